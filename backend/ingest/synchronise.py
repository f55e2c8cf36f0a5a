"""Automatic synchronisation of a whole trial: picks the method per device kind.

* streams with accelerometer columns -> accelerometer-magnitude cross-correlation with the
  reference (crank IMU, 4iiii crank accelerometer, Delsys sensor on the crank, frame IMU);
* files recorded by the same device (MetaWear gyro + accel, reed + crank torque) share a
  clock: ``same_clock={"crank_imu_gyro": "crank_imu_acc", "crank_reed": "crank_pm"}``;
* ergometer crank-angle events (SRM, Sec. 4.1) -> the crank angle against a synchronised
  crank accelerometer, by gravity's turn in the sensor's axes (`crank_accel`);
* mocap -> the ergometer crank angle (5-deg events, or a Spike2 angle channel) vs the pedal:
  the pedal spindle found from the heel and toe markers (`clocks.pedal_spindle`), whose angle
  about the bottom bracket is the crank angle itself, when a known marker set gives them;
  else a foot (pedal) marker found by its crank-sized circle, or named (Sec. 4.1);
* timing gates -> gate release at crank-motion onset (Sec. 5.1.1).
The reference is a crank accelerometer, or, in a lab trial without one (ergometer + motion
capture), the ergometer's own clock. The result is a TrialClocks: offsets per recording,
never modified raw data; a recording whose data cannot time it reliably is left without a
clock map, with the reason.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd

from backend.ingest.clocks import (
    ClockMap,
    NotSynchronisable,
    TrialClocks,
    accel_axes,
    pedal_marker,
    pedal_spindle,
    sync_by_accel,
    sync_gates_to_onset,
    sync_mocap_to_crank,
    with_reference_clock,
)
from backend.ingest.crank_accel import sync_events_to_crank_accel
from backend.ingest.ergometer import crank_from_angle_channel
from backend.ingest.joint_angles import lab_axes, leg_points, sagittal
from backend.ingest.parsed import ParsedRecording, ParsedStream

# ergometer streams that carry a crank angle a mocap recording can be timed on
CRANK_ANGLE_STREAMS = ("crank_events", "crank_angle")


def accel_stream(rec: ParsedRecording) -> ParsedStream | None:
    for st in rec.streams.values():
        if {"accel_x_m_s2", "accel_y_m_s2", "accel_z_m_s2"} <= set(st.data.columns):
            return st
    return None


def synchronise_recordings(
    recs: dict[str, ParsedRecording],
    reference: str,
    *,
    same_clock: dict[str, str] | None = None,
    crank_gyro: str | None = None,
    gyro_axis: str = "z",
    foot_marker: str | None = None,
    max_lag_s: float = 30.0,
) -> TrialClocks:
    """Clock maps for every recording in ``recs`` onto ``reference``'s clock.

    A recording that cannot be synchronised gets no clock map but a reason in
    ``TrialClocks.unsynchronised`` (a method refusing its data, e.g. a stationary frame IMU,
    or no method for it): never a guessed offset. ``foot_marker`` None: the mocap marker
    that circles the bottom bracket is found (``pedal_marker``).
    """
    same_clock = dict(same_clock or {})
    sync = TrialClocks(reference)
    ref_acc = accel_stream(recs[reference])
    if ref_acc is None and not set(CRANK_ANGLE_STREAMS) & set(recs[reference].streams):
        raise ValueError(
            f"reference '{reference}' has neither an accelerometer nor an ergometer crank angle"
        )
    pending = [k for k in recs if k != reference and k not in same_clock]
    for key in pending:
        acc = accel_stream(recs[key])
        if acc is not None and ref_acc is None:
            sync.unsynchronised[key] = (
                "cannot synchronise on the accelerometer: the reference recording has none"
            )
        elif acc is not None:
            try:
                sync.clocks[key] = sync_by_accel(ref_acc, acc, max_lag_s=max_lag_s)
            except NotSynchronisable as exc:
                sync.unsynchronised[key] = f"cannot synchronise on the accelerometer: {exc}"
    _share_clocks(sync, same_clock)
    gyro = None
    if crank_gyro is not None and crank_gyro in sync.clocks:
        st = recs[crank_gyro].stream("gyroscope")
        gyro = (sync.to_trial(crank_gyro, st.time), st.data[f"gyro_{gyro_axis}_rad_s"].to_numpy())
    for key, rec in recs.items():
        if key in sync.clocks or key in sync.unsynchronised:
            continue
        if rec.device_kind == "ergometer" and "crank_events" in rec.streams:
            try:
                sync.clocks[key] = sync_crank_events(
                    rec.stream("crank_events"), recs, sync, max_lag_s
                )
            except NotSynchronisable as exc:
                sync.unsynchronised[key] = str(exc)
        elif rec.device_kind == "timing" and gyro is not None:
            g = rec.stream("gates").data
            sync.clocks[key] = sync_gates_to_onset(float(g["time_s"].iloc[0]), *gyro)
    _share_clocks(sync, same_clock)  # second pass: owners synced above
    erg = next(
        (
            k
            for k, r in recs.items()
            if set(CRANK_ANGLE_STREAMS) & set(r.streams) and k in sync.clocks
        ),
        None,
    )
    for key, rec in recs.items():
        if rec.device_kind != "mocap" or key in sync.clocks or key in sync.unsynchronised:
            continue
        if erg is None:
            sync.unsynchronised[key] = (
                "cannot synchronise mocap: it is timed on an ergometer crank angle, and no "
                "synchronised ergometer crank-angle recording is in the trial"
            )
            continue
        try:
            m = sync_mocap(rec.stream("markers"), recs[erg], foot_marker, max_lag_s)
        except NotSynchronisable as exc:
            sync.unsynchronised[key] = str(exc)
            continue
        sync.clocks[key] = with_reference_clock(m, sync.clocks[erg])
    for key, rec in recs.items():
        if key not in sync.clocks and key not in sync.unsynchronised:
            sync.unsynchronised[key] = _no_method(key, rec, same_clock, crank_gyro, gyro)
    return sync


def sync_crank_events(
    events: ParsedStream, recs: dict[str, ParsedRecording], sync: TrialClocks, max_lag_s: float
) -> ClockMap:
    """An ergometer's clock from its crank-angle events against a synchronised accelerometer
    on the crank (`crank_accel.sync_events_to_crank_accel`): the reference's first, then the
    other synchronised ones in turn; one that does not turn with the crank (a frame IMU) is
    refused by its fit. NotSynchronisable with every attempt's reason when none fits."""
    order = [sync.reference] + [k for k in sync.clocks if k != sync.reference]
    reasons = []
    for key in order:
        acc = accel_stream(recs[key]) if key in recs else None
        if acc is None:
            continue
        t, a = accel_axes(acc, drop_saturated=True)
        try:
            return sync_events_to_crank_accel(
                events.time,
                events.data["crank_angle_rad"].to_numpy(),
                sync.to_trial(key, t),
                a,
                max_lag_s=max_lag_s,
            )
        except NotSynchronisable as exc:
            reasons.append(f"on {recs[key].source}: {exc}")
    why = "; ".join(reasons) or "no synchronised accelerometer is in the trial"
    raise NotSynchronisable(
        f"cannot synchronise the crank-angle events on a crank accelerometer: {why}"
    )


