"""Viewer recordings of results, cached as result files (issue 15).

A recording is composed on request from points files (worker.problems.points) without
CasADi: a result alone, with its measured trial as a ghost figure (a tracking fit's
points_measured.parquet, at the same time or the same crank angle), or with other results
overlaid in other colours (e.g. two start angles of a sweep). It is cached in the first
result's folder under viewer/, named by what went into it, so a second look is a file read.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Literal
from urllib.parse import urlencode

import pandas as pd

from .scene import FIGURE_COLOURS, GHOST, Figure, align_by_crank, record

SCENE_VERSION = "2"  # bump when the scene's drawing changes: cached recordings are rebuilt
Align = Literal["time", "crank"]
VIEWER_CLIENT = "/viewer/"


class NoPoints(LookupError):
    """A result without points.parquet (solved before the viewer existed, or not a motion)."""


@dataclass(frozen=True)
class View:
    """What a recording shows: a result (its folder and a name), others overlaid, a ghost."""

    folder: Path
    name: str
    others: tuple[tuple[Path, str], ...] = ()
    ghost: bool = True
    align: Align = "time"

    def key(self) -> str:
        parts = [SCENE_VERSION, self.ghost, self.align, self.name]
        for folder, name in ((self.folder, self.name), *self.others):
            points = folder / "points.parquet"
            parts += [str(folder), name, points.stat().st_mtime_ns if points.exists() else 0]
        return hashlib.sha256(repr(parts).encode()).hexdigest()[:20]


def points_of(folder: Path) -> pd.DataFrame:
    path = folder / "points.parquet"
    if not path.is_file():
        raise NoPoints(
            "this result has no point positions for the 3D viewer (it was solved before the "
            "viewer existed): run the simulation again to see it in 3D"
        )
    return pd.read_parquet(path)


def has_ghost(folder: Path) -> bool:
    return (folder / "points_measured.parquet").is_file()


def figures(view: View) -> list[Figure]:
    main = points_of(view.folder)
    out = [Figure(main, FIGURE_COLOURS[0], view.name)]
    if view.ghost and has_ghost(view.folder):
        ghost = pd.read_parquet(view.folder / "points_measured.parquet")
        if view.align == "crank":
            ghost = align_by_crank(ghost, main)
        out.append(Figure(ghost, GHOST, "measured"))
    for k, (folder, name) in enumerate(view.others, start=1):
        out.append(Figure(points_of(folder), FIGURE_COLOURS[k % len(FIGURE_COLOURS)], name))
    return out


def recording_file(view: View) -> Path:
    """The `.viser` recording of `view`, built once and kept in the result's folder."""
    path = view.folder / "viewer" / f"{view.key()}.viser"
    if not path.is_file():
        data = record(figures(view))  # the page around it names the result
        path.parent.mkdir(exist_ok=True)
        tmp = path.with_suffix(".tmp")
        tmp.write_bytes(data)
        tmp.replace(path)  # atomic: a concurrent reader sees the whole file or none
    return path


def standalone_html(view: View) -> str:
    """The recording as one HTML file (viser's as_html) that plays offline."""
    return record(figures(view), title=view.name, html=True)


def camera(frame: pd.DataFrame) -> dict[str, str]:
    """Side view from the rider's right, looking at the bicycle at the start."""
    track = "hub_rear_x" in frame
    xs = [frame[c].iloc[0] for c in ("bb_x", "hip_r_x", "hub_rear_x", "hub_front_x") if c in frame]
    zs = [frame[c].iloc[0] for c in ("bb_z", "hip_r_z") if c in frame]
    x, z = float(sum(xs) / len(xs)), float(sum(zs) / len(zs))
    return {
        "initialCameraPosition": f"{x:.3f},{-2.6 if track else -1.7},{z + 0.3:.3f}",
        "initialCameraLookAt": f"{x:.3f},0,{z + 0.1:.3f}",
        "initialCameraUp": "0,0,1",
    }


def viewer_src(recording_url: str, frame: pd.DataFrame) -> str:
    """The iframe's address: viser's client playing `recording_url` from the side."""
    return f"{VIEWER_CLIENT}?{urlencode({'playbackPath': recording_url, **camera(frame)})}"
