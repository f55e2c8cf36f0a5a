"""Athletes: anthropometrics, measured segments and per-side strength, scoped to the caller's
team; every record is checked against the settings contract the simulations use."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query, status
from pydantic import ValidationError
from sqlalchemy import func

from backend.athletes import service
from backend.athletes.schemas import (
    AthleteIn,
    AthleteOut,
    AthletePatch,
    SegmentsFromMarkersIn,
    SegmentsFromMarkersOut,
)
from backend.db.models import Athlete
from backend.http.deps import DB, AppSettings, CurrentUser, get_owned, scoped
from backend.http.errors import invalid_request
from backend.http.pagination import Page, PageParams, paginate

router = APIRouter(prefix="/api/athletes", tags=["athletes"])


@router.post("", response_model=AthleteOut, status_code=status.HTTP_201_CREATED)
def create_athlete(body: AthleteIn, user: CurrentUser, db: DB) -> AthleteOut:
    return service.out(service.create(db, user, body))


@router.get("", response_model=Page[AthleteOut])
def list_athletes(
    user: CurrentUser,
    db: DB,
    page: PageParams,
    name: Annotated[str | None, Query(description="case-insensitive substring")] = None,
) -> dict:
    q = scoped(Athlete, user)
    if name:
        q = q.where(func.lower(Athlete.name).contains(name.lower()))
    found = paginate(db, q, Athlete.id, page)
    found["items"] = [service.out(a) for a in found["items"]]
    return found


@router.get("/{athlete_id}", response_model=AthleteOut)
def get_athlete(athlete_id: int, user: CurrentUser, db: DB) -> AthleteOut:
    return service.out(get_owned(db, Athlete, athlete_id, user))


@router.patch("/{athlete_id}", response_model=AthleteOut)
def update_athlete(athlete_id: int, body: AthletePatch, user: CurrentUser, db: DB) -> AthleteOut:
    athlete = get_owned(db, Athlete, athlete_id, user)
    try:
        record = service.merged(athlete, body)
    except ValidationError as exc:
        raise invalid_request(exc, ["body"]) from None
    service.update(athlete, record)
    return service.out(athlete)


@router.delete("/{athlete_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_athlete(athlete_id: int, user: CurrentUser, db: DB) -> None:
    db.delete(get_owned(db, Athlete, athlete_id, user))


@router.post(
    "/{athlete_id}/segments/from-markers",
    response_model=SegmentsFromMarkersOut,
    responses={
        422: {
            "description": "the recording has no markers, is not this athlete's, or no known "
            "marker set gives the thigh and shank: `missing` names the absent markers"
        }
    },
)
def segments_from_markers(
    athlete_id: int, body: SegmentsFromMarkersIn, user: CurrentUser, db: DB, settings: AppSettings
) -> SegmentsFromMarkersOut:
    """Segment lengths (thigh, shank, foot, trunk, upper arm, forearm, hand) from the marker
    positions of a static or dynamic trial: per segment the median over the frames of the
    distance between its two ends, with the interquartile range and the frames used; stored
    as the athlete's measured length overrides (README: "Segment lengths from markers")."""
    athlete = get_owned(db, Athlete, athlete_id, user)
    return service.segments_from_markers(db, user, athlete, body, settings.files_dir)