def ergometer_crank_angle(rec: ParsedRecording) -> tuple[np.ndarray, np.ndarray, bool]:
    """(device time, total crank angle in StartLab's convention, whether the crank only turns
    forward) of an ergometer recording: its 5-deg angle events (ergometer_angle/1: 0 = right
    crank at TDC), else its Spike2 angle channel (`ergometer.crank_from_angle_channel`)."""
    if "crank_events" in rec.streams:
        ev = rec.stream("crank_events")
        return ev.time, ev.data["crank_angle_rad"].to_numpy(), True
    st = rec.stream("crank_angle")
    crank = crank_from_angle_channel(st.time, st.data["crank_angle_rad"].to_numpy())
    return crank.t, crank.angle_rad, False


def sync_mocap(
    mk: ParsedStream, erg: ParsedRecording, foot_marker: str | None, max_lag_s: float
) -> ClockMap:
    """Mocap clock onto the ergometer's by the crank angle both see (Sec. 4.1: the thesis
    aligned "the crank angle and the position of the foot marker" by hand).

    With a known marker set's hip, heel and toe on a leg (the right first, the leg Sec. 4.1
    measures): lab axes from the markers (`joint_angles.lab_axes`), the pedal spindle's path
    in the sagittal plane (`clocks.pedal_spindle`), whose angle about its circle's centre is
    that side's crank angle (the left one half a revolution on), so the marker-crank angle is
    known and the time offset alone is fitted. Otherwise (or with ``foot_marker`` named) the
    old way: a foot marker's angle, with the marker-crank angle fitted too, which a steady
    cadence leaves poorly determined. NotSynchronisable says why not."""
    crank_t, crank, monotonic = ergometer_crank_angle(erg)
    legs = {side: leg_points(mk.data, side, ("hip", "heel", "toe")) for side in ("right", "left")}
    side = next((s for s in ("right", "left") if legs[s] is not None), None)
    if foot_marker is None and side is not None:
        points, names = legs[side]
        forward, up = lab_axes(points["hip"], points["toe"])
        offset = 0.0 if side == "right" else math.pi  # spindle angle - right crank angle
        try:
            spindle = pedal_spindle(
                sagittal(points["heel"], forward, up), sagittal(points["toe"], forward, up)
            )
            m = sync_mocap_to_crank(
                mk.time,
                spindle.xy,
                crank_t,
                crank,
                max_lag_s=max_lag_s,
                angle_offset_rad=offset,
                monotonic=monotonic,
            )
        except NotSynchronisable as exc:
            raise NotSynchronisable(
                f"cannot synchronise mocap on the {side} pedal spindle: {exc}"
            ) from None
        details = {
            **m.details,
            "side": side,
            "foot_markers": [*names["heel"], *names["toe"]],
            "lab_axes": {"forward": forward, "up": up},
            "spindle_in_foot_m": list(spindle.in_foot_m),
            "crank_radius_m": spindle.radius_m,
            "spindle_circle_rms_m": spindle.rms_m,
        }
        return replace(m, method="crank_angle_vs_pedal_spindle", details=details)
    if foot_marker is None:
        marker = pedal_marker(_markers(mk))
        if marker is None:
            raise NotSynchronisable(
                "cannot synchronise mocap: no marker circles the bottom bracket at a crank's "
                "radius (name the pedal/toe marker as foot_marker)"
            )
        foot = mk.data[[f"{marker}_{a}_m" for a in "xyz"]].to_numpy()  # lab axes unknown
    else:
        marker = foot_marker
        foot = mk.data[[f"{marker}_x_m", f"{marker}_y_m"]].to_numpy()
    try:
        m = sync_mocap_to_crank(
            mk.time, foot, crank_t, crank, max_lag_s=max_lag_s, monotonic=monotonic
        )
    except NotSynchronisable as exc:
        raise NotSynchronisable(f"cannot synchronise mocap on marker {marker}: {exc}") from None
    return replace(m, details={**m.details, "foot_marker": marker})


