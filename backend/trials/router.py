"""Testing sessions and their trials, scoped to the caller's team."""

from __future__ import annotations

from fastapi import APIRouter, status

from backend.db.models import TrainingSession, Trial, TrialKind
from backend.http.deps import DB, CurrentUser, scoped
from backend.http.items import item_routes
from backend.http.pagination import Page, PageParams, paginate
from backend.trials import service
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
    return service.create_session(db, user, **body.model_dump())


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


@router.post("/trials", response_model=TrialOut, status_code=status.HTTP_201_CREATED)
def create_trial(body: TrialIn, user: CurrentUser, db: DB) -> Trial:
    return service.create_trial(db, user, **body.model_dump())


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
