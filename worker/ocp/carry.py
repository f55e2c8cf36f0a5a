"""Multipliers carried onto a refined mesh (issue 16): a mesh whose every interval is a piece of
one interval of the mesh before (error refinement and doubling both nest) starts from the
solution's point, as before, and from its multipliers mapped onto the new layout, so that IPOPT
can warm-start (warm_start_init_point) instead of computing its first multipliers afresh and
pushing the point off its active bounds.

The map follows what each multiplier approximates (Betts 2010, Sec. 4.11, the discrete
adjoints of collocation): a Simpson (or trapezoidal) defect's multiplier is the scaled costate
at the interval, O(1) in h: every piece of an interval gets its value. The multipliers of
pointwise constraints (path constraints, algebraic residuals, variable bounds) and of the
Hermite–Simpson midpoint defect are the costate-like density times the point's quadrature
weight, O(h): a point's multiplier is its source point's density times its own weight, the
source being the point itself when the old mesh had it, else the old interval's midpoint
(Hermite–Simpson) or its nearer node (trapezoidal). Intervals not split, with neighbours not
split, keep their multipliers exactly. Boundary, link, duration and parameter multipliers are
copied.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .interpolation import HERMITE_SIMPSON, locate
from .transcription import Transcription, phase_mesh

NEST_TOL = 1e-12  # an old breakpoint must be a new one to this precision
# IPOPT's warm_start_bound_push and warm_start_mult_bound_push for a carried start: carried
# multipliers are approximations, and a little room off the bounds paid on the sprint's
# doubling (ocp README, Findings: 1e-7 against the stored starts' 1e-9).
CARRIED_PUSH = 1e-7


def point_weights(scheme: str, tau_nodes: np.ndarray) -> np.ndarray:
    """Quadrature weight (in normalised time) of each collocation point: Simpson's rule
    (node h/6 from each side, midpoint 4h/6) or the trapezoidal rule."""
    h = np.diff(tau_nodes)
    if scheme == HERMITE_SIMPSON:
        w = np.zeros(2 * len(h) + 1)
        w[0:-1:2] += h / 6
        w[2::2] += h / 6
        w[1::2] = 4 * h / 6
        return w
    w = np.zeros(len(h) + 1)
    w[:-1] += h / 2
    w[1:] += h / 2
    return w


def closest(nodes: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(index of the breakpoint of `nodes` closest to each value, whether it is that value)."""
    j = np.clip(np.searchsorted(nodes, values), 1, len(nodes) - 1)
    j = np.where(np.abs(nodes[j - 1] - values) <= np.abs(nodes[j] - values), j - 1, j)
    return j, np.abs(nodes[j] - values) <= NEST_TOL


def nests(old_nodes: np.ndarray, new_nodes: np.ndarray) -> bool:
    """True when every interval of `new_nodes` lies within one interval of `old_nodes`."""
    return bool(np.all(closest(new_nodes, old_nodes)[1]))


def refines(old_nodes: Mapping[str, np.ndarray], mesh) -> bool:
    """Whether `mesh` (as `Transcription` takes it) refines every phase of the solved mesh
    `old_nodes`, so that its multipliers can be carried (a per-phase interval count rounded
    from a ratio, as the standing start's gate phase, need not nest)."""
    return all(
        nests(np.asarray(nodes), phase_mesh(mesh, name)) for name, nodes in old_nodes.items()
    )


