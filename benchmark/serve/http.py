"""What the server's routes share: the state, the answers with their security headers, who is asking."""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse

from benchmark.formats import GroundTruth
from benchmark.serve.board import Board
from benchmark.serve.config import Phase, ServerConfig
from benchmark.serve.intake import LimitError
from benchmark.serve.pool import WorkerPool
from benchmark.serve.teams import Team, authenticate
from benchmark.serve.uploads import UploadError

TOKEN_COOKIE = "bench_token"
SECURITY_HEADERS = {"Content-Security-Policy": "default-src 'none'; style-src 'unsafe-inline'; img-src data:; "
                    "form-action 'self'; frame-ancestors 'none'", "X-Content-Type-Options": "nosniff",
                    "Referrer-Policy": "no-referrer"}
AUTH_STATUS = {"missing": 401, "invalid": 401, "revoked": 403}
AUTH_TEXT = {"missing": "no token: send 'Authorization: Bearer <team token>'",
             "invalid": "the token is not valid", "revoked": "the team's token has been revoked"}


@dataclass
class State:
    """What the handlers share: the settings, the database, each phase's ground truth (for the checker) and
    board, the workers."""

    config: ServerConfig
    engine: Any
    ground_truths: dict[str, GroundTruth]
    boards: dict[str, Board]
    pool: WorkerPool | None = None


def state_of(request: Request) -> State:
    """The application's :class:`State`."""
    return request.app.state.serve


def html(text: str, status: int = 200, **kwargs: Any) -> HTMLResponse:
    """An HTML answer with the security headers."""
    return HTMLResponse(text, status, headers=SECURITY_HEADERS, **kwargs)


def json_answer(value: Any, status: int = 200, headers: dict[str, str] | None = None) -> JSONResponse:
    """A JSON answer with the security headers."""
    return JSONResponse(value, status, headers={**SECURITY_HEADERS, **(headers or {})})


def refusal(error: UploadError) -> JSONResponse:
    """The JSON answer to a refused request (429 with ``Retry-After`` and ``reset_at``)."""
    headers, body = {}, {"error": str(error)}
    if isinstance(error, LimitError):
        headers["Retry-After"] = str(max(1, int(error.reset_at - time.time())))
        body["reset_at"] = error.reset_at
    return json_answer(body, error.status, headers)


def bearer(request: Request) -> str | None:
    """The request's bearer token, if any."""
    scheme, _, token = request.headers.get("authorization", "").partition(" ")
    return token.strip() if scheme.lower() == "bearer" and token.strip() else None


def team_of(state: State, token: str | None) -> Team:
    """The team of ``token``.

    Raises:
        UploadError: 401 no or a wrong token, 403 a revoked one.
    """
    team, why = authenticate(state.engine, token)
    if team is None:
        raise UploadError(AUTH_STATUS[why], AUTH_TEXT[why])
    return team


def owner(request: Request) -> Team:
    """The calling team, by its bearer token or the upload form's cookie (raises as :func:`team_of`)."""
    return team_of(state_of(request), bearer(request) or request.cookies.get(TOKEN_COOKIE))


def phase_of(state: State, name: str | None) -> Phase:
    """The phase called ``name`` (None: the current one).

    Raises:
        UploadError: 404 for a phase the server does not have.
    """
    from benchmark.errors import BenchmarkError

    try:
        return state.config.phase(name or None)
    except BenchmarkError as error:
        raise UploadError(404, str(error)) from error
