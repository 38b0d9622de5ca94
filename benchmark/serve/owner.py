"""A team's own view: its submissions (page and API), and which one each phase's board shows.

A team sees only its own submissions: another team's is answered 404, as one that does not exist.
"""

from __future__ import annotations

import json
from typing import Any

from starlette.requests import Request
from starlette.responses import RedirectResponse, Response

from benchmark.serve.http import SECURITY_HEADERS, State, html, json_answer, owner, phase_of, state_of
from benchmark.serve.intake import owned_submission, team_submissions
from benchmark.serve.pages import render, result_tables, retention_plots
from benchmark.serve.selection import clear_selection, select_submission, selected_ids
from benchmark.serve.uploads import UploadError

NOT_FOUND = "no such submission of your team"


def _own_row(request: Request) -> tuple[State, Any, Any]:
    """The state, the requested submission of the caller's team (or None) and the caller's team."""
    state, team = state_of(request), owner(request)
    return state, owned_submission(state.engine, team.id, request.path_params["submission_id"]), team


def _evaluation(state: State, row: Any) -> Any:
    """The cached score of a scored row against its phase's ground truth, or None."""
    from benchmark.leaderboard.cache import cache_key

    board = state.boards.get(row.phase)
    if row.status != "scored" or board is None:
        return None
    return board.cache.get(cache_key(row.sha256, board.ground_truth.sha256, state.config.leaderboard.scoring_config()))


def submission_page(request: Request) -> Response:
    """``GET /submissions/ID``: the owner's page (bearer token, or the form's cookie): every metric on each
    subset, the retention curves, the metadata, and whether the board shows it; 404 for anyone else."""
    from benchmark.report.display import fmt

    try:
        state, row, team = _own_row(request)
    except UploadError as error:
        return html(render("message.html", title="Sign in", message=str(error)), error.status)
    if row is None:
        return html(render("message.html", title="Not found", message=NOT_FOUND), 404)
    cached = _evaluation(state, row)
    metadata = sorted((str(k), json.dumps(v) if not isinstance(v, str) else v)
                      for k, v in (cached.metadata if cached else {}).items())
    selected = selected_ids(state.engine, team.id).get(row.phase)
    plots = retention_plots(cached.result, state.config.leaderboard.curve_points) if cached else []
    return html(render("submission.html", title=f"Submission {row.id}", row=row, team=team.name,
                       score=fmt(row.score), reasons=[r for r in row.reasons.splitlines() if r],
                       tables=result_tables(cached.result if cached else None), metadata=metadata,
                       selected=selected == row.id, chosen=selected is not None, plots=plots))


def _row_json(row: Any, selected: dict[str, int]) -> dict[str, Any]:
    return {"id": row.id, "phase": row.phase, "file_name": row.file_name, "sha256": row.sha256,
            "n_bytes": row.n_bytes, "status": row.status, "score_r_auc_cnll": row.score,
            "created_at": row.created_at, "selected": selected.get(row.phase) == row.id,
            "reasons": [r for r in row.reasons.splitlines() if r]}


def api_submission(request: Request) -> Response:
    """``GET /api/submissions/ID``: the owner's submission as JSON; 404 for anyone else's."""
    try:
        state, row, team = _own_row(request)
    except UploadError as error:
        return json_answer({"error": str(error)}, error.status)
    if row is None:
        return json_answer({"error": NOT_FOUND}, 404)
    return json_answer(_row_json(row, selected_ids(state.engine, team.id)))


def api_submissions(request: Request) -> Response:
    """``GET /api/submissions[?phase=NAME]``: the caller's team's submissions (of one phase), newest first,
    and the submission it selected in each phase."""
    state = state_of(request)
    try:
        team = owner(request)
        phase = request.query_params.get("phase")
        if phase is not None:
            phase_of(state, phase)
    except UploadError as error:
        return json_answer({"error": str(error)}, error.status)
    selected = selected_ids(state.engine, team.id)
    rows = [r for r in team_submissions(state.engine, team.id) if phase is None or r.phase == phase]
    return json_answer({"team": team.name, "selected": selected, "submissions": [_row_json(r, selected) for r in rows]})


def api_select(request: Request) -> Response:
    """``POST /api/submissions/ID/select``: show this scored submission on its phase's board instead of the
    team's best; ``DELETE`` the same path: show the best again. 404 for another team's, 409 for one not
    scored."""
    state = state_of(request)
    try:
        team, submission_id = owner(request), request.path_params["submission_id"]
        if request.method == "DELETE":
            clear_selection(state.engine, team, submission_id)
        else:
            select_submission(state.engine, team, submission_id)
    except UploadError as error:
        return json_answer({"error": str(error)}, error.status)
    return json_answer({"team": team.name, "selected": selected_ids(state.engine, team.id)})


async def form_select(request: Request) -> Response:
    """``POST /submissions/ID/select`` (the owner's page): ``show=this`` selects it, ``show=best`` clears the
    selection; answers with a redirect to the page."""
    state = state_of(request)
    form = await request.form(max_files=0, max_fields=4)
    try:
        team, submission_id = owner(request), request.path_params["submission_id"]
        if form.get("show") == "best":
            clear_selection(state.engine, team, submission_id)
        else:
            select_submission(state.engine, team, submission_id)
    except UploadError as error:
        return html(render("message.html", title="Not shown", message=str(error)), error.status)
    return RedirectResponse(f"/submissions/{submission_id}", 303, headers=SECURITY_HEADERS)
