"""Head-unit CSV dialects: Wattbike TXT, CycleOps Joule CSV, Motorola MOTOACTV CSV."""

from __future__ import annotations

import numpy as np
import pandas as pd

from backend.ingest.errors import IngestError
from backend.ingest.parsed import TIME, ParsedRecording, check_time, make_stream
from backend.ingest.readers.table import (
    decode_text,
    first_line,
    numeric,
    read_table,
    require_columns,
)
from backend.ingest.registry import Reader, register
from worker.sim.units import KMH, PER_MINUTE, RPM


def _clock_seconds(text: pd.Series, scale: tuple[float, float, float]) -> np.ndarray:
    """Three-field clock to seconds, unwrapping the leading field when it rolls over."""
    parts = text.astype(str).str.strip().str.split(":", expand=True)
    if parts.shape[1] != 3:
        raise ValueError("not a three-field clock")
    t = parts.astype(float).to_numpy() @ np.array(scale)
    period = 60 * scale[0]  # the leading field wraps at 60 (mm:ss:cc drops the hour)
    wraps = np.concatenate([[0], np.cumsum(np.diff(t) < -period / 2)])
    return t + period * wraps


def wattbike_time(
    file: str, clock: pd.Series, speed_m_s: np.ndarray, distance_m: np.ndarray
) -> tuple[np.ndarray, str]:
    """Wattbike writes a three-field clock under "Elapsed time total [s]".

    Whether it is hh:mm:ss or mm:ss:cc is decided by which reading makes the integral of
    velocity match the Distance column (the 2011 export steps 00:01:00, 00:02:00, ... one
    row per second, i.e. mm:ss:cc).
    """
    best = None
    for label, scale in (("hh:mm:ss", (3600.0, 60.0, 1.0)), ("mm:ss:cc", (60.0, 1.0, 0.01))):
        try:
            t = _clock_seconds(clock, scale)
        except ValueError as exc:
            raise IngestError(
                file,
                f"time '{clock.iloc[0]}' is not a clock value",
                column="Elapsed time total [s]",
                expected="hh:mm:ss",
            ) from exc
        d = np.concatenate([[0], np.cumsum(0.5 * (speed_m_s[1:] + speed_m_s[:-1]) * np.diff(t))])
        span = distance_m[-1] - distance_m[0]
        err = abs(d[-1] - span) / max(span, 1.0)
        if best is None or err < best[2]:
            best = (t, label, err)
    return best[0], best[1]


def _sniff_wattbike(head: bytes, filename: str) -> bool:
    # Wattbike Expert exports start with the clock; others put a row "Index" column first
    columns = first_line(head).split("\t")
    return columns[:2] == ["Elapsed time total [s]", "Cadence [1/min]"] or columns[:3] == [
        "Index",
        "Elapsed time total [s]",
        "Cadence [1/min]",
    ]


def _read_wattbike(data: bytes, file: str) -> ParsedRecording:
    df = read_table(data, file, sep="\t")
    cols = [
        "Elapsed time total [s]",
        "Cadence [1/min]",
        "Velocity [km/h]",
        "Distance total [m]",
        "Torque per revolution [Nm]",
        "Power per revolution [W]",
    ]
    require_columns(df, file, cols)
    v = numeric(df, file, "Velocity [km/h]") * KMH
    dist = numeric(df, file, "Distance total [m]")
    t, fmt = wattbike_time(file, df["Elapsed time total [s]"], v, dist)
    check_time(file, t, "Elapsed time total [s]", max_gap_factor=None)
    out = pd.DataFrame(
        {
            TIME: t,
            "cadence_rad_s": numeric(df, file, "Cadence [1/min]") * RPM,
            "speed_m_s": v,
            "distance_m": dist,
            "crank_torque_Nm": numeric(df, file, "Torque per revolution [Nm]"),
            "power_W": numeric(df, file, "Power per revolution [W]"),
        }
    )
    if "Heart rate [1/min]" in df:
        out["heart_rate_hz"] = numeric(df, file, "Heart rate [1/min]", missing=("--",)) * PER_MINUTE
    st = make_stream(
        "record", out, None, clock_format=fmt, note="torque and power are per-revolution values"
    )
    return ParsedRecording(file, "wattbike_txt", "power_file", {"record": st})


