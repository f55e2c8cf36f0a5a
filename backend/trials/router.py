"""Testing sessions and their trials, scoped to the caller's team."""

from __future__ import annotations

from datetime import UTC, datetime

from fastapi import APIRouter, status
from sqlalchemy.orm import Session

from backend.db.models import Athlete, TrainingSession, Trial, TrialKind, User
from backend.http.deps import DB, CurrentUser, get_owned, scoped
from backend.http.items import item_routes
from backend.http.pagination import Page, PageParams, paginate
from backend.trials.schemas import (
    SessionIn,
    SessionOut,
    SessionPatch,
    TrialIn,
    TrialOut,
    TrialPatch,
)

router = APIRouter(prefix="/api", tags=["sessions and trials"])


@router.post("/sessions", response_model=SessionOut, status_code=status.HTTP_201_CREATED)
def create_session(body: SessionIn, user: CurrentUser, db: DB) -> TrainingSession:
    get_owned(db, Athlete, body.athlete_id, user)
    row = TrainingSession(
        team_id=user.team_id,
        athlete_id=body.athlete_id,
        date=body.date or datetime.now(UTC),
        location=body.location,
        notes=body.notes,
    )
    db.add(row)
    db.flush()
    return row


@router.get("/sessions", response_model=Page[SessionOut])
def list_sessions(
    user: CurrentUser,
    db: DB,
    page: PageParams,
    athlete_id: int | None = None,
) -> dict:
    q = scoped(TrainingSession, user)
    if athlete_id is not None:
        q = q.where(TrainingSession.athlete_id == athlete_id)
    return paginate(db, q, TrainingSession.date.desc(), page)


def _trial(user: User, db: Session, body: TrialIn) -> Trial:
    session = get_owned(db, TrainingSession, body.session_id, user)
    row = Trial(team_id=user.team_id, athlete_id=session.athlete_id, **body.model_dump())
    db.add(row)
    db.flush()
    return row


@router.post("/trials", response_model=TrialOut, status_code=status.HTTP_201_CREATED)
def create_trial(body: TrialIn, user: CurrentUser, db: DB) -> Trial:
    return _trial(user, db, body)


@router.get("/trials", response_model=Page[TrialOut])
def list_trials(
    user: CurrentUser,
    db: DB,
    page: PageParams,
    session_id: int | None = None,
    athlete_id: int | None = None,
    kind: TrialKind | None = None,
) -> dict:
    q = scoped(Trial, user)
    if session_id is not None:
        q = q.where(Trial.session_id == session_id)
    if athlete_id is not None:
        q = q.where(Trial.athlete_id == athlete_id)
    if kind is not None:
        q = q.where(Trial.kind == kind)
    return paginate(db, q, Trial.id, page)


item_routes(router, "/sessions", TrainingSession, SessionOut, SessionPatch)
item_routes(router, "/trials", Trial, TrialOut, TrialPatch)
