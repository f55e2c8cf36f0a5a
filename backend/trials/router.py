"""Testing sessions and their trials, scoped to the caller's team."""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Annotated

from fastapi import APIRouter, Query, status
from sqlalchemy.orm import Session

from backend.db.models import Athlete, TrainingSession, Trial, TrialKind, User
from backend.http.deps import DB, CurrentUser, get_owned, scoped
from backend.http.pagination import Page, paginate
from backend.trials.schemas import (
    SessionIn,
    SessionOut,
    SessionPatch,
    TrialIn,
    TrialOut,
    TrialPatch,
)

router = APIRouter(prefix="/api", tags=["sessions and trials"])

Limit = Annotated[int, Query(ge=1, le=200)]
Offset = Annotated[int, Query(ge=0)]


def _patch(row: object, body) -> None:  # noqa: ANN001
    for key, value in body.model_dump(exclude_unset=True).items():
        setattr(row, key, value)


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
    limit: Limit = 50,
    offset: Offset = 0,
    athlete_id: int | None = None,
) -> dict:
    q = scoped(TrainingSession, user)
    if athlete_id is not None:
        q = q.where(TrainingSession.athlete_id == athlete_id)
    return paginate(db, q, TrainingSession.date.desc(), limit, offset)


@router.get("/sessions/{session_id}", response_model=SessionOut)
def get_session(session_id: int, user: CurrentUser, db: DB) -> TrainingSession:
    return get_owned(db, TrainingSession, session_id, user)


@router.patch("/sessions/{session_id}", response_model=SessionOut)
def update_session(
    session_id: int, body: SessionPatch, user: CurrentUser, db: DB
) -> TrainingSession:
    row = get_owned(db, TrainingSession, session_id, user)
    _patch(row, body)
    return row


@router.delete("/sessions/{session_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_session(session_id: int, user: CurrentUser, db: DB) -> None:
    db.delete(get_owned(db, TrainingSession, session_id, user))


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
    limit: Limit = 50,
    offset: Offset = 0,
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
    return paginate(db, q, Trial.id, limit, offset)


@router.get("/trials/{trial_id}", response_model=TrialOut)
def get_trial(trial_id: int, user: CurrentUser, db: DB) -> Trial:
    return get_owned(db, Trial, trial_id, user)


@router.patch("/trials/{trial_id}", response_model=TrialOut)
def update_trial(trial_id: int, body: TrialPatch, user: CurrentUser, db: DB) -> Trial:
    row = get_owned(db, Trial, trial_id, user)
    _patch(row, body)
    return row


@router.delete("/trials/{trial_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_trial(trial_id: int, user: CurrentUser, db: DB) -> None:
    db.delete(get_owned(db, Trial, trial_id, user))
