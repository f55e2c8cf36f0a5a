"""Request/response bodies of the REST API (stable field names: clients rely on them)."""

from __future__ import annotations

from datetime import datetime
from typing import Any, Generic, Literal, TypeVar

from pydantic import BaseModel, ConfigDict, Field

from backend.db.models import JobStatus, Role, Sex, TrialKind
from backend.jobs.athlete import SEGMENTS

T = TypeVar("T")


class Page(BaseModel, Generic[T]):
    items: list[T]
    total: int
    limit: int
    offset: int


class LoginIn(BaseModel):
    email: str = Field(examples=["coach@demo.startlab"])
    password: str = Field(examples=["demo-password"])


class TokenOut(BaseModel):
    access_token: str
    token_type: str = "bearer"
    expires_at: datetime | None = None


class ApiTokenIn(BaseModel):
    name: str = Field(min_length=1, max_length=200, examples=["analysis notebook"])


class ApiTokenOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    name: str
    created_at: datetime
    last_used_at: datetime | None
    revoked: bool


class ApiTokenCreated(ApiTokenOut):
    token: str = Field(description="shown once; store it now")


class UserOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    email: str
    name: str
    role: Role
    team_id: int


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


class JobIn(BaseModel):
    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "kind": "ergometer-predictive",
                    "athlete_id": 1,
                    "settings": {"duration": 5.5, "solver": {"mesh": 100, "max_meshes": 3}},
                },
                {
                    "kind": "ergometer-tracking",
                    "athlete_id": 1,
                    "trial_id": 2,
                    "settings": {"duration": 2.0, "solver": {"mesh": 40}},
                    "idempotency_key": "trial-2-fit-1",
                },
                {
                    "kind": "sweep",
                    "athlete_id": 1,
                    "settings": {
                        "kind": "standing-start",
                        "base": {"solver": {"mesh": 100}},
                        "grid": {"bicycle.crank_length": [0.165, 0.17, 0.175]},
                    },
                },
            ]
        },
    )
    kind: str = Field(
        description="ergometer-predictive | ergometer-tracking | standing-start | sweep | nlp-demo",
        examples=["ergometer-predictive"],
    )
    settings: dict[str, Any] = Field(
        default_factory=dict,
        description="any field of the kind's settings object (unknown names: 422)",
        examples=[{"duration": 5.5, "solver": {"mesh": 100}}],
    )
    athlete_id: int | None = None
    trial_id: int | None = None
    idempotency_key: str | None = Field(
        None, max_length=200, description="resubmitting the same key returns the same job"
    )


class JobOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    kind: str
    status: JobStatus
    settings: dict[str, Any]
    athlete_id: int | None
    trial_id: int | None
    progress: dict[str, Any]
    error: str | None
    attempts: int
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    result: dict[str, Any] | None = None


class JobEventOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    at: datetime
    kind: str
    data: dict[str, Any]


class SessionIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    athlete_id: int
    date: datetime | None = Field(None, description="defaults to now (UTC)")
    location: str = Field("", max_length=200, examples=["Mattamy National Cycling Centre"])
    notes: str = ""


class SessionPatch(BaseModel):
    model_config = ConfigDict(extra="forbid")
    date: datetime | None = None
    location: str | None = Field(None, max_length=200)
    notes: str | None = None


class SessionOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    athlete_id: int
    date: datetime
    location: str
    notes: str


class TrialIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    session_id: int
    kind: TrialKind
    label: str = Field("", max_length=200, examples=["standing start 3"])
    notes: str = ""


class TrialPatch(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kind: TrialKind | None = None
    label: str | None = Field(None, max_length=200)
    notes: str | None = None


class TrialOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    session_id: int
    athlete_id: int
    kind: TrialKind
    label: str
    notes: str
    created_at: datetime


class StreamOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    recording_id: int
    trial_id: int
    name: str
    kind: str
    rate_hz: float | None
    n_samples: int
    columns: dict[str, Any]
    clock_offset_s: float | None
    clock_drift: float | None
    sync_quality: float | None
    sync_override: bool


class RecordingOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    trial_id: int
    device_kind: str
    original_filename: str
    sha256: str
    size_bytes: int
    content_type: str
    validation: dict[str, Any]
    uploaded_at: datetime
    streams: list[StreamOut] = []


class SyncIn(BaseModel):
    """Optional hints; by default StartLab picks the reference and device groups itself."""

    model_config = ConfigDict(extra="forbid")
    reference_recording_id: int | None = Field(
        None, description="the recording whose clock is the trial clock (a crank IMU)"
    )
    same_clock: dict[int, int] = Field(
        default_factory=dict, description="recording id -> recording id recorded by the same device"
    )
    crank_gyro_recording_id: int | None = None
    foot_marker: str | None = Field(None, description="mocap marker on the foot (Sec. 4.1)")


class SyncOverrideIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    offset_s: float = Field(description="t_trial = offset_s + (1 + drift) * t_device")
    drift: float = Field(0.0, ge=-0.01, le=0.01)
    note: str = Field("", max_length=500)
