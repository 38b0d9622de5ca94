"""The challenge server's web application (Starlette): each phase's board, uploads over the API and a form,
health; the owner's routes are :mod:`benchmark.serve.owner`'s.

No route serves a file: the boards and pages are rendered from the database and the score cache, and
nothing under the challenge folder (the ground truths, stored submissions) is reachable by any path.
The request handlers receive and check uploads; the scoring happens in the worker processes.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from typing import Any

import numpy as np
from starlette.applications import Starlette
from starlette.concurrency import run_in_threadpool
from starlette.requests import Request
from starlette.responses import Response
from starlette.routing import Route

from benchmark.serve import owner
from benchmark.serve.board import Board
from benchmark.serve.config import Phase, ServerConfig
from benchmark.serve.http import (
    SECURITY_HEADERS,
    TOKEN_COOKIE,
    State,
    bearer,
    html,
    json_answer,
    phase_of,
    refusal,
    state_of,
    team_of,
)
from benchmark.serve.intake import accept, check_limits, load_private_ground_truth
from benchmark.serve.pages import board_page, render
from benchmark.serve.pool import WorkerPool
from benchmark.serve.teams import Team
from benchmark.serve.uploads import UploadError, receive

log = logging.getLogger(__name__)


async def _receive_and_accept(request: Request, state: State, team_from: Any, phase_name: str | None) -> Any:
    """Receive the body and accept the file for its phase: ``team_from(fields)`` authorises, and the phase
    (``phase_name``, else the form's ``phase`` field, else the current one) is checked, before the file is
    written."""
    config = state.config
    holder: dict[str, Any] = {}

    def before_file(fields: Any) -> None:
        holder["team"] = team = team_from(fields)
        holder["phase"] = phase = phase_of(state, phase_name or fields.get("phase"))
        check_limits(state.engine, team, phase)

    config.tmp_dir.mkdir(parents=True, exist_ok=True)
    upload = await receive(request.stream(), request.headers.get("content-type", ""),
                           request.headers.get("content-length"), config.tmp_dir, config.max_upload_bytes,
                           before_file)
    phase: Phase = holder["phase"]
    accepted = await run_in_threadpool(accept, config, state.engine, holder["team"], upload, phase,
                                       state.ground_truths[phase.name])
    return holder["team"], accepted, upload.fields


async def api_submit(request: Request) -> Response:
    """``POST /api/submissions[?phase=NAME]``: 202 queued, 422 rejected with every reason,
    401/403/404/413/415/429 refused (403 also for a closed phase)."""
    state = state_of(request)
    try:
        team: Team = team_of(state, bearer(request))  # before a byte of the body is read
        phase_of(state, request.query_params.get("phase"))
        _, accepted, _ = await _receive_and_accept(request, state, lambda fields: team,
                                                   request.query_params.get("phase"))
    except UploadError as error:
        return refusal(error)
    body = {"id": accepted.submission_id, "status": accepted.status, "sha256": accepted.sha256,
            "phase": accepted.phase, "reasons": list(accepted.reasons), "url": f"/submissions/{accepted.submission_id}"}
    return json_answer(body, 202 if accepted.status == "queued" else 422)


def _submit_page(state: State, message: str = "", reasons: tuple[str, ...] = (), submission_id: int | None = None,
                 status: int = 200) -> Response:
    open_phases = [p.name for p in state.config.phases if p.open]
    return html(render("submit.html", title="Submit", message=message, reasons=list(reasons),
                       submission_id=submission_id, phases=open_phases,
                       current=state.config.phase(None).name), status)


async def form_submit(request: Request) -> Response:
    """``POST /submit``: the upload form (token and phase fields first, then the file); answers with the form."""
    state = state_of(request)
    try:
        _, accepted, fields = await _receive_and_accept(request, state,
                                                        lambda fields: team_of(state, fields.get("token")), None)
    except UploadError as error:
        return _submit_page(state, str(error), status=error.status)
    message = (f"accepted: submission {accepted.submission_id} is queued for scoring in phase {accepted.phase!r}"
               if accepted.status == "queued" else f"rejected: submission {accepted.submission_id} cannot be scored")
    response = _submit_page(state, message, accepted.reasons, accepted.submission_id,
                            202 if accepted.status == "queued" else 422)
    response.set_cookie(TOKEN_COOKIE, fields.get("token", ""), httponly=True, samesite="strict",
                        secure=request.url.scheme == "https")
    return response


def submit_page(request: Request) -> Response:
    """``GET /submit``: the upload form."""
    return _submit_page(state_of(request))


def board(request: Request) -> Response:
    """``GET /`` (the current phase's board) and ``GET /phases/NAME`` (any phase's)."""
    state = state_of(request)
    try:
        phase = phase_of(state, request.path_params.get("phase"))
    except UploadError as error:
        return html(render("message.html", title="Not found", message=str(error)), 404)
    return html(state.boards[phase.name].view(state.engine, "html"))


def board_json(record: Any) -> str:
    """The board's record as ``bench leaderboard`` writes leaderboard.json, without its indentation (an
    indented dump takes the pure-Python encoder: a minute at a thousand entries)."""
    value = record.to_json_dict() if record is not None else {"entries": [], "tables": {}}
    return json.dumps(value, allow_nan=False, separators=(",", ":")) + "\n"


def api_leaderboard(request: Request) -> Response:
    """``GET /api/leaderboard[?phase=NAME]``: a phase's board record, as ``bench leaderboard`` writes
    leaderboard.json (the current phase's by default)."""
    state = state_of(request)
    try:
        phase = phase_of(state, request.query_params.get("phase"))
    except UploadError as error:
        return refusal(error)
    return Response(state.boards[phase.name].view(state.engine, "json"), media_type="application/json",
                    headers=SECURITY_HEADERS)


def health(request: Request) -> Response:
    """``GET /health``: submissions by status, running workers, the phases."""
    from sqlalchemy import func, select

    from benchmark.serve.db import submissions

    state = state_of(request)
    with state.engine.connect() as db:
        counts = dict(db.execute(select(submissions.c.status, func.count()).group_by(submissions.c.status)).all())
    workers = state.pool.alive() if state.pool else 0
    phases = [{"name": p.name, "open": p.open, "current": p == state.config.phase(None)} for p in state.config.phases]
    return json_answer({"status": "ok", "workers": workers, "submissions": counts, "phases": phases})


async def _supervise(state: State) -> None:
    while True:
        await asyncio.sleep(1.0)
        await run_in_threadpool(state.pool.check)
        for phase_board in state.boards.values():
            try:
                await run_in_threadpool(phase_board.refresh, state.engine)
            except Exception:  # noqa: BLE001 (a request builds it again and answers with the error)
                log.exception("the board of phase %r could not be built", phase_board.phase)


def _boards(config: ServerConfig) -> tuple[dict[str, Any], dict[str, Board]]:
    """Each phase's ground truth (loaded once) and board."""
    from benchmark.io import file_sha256
    from benchmark.leaderboard import GroundTruthInfo

    truths, boards = {}, {}
    links = [(p.name, f"/phases/{p.name}") for p in config.phases]
    for phase in config.phases:
        truths[phase.name] = gt = load_private_ground_truth(phase.ground_truth)
        info = GroundTruthInfo(phase.ground_truth.name, file_sha256(phase.ground_truth), int(gt.n),
                               int(np.sum(gt.is_ood)))
        title = "Leaderboard" if len(config.phases) == 1 else f"Leaderboard: phase {phase.name}"
        views = {"html": lambda record, title=title, phase=phase: board_page(record, title, phase, links),
                 "json": board_json}
        boards[phase.name] = Board(config, phase.name, info, views)
    return truths, boards


def create_app(config: ServerConfig, start_workers: bool = True) -> Starlette:
    """The application: loads each phase's ground truth once, requeues what a stopped server was scoring,
    and (with ``start_workers``) runs the scoring workers for its life.

    Raises:
        BenchmarkError: a ground truth or the database cannot be opened.
    """
    from benchmark.serve.db import connect
    from benchmark.serve.queue import requeue

    engine = connect(config.database_url())
    truths, boards = _boards(config)
    state = State(config, engine, truths, boards)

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

    routes = [Route("/", board), Route("/phases/{phase}", board), Route("/health", health),
              Route("/submit", submit_page, methods=["GET"]), Route("/submit", form_submit, methods=["POST"]),
              Route("/api/leaderboard", api_leaderboard),
              Route("/api/submissions", api_submit, methods=["POST"]),
              Route("/api/submissions", owner.api_submissions, methods=["GET"]),
              Route("/api/submissions/{submission_id:int}", owner.api_submission),
              Route("/api/submissions/{submission_id:int}/select", owner.api_select, methods=["POST", "DELETE"]),
              Route("/submissions/{submission_id:int}", owner.submission_page),
              Route("/submissions/{submission_id:int}/select", owner.form_select, methods=["POST"])]
    app = Starlette(routes=routes, lifespan=lifespan)
    app.state.serve = state
    return app
