"""The challenge server's web application (Starlette): the board, uploads over the API and a form, the
owner's pages, health.

No route serves a file: the board and pages are rendered from the database and the score cache, and
nothing under the challenge folder (the ground truth, stored submissions) is reachable by any path.
The request handlers receive and check uploads; the scoring happens in the worker processes.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse, RedirectResponse, Response
from starlette.routing import Route

from benchmark.formats import GroundTruth
from benchmark.serve.board import Board
from benchmark.serve.config import ServerConfig
from benchmark.serve.intake import (
    LimitError,
    accept,
    check_limits,
    load_private_ground_truth,
    owned_submission,
    team_submissions,
)
from benchmark.serve.pages import board_page, render, result_tables, retention_plots
from benchmark.serve.pool import WorkerPool
from benchmark.serve.selection import clear_selection, select_submission, selected_id
from benchmark.serve.teams import Team, authenticate
from benchmark.serve.uploads import UploadError, receive

log = logging.getLogger(__name__)

TOKEN_COOKIE = "bench_token"
SECURITY_HEADERS = {"Content-Security-Policy": "default-src 'none'; style-src 'unsafe-inline'; img-src data:; "
                    "form-action 'self'; "
                    "frame-ancestors 'none'", "X-Content-Type-Options": "nosniff", "Referrer-Policy": "no-referrer"}
AUTH_STATUS = {"missing": 401, "invalid": 401, "revoked": 403}
AUTH_TEXT = {"missing": "no token: send 'Authorization: Bearer <team token>'",
             "invalid": "the token is not valid", "revoked": "the team's token has been revoked"}


@dataclass
class State:
    """What the handlers share: the settings, the database, the ground truth (for the checker), the board."""

    config: ServerConfig
    engine: Any
    ground_truth: GroundTruth
    board: Board
    pool: WorkerPool | None = None


def _html(text: str, status: int = 200, **kwargs: Any) -> HTMLResponse:
    return HTMLResponse(text, status, headers=SECURITY_HEADERS, **kwargs)


def _json(value: Any, status: int = 200, headers: dict[str, str] | None = None) -> JSONResponse:
    return JSONResponse(value, status, headers={**SECURITY_HEADERS, **(headers or {})})


def _bearer(request: Request) -> str | None:
    scheme, _, token = request.headers.get("authorization", "").partition(" ")
    return token.strip() if scheme.lower() == "bearer" and token.strip() else None


def _team(state: State, token: str | None) -> Team:
    team, why = authenticate(state.engine, token)
    if team is None:
        raise UploadError(AUTH_STATUS[why], AUTH_TEXT[why])
    return team


def _refusal(error: UploadError) -> dict[str, Any]:
    headers = {}
    if isinstance(error, LimitError):
        headers["Retry-After"] = str(max(1, int(error.reset_at - time.time())))
    return {"status": error.status, "headers": headers,
            "body": {"error": str(error), **({"reset_at": error.reset_at} if isinstance(error, LimitError) else {})}}


async def _receive_and_accept(request: Request, state: State, team_of: Any) -> Any:
    """Receive the body (``team_of(fields)`` authorises before the file is written) and accept the file."""
    config = state.config
    holder: dict[str, Team] = {}

    def before_file(fields: Any) -> None:
        holder["team"] = team = team_of(fields)
        check_limits(config, state.engine, team)

    config.tmp_dir.mkdir(parents=True, exist_ok=True)
    upload = await receive(request.stream(), request.headers.get("content-type", ""),
                           request.headers.get("content-length"), config.tmp_dir, config.max_upload_bytes,
                           before_file)
    accepted = await run_in_threadpool(accept, config, state.engine, holder["team"], upload, state.ground_truth)
    return holder["team"], accepted, upload.fields


async def api_submit(request: Request) -> Response:
    """``POST /api/submissions``: 202 queued, 422 rejected with every reason, 401/403/413/415/429 refused."""
    state: State = request.app.state.serve
    try:
        team = _team(state, _bearer(request))  # before a byte of the body is read
        _, accepted, _ = await _receive_and_accept(request, state, lambda fields: team)
    except UploadError as error:
        refusal = _refusal(error)
        return _json(refusal["body"], refusal["status"], refusal["headers"])
    body = {"id": accepted.submission_id, "status": accepted.status, "sha256": accepted.sha256,
            "reasons": list(accepted.reasons), "url": f"/submissions/{accepted.submission_id}"}
    return _json(body, 202 if accepted.status == "queued" else 422)


async def form_submit(request: Request) -> Response:
    """``POST /submit``: the upload form (token field first, then the file); answers with the form again."""
    state: State = request.app.state.serve
    title = "Submit"
    try:
        _, accepted, fields = await _receive_and_accept(request, state,
                                                        lambda fields: _team(state, fields.get("token")))
    except UploadError as error:
        return _html(render("submit.html", title=title, message=str(error), reasons=[], submission_id=None),
                     error.status)
    message = (f"accepted: submission {accepted.submission_id} is queued for scoring" if accepted.status == "queued"
               else f"rejected: submission {accepted.submission_id} cannot be scored")
    response = _html(render("submit.html", title=title, message=message, reasons=list(accepted.reasons),
                            submission_id=accepted.submission_id), 202 if accepted.status == "queued" else 422)
    response.set_cookie(TOKEN_COOKIE, fields.get("token", ""), httponly=True, samesite="strict",
                        secure=request.url.scheme == "https")
    return response


def submit_page(request: Request) -> Response:
    """``GET /submit``: the upload form."""
    return _html(render("submit.html", title="Submit", message="", reasons=[], submission_id=None))


def board(request: Request) -> Response:
    """``GET /``: the public board."""
    state: State = request.app.state.serve
    return _html(state.board.view(state.engine, "html"))


def board_json(record: Any) -> str:
    """The board's record as ``bench leaderboard`` writes leaderboard.json, without its indentation (an
    indented dump takes the pure-Python encoder: a minute at a thousand entries)."""
    value = record.to_json_dict() if record is not None else {"entries": [], "tables": {}}
    return json.dumps(value, allow_nan=False, separators=(",", ":")) + "\n"


def api_leaderboard(request: Request) -> Response:
    """``GET /api/leaderboard``: the board's record, as ``bench leaderboard`` writes leaderboard.json."""
    state: State = request.app.state.serve
    return Response(state.board.view(state.engine, "json"), media_type="application/json", headers=SECURITY_HEADERS)


