"""Bodies of the recording and stream routes."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from backend.http.bodies import RowOut


class StreamOut(RowOut):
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


class RecordingOut(RowOut):
    trial_id: int
    device_kind: str
    original_filename: str
    sha256: str
    size_bytes: int
    content_type: str
    validation: dict[str, Any]
    uploaded_at: datetime
    streams: list[StreamOut] = []
