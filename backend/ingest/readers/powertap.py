"""PowerTap CSV: the export of CycleOps PowerAgent for a PowerTap hub (GoldenCheetah reads it
as "PowerTap CSV", src/FileIO/CsvRideFile.cpp). One header line, then one row per recording
interval (1.26 s by default)::

    Minutes, Torq (N-m),Km/h,Watts,Km,Cadence,Hrate,ID[,Altitude (m)]

or with ``MPH``, ``Miles`` and ``Altitude (feet)``. The torque is the hub's (a PowerTap
measures at the rear wheel): it is stored as ``wheel_torque_Nm``, as the MOTOACTV reader
stores its PowerTap's, never as a crank torque. ``ID`` is the interval (lap) number. A heart
rate of 0 or -1 is no strap; a channel without any reading is left out and listed.
"""

from __future__ import annotations

import re

import numpy as np
import pandas as pd

from backend.ingest.errors import IngestError
from backend.ingest.parsed import TIME, ParsedRecording, check_time, make_stream
from backend.ingest.readers.table import decode_text, first_line, numeric, read_table
from backend.ingest.registry import Reader, register
from worker.sim.units import FOOT, KMH, MILE, MPH, PER_MINUTE, RPM

HEADER = re.compile(
    r"Minutes, ?Torq \(N-m\),(Km/h|MPH),Watts,(Km|Miles),Cadence,Hrate,ID", re.IGNORECASE
)
# file column -> (SI column, SI per file unit)
CHANNELS = {
    "Torq (N-m)": ("wheel_torque_Nm", 1.0),
    "Km/h": ("speed_m_s", KMH),
    "MPH": ("speed_m_s", MPH),
    "Watts": ("power_W", 1.0),
    "Km": ("distance_m", 1000.0),
    "Miles": ("distance_m", MILE),
    "Cadence": ("cadence_rad_s", RPM),
    "Hrate": ("heart_rate_hz", PER_MINUTE),
    "Altitude (m)": ("altitude_m", 1.0),
    "Altitude (feet)": ("altitude_m", FOOT),
}


def _sniff(head: bytes, filename: str) -> bool:
    return HEADER.match(first_line(head)) is not None


def check_rows(text: str, file: str) -> None:
    """Every data row has the header's number of fields; a short last row is a file cut off
    mid-row (a download or copy that stopped), named as such with its row number."""
    lines = [ln for ln in text.splitlines() if ln.strip()]
    width = len(lines[0].split(","))
    for i, line in enumerate(lines[1:], start=1):
        n = len(line.split(","))
        if n == width:
            continue
        last = i == len(lines) - 1 and n < width
        raise IngestError(
            file,
            f"the file ends in the middle of row {i} ({n} of {width} fields): it was truncated"
            if last
            else f"row {i} has {n} fields, the header {width}",
            row=i,
            expected=f"{width} comma-separated fields on every row (the whole export)",
        )


def _read(data: bytes, file: str) -> ParsedRecording:
    text = decode_text(data)
    check_rows(text, file)
    df = read_table(text, file)
    t = numeric(df, file, "Minutes") * 60.0
    check_time(file, t, "Minutes", max_gap_factor=None)  # PowerAgent drops paused intervals
    out: dict[str, np.ndarray] = {TIME: t}
    absent = []
    for src, (col, k) in CHANNELS.items():
        if src not in df:
            continue
        v = numeric(df, file, src)
        if src == "Hrate":
            v = np.where(v > 0, v, np.nan)  # 0 / -1: no heart-rate strap
        if np.isnan(v).all():
            absent.append(src)
            continue
        out[col] = v * k
    out["interval"] = numeric(df, file, "ID").astype(int)
    st = make_stream(
        "record",
        pd.DataFrame(out),
        None,
        absent_channels=absent,
        note="PowerTap torque is the rear hub's (wheel_torque_Nm), not the crank's",
    )
    return ParsedRecording(file, "powertap_csv", "power_file", {"record": st})


register(Reader("powertap_csv", "power_file", ("csv",), _sniff, _read, "a PowerTap CSV export"))
