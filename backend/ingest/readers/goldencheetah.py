"""GoldenCheetah exports: the CSV (secs,cad,hr,km,kph,nm,watts,...) and native JSON ride.

GoldenCheetah writes -255 for "no data" in lrbalance (and some other channels); those
become NaN. ``lrbalance`` is the left-side share in percent. Channels that are zero on
every row (e.g. ``nm`` from a meter that does not report torque) are dropped and listed
in the metadata: a constant 0 N·m while power is positive is absence, not data.
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from backend.ingest.errors import IngestError
from backend.ingest.parsed import TIME, ParsedRecording, check_time, make_stream
from backend.ingest.readers.table import decode_text, first_line, numeric, read_table
from backend.ingest.registry import Reader, register
from worker.sim.units import KMH, PER_MINUTE, RPM

MISSING = -255.0
_MAP = {  # GC channel -> (column, factor)
    "cad": ("cadence_rad_s", RPM),
    "hr": ("heart_rate_hz", PER_MINUTE),
    "km": ("distance_m", 1000.0),
    "kph": ("speed_m_s", KMH),
    "nm": ("crank_torque_Nm", 1.0),
    "watts": ("power_W", 1.0),
    "alt": ("altitude_m", 1.0),
    "slope": ("slope_frac", 0.01),
    "temp": ("temperature_C", 1.0),
    "lrbalance": ("left_balance_frac", 0.01),
    "lte": ("left_torque_effectiveness_frac", 0.01),
    "rte": ("right_torque_effectiveness_frac", 0.01),
    "lps": ("left_pedal_smoothness_frac", 0.01),
    "rps": ("right_pedal_smoothness_frac", 0.01),
}


def _build(file: str, get, names: list[str], fmt: str, t: np.ndarray) -> ParsedRecording:
    check_time(file, t, "secs", max_gap_factor=None)
    out = {TIME: t - t[0]}
    dropped = []
    for ch, (col, k) in _MAP.items():
        if ch not in names:
            continue
        v = get(ch)
        v = np.where(v == MISSING, np.nan, v)
        if ch == "temp":
            v = np.where(v <= -200, np.nan, v)
        if np.all(np.nan_to_num(v) == 0) and ch not in ("cad", "watts", "kph", "km"):
            dropped.append(ch)
            continue
        out[col] = v * k
    st = make_stream(
        "record", pd.DataFrame(out), None, absent_channels=dropped, start_offset_s=float(t[0])
    )
    return ParsedRecording(file, fmt, "power_file", {"record": st})


def _sniff_csv(head: bytes, filename: str) -> bool:
    return first_line(head).replace(" ", "").lower().startswith("secs,cad,hr,km,kph,nm,watts")


def _read_csv(data: bytes, file: str) -> ParsedRecording:
    df = read_table(data, file)
    df.columns = [c.lower() for c in df.columns]
    t = numeric(df, file, "secs")
    return _build(file, lambda c: numeric(df, file, c), list(df.columns), "goldencheetah_csv", t)


def _sniff_json(head: bytes, filename: str) -> bool:
    h = head.lstrip(b"\xef\xbb\xbf").lstrip()
    return h.startswith(b"{") and b'"RIDE"' in h[:200]


def _read_json(data: bytes, file: str) -> ParsedRecording:
    try:
        ride = json.loads(decode_text(data))["RIDE"]
    except (json.JSONDecodeError, KeyError, TypeError) as exc:
        raise IngestError(
            file,
            f"not a GoldenCheetah JSON ride: {exc}",
            expected='an object {"RIDE": {"SAMPLES": [...]}}',
        ) from exc
    samples = ride.get("SAMPLES") or []
    if not samples:
        raise IngestError(file, "ride has no SAMPLES", expected="at least 2 samples")
    df = pd.DataFrame(samples)
    df.columns = [c.lower() for c in df.columns]
    if "secs" not in df:
        raise IngestError(file, "samples have no SECS", column="SECS")
    t = pd.to_numeric(df["secs"], errors="coerce").to_numpy(dtype=float)
    rec = _build(
        file,
        lambda c: pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=float),
        list(df.columns),
        "goldencheetah_json",
        t,
    )
    rec.metadata.update({"start_time": ride.get("STARTTIME"), "device": ride.get("DEVICETYPE")})
    rec.streams["record"].nominal_rate_hz = 1.0 / float(ride.get("RECINTSECS") or 1)
    return rec


register(
    Reader(
        "goldencheetah_csv",
        "power_file",
        ("csv",),
        _sniff_csv,
        _read_csv,
        "a GoldenCheetah CSV export",
    )
)
register(
    Reader(
        "goldencheetah_json",
        "power_file",
        ("json",),
        _sniff_json,
        _read_json,
        "a GoldenCheetah JSON ride",
    )
)
