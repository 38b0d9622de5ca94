"""Which of its scored submissions a team shows on a phase's board: the one it selected, else its best.

A team's best is its lowest R-AUC cNLL, the earlier submission on a tie. A selection names one scored
submission of the team; while that submission is not scored (a rescore is under way, or the workers
rejected it) the board shows the team's best instead, and the selection holds again once it is.
"""

from __future__ import annotations

import time
from typing import Any

from sqlalchemy import Engine, and_, delete, insert, select

from benchmark.serve.db import selections, submissions, teams
from benchmark.serve.teams import Team
from benchmark.serve.uploads import UploadError


def shown_submissions(engine: Engine, phase: str) -> list[Any]:
    """(name, id, sha256, suffix, score) of the submission each visible team shows in ``phase``; by team name."""
    query = (select(teams.c.name, submissions.c.id, submissions.c.sha256, submissions.c.suffix,
                    submissions.c.score, selections.c.submission_id.label("selected"))
             .join(teams, teams.c.id == submissions.c.team_id)
             .outerjoin(selections, and_(selections.c.team_id == teams.c.id, selections.c.phase == phase))
             .where(and_(submissions.c.status == "scored", submissions.c.phase == phase,
                         teams.c.hidden.is_(False)))
             .order_by(teams.c.name, submissions.c.score, submissions.c.id))
    shown: dict[str, Any] = {}
    with engine.connect() as db:
        for row in db.execute(query):
            if row.id == row.selected or row.name not in shown:
                shown[row.name] = row
    return list(shown.values())


def selected_ids(engine: Engine, team_id: int) -> dict[str, int]:
    """Phase -> the submission the team selected there (a phase it selected none in is absent)."""
    with engine.connect() as db:
        return dict(db.execute(select(selections.c.phase, selections.c.submission_id)
                               .where(selections.c.team_id == team_id)).all())


def _own(db: Any, team: Team, submission_id: int) -> Any:
    row = db.execute(select(submissions.c.status, submissions.c.phase).where(and_(
        submissions.c.id == submission_id, submissions.c.team_id == team.id))).first()
    if row is None:
        raise UploadError(404, f"team {team.name!r} has no submission {submission_id}")
    return row


def select_submission(engine: Engine, team: Team, submission_id: int) -> None:
    """Show ``submission_id`` on its phase's board for ``team``.

    Raises:
        UploadError: 404 when the team has no such submission, 409 when it is not scored.
    """
    with engine.begin() as db:
        row = _own(db, team, submission_id)
        if row.status != "scored":
            raise UploadError(409, f"submission {submission_id} is {row.status}: only a scored submission can be "
                              "shown on the board")
        db.execute(delete(selections).where(and_(selections.c.team_id == team.id, selections.c.phase == row.phase)))
        db.execute(insert(selections).values(team_id=team.id, phase=row.phase, submission_id=submission_id,
                                             selected_at=time.time()))


def clear_selection(engine: Engine, team: Team, submission_id: int) -> None:
    """Show the team's best submission again on the board of ``submission_id``'s phase.

    Raises:
        UploadError: 404 when the team has no such submission.
    """
    with engine.begin() as db:
        row = _own(db, team, submission_id)
        db.execute(delete(selections).where(and_(selections.c.team_id == team.id, selections.c.phase == row.phase)))
