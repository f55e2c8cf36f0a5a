"""Plotly figures of the pages, built on the server as JSON (data + layout), in the thesis's
visual language: simulation solid blue, measurement dashed red, gate release a black dashed
line. Long series are downsampled (min and max per bucket, so peaks survive) before they
leave the server; the raw data stays downloadable."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from frontend.units import DisplayUnit

SIMULATION = {"color": "#1f4e9c", "width": 2}
MEASUREMENT = {"color": "#c0392b", "width": 2, "dash": "dash"}
GATE = {"color": "black", "width": 1.5, "dash": "dash"}
MAX_POINTS = 2000  # per trace: a plot's width in pixels, twice over


def downsample(x: np.ndarray, y: np.ndarray, n: int = MAX_POINTS) -> tuple[np.ndarray, np.ndarray]:
    """At most ~n points: the first, min, max and last sample of each of n/4 buckets of x, in
    x order (an M4 reduction), so a plot of the result draws the same envelope."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if len(x) <= n:
        return x, y
    buckets = max(1, n // 4)
    edges = np.linspace(0, len(x), buckets + 1).astype(int)
    keep = []
    for a, b in zip(edges[:-1], edges[1:], strict=True):
        if b <= a:
            continue
        seg = y[a:b]
        finite = np.isfinite(seg)
        idx = {a, b - 1}
        if finite.any():
            idx |= {
                a + int(np.nanargmin(np.where(finite, seg, np.nan))),
                a + int(np.nanargmax(np.where(finite, seg, np.nan))),
            }
        keep.extend(sorted(idx))
    keep_arr = np.asarray(keep)
    return x[keep_arr], y[keep_arr]


def _clean(v: np.ndarray) -> list[float | None]:
    return [None if not math.isfinite(float(e)) else float(e) for e in v]


def trace(
    x: Sequence[float],
    y: Sequence[float],
    name: str,
    line: dict,
    x_unit: DisplayUnit | None = None,
    y_unit: DisplayUnit | None = None,
) -> dict[str, Any]:
    xs, ys = downsample(np.asarray(x, float), np.asarray(y, float))
    if x_unit is not None:
        xs = x_unit.show(xs)
    if y_unit is not None:
        ys = y_unit.show(ys)
    return {
        "type": "scatter",
        "mode": "lines",
        "name": name,
        "x": _clean(xs),
        "y": _clean(ys),
        "line": line,
    }


def figure(
    title: str, x_label: str, y_label: str, traces: list[dict], shapes: list | None = None
) -> dict[str, Any]:
    """A figure with labelled axes (each label carries its unit)."""
    return {
        "data": traces,
        "layout": {
            "title": {"text": title, "font": {"size": 14}},
            "xaxis": {"title": {"text": x_label}, "zeroline": False},
            "yaxis": {"title": {"text": y_label}, "zeroline": False},
            "margin": {"l": 60, "r": 20, "t": 40, "b": 50},
            "legend": {"orientation": "h", "y": -0.25},
            "height": 320,
            "shapes": shapes or [],
        },
    }


def vertical_line(x: float, style: dict = GATE) -> dict[str, Any]:
    """A vertical line across the plot at x (e.g. the gate release)."""
    return {
        "type": "line",
        "xref": "x",
        "yref": "paper",
        "x0": x,
        "x1": x,
        "y0": 0,
        "y1": 1,
        "line": style,
    }
