"""Where a solved trajectory rides its bounds (NumPy only: a pure function of the points).

A variable is *on* a bound at a collocation point when it lies within

    tol = RTOL x (upper - lower)          (pointwise for time-varying bounds)

of it, or beyond it (IPOPT's own bound relaxation); a one-sided bound (the other side
infinite) uses RTOL x the variable's scale instead of the range. RTOL = 1e-3: an interior
point solution stays strictly inside an active bound by about barrier / multiplier (~1e-8
of the scale at tol 1e-6), so 1e-3 catches every active bound whatever the solver's
tolerances, and still means "on it" for a reader: 0.02 rad/s (0.19 rpm) of the crank's
0-20 rad/s, 0.3 N·m of a 300 N·m torque capacity.

It *rides* the bound on a stretch: a run of consecutive points on it that spans at least
MIN_FRACTION (2 %) of the phase's duration and has at least MIN_POINTS (3) points; up to
MAX_GAP (2) points just off the bound between two runs do not break the stretch (a solved
sprint on its crank-rate bound dipped 0.11 % below it at one node). A bound touched at one
or two points is not reported: an initial state fixed at a bound (a crank at rest on its
zero-rate bound), a node grazing it in a turn. The time on a stretch is the time from its
first to its last point, so a signal clipped on [t_a, t_b] of the grid reports exactly
t_b - t_a. Variables fixed by their bounds (lower = upper) ride nothing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RTOL = 1e-3  # of the bound's range (module docstring)
MIN_FRACTION = 0.02  # of the phase's duration, shortest stretch reported
MIN_POINTS = 3  # consecutive collocation points, shortest stretch reported
MAX_GAP = 2  # points off the bound that do not break a stretch
SIDES = ("lower", "upper")


@dataclass(frozen=True)
class Bounded:
    """One variable at a phase's collocation points with its bounds: constants or one value
    per point (time-varying), ±inf where there is none. `scale`: the tolerance's reference
    for a one-sided bound (default: the bound's magnitude, at least 1)."""

    name: str
    values: np.ndarray
    lower: float | np.ndarray
    upper: float | np.ndarray
    scale: float | None = None


@dataclass(frozen=True)
class Riding:
    """The stretches where one variable rides one side of its bounds."""

    name: str
    side: str  # "lower" | "upper"
    time: float  # s on the bound: sum over the stretches of last - first point time
    fraction: float  # time / duration
    first: float  # s, first point of the first stretch
    last: float  # s, last point of the last stretch
    stretches: int
    points: np.ndarray  # indices of the points on the reported stretches


def runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every maximal run of True in `mask` (last inclusive)."""
    m = np.r_[False, np.asarray(mask, bool), False].astype(np.int8)
    edges = np.flatnonzero(np.diff(m))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def bridged(spans: list[tuple[int, int]], max_gap: int = MAX_GAP) -> list[tuple[int, int]]:
    """`spans` (sorted runs) with those at most `max_gap` points apart joined."""
    out: list[tuple[int, int]] = []
    for a, b in spans:
        if out and a - out[-1][1] - 1 <= max_gap:
            out[-1] = (out[-1][0], b)
        else:
            out.append((a, b))
    return out


def tolerance(var: Bounded, n: int, rtol: float = RTOL) -> np.ndarray:
    """Distance from a bound (per point) within which `var` counts as on it."""
    lo = np.broadcast_to(np.asarray(var.lower, float), (n,))
    hi = np.broadcast_to(np.asarray(var.upper, float), (n,))
    width = hi - lo
    finite_side = np.where(np.isfinite(lo), np.abs(lo), np.abs(hi))
    one_sided = var.scale if var.scale is not None else np.maximum(finite_side, 1.0)
    with np.errstate(invalid="ignore"):
        ref = np.where(np.isfinite(width), width, one_sided)
    return rtol * ref


def riding(
    t: np.ndarray,
    var: Bounded,
    duration: float | None = None,
    rtol: float = RTOL,
    min_fraction: float = MIN_FRACTION,
    min_points: int = MIN_POINTS,
) -> list[Riding]:
    """Each side of `var`'s bounds it rides (module docstring) over the points at times `t`
    (increasing; `duration` defaults to their span)."""
    t = np.asarray(t, float)
    v = np.asarray(var.values, float)
    n = len(t)
    lo = np.broadcast_to(np.asarray(var.lower, float), (n,))
    hi = np.broadcast_to(np.asarray(var.upper, float), (n,))
    T = float(t[-1] - t[0]) if duration is None else float(duration)
    if n == 0 or T <= 0 or np.all(lo == hi):
        return []
    tol = tolerance(var, n, rtol)
    out = []
    for side, bound in zip(SIDES, (lo, hi), strict=True):
        finite = np.isfinite(bound)
        if not finite.any():
            continue
        gap = np.where(finite, v - bound if side == "lower" else bound - v, np.inf)
        kept = [
            (a, b)
            for a, b in bridged(runs(finite & (gap <= tol)))
            if b - a + 1 >= min_points and t[b] - t[a] >= min_fraction * T
        ]
        if kept:
            time = float(sum(t[b] - t[a] for a, b in kept))
            points = np.concatenate([np.arange(a, b + 1) for a, b in kept])
            out.append(
                Riding(
                    var.name,
                    side,
                    time,
                    time / T,
                    float(t[kept[0][0]]),
                    float(t[kept[-1][1]]),
                    len(kept),
                    points,
                )
            )
    return out
