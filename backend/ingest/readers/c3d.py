"""C3D motion capture via ezc3d: marker trajectories (m) and analog channels.

Occluded markers stay NaN (occlusion is data, not an error); the NaN fraction is
reported in the stream metadata.
"""

from __future__ import annotations

import os
import re
import tempfile

import ezc3d
import numpy as np
import pandas as pd

from backend.ingest.errors import IngestError
from backend.ingest.parsed import TIME, ParsedRecording, check_time, make_stream
from backend.ingest.registry import Reader, register

_LENGTH = {"mm": 1e-3, "cm": 1e-2, "m": 1.0}


def safe_name(label: str) -> str:
    return re.sub(r"[^0-9A-Za-z]+", "_", label.strip()).strip("_") or "unnamed"


def _sniff(head: bytes, filename: str) -> bool:
    return len(head) >= 512 and head[1] == 0x50 and filename.lower().endswith(".c3d")


def _param(c: dict, group: str, name: str, default=None):
    try:
        return c["parameters"][group][name]["value"]
    except KeyError:
        return default


def _read(data: bytes, file: str) -> ParsedRecording:
    fd, path = tempfile.mkstemp(suffix=".c3d")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        try:
            c = ezc3d.c3d(path)
        except Exception as exc:
            raise IngestError(
                file,
                f"not a readable C3D file: {exc}",
                expected="a C3D file as exported by the mocap system",
            ) from exc
    finally:
        os.unlink(path)
    streams = {}
    rate = float(_param(c, "POINT", "RATE", [0])[0])
    labels = list(_param(c, "POINT", "LABELS", []))
    pts = c["data"]["points"]  # (4, n_markers, n_frames)
    n_frames = pts.shape[2]
    if rate <= 0:
        raise IngestError(file, "POINT:RATE is not positive", expected="a frame rate in Hz")
    if n_frames >= 1 and pts.shape[1] > 0:
        units = str((_param(c, "POINT", "UNITS", ["mm"]) or ["mm"])[0]).strip().lower()
        if units not in _LENGTH:
            raise IngestError(file, f"unknown POINT:UNITS '{units}'", expected="mm, cm or m")
        first = int(c["header"]["points"]["first_frame"])
        t = (first + np.arange(n_frames)) / rate
        check_time(file, t, "frame")
        cols = {TIME: t}
        for i, lab in enumerate(labels[: pts.shape[1]]):
            base = safe_name(lab)
            for k, ax in enumerate("xyz"):
                cols[f"{base}_{ax}_m"] = pts[k, i, :] * _LENGTH[units]
        df = pd.DataFrame(cols)
        nan_frac = float(np.isnan(pts[:3]).mean())
        streams["markers"] = make_stream(
            "markers",
            df,
            rate,
            labels=labels,
            nan_fraction=nan_frac,
            source_units=units,
        )
    an = c["data"]["analogs"]  # (1, n_channels, n_samples)
    if an.size:
        arate = float(_param(c, "ANALOG", "RATE", [0])[0])
        alabels = list(_param(c, "ANALOG", "LABELS", []))
        aunits = list(_param(c, "ANALOG", "UNITS", [""] * len(alabels)))
        first = int(c["header"]["points"]["first_frame"])
        ta = first / rate + np.arange(an.shape[2]) / arate
        cols = {TIME: ta}
        for i, lab in enumerate(alabels[: an.shape[1]]):
            unit = safe_name(aunits[i]) if i < len(aunits) and aunits[i].strip() else "raw"
            cols[f"{safe_name(lab)}_{unit}"] = an[0, i, :]
        streams["analog"] = make_stream("analog", pd.DataFrame(cols), arate, labels=alabels)
    if not streams:
        raise IngestError(
            file, "C3D holds no marker frames or analog samples", expected="at least one frame"
        )
    return ParsedRecording(
        file,
        "c3d",
        "mocap",
        streams,
        metadata={
            "manufacturer": str((_param(c, "MANUFACTURER", "COMPANY", [""]) or [""])[0]),
        },
    )


register(Reader("c3d", "mocap", ("c3d",), _sniff, _read, "a C3D motion-capture file"))
