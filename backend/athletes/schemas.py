"""Bodies of the athlete routes (stable field names: clients rely on them)."""

from __future__ import annotations

from datetime import datetime
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field

from backend.athletes.service import SEGMENTS
from backend.db.models import Sex

Joint = Literal["hip", "knee", "ankle", "shoulder", "elbow", "wrist"]


Segment = Literal[SEGMENTS]  # de Leva segment names (backend/jobs/athlete.py)


C1Group = Literal[
    "hip_ext",
    "hip_flex",
    "knee_ext",
    "knee_flex",
    "ankle_plantar",
    "ankle_dorsi",
    "shoulder_flex",
    "shoulder_ext",
    "elbow_flex",
    "elbow_ext",
    "wrist_radial",
    "wrist_ulnar",
]


class SegmentIn(BaseModel):
    """Measured values replacing the scaled de Leva ones (SI: m, kg, m from the proximal
    joint, kg·m² about the COM); any subset."""

    model_config = ConfigDict(extra="forbid")
    length: float | None = Field(None, gt=0, lt=1.5)
    mass: float | None = Field(None, gt=0, lt=100)
    com: float | None = Field(None, gt=0, lt=1.5)
    inertia: float | None = Field(None, gt=0, lt=50)


class StrengthIn(BaseModel):
    """Per-side multipliers of the maximum joint torques (the measured athlete was
    asymmetric, thesis Sec. 5.1.2) and per-group maximum isometric torques C1 (N·m,
    Table 3.3; upper-limb values are for the lumped pair of arms)."""

    model_config = ConfigDict(extra="forbid")
    left: dict[Joint, float] = Field(default_factory=dict, examples=[{"knee": 0.92}])
    right: dict[Joint, float] = Field(default_factory=dict)
    c1: dict[C1Group, float] = Field(default_factory=dict, examples=[{"hip_ext": 400.0}])


class AthleteIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1, max_length=200, examples=["Cyclist X"])
    sex: Sex
    height_m: float = Field(gt=1.0, lt=2.5, examples=[1.83])
    mass_kg: float = Field(gt=30, lt=200, examples=[90.0])
    segments: dict[Segment, SegmentIn] = Field(
        default_factory=dict,
        description="measured overrides of de Leva segment values (e.g. from DXA), per segment",
        examples=[{"thigh": {"length": 0.46, "mass": 11.2}}],
    )
    strength: StrengthIn = Field(default_factory=StrengthIn)
    notes: str = ""


class AthletePatch(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str | None = Field(None, min_length=1, max_length=200)
    sex: Sex | None = None
    height_m: float | None = Field(None, gt=1.0, lt=2.5)
    mass_kg: float | None = Field(None, gt=30, lt=200)
    segments: dict[Segment, SegmentIn] | None = None
    strength: StrengthIn | None = None
    notes: str | None = None


class AthleteOut(AthleteIn):
    model_config = ConfigDict(from_attributes=True, extra="ignore")
    id: int
    created_at: datetime
