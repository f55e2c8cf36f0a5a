"""Error-based mesh refinement (issue 16, item 4): the next mesh splits only the intervals whose
a posteriori error is over tolerance, instead of doubling every interval.

The error of an interval is the relative local error of the collocation polynomials against
the dynamics at fine points (`max_defect`'s per-interval values, worker/ocp/diagnostics.py:
h · max|x'_poly − f| / (1 + max|x|), the kind of measure Betts (2010, Sec. 4.7) and GPOPS-II
(Patterson & Rao 2014, Sec. 4) refine on), and what a problem adds
(`RefinementHooks.interval_errors`: the thesis problems add the work-energy audit's interval
gaps when it flags a mesh). Path constraints are not split on (their violations come in mixed
units); a mesh accurate by every measure but not yet accepted (loop error, a relaxed band) is
doubled. An interval over tolerance is split into 2, or 4
when its error is over 2^ORDER times the tolerance; the dyadic splits keep the meshes of
nearby problems identical where their errors agree, so a stored neighbour's solution still
fits the refined mesh (worker/problems/store.py keys solutions by mesh).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

# Observed order of the per-interval error: on the default ergometer sprint the largest error
# falls 4.2x, 8.3x and 7.1x per halving of h (50 -> 100 -> 200 -> 400 intervals,
# bench/bench_mesh_error.py, 2026-12-18), so n pieces divide it by about n**3.
ORDER = 3.0
MAX_LEVELS = 2  # one refinement splits an interval into at most 2**MAX_LEVELS pieces
# Splits aim at tol / SAFETY, and an interval within tol but over tol / SAFETY is split too:
# the optimum moves when the mesh changes, and errors just under tolerance rise over it. On
# the default sprint at defect_tol 1e-2, SAFETY 1 was not accepted after 4 meshes (50, 130,
# 152, 157 intervals: the largest error moved to the intervals left alone); SAFETY 4 was
# accepted on its second mesh (50, 184) (bench/bench_mesh_error.py, 2026-12-18).
SAFETY = 4.0


def split_counts(error: np.ndarray, tol: float) -> np.ndarray:
    """Pieces per interval: 1 within `tol` / SAFETY; else the least power of two n with
    error / n**ORDER <= tol / SAFETY, at most 2**MAX_LEVELS."""
    ratio = np.maximum(np.asarray(error, float) * SAFETY / tol, 1.0)
    levels = np.clip(np.ceil(np.log2(ratio) / ORDER - 1e-12), 0, MAX_LEVELS)
    levels[ratio > 1.0] = np.maximum(levels[ratio > 1.0], 1)
    return (2**levels).astype(int)


def cap_counts(counts: np.ndarray, error: np.ndarray, max_intervals: int) -> np.ndarray:
    """The same splits, fewest first on the smallest errors, until the mesh has at most
    `max_intervals` intervals (the contract's memory bound)."""
    counts = counts.copy()
    for i in np.argsort(error):  # smallest error first
        if counts.sum() <= max_intervals:
            break
        counts[i] = 1
    return counts


def split(tau_nodes: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Breakpoints with interval k of `tau_nodes` cut into counts[k] equal pieces."""
    pieces = [
        np.linspace(a, b, n + 1)[:-1]
        for a, b, n in zip(tau_nodes[:-1], tau_nodes[1:], counts, strict=True)
    ]
    return np.append(np.concatenate(pieces), tau_nodes[-1])


def refined_mesh(
    tau_nodes: Mapping[str, np.ndarray],
    over: Mapping[str, np.ndarray],
    max_intervals: int,
) -> dict[str, np.ndarray] | None:
    """Breakpoints per phase of the next mesh from each interval's error in units of its
    tolerance (`over` > 1: over it), or None when no interval is over (or none may be split
    any more)."""
    out, changed = {}, False
    for name, nodes in tau_nodes.items():
        err = np.asarray(over[name], float)
        counts = cap_counts(split_counts(err, 1.0), err, max_intervals)
        changed |= bool((counts > 1).any())
        out[name] = split(np.asarray(nodes, float), counts)
    return out if changed else None


def doubled_mesh(tau_nodes: Mapping[str, np.ndarray], max_intervals: int) -> dict[str, np.ndarray]:
    """Every interval halved (what a mesh that is accurate but not yet accepted gets: a
    flagged audit or a relaxed band), within `max_intervals` per phase."""
    out = {}
    for name, nodes in tau_nodes.items():
        nodes = np.asarray(nodes, float)
        n = len(nodes) - 1
        counts = np.full(n, 2) if 2 * n <= max_intervals else np.ones(n, int)
        out[name] = split(nodes, counts)
    return out


__all__ = ["ORDER", "doubled_mesh", "refined_mesh", "split", "split_counts"]
