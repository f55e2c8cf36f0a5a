"""Athletes: anthropometrics and strength overrides, scoped to the caller's team."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, status
from sqlalchemy import func

from backend.athletes.schemas import AthleteIn, AthleteOut, AthletePatch
from backend.db.models import Athlete
from backend.http.deps import DB, CurrentUser, get_owned, scoped
from backend.http.pagination import Page, paginate

router = APIRouter(prefix="/api/athletes", tags=["athletes"])


@router.post("", response_model=AthleteOut, status_code=status.HTTP_201_CREATED)
def create_athlete(body: AthleteIn, user: CurrentUser, db: DB) -> Athlete:
    athlete = Athlete(team_id=user.team_id, **body.model_dump(exclude_none=True))
    db.add(athlete)
    db.flush()
    return athlete


@router.get("", response_model=Page[AthleteOut])
def list_athletes(
    user: CurrentUser,
    db: DB,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    offset: Annotated[int, Query(ge=0)] = 0,
    name: Annotated[str | None, Query(description="case-insensitive substring")] = None,
) -> dict:
    q = scoped(Athlete, user)
    if name:
        q = q.where(func.lower(Athlete.name).contains(name.lower()))
    return paginate(db, q, Athlete.id, limit, offset)


@router.get("/{athlete_id}", response_model=AthleteOut)
def get_athlete(athlete_id: int, user: CurrentUser, db: DB) -> Athlete:
    return get_owned(db, Athlete, athlete_id, user)


@router.patch("/{athlete_id}", response_model=AthleteOut)
def update_athlete(athlete_id: int, body: AthletePatch, user: CurrentUser, db: DB) -> Athlete:
    athlete = get_owned(db, Athlete, athlete_id, user)
    for key, value in body.model_dump(exclude_unset=True).items():
        if key in ("segments", "strength") and value is not None:
            value = _drop_none(value)
        setattr(athlete, key, value)
    return athlete


@router.delete("/{athlete_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_athlete(athlete_id: int, user: CurrentUser, db: DB) -> None:
    db.delete(get_owned(db, Athlete, athlete_id, user))


def _drop_none(value: dict) -> dict:
    return {
        k: _drop_none(v) if isinstance(v, dict) else v for k, v in value.items() if v is not None
    }
