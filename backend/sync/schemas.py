"""Bodies of the sync routes."""

from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field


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
