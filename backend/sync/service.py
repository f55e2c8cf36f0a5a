"""Synchronising a trial's stored recordings (backend.ingest.session) and storing the result.

Each stream row gets `clock_offset_s`, `clock_drift` (t_trial = offset + (1 + drift)·t_device;
None when the record is too short to show a drift: none is applied, and the report's
`drift_reason` says why) and `sync_quality`; the method and the automatic estimate live in
`columns["sync"]`. Raw files
and Parquet streams are never rewritten. Streams with a manual override keep it when the
automatic sync runs again.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.db.models import Recording, Stream, Trial
from backend.ingest.clocks import ClockMap
from backend.ingest.parsed import TIME, ParsedRecording, ParsedStream, measured_rate
from backend.ingest.synchronise import CRANK_ANGLE_STREAMS, accel_stream, synchronise_recordings
from backend.recordings.service import json_safe


class SyncError(ValueError):
    """The trial cannot be synchronised as asked; the message says why."""


@dataclass
class SyncPlan:
    reference: int | None = None  # recording id
    same_clock: dict[int, int] = field(default_factory=dict)  # recording -> owner recording
    crank_gyro: int | None = None
    foot_marker: str | None = None


def _load(files_dir: Path, rec: Recording, streams: list[Stream]) -> ParsedRecording:
    data = {}
    for s in streams:
        frame = pd.read_parquet(files_dir / s.storage_path)
        rate = measured_rate(frame[TIME].to_numpy()) if TIME in frame else None
        data[s.name] = ParsedStream(
            s.name,
            frame,
            s.columns.get("nominal_rate_hz"),
            rate,
            s.kind,
            metadata=dict(s.columns.get("metadata") or {}),
        )
    return ParsedRecording(
        rec.original_filename,
        rec.validation.get("format", ""),
        rec.device_kind,
        data,
        metadata=dict(rec.validation.get("metadata") or {}),
        sha256=rec.sha256,
    )


def clock_identity(rec: ParsedRecording) -> tuple[str, str] | None:
    """What a file's own content says about the clock that stamped it: the device its header
    names (`# device: …`, docs/csv-schemas.md), or a logger's absolute start (MetaWear: the
    epoch of its first sample, to the millisecond, shared by the sensors of one board).
    None when nothing in the file ties it to another: its clock is measured. A filename is
    never evidence ("rider1_trial3_crank.csv" and "rider1_trial3_power.csv" are two devices)."""
    device = str(rec.metadata.get("device") or "").strip().lower()
    if device:
        return ("device", device)
    epochs = {
        round(float(st.metadata["start_epoch_s"]), 3)
        for st in rec.streams.values()
        if st.metadata.get("start_epoch_s") is not None
    }
    return ("epoch", f"{epochs.pop():.3f}") if len(epochs) == 1 else None


def default_plan(recs: dict[int, ParsedRecording], names: dict[int, str]) -> SyncPlan:
    """Reference = a crank accelerometer if any, else the first accelerometer, else (a lab
    trial of an ergometer and motion capture) the first ergometer recording with a crank
    angle; files whose content names the same clock (`clock_identity`) share it (owner: the
    member with an accelerometer, else the member with crank-angle events: an ergometer's
    torque file is timed by its angle file of the same device); every other file's clock is
    measured."""
    with_acc = [k for k, r in recs.items() if accel_stream(r) is not None]
    with_angle = [
        k
        for k, r in recs.items()
        if r.device_kind == "ergometer" and set(CRANK_ANGLE_STREAMS) & set(r.streams)
    ]
    if not with_acc and not with_angle:
        raise SyncError(
            "no recording of this trial has an accelerometer or an ergometer crank angle to "
            "synchronise on"
        )
    crank = [k for k in with_acc if "crank" in names[k].lower() and recs[k].device_kind == "imu"]
    reference = (crank or with_acc or with_angle)[0]
    groups: dict[object, list[int]] = {}
    for k, rec in recs.items():
        groups.setdefault(clock_identity(rec) or ("own", k), []).append(k)
    same: dict[int, int] = {}
    for members in groups.values():
        owners = [k for k in members if k in with_acc] or [
            k for k in members if "crank_events" in recs[k].streams
        ]
        if owners and len(members) > 1:
            same.update({k: owners[0] for k in members if k != owners[0]})
    group_of_ref = next(m for m in groups.values() if reference in m)
    gyro = next((k for k in group_of_ref if "gyroscope" in recs[k].streams), None)
    return SyncPlan(reference, same, gyro)


def synchronise_trial(
    db: Session, trial: Trial, files_dir: Path, plan: SyncPlan | None = None
) -> dict[str, Any]:
    recordings = list(
        db.scalars(
            select(Recording)
            .where(Recording.trial_id == trial.id, Recording.team_id == trial.team_id)
            .order_by(Recording.id)
        )
    )
    streams = list(db.scalars(select(Stream).where(Stream.trial_id == trial.id)))
    by_rec: dict[int, list[Stream]] = {}
    for s in streams:
        by_rec.setdefault(s.recording_id, []).append(s)
    timed = {
        r.id: r
        for r in recordings
        if any(s.kind != "table" and "calibration" not in s.name for s in by_rec.get(r.id, []))
        and "calibration" not in r.original_filename
        and "neutral" not in r.original_filename
    }
    if len(timed) < 2:
        raise SyncError("a trial needs at least two recordings to synchronise")
    recs = {k: _load(files_dir, r, by_rec[k]) for k, r in timed.items()}
    names = {k: r.original_filename for k, r in timed.items()}
    plan = plan or default_plan(recs, names)
    for rid in [plan.reference, plan.crank_gyro, *plan.same_clock, *plan.same_clock.values()]:
        if rid is not None and rid not in recs:
            raise SyncError(f"recording {rid} is not a time-series recording of trial {trial.id}")
    key = str
    try:
        sync = synchronise_recordings(
            {key(k): v for k, v in recs.items()},
            key(plan.reference),
            same_clock={key(a): key(b) for a, b in plan.same_clock.items()},
            crank_gyro=key(plan.crank_gyro) if plan.crank_gyro is not None else None,
            foot_marker=plan.foot_marker,
        )
    except (ValueError, KeyError) as exc:
        raise SyncError(str(exc)) from exc
    report: dict[str, Any] = {"reference_recording_id": plan.reference, "recordings": {}}
    for rid in recs:
        clock = sync.clocks.get(key(rid))
        report["recordings"][rid] = _clock_json(clock)
        for s in by_rec[rid]:
            if s.sync_override:
                continue
            if clock is None:  # no stale automatic map from an earlier run stays behind
                _clear(s, sync.unsynchronised.get(key(rid), "not synchronised"))
            else:
                _apply(s, clock, manual=False)
    unsynced = [names[r] for r in recs if key(r) not in sync.clocks]
    report["unsynchronised"] = unsynced
    report["unsynchronised_reasons"] = {
        names[r]: sync.unsynchronised.get(key(r), "not synchronised")
        for r in recs
        if key(r) not in sync.clocks
    }
    return report


def _clock_json(clock: ClockMap | None) -> dict[str, Any] | None:
    if clock is None:
        return None
    return {
        "offset_s": clock.offset_s,
        "drift": clock.drift,  # None: not estimated, drift_reason says why
        "drift_se": clock.details.get("drift_se") if clock.drift is not None else None,
        "drift_reason": clock.details.get("drift_reason") if clock.drift is None else None,
        "quality": clock.quality,
        "method": clock.method,
        "manual": clock.manual,
    }


def _apply(s: Stream, clock: ClockMap, manual: bool, note: str = "") -> None:
    previous = dict(s.columns.get("sync") or {})
    s.clock_offset_s = float(clock.offset_s)
    s.clock_drift = None if clock.drift is None else float(clock.drift)
    s.sync_quality = None if clock.quality is None else float(clock.quality)
    s.sync_override = manual
    entry = {"method": clock.method, "details": json_safe(clock.details)}
    if manual:
        entry["note"] = note
        entry["automatic"] = previous.get("automatic") or (
            previous if previous.get("method") not in (None, "manual") else None
        )
    else:
        entry["automatic"] = None
    s.columns = {**s.columns, "sync": entry}


def _clear(s: Stream, reason: str) -> None:
    s.clock_offset_s = None
    s.clock_drift = None
    s.sync_quality = None
    s.columns = {**s.columns, "sync": {"method": None, "unsynchronised": reason}}


def override_stream(s: Stream, offset_s: float, drift: float, note: str) -> None:
    _apply(s, ClockMap(offset_s, drift, None, "manual", True), manual=True, note=note)


def clear_override(s: Stream) -> None:
    s.sync_override = False
