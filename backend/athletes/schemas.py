"""Bodies of the athlete routes. The record's body fields are the simulation's athlete
(worker.sim.anthropometry.AthleteBody): one shape, one set of bounds."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import ConfigDict, Field, model_validator

from backend.http.bodies import RowOut, patch_of
from worker.sim.anthropometry import AthleteBody

REQUIRED = ("sex", "height_m", "mass_kg")
NOTES_MAX = 10_000


class AthleteIn(AthleteBody):
    """A new athlete: sex, height and mass are required; segments and strength optional."""

    model_config = ConfigDict(
        json_schema_extra=lambda schema: schema.update(
            required=sorted({*schema.get("required", []), *REQUIRED, "name"})
        )
    )
    name: str = Field(min_length=1, max_length=200, examples=["Cyclist X"])
    notes: str = Field("", max_length=NOTES_MAX)

    @model_validator(mode="before")
    @classmethod
    def _required(cls, data: Any) -> Any:
        if isinstance(data, dict):
            missing = [k for k in REQUIRED if k not in data]
            if missing:
                raise ValueError(f"missing {', '.join(missing)}")
        return data

    def body(self) -> dict[str, Any]:
        """The columns of the athlete row."""
        return self.model_dump(mode="json")


class AthleteOut(RowOut):
    """An athlete as stored. `problems` lists what the settings contract refuses in a record
    stored before a bound existed (a simulation of it is refused until it is fixed)."""

    name: str
    sex: str
    height_m: float
    mass_kg: float
    segments: dict[str, dict[str, float]]
    strength: dict[str, dict[str, float]]
    notes: str
    created_at: datetime
    problems: list[str] = []


# Any subset of the fields; the merged record is checked as a whole (athletes.service.merged).
AthletePatch = patch_of(AthleteIn)
