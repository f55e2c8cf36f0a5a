"""Bodies of the athlete routes. The record's body fields are the simulation's athlete
(worker.sim.anthropometry.AthleteBody): one shape, one set of bounds."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

from backend.athletes.markers import SPREAD
from backend.http.bodies import Body, RowOut, patch_of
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
    segment_sources: dict[str, dict[str, Any]] = Field(
        default_factory=dict,
        description="where measured segment values came from, per segment (method, "
        "recording, markers, length, spread); dropped when the segment's length is changed",
    )
    strength: dict[str, dict[str, float]]
    notes: str
    created_at: datetime
    problems: list[str] = []


# Any subset of the fields; the merged record is checked as a whole (athletes.service.merged).
AthletePatch = patch_of(AthleteIn)


class SegmentsFromMarkersIn(Body):
    """Which marker recording (a TRC or C3D of a trial of this athlete), side and frames."""

    recording_id: int = Field(description="a motion-capture recording of this athlete's trial")
    side: Literal["auto", "left", "right"] = Field(
        "auto",
        description="limb side to store; auto: per segment the side with more usable frames "
        "(a tie: right)",
    )
    start_s: float | None = Field(
        None, allow_inf_nan=False, description="first frame kept, s on the recording's clock"
    )
    end_s: float | None = Field(
        None, allow_inf_nan=False, description="last frame kept, s on the recording's clock"
    )

    @model_validator(mode="after")
    def _window(self) -> SegmentsFromMarkersIn:
        if self.start_s is not None and self.end_s is not None and self.end_s <= self.start_s:
            raise ValueError(f"end_s {self.end_s:g} is not after start_s {self.start_s:g}")
        return self


class SideLengthOut(BaseModel):
    """A segment on one side: median length over the frames, interquartile range, frames."""

    length_m: float
    spread_m: float
    n_frames: int
    markers: list[str]


class MeasuredSegmentOut(SideLengthOut):
    side: str = Field(description="left, right, or central (the trunk)")
    ends: list[str] = Field(description="what each end is and the markers that define it")
    by_side: dict[str, SideLengthOut] = Field(description="every side measured")


class NotMeasuredOut(BaseModel):
    reason: str
    missing: dict[str, list[str]] = Field(description="by side, the markers the file lacks")


class SegmentsFromMarkersOut(BaseModel):
    """The measured lengths, what could not be measured and why, and the athlete as stored."""

    recording_id: int
    filename: str
    marker_set: str
    n_frames: int = Field(description="frames in the window")
    window_s: tuple[float, float]
    spread: str = SPREAD
    segments: dict[str, MeasuredSegmentOut]
    not_measured: dict[str, NotMeasuredOut]
    stored: dict[str, float] = Field(
        description="length overrides written, m, by model segment (the trunk split over "
        "lower, mid and upper trunk in de Leva's proportions)"
    )
    athlete: AthleteOut
