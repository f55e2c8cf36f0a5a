"""Creating training sessions and trials (the API and the pages share this)."""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy.orm import Session

from backend.db.models import Athlete, TrainingSession, Trial, TrialKind, User
from backend.http.deps import get_owned


def create_session(
    db: Session,
    user: User,
    athlete_id: int,
    date: datetime | None = None,
    location: str = "",
    notes: str = "",
) -> TrainingSession:
    get_owned(db, Athlete, athlete_id, user)
    row = TrainingSession(
        team_id=user.team_id,
        athlete_id=athlete_id,
        date=date or datetime.now(UTC),
        location=location,
        notes=notes,
    )
    db.add(row)
    db.flush()
    return row


def create_trial(
    db: Session, user: User, session_id: int, kind: TrialKind, label: str = "", notes: str = ""
) -> Trial:
    session = get_owned(db, TrainingSession, session_id, user)
    row = Trial(
        team_id=user.team_id,
        athlete_id=session.athlete_id,
        session_id=session_id,
        kind=kind,
        label=label,
        notes=notes,
    )
    db.add(row)
    db.flush()
    return row