def health(request: Request) -> Response:
    """``GET /health``: submissions by status and running workers."""
    from sqlalchemy import func, select

    from benchmark.serve.db import submissions

    state: State = request.app.state.serve
    with state.engine.connect() as db:
        counts = dict(db.execute(select(submissions.c.status, func.count()).group_by(submissions.c.status)).all())
    workers = state.pool.alive() if state.pool else 0
    return _json({"status": "ok", "workers": workers, "submissions": counts})


def _owner(request: Request, state: State) -> Team:
    return _team(state, _bearer(request) or request.cookies.get(TOKEN_COOKIE))


def _own_row(request: Request) -> tuple[State, Any, Any]:
    """The state, the requested submission of the caller's team (or None) and the caller's team."""
    state: State = request.app.state.serve
    team = _owner(request, state)
    raw = request.path_params["submission_id"]
    return state, owned_submission(state.engine, team.id, raw), team


def _evaluation(state: State, row: Any) -> Any:
    from benchmark.leaderboard.cache import cache_key

    if row.status != "scored":
        return None
    cached = state.board.cache.get(cache_key(row.sha256, state.board.ground_truth.sha256,
                                             state.config.leaderboard.scoring_config()))
    return cached


def submission_page(request: Request) -> Response:
    """``GET /submissions/ID``: the owner's page (bearer token, or the form's cookie); 404 for anyone else."""
    from benchmark.report.display import fmt

    try:
        state, row, team = _own_row(request)
    except UploadError as error:
        return _html(render("submit.html", title="Sign in", message=str(error), reasons=[], submission_id=None),
                     error.status)
    if row is None:
        return _html(render("submit.html", title="Not found", message="no such submission of your team",
                            reasons=[], submission_id=None), 404)
    cached = _evaluation(state, row)
    metadata = sorted((str(k), json.dumps(v) if not isinstance(v, str) else v)
                      for k, v in (cached.metadata if cached else {}).items())
    selected = selected_id(state.engine, team.id)
    plots = retention_plots(cached.result, state.config.leaderboard.curve_points) if cached else []
    return _html(render("submission.html", title=f"Submission {row.id}", row=row, team=team.name,
                        score=fmt(row.score), reasons=[r for r in row.reasons.splitlines() if r],
                        tables=result_tables(cached.result if cached else None), metadata=metadata,
                        selected=selected == row.id, chosen=selected is not None, plots=plots))


def _row_json(row: Any, selected: int | None) -> dict[str, Any]:
    return {"id": row.id, "file_name": row.file_name, "sha256": row.sha256, "n_bytes": row.n_bytes,
            "status": row.status, "score_r_auc_cnll": row.score, "created_at": row.created_at,
            "selected": row.id == selected, "reasons": [r for r in row.reasons.splitlines() if r]}


