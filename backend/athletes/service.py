"""An athlete row as the simulation's athlete, and the checks of the settings contract."""

from __future__ import annotations

from typing import Any

from pydantic import ValidationError
from sqlalchemy.orm import Session

from backend.athletes.schemas import AthleteIn, AthleteOut, AthletePatch
from backend.db.models import Athlete, Sex, User
from worker.sim.anthropometry import AthleteBody

BODY_FIELDS = tuple(AthleteBody.model_fields)


def row_fields(athlete: Athlete) -> dict[str, Any]:
    return {
        "name": athlete.name,
        "sex": Sex(athlete.sex).value,
        "height_m": athlete.height_m,
        "mass_kg": athlete.mass_kg,
        "segments": dict(athlete.segments or {}),
        "strength": dict(athlete.strength or {}),
        "notes": athlete.notes,
    }


def athlete_settings(athlete: Athlete) -> dict[str, Any]:
    """The row's body as job settings (`settings.athlete`); ValueError naming the field the
    contract refuses (a record stored before its bound existed)."""
    data = {k: v for k, v in row_fields(athlete).items() if k in BODY_FIELDS}
    return AthleteBody.model_validate(data).model_dump(mode="json")


def problems(athlete: Athlete) -> list[str]:
    try:
        AthleteIn.model_validate(row_fields(athlete))
    except ValidationError as exc:
        return [
            ".".join(str(p) for p in e["loc"]) + (": " if e["loc"] else "") + e["msg"]
            for e in exc.errors()
        ]
    return []


def merged(athlete: Athlete, patch: AthletePatch) -> AthleteIn:
    """The row with the patch applied, validated as a whole (ValidationError)."""
    return AthleteIn.model_validate({**row_fields(athlete), **patch.model_dump(exclude_unset=True)})


def create(db: Session, user: User, record: AthleteIn) -> Athlete:
    athlete = Athlete(team_id=user.team_id, **record.body())
    db.add(athlete)
    db.flush()
    return athlete


def update(athlete: Athlete, record: AthleteIn) -> None:
    for key, value in record.body().items():
        setattr(athlete, key, value)


def out(athlete: Athlete) -> AthleteOut:
    o = AthleteOut.model_validate(athlete)
    o.problems = problems(athlete)
    return o
