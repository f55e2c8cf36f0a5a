"""Garmin TCX (XML): trackpoints (power from the ActivityExtension TPX) and laps."""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd

from backend.ingest.errors import IngestError
from backend.ingest.parsed import (
    TIME,
    ParsedRecording,
    check_time,
    make_stream,
    merge_duplicate_times,
)
from backend.ingest.readers.table import parse_xml
from backend.ingest.registry import Reader, register
from worker.sim.units import PER_MINUTE, RPM


def _local(tag: str) -> str:
    return tag.rsplit("}", 1)[-1]


def _sniff(head: bytes, filename: str) -> bool:
    return b"<TrainingCenterDatabase" in head


def _find(el: ET.Element, name: str) -> str | None:
    for c in el.iter():
        if _local(c.tag) == name:
            return c.text
    return None


def _read(data: bytes, file: str) -> ParsedRecording:
    root = parse_xml(data, file, "TCX", "a complete TCX file")
    rows, laps = [], []
    for lap in (e for e in root.iter() if _local(e.tag) == "Lap"):
        laps.append(
            {
                "start": lap.get("StartTime"),
                "seconds": float(_find(lap, "TotalTimeSeconds") or "nan"),
                "distance_m": float(_find(lap, "DistanceMeters") or "nan"),
            }
        )
    for tp in (e for e in root.iter() if _local(e.tag) == "Trackpoint"):
        r = {}
        for c in tp.iter():
            name = _local(c.tag)
            if name in ("Time", "DistanceMeters", "Cadence", "Speed", "Watts", "AltitudeMeters"):
                r[name] = c.text
            elif name == "HeartRateBpm":
                r[name] = _find(c, "Value")
        rows.append(r)
    if not rows:
        raise IngestError(file, "TCX has no trackpoints", expected="at least 2 trackpoints")
    df = pd.DataFrame(rows)
    ts = pd.to_datetime(df["Time"], utc=True, errors="coerce")
    if ts.isna().any():
        i = int(np.argmax(ts.isna().to_numpy()))
        raise IngestError(
            file, "trackpoint without a valid <Time>", row=i + 1, expected="an ISO 8601 time"
        )
    df[TIME] = (ts - ts.iloc[0]).dt.total_seconds().to_numpy()
    df, n_dup = merge_duplicate_times(file, df.drop(columns="Time"))
    t = df[TIME].to_numpy()
    check_time(file, t, "Time", max_gap_factor=None)
    out = pd.DataFrame({TIME: t})
    for src, col, k in (
        ("Watts", "power_W", 1.0),
        ("Cadence", "cadence_rad_s", RPM),
        ("HeartRateBpm", "heart_rate_hz", PER_MINUTE),
        ("Speed", "speed_m_s", 1.0),
        ("DistanceMeters", "distance_m", 1.0),
        ("AltitudeMeters", "altitude_m", 1.0),
    ):
        if src in df:
            out[col] = pd.to_numeric(df[src], errors="coerce").to_numpy() * k
    t0 = ts.iloc[0]
    lap_t = [(pd.Timestamp(x["start"]) - t0).total_seconds() for x in laps]
    lap_df = pd.DataFrame(
        {
            TIME: lap_t,
            "duration_s": [x["seconds"] for x in laps],
            "distance_m": [x["distance_m"] for x in laps],
        }
    )
    streams = {"record": make_stream("record", out, None, merged_duplicate_times=n_dup)}
    if len(lap_df):
        streams["laps"] = make_stream("laps", lap_df, None, kind="events")
    return ParsedRecording(
        file,
        "tcx",
        "power_file",
        streams,
        metadata={"start_time": t0.isoformat(), "n_laps": len(laps)},
    )


register(Reader("tcx", "power_file", ("tcx",), _sniff, _read, "a Garmin TCX file"))