def api_submission(request: Request) -> Response:
    """``GET /api/submissions/ID``: the owner's submission as JSON; 404 for anyone else's."""
    try:
        state, row, team = _own_row(request)
    except UploadError as error:
        return _json({"error": str(error)}, error.status)
    if row is None:
        return _json({"error": "no such submission of your team"}, 404)
    return _json(_row_json(row, selected_id(state.engine, team.id)))


def api_submissions(request: Request) -> Response:
    """``GET /api/submissions``: the caller's team's submissions, newest first."""
    state: State = request.app.state.serve
    try:
        team = _owner(request, state)
    except UploadError as error:
        return _json({"error": str(error)}, error.status)
    selected = selected_id(state.engine, team.id)
    return _json({"team": team.name, "selected": selected,
                  "submissions": [_row_json(r, selected) for r in team_submissions(state.engine, team.id)]})


def api_select(request: Request) -> Response:
    """``POST /api/submissions/ID/select``: show this scored submission on the board instead of the team's
    best; ``DELETE`` the same path: show the best again. 404 for another team's, 409 for one not scored."""
    state: State = request.app.state.serve
    try:
        team = _owner(request, state)
        if request.method == "DELETE":
            clear_selection(state.engine, team)
        else:
            select_submission(state.engine, team, request.path_params["submission_id"])
    except UploadError as error:
        return _json({"error": str(error)}, error.status)
    return _json({"team": team.name, "selected": selected_id(state.engine, team.id)})


async def form_select(request: Request) -> Response:
    """``POST /submissions/ID/select`` (the owner's page): ``show=this`` selects it, ``show=best`` clears the
    selection; answers with the page again."""
    state: State = request.app.state.serve
    form = await request.form(max_files=0, max_fields=4)
    try:
        team = _owner(request, state)
        if form.get("show") == "best":
            clear_selection(state.engine, team)
        else:
            select_submission(state.engine, team, request.path_params["submission_id"])
    except UploadError as error:
        return _html(render("submit.html", title="Not shown", message=str(error), reasons=[], submission_id=None),
                     error.status)
    return RedirectResponse(f"/submissions/{request.path_params['submission_id']}", 303, headers=SECURITY_HEADERS)


async def _supervise(state: State) -> None:
    while True:
        await asyncio.sleep(1.0)
        await run_in_threadpool(state.pool.check)
        try:
            await run_in_threadpool(state.board.refresh, state.engine)
        except Exception:  # noqa: BLE001 (a request builds it again and answers with the error)
            log.exception("the board could not be built")


def create_app(config: ServerConfig, start_workers: bool = True) -> Starlette:
    """The application: loads the ground truth once, requeues what a stopped server was scoring, and (with
    ``start_workers``) runs the scoring workers for its life.

    Raises:
        BenchmarkError: the ground truth or the database cannot be opened.
    """
    from benchmark.io import file_sha256
    from benchmark.leaderboard import GroundTruthInfo
    from benchmark.serve.db import connect
    from benchmark.serve.queue import requeue

    engine = connect(config.database_url())
    ground_truth = load_private_ground_truth(config.ground_truth)
    info = GroundTruthInfo(config.ground_truth.name, file_sha256(config.ground_truth), int(ground_truth.n),
                           int(np.sum(ground_truth.is_ood)))
    views = {"html": lambda record: board_page(record, "Leaderboard"), "json": board_json}
    state = State(config, engine, ground_truth, Board(config, info, views))

    @contextlib.asynccontextmanager
    async def lifespan(app: Starlette):  # noqa: ANN202
        requeue(engine)  # what the last server was scoring when it stopped
        task = None
        if start_workers:
            state.pool = WorkerPool(config, engine)
            state.pool.start()
            task = asyncio.create_task(_supervise(state))
        yield
        if task is not None:
            task.cancel()
            state.pool.stop()

    routes = [Route("/", board), Route("/health", health), Route("/submit", submit_page, methods=["GET"]),
              Route("/submit", form_submit, methods=["POST"]), Route("/api/leaderboard", api_leaderboard),
              Route("/api/submissions", api_submit, methods=["POST"]),
              Route("/api/submissions", api_submissions, methods=["GET"]),
              Route("/api/submissions/{submission_id:int}", api_submission),
              Route("/api/submissions/{submission_id:int}/select", api_select, methods=["POST", "DELETE"]),
              Route("/submissions/{submission_id:int}", submission_page),
              Route("/submissions/{submission_id:int}/select", form_select, methods=["POST"])]
    app = Starlette(routes=routes, lifespan=lifespan)
    app.state.serve = state
    return app