def _markers(stream: ParsedStream) -> dict[str, np.ndarray]:
    """name -> (n, 3) positions of a mocap stream's ``<name>_x/y/z_m`` columns."""
    cols = set(stream.data.columns)
    names = sorted(c[:-4] for c in cols if c.endswith("_x_m"))
    return {
        m: stream.data[[f"{m}_{a}_m" for a in "xyz"]].to_numpy()
        for m in names
        if {f"{m}_y_m", f"{m}_z_m"} <= cols
    }


def _share_clocks(sync: TrialClocks, same_clock: dict[str, str]) -> None:
    """Files of one device get its clock map, or its reason for having none."""
    for key, owner in same_clock.items():
        if key in sync.clocks or key in sync.unsynchronised:
            continue
        if owner in sync.clocks:
            sync.clocks[key] = sync.clocks[owner]
        elif owner in sync.unsynchronised:
            reason = sync.unsynchronised[owner]
            sync.unsynchronised[key] = f"same device clock as '{owner}': {reason}"


def _no_method(
    key: str,
    rec: ParsedRecording,
    same_clock: dict[str, str],
    crank_gyro: str | None,
    gyro: tuple | None,
) -> str:
    if key in same_clock:
        return f"cannot synchronise: it shares the clock of '{same_clock[key]}', which has none"
    if rec.device_kind == "timing" and gyro is None:
        why = "no crank gyroscope given" if crank_gyro is None else "the crank gyro has no clock"
        return f"cannot synchronise a timing recording: {why}"
    return (
        f"cannot synchronise: no method for this {rec.device_kind or 'unknown'} recording "
        "(no accelerometer, no crank angle); name the recording it shares a clock with "
        "(same_clock)"
    )


def on_trial_clock(stream: ParsedStream, sync: TrialClocks, key: str) -> pd.DataFrame:
    """A derived copy of ``stream.data`` with ``trial_time_s`` added (raw data untouched)."""
    out = stream.data.copy()
    out.insert(1, "trial_time_s", sync.to_trial(key, stream.time))
    return out
