"""Sync routes: align a trial's streams on one clock; manual override per stream."""

from __future__ import annotations

from fastapi import APIRouter

from backend.db.models import Stream, Trial
from backend.http.deps import DB, AppSettings, CurrentUser, get_owned, scoped
from backend.http.errors import ApiProblem
from backend.recordings.schemas import StreamOut
from backend.sync.schemas import SyncIn, SyncOverrideIn
from backend.sync.service import (
    SyncError,
    SyncPlan,
    clear_override,
    override_stream,
    synchronise_trial,
)

router = APIRouter(prefix="/api", tags=["sync"])


def _trial_streams(db: DB, user: CurrentUser, trial_id: int) -> list[Stream]:
    get_owned(db, Trial, trial_id, user)
    q = scoped(Stream, user).where(Stream.trial_id == trial_id).order_by(Stream.id)
    return list(db.scalars(q))


@router.post("/trials/{trial_id}/sync")
def sync_trial(
    trial_id: int, user: CurrentUser, db: DB, settings: AppSettings, body: SyncIn | None = None
) -> dict:
    """Align every stream of the trial on one clock (accelerometer cross-correlation, shared
    device clocks, an SRM's crank-angle events vs a crank accelerometer, the ergometer crank
    angle vs the pedal spindle for motion capture, crank-motion onset for timing gates;
    thesis Sec. 4.1, 5.1.1). A trial without a crank IMU (ergometer + motion capture) runs on
    the ergometer's clock. Each recording's drift is null with a `drift_reason` where the
    record is too short to show one. Streams with a manual override keep it."""
    trial = get_owned(db, Trial, trial_id, user)
    plan = None
    if body is not None and body.reference_recording_id is not None:
        plan = SyncPlan(
            body.reference_recording_id,
            dict(body.same_clock),
            body.crank_gyro_recording_id,
            body.foot_marker,
        )
    try:
        report = synchronise_trial(db, trial, settings.files_dir, plan)
    except SyncError as exc:
        raise ApiProblem(422, "Cannot synchronise", str(exc)) from None
    report["streams"] = [
        StreamOut.model_validate(s).model_dump(mode="json")
        for s in _trial_streams(db, user, trial_id)
    ]
    return report


@router.get("/trials/{trial_id}/sync", response_model=list[StreamOut])
def get_trial_sync(trial_id: int, user: CurrentUser, db: DB) -> list[Stream]:
    """Current clock map of every stream (offset, drift, quality, method, manual)."""
    return _trial_streams(db, user, trial_id)


@router.put("/streams/{stream_id}/sync", response_model=StreamOut)
def override_sync(stream_id: int, body: SyncOverrideIn, user: CurrentUser, db: DB) -> Stream:
    """Manual clock correction; the automatic estimate is kept beside it."""
    s = get_owned(db, Stream, stream_id, user)
    override_stream(s, body.offset_s, body.drift, body.note)
    return s


@router.delete("/streams/{stream_id}/sync", response_model=StreamOut)
def clear_sync_override(stream_id: int, user: CurrentUser, db: DB) -> Stream:
    """Drop the manual override: the next automatic sync sets this stream again."""
    s = get_owned(db, Stream, stream_id, user)
    clear_override(s)
    return s
