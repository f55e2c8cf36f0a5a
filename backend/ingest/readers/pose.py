"""Retul Vantage .pose bike-fit exports (XML ``<Motion>``).

Each ``<stxyz>`` frame lists 8 LED landmarks (ft, he, an, kn, hp, sh, el, wr) as
``s <time_s> <x> <y> <z>`` in mm. LEDs are strobed one after another, so every landmark
keeps its own time column (``<lm>_time_s``); ``time_s`` is the frame's first LED time.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd

from backend.ingest.errors import IngestError
from backend.ingest.parsed import TIME, ParsedRecording, check_time, make_stream
from backend.ingest.readers.table import parse_xml
from backend.ingest.registry import Reader, register

LANDMARKS = {
    "ft": "foot",
    "he": "heel",
    "an": "ankle",
    "kn": "knee",
    "hp": "hip",
    "sh": "shoulder",
    "el": "elbow",
    "wr": "wrist",
}


def _sniff(head: bytes, filename: str) -> bool:
    return b"<Motion>" in head[:200] and b"<stxyz>" in head


def _vec(root: ET.Element, tag: str) -> list[float] | None:
    el = root.find(tag)
    return [float(x) for x in el.text.split()] if el is not None and el.text else None


def _read(data: bytes, file: str) -> ParsedRecording:
    root = parse_xml(data, file, ".pose", "a complete Retul .pose export")
    frames = root.findall("stxyz")
    if len(frames) < 2:
        raise IngestError(file, f"{len(frames)} landmark frames", expected="at least 2")
    names = [c.tag for c in frames[0]]
    arr = np.full((len(frames), len(names), 4), np.nan)
    for i, fr in enumerate(frames):
        for c in fr:
            if c.tag not in names:
                continue
            parts = (c.text or "").split()
            if len(parts) != 5 or parts[0] != "s":
                raise IngestError(
                    file,
                    f"landmark '{c.tag}' line '{c.text}' is malformed",
                    row=i + 1,
                    expected="'s <time> <x> <y> <z>'",
                )
            arr[i, names.index(c.tag)] = [float(p) for p in parts[1:]]
    t = arr[:, 0, 0]
    check_time(file, t, "frame time", max_gap_factor=None)
    cols = {TIME: t}
    for j, nm in enumerate(names):
        base = LANDMARKS.get(nm, nm)
        cols[f"{base}_time_s"] = arr[:, j, 0]
        for k, ax in enumerate("xyz"):
            cols[f"{base}_{ax}_m"] = arr[:, j, k + 1] * 1e-3
    meta = {k: (root.findtext(k) or "").strip() for k in ("title", "dateTime", "viewedSide")}
    meta.update({"upward": _vec(root, "upward"), "forward": _vec(root, "forward")})
    for k in ("psoX", "psoZ"):
        v = root.findtext(k)
        meta[f"{k}_m"] = float(v) * 1e-3 if v else None
    st = make_stream(
        "landmarks",
        pd.DataFrame(cols),
        None,
        labels=names,
        led_stagger_s=float(np.median(np.diff(arr[:, :, 0], axis=1))),
    )
    return ParsedRecording(file, "retul_pose", "mocap", {"landmarks": st}, metadata=meta)


register(Reader("retul_pose", "mocap", ("pose", "xml"), _sniff, _read, "a Retul .pose file"))
