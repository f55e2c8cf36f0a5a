"""IMU CSV exports: mbientlab MetaWear (MetaBase) and the rock-no-rock accelerometer CSV.

MetaBase writes one file per sensor: ``epoc (ms), timestamp (-0400), elapsed (s),
x-axis (<unit>), ...`` with unit g (accelerometer), deg/s (gyroscope) or T
(magnetometer). Values are converted once: g -> m/s^2, deg/s -> rad/s.
Each stream reports per-axis clipping (samples pinned at the extreme value) and
flat-lined axes (zero variance), e.g. the saturated MetaWear magnetometer x/y.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pandas as pd

from backend.ingest.errors import IngestError
from backend.ingest.parsed import TIME, ParsedRecording, check_time, make_stream
from backend.ingest.readers.table import first_line, numeric, read_table, require_columns
from backend.ingest.registry import Reader, register
from worker.sim.units import DEG

G = 9.80665  # standard gravity, m/s^2
_SENSORS = {
    "g": ("accelerometer", "accel", "m_s2", G),
    "m/s2": ("accelerometer", "accel", "m_s2", 1.0),
    "deg/s": ("gyroscope", "gyro", "rad_s", DEG),
    "rad/s": ("gyroscope", "gyro", "rad_s", 1.0),
    "t": ("magnetometer", "mag", "T", 1.0),
    "ut": ("magnetometer", "mag", "T", 1e-6),
}
_AXIS = re.compile(r"^([xyz])-axis \((.+)\)$")


# standard full-scale ranges of MEMS IMUs (accelerometer g, gyroscope deg/s)
FULL_SCALE = {
    "accel": [G * g for g in (2, 4, 8, 16, 32)],
    "gyro": [math.radians(w) for w in (125, 250, 500, 1000, 2000, 4000)],
}


def axis_quality(v: np.ndarray, kind: str | None = None, tol: float = 1e-3) -> dict:
    """Clipped fraction and flat-line flag of one axis.

    Clipping: samples within ``tol`` (relative) of a standard full-scale range that the
    axis reaches (the rock-no-rock frame IMU touches +/-16 g = 156.9 m/s^2), or three or
    more samples pinned at exactly the axis extreme (an unknown range).
    """
    finite = v[np.isfinite(v)]
    if finite.size == 0 or np.ptp(finite) == 0:
        return {"clipped_fraction": 0.0, "flat": True, "full_scale": None}
    peak = float(np.abs(finite).max())
    for fs in FULL_SCALE.get(kind or "", []):
        if abs(peak / fs - 1) < tol:
            n = int((np.abs(finite) >= fs * (1 - tol)).sum())
            return {"clipped_fraction": n / len(v), "flat": False, "full_scale": fs}
    counts = [int((v == finite.max()).sum()), int((v == finite.min()).sum())]
    clipped = sum(n for n in counts if n >= 3)
    return {"clipped_fraction": clipped / len(v), "flat": False, "full_scale": None}


def _quality(df: pd.DataFrame) -> dict:
    return {c: axis_quality(df[c].to_numpy(), c.split("_")[0]) for c in df.columns if c != TIME}


def _sniff_metawear(head: bytes, filename: str) -> bool:
    return first_line(head).startswith("epoc (ms),timestamp")


def _read_metawear(data: bytes, file: str) -> ParsedRecording:
    df = read_table(data, file)
    require_columns(df, file, ["epoc (ms)", "elapsed (s)"])
    axes = [(m.group(1), m.group(2), c) for c in df.columns if (m := _AXIS.match(c))]
    if len(axes) != 3:
        raise IngestError(
            file,
            "MetaWear export needs x-, y- and z-axis columns",
            expected="columns like 'x-axis (g)', 'y-axis (g)', 'z-axis (g)'",
        )
    unit = axes[0][1].lower()
    if unit not in _SENSORS or any(a[1].lower() != unit for a in axes):
        raise IngestError(
            file,
            f"unknown or mixed axis unit '{axes[0][1]}'",
            column=axes[0][2],
            expected="g, m/s2, deg/s, rad/s, T or uT",
        )
    sensor, prefix, si, k = _SENSORS[unit]
    epoch_ms = numeric(df, file, "epoc (ms)")
    t = numeric(df, file, "elapsed (s)")
    check_time(file, t, "elapsed (s)")
    out = pd.DataFrame({TIME: t})
    for ax, _, col in axes:
        v = numeric(df, file, col)
        if not np.isfinite(v).all():
            i = int(np.argmax(~np.isfinite(v)))
            raise IngestError(file, "missing value", column=col, row=i + 1, expected="a number")
        out[f"{prefix}_{ax}_{si}"] = v * k
    st = make_stream(
        sensor, out, None, axis_quality=_quality(out), start_epoch_s=float(epoch_ms[0]) / 1000.0
    )
    m = re.search(r"_([0-9A-F]{12})_", file)
    return ParsedRecording(
        file,
        "metawear_csv",
        "imu",
        {sensor: st},
        metadata={"mac": m.group(1) if m else None, "sensor": sensor},
    )


def _sniff_accel_csv(head: bytes, filename: str) -> bool:
    return (
        first_line(head).replace(" ", "") == "timestamp,accel_x(m/s2),accel_y(m/s2),accel_z(m/s2)"
    )


def _read_accel_csv(data: bytes, file: str) -> ParsedRecording:
    df = read_table(data, file)
    cols = ["timestamp", "accel_x (m/s2)", "accel_y (m/s2)", "accel_z (m/s2)"]
    require_columns(df, file, cols)
    t = numeric(df, file, "timestamp")
    # BLE IMUs drop packets: irregular sampling is the device's nature; report dropouts
    check_time(file, t, "timestamp", max_gap_factor=None)
    out = pd.DataFrame({TIME: t})
    for c, ax in zip(cols[1:], "xyz", strict=True):
        v = numeric(df, file, c)
        if not np.isfinite(v).all():
            i = int(np.argmax(~np.isfinite(v)))
            raise IngestError(file, "missing value", column=c, row=i + 1, expected="a number")
        out[f"accel_{ax}_m_s2"] = v
    dt = np.diff(t)
    med = float(np.median(dt))
    st = make_stream(
        "accelerometer",
        out,
        None,
        axis_quality=_quality(out),
        dropouts=int((dt > 2.5 * med).sum()),
        max_interval_s=float(dt.max()),
    )
    return ParsedRecording(file, "accel_csv", "imu", {"accelerometer": st})


register(
    Reader(
        "metawear_csv",
        "imu",
        ("csv",),
        _sniff_metawear,
        _read_metawear,
        "a MetaWear MetaBase CSV export",
    )
)
register(
    Reader(
        "accel_csv",
        "imu",
        ("csv",),
        _sniff_accel_csv,
        _read_accel_csv,
        "an accelerometer CSV (timestamp, accel_x/y/z in m/s2)",
    )
)