class PhaseMap:
    """Where each point and interval of one phase's new mesh takes its multipliers from."""

    def __init__(self, scheme: str, old_nodes: np.ndarray, new_nodes: np.ndarray) -> None:
        if not nests(old_nodes, new_nodes):
            raise ValueError("the new mesh does not refine the old one: no multipliers to carry")
        self.hs = scheme == HERMITE_SIMPSON
        mids = 0.5 * (new_nodes[:-1] + new_nodes[1:])
        self.interval, _ = locate(old_nodes, mids)  # old interval of each new interval
        # the fraction of its old interval each new interval is
        self.fraction = np.diff(new_nodes) / np.diff(old_nodes)[self.interval]
        old_index, is_old = closest(old_nodes, new_nodes)
        step = 2 if self.hs else 1
        node_src = np.where(is_old, step * old_index, -1)
        k = np.append(self.interval, self.interval[-1])  # old interval of each new node
        if self.hs:  # a new node inside an old interval: that interval's midpoint
            node_src = np.where(is_old, node_src, 2 * k + 1)
            src = np.empty(2 * len(mids) + 1, int)
            src[0::2], src[1::2] = node_src, 2 * self.interval + 1
        else:  # the nearer node of the old interval
            s = (new_nodes - old_nodes[k]) / np.diff(old_nodes)[k]
            src = np.where(is_old, node_src, k + (s > 0.5))
        self.src = src
        self.ratio = point_weights(scheme, new_nodes) / point_weights(scheme, old_nodes)[src]

    def points(self, old: np.ndarray) -> np.ndarray:
        """Pointwise multipliers (rows: one per entry of a point; columns: points)."""
        return old[:, self.src] * self.ratio

    def defects(self, old: np.ndarray) -> np.ndarray:
        """Defect multipliers (rows: the interval's defects; columns: intervals): Simpson and
        trapezoidal defects copied, Hermite–Simpson midpoint defects (the first half of the
        rows) scaled by the piece's fraction of its interval."""
        new = old[:, self.interval].copy()
        if self.hs:
            n_mid = old.shape[0] // 2
            new[:n_mid] *= self.fraction
        return new

    def path(self, old: np.ndarray) -> np.ndarray:
        """Path-constraint multipliers of the intervals (rows: the left node's constraints,
        then the midpoint's for Hermite–Simpson) mapped as points."""
        per = 2 if self.hs else 1
        nc = old.shape[0] // per
        n_old = old.shape[1]
        by_point = np.zeros((nc, per * n_old + 1))
        for i in range(per):
            by_point[:, i::per][:, :n_old] = old[i * nc : (i + 1) * nc]
        mapped = self.points(by_point)[:, :-1]  # the last node is the path_end block's
        return np.vstack([mapped[:, i::per] for i in range(per)])

    def end(self, old: np.ndarray) -> np.ndarray:
        """The last node's path multipliers (its weight changes with the last interval's)."""
        return old * self.ratio[-1]


def carried_multipliers(
    tr: Transcription, old_nodes: Mapping[str, np.ndarray], lam_x: np.ndarray, lam_g: np.ndarray
) -> dict[str, np.ndarray]:
    """{lam_x0, lam_g0} of `tr` from the scaled multipliers of the same OCP solved on
    `old_nodes` (per phase: breakpoints the new mesh refines). ValueError when it does not."""
    maps = {
        lay.phase.name: PhaseMap(tr.scheme, np.asarray(old_nodes[lay.phase.name]), lay.tau_nodes)
        for lay in tr.layouts
    }
    new_x = np.zeros(tr.n_w)
    at = 0  # the old decision vector has the same blocks in the same order
    for lay in tr.layouts:
        m = maps[lay.phase.name]
        n_old = len(old_nodes[lay.phase.name]) - 1
        npts_old = (2 if m.hs else 1) * n_old + 1
        block = lam_x[at : at + lay.nw * npts_old].reshape(lay.nw, npts_old, order="F")
        new_x[lay.w_slice] = m.points(block).ravel(order="F")
        at += lay.nw * npts_old
        if lay.T_index is not None:
            new_x[lay.T_index] = lam_x[at]
            at += 1
    new_x[tr.p_slice] = lam_x[at:]
    if at + (tr.p_slice.stop - tr.p_slice.start) != len(lam_x):
        raise ValueError("the multipliers do not belong to this OCP")
    new_g = np.zeros(len(tr.lbg))
    at = 0
    n_new = {lay.phase.name: lay.n_intervals for lay in tr.layouts}
    for phase, kind, sl in tr.g_blocks:
        size = sl.stop - sl.start
        if kind in ("defect", "path"):
            m = maps[phase]
            rows = size // n_new[phase]
            n_old = len(old_nodes[phase]) - 1
            old = lam_g[at : at + rows * n_old].reshape(rows, n_old, order="F")
            mapped = m.defects(old) if kind == "defect" else m.path(old)
            new_g[sl] = mapped.ravel(order="F")
            at += rows * n_old
        else:
            old = lam_g[at : at + size]
            new_g[sl] = maps[phase].end(old) if kind == "path_end" else old
            at += size
    if at != len(lam_g):
        raise ValueError("the multipliers do not belong to this OCP")
    return {"lam_x0": new_x, "lam_g0": new_g}


__all__ = [
    "CARRIED_PUSH",
    "PhaseMap",
    "carried_multipliers",
    "closest",
    "nests",
    "point_weights",
    "refines",
]