def _sniff_joule(head: bytes, filename: str) -> bool:
    return first_line(head).startswith("Version,Date/Time,Km,Minutes")


def _read_joule(data: bytes, file: str) -> ParsedRecording:
    lines = decode_text(data).splitlines()
    start = next((i for i, ln in enumerate(lines) if ln.startswith("Minutes,")), None)
    if start is None:
        raise IngestError(file, "no 'Minutes,...' data header", expected="a Joule CSV export")
    df = read_table("\n".join(lines[start:]), file)
    require_columns(df, file, ["Minutes", "Torq (N-m)", "Watts", "Cadence"])
    t = numeric(df, file, "Minutes", row_offset=start + 2) * 60.0
    check_time(file, t, "Minutes", max_gap_factor=None, row_offset=start + 2)
    out = pd.DataFrame(
        {
            TIME: t,
            "torque_Nm": numeric(df, file, "Torq (N-m)"),
            "power_W": numeric(df, file, "Watts"),
            "cadence_rad_s": numeric(df, file, "Cadence") * RPM,
        }
    )
    for src, col, k in (
        ("Km/h", "speed_m_s", KMH),
        ("Km", "distance_m", 1000.0),
        ("Hrate", "heart_rate_hz", PER_MINUTE),
        ("Altitude (m)", "altitude_m", 1.0),
    ):
        if src in df:
            out[col] = numeric(df, file, src) * k
    meta = dict(zip(lines[0].split(","), lines[1].split(","), strict=False))
    st = make_stream("record", out, None, note="Joule torque is the power meter's (hub) torque")
    return ParsedRecording(
        file,
        "joule_csv",
        "power_file",
        {"record": st},
        metadata={"start_time": meta.get("Date/Time"), "device": meta.get("Device Type")},
    )


def _sniff_motoactv(head: bytes, filename: str) -> bool:
    return first_line(head).startswith('"DISTANCE","activity_id"')


def _read_motoactv(data: bytes, file: str) -> ParsedRecording:
    df = read_table(data, file)
    require_columns(df, file, ["timestamp_epoch", "POWER", "CADENCE"])
    ms = numeric(df, file, "timestamp_epoch")
    t = (ms - ms[0]) / 1000.0
    check_time(file, t, "timestamp_epoch", max_gap_factor=None)
    out = pd.DataFrame(
        {
            TIME: t,
            "power_W": numeric(df, file, "POWER"),
            "cadence_rad_s": numeric(df, file, "CADENCE") * RPM,
        }
    )
    for src, col, k in (
        ("HEARTRATE", "heart_rate_hz", PER_MINUTE),
        ("SPEED", "speed_m_s", 1.0),
        ("DISTANCE", "distance_m", 1.0),
        ("wheel_torque", "wheel_torque_Nm", 1.0),
        ("ELEVATION", "altitude_m", 1.0),
    ):
        if src in df:
            out[col] = numeric(df, file, src) * k
    st = make_stream("record", out, None, start_epoch_s=float(ms[0]) / 1000.0)
    return ParsedRecording(file, "motoactv_csv", "power_file", {"record": st})


register(
    Reader(
        "wattbike_txt",
        "power_file",
        ("txt",),
        _sniff_wattbike,
        _read_wattbike,
        "a Wattbike TXT export",
    )
)
register(
    Reader(
        "joule_csv",
        "power_file",
        ("csv",),
        _sniff_joule,
        _read_joule,
        "a CycleOps Joule CSV export",
    )
)
register(
    Reader(
        "motoactv_csv",
        "power_file",
        ("csv",),
        _sniff_motoactv,
        _read_motoactv,
        "a MOTOACTV CSV export",
    )
)
