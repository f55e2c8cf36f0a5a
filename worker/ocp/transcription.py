"""Direct-collocation transcription of an `OCP` into an NLP.

Schemes (phase-local normalised time tau in [0, 1], interval k of length h = T * dtau_k):

- ``"trapezoidal"``: variables w = [x; u; z] at the N+1 mesh nodes;
  defect  x_{k+1} - x_k - h/2 (f_k + f_{k+1}) = 0;  g and h enforced at every node;
  Lagrange cost by the trapezoidal rule.
- ``"hermite-simpson"`` (SEPARATED form): w also at the N interval midpoints (2N+1 points);
  midpoint defect  x_m - (x_k + x_{k+1})/2 - h/8 (f_k - f_{k+1}) = 0  and Simpson defect
  x_{k+1} - x_k - h/6 (f_k + 4 f_m + f_{k+1}) = 0;  g and h enforced at nodes and midpoints;
  Lagrange cost by Simpson's rule. Separated rather than compressed because its Jacobian and
  Hessian are sparser (each constraint touches fewer points) and midpoint controls are free.

Performance layout: all work of one interval (point evaluations of f, g, h, L at its left
node [and midpoint] and f, L at its right node; defects; quadrature) is one SX Function, which
is `map`ped over the N intervals; the last node's g, h are a second small SX Function. The NLP
is then an MX graph of a handful of nodes whatever the mesh size, so build time and memory do
not grow with N beyond the variable vectors, and derivatives (including the exact Hessian of
the Lagrangian) are mapped SX functions too. Shared nodes evaluate f twice (once per adjacent
interval); in the implicit-dynamics formulation f is trivial (qd, qdd, u) and the expensive
residual g is evaluated once per point. Derivatives of the interval function come from its
sparse symbolic Jacobians, optionally compiled to C (`compiled.py`, `jit`).

Scaling: the NLP works with scaled variables w~ = w / s (purely multiplicative, s from the
bounds, see `problem.scale_array`), durations by their initial value, defects by the state
scale, algebraic residuals by `algebraic_scale`, path constraints by their half band width, and
the objective by `OCP.objective_scale`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .compiled import derivative_options
from .interpolation import HERMITE_SIMPSON, TRAPEZOIDAL
from .problem import OCP, Phase

SCHEMES = (TRAPEZOIDAL, HERMITE_SIMPSON)


def uniform_mesh(n: int) -> np.ndarray:
    """N-interval uniform mesh on normalised time [0, 1]."""
    return np.linspace(0.0, 1.0, int(n) + 1)


def phase_mesh(mesh, phase_name: str) -> np.ndarray:
    """Breakpoints in [0, 1] of `phase_name` for a mesh given as in `Transcription`."""
    nodes = mesh.get(phase_name) if isinstance(mesh, dict) else mesh
    return uniform_mesh(nodes) if np.isscalar(nodes) else np.asarray(nodes, float)


def nlp_signature(ocp: OCP, mesh, scheme: str) -> str:
    """Hash of everything that fixes the layout and scaling of the NLP's vectors (variables,
    constraints, multipliers), not its bounds or fixed values: two NLPs with equal signatures
    can start from each other's solution and multipliers (worker/problems/store.py)."""
    h = hashlib.sha256(scheme.encode())
    fixed = np.isfinite(ocp.plb) & (ocp.plb == ocp.pub)
    for a in (fixed, ocp.ps[~fixed], [ocp.objective_scale, len(ocp.links)]):
        h.update(np.asarray(a, float).tobytes())
    for ph in ocp.phases:
        h.update(f"{ph.name}:{ph.nx},{ph.nu},{ph.nz},{ph.nd},{ph.free_duration}".encode())
        for a in (ph.xs, ph.us, ph.zs, ph.gs, ph.hs, [ph.duration_initial]):
            h.update(np.asarray(a, float).tobytes())
        h.update(phase_mesh(mesh, ph.name).tobytes())
    return h.hexdigest()[:24]


@dataclass
class PhaseLayout:
    """Where one phase sits in the NLP vectors."""

    phase: Phase
    tau_nodes: np.ndarray  # mesh breakpoints in [0, 1]
    tau_points: np.ndarray  # collocation points (nodes [+ midpoints]) in [0, 1]
    w_slice: slice  # scaled W (nw x npts, column-major) in the decision vector
    T_index: int | None  # index of scaled duration in decision vector (None if fixed)
    T_scale: float
    ws: np.ndarray  # scale of one column [xs; us; zs]
    data: np.ndarray  # known data at points (nd x npts)

    @property
    def n_intervals(self) -> int:
        return len(self.tau_nodes) - 1

    @property
    def npts(self) -> int:
        return len(self.tau_points)

    @property
    def nw(self) -> int:
        return self.phase.nx + self.phase.nu + self.phase.nz


class Transcription:
    """The NLP {x, f, g} with bounds for one OCP, scheme and mesh.

    mesh: per phase, an int (uniform) or an array of breakpoints in [0, 1]; a single value
    applies to all phases. map_mode: "serial" or "thread" (with `n_threads`). jit: compile
    the interval functions and their derivatives to C (cached on disk, `compiled.py`).
    """

    def __init__(
        self,
        ocp: OCP,
        mesh: int | np.ndarray | dict[str, int | np.ndarray],
        scheme: str = HERMITE_SIMPSON,
        map_mode: str = "serial",
        n_threads: int = 2,
        jit: bool = False,
    ) -> None:
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}")
        self.ocp, self.scheme, self.map_mode, self.n_threads = ocp, scheme, map_mode, n_threads
        self.jit = jit
        self.signature = nlp_signature(ocp, mesh, scheme)
        self.layouts: list[PhaseLayout] = []
        blocks: list[ca.MX] = []
        lbw: list[np.ndarray] = []
        ubw: list[np.ndarray] = []
        offset = 0
        for ph in ocp.phases:
            tau_nodes = phase_mesh(mesh, ph.name)
            if (
                tau_nodes[0] != 0.0
                or abs(tau_nodes[-1] - 1.0) > 1e-12
                or np.any(np.diff(tau_nodes) <= 0)
            ):
                raise ValueError(f"phase {ph.name}: mesh must increase from 0 to 1")
            if scheme == HERMITE_SIMPSON:
                mids = 0.5 * (tau_nodes[:-1] + tau_nodes[1:])
                tau_points = np.empty(2 * len(mids) + 1)
                tau_points[0::2], tau_points[1::2] = tau_nodes, mids
            else:
                tau_points = tau_nodes.copy()
            ws = np.concatenate([ph.xs, ph.us, ph.zs])
            nw, npts = len(ws), len(tau_points)
            W = ca.MX.sym(f"W_{ph.name}", nw, npts)
            blocks.append(ca.vec(W))
            lo = np.tile(np.concatenate([ph.xlb, ph.ulb, ph.zlb])[:, None], (1, npts))
            hi = np.tile(np.concatenate([ph.xub, ph.uub, ph.zub])[:, None], (1, npts))
            lo[: ph.nx, 0], hi[: ph.nx, 0] = ph.x0lb, ph.x0ub
            lo[: ph.nx, -1], hi[: ph.nx, -1] = ph.xflb, ph.xfub
            lbw.append((lo / ws[:, None]).ravel(order="F"))
            ubw.append((hi / ws[:, None]).ravel(order="F"))
            w_slice = slice(offset, offset + nw * npts)
            offset += nw * npts
            T_index, T_scale = None, ph.duration_initial
            if ph.free_duration:
                Tsym = ca.MX.sym(f"T_{ph.name}")
                blocks.append(Tsym)
                lo_T, hi_T = ph.duration_bounds
                lbw.append(np.array([lo_T / T_scale]))
                ubw.append(np.array([hi_T / T_scale]))
                T_index = offset
                offset += 1
            data = self._data_on_points(ph, tau_points)
            self.layouts.append(
                PhaseLayout(ph, tau_nodes, tau_points, w_slice, T_index, T_scale, ws, data)
            )
        # Fixed parameters (lb == ub: athlete, bicycle, settings) are the NLP's parameter
        # vector `c`, not decision variables: their values stay out of the compiled interval
        # functions (one object per model structure, compiled.py) and out of the derivatives.
        self.p_fixed = np.isfinite(ocp.plb) & (ocp.plb == ocp.pub)
        self.p_scale = np.where(self.p_fixed, 1.0, ocp.ps)
        self.p_values = ocp.plb[self.p_fixed].astype(float)
        free = ~self.p_fixed
        P_free = ca.MX.sym("P", int(free.sum()))
        self.c = ca.MX.sym("C", int(self.p_fixed.sum()))
        self._p_free = np.flatnonzero(free)
        picks, i_free, i_fixed = [], 0, 0
        for fixed in self.p_fixed:
            picks.append(self.c[i_fixed] if fixed else P_free[i_free])
            i_fixed, i_free = i_fixed + int(fixed), i_free + int(not fixed)
        P = ca.vertcat(*picks) if picks else ca.MX(0, 1)
        blocks.append(P_free)
        lbw.append(ocp.plb[free] / ocp.ps[free])
        ubw.append(ocp.pub[free] / ocp.ps[free])
        self.p_slice = slice(offset, offset + len(self._p_free))
        self.w = ca.vertcat(*blocks)
        self.lbw, self.ubw = np.concatenate(lbw), np.concatenate(ubw)
        self._build(P)

    @staticmethod
    def _data_on_points(ph: Phase, tau_points: np.ndarray) -> np.ndarray:
        if ph.nd == 0:
            return np.zeros((0, len(tau_points)))
        if ph.data is None:
            raise ValueError(f"phase {ph.name}: data_names given but no data")
        t, vals = (
            np.asarray(ph.data[0], float),
            np.asarray(ph.data[1], float).reshape(len(ph.data[0]), -1),
        )
        # Data live on phase-local time; for a free duration they are placed on the initial
        # duration (tracking problems have fixed durations).
        tp = tau_points * ph.duration_initial
        return np.vstack([np.interp(tp, t, vals[:, j]) for j in range(ph.nd)])

    # ------------------------------------------------------------------ NLP assembly
    def _interval_function(self, lay: PhaseLayout) -> ca.Function:
        ph, ocp = lay.phase, self.ocp
        nx, nu, nw = ph.nx, ph.nu, lay.nw
        point = ph.fun["point"]
        ws = ca.DM(lay.ws)
        p_s = ca.SX.sym("p", ocp.np)
        p = p_s * ca.DM(self.p_scale)
        h = ca.SX.sym("h")

        def split(w_s: ca.SX):
            w = w_s * ws
            return w[:nx], w[nx : nx + nu], w[nx + nu :]

        def cons(gv, hv):
            return ca.vertcat(gv / ca.DM(ph.gs), hv / ca.DM(ph.hs))

        wl, wr = ca.SX.sym("wl", nw), ca.SX.sym("wr", nw)
        dl, dr = ca.SX.sym("dl", ph.nd), ca.SX.sym("dr", ph.nd)
        xl, ul, zl = split(wl)
        xr, ur, zr = split(wr)
        fl, gl, hl, Ll = point(xl, ul, zl, p, dl)
        fr, _, _, Lr = point(xr, ur, zr, p, dr)
        xs = ca.DM(ph.xs)
        if self.scheme == TRAPEZOIDAL:
            defect = (xr - xl - h / 2 * (fl + fr)) / xs
            c = cons(gl, hl)
            J = h / 2 * (Ll + Lr)
            ins, names = [wl, wr, h, p_s, dl, dr], ["wl", "wr", "h", "p", "dl", "dr"]
        else:
            wm, dm = ca.SX.sym("wm", nw), ca.SX.sym("dm", ph.nd)
            xm, um, zm = split(wm)
            fm, gm, hm, Lm = point(xm, um, zm, p, dm)
            d_mid = (xm - (xl + xr) / 2 - h / 8 * (fl - fr)) / xs
            d_sim = (xr - xl - h / 6 * (fl + 4 * fm + fr)) / xs
            defect = ca.vertcat(d_mid, d_sim)
            c = ca.vertcat(cons(gl, hl), cons(gm, hm))
            J = h / 6 * (Ll + 4 * Lm + Lr)
            ins = [wl, wm, wr, h, p_s, dl, dm, dr]
            names = ["wl", "wm", "wr", "h", "p", "dl", "dm", "dr"]
        F = ca.Function(
            f"{ph.name}_interval",
            ins,
            [defect, c, J / ocp.objective_scale],
            names,
            ["defect", "cons", "J"],
        )
        # expand: SX even if point functions were MX; options: derivative strategy + C code
        return F.expand(F.name(), derivative_options(self.jit))

    def _end_function(self, lay: PhaseLayout) -> ca.Function:
        ph = lay.phase
        w_s, p_s, d = ca.SX.sym("w", lay.nw), ca.SX.sym("p", self.ocp.np), ca.SX.sym("d", ph.nd)
        w = w_s * ca.DM(lay.ws)
        nx, nu = ph.nx, ph.nu
        _, gv, hv, _ = ph.fun["point"](
            w[:nx], w[nx : nx + nu], w[nx + nu :], p_s * ca.DM(self.p_scale), d
        )
        return ca.Function(
            f"{ph.name}_end", [w_s, p_s, d], [ca.vertcat(gv / ca.DM(ph.gs), hv / ca.DM(ph.hs))]
        ).expand()

    def _map(self, F: ca.Function, n: int) -> ca.Function:
        if self.map_mode == "thread" and n > 1:
            return F.map(n, "thread", self.n_threads)
        return F.map(n, "serial")

    def _build(self, P: ca.MX) -> None:
        ocp = self.ocp
        g, lbg, ubg = [], [], []
        J = 0
        self.g_blocks: list[tuple[str, str, slice]] = []  # (phase, kind, slice of g)
        n_g = 0
        x0s, xfs, Ts = [], [], []

        def add(kind: str, phase: str, expr: ca.MX, lo: np.ndarray, hi: np.ndarray) -> None:
            nonlocal n_g
            n = expr.numel()
            if n == 0:
                return
            g.append(ca.vec(expr))
            lbg.append(np.broadcast_to(lo, (n,)).astype(float))
            ubg.append(np.broadcast_to(hi, (n,)).astype(float))
            self.g_blocks.append((phase, kind, slice(n_g, n_g + n)))
            n_g += n

        for lay in self.layouts:
            ph = lay.phase
            W = ca.reshape(self.w[lay.w_slice], lay.nw, lay.npts)
            T = (
                self.w[lay.T_index] * lay.T_scale
                if lay.T_index is not None
                else lay.phase.duration_initial
            )
            N = lay.n_intervals
            h = T * ca.DM(np.diff(lay.tau_nodes)).T
            Fm = self._map(self._interval_function(lay), N)
            D = lay.data
            if self.scheme == TRAPEZOIDAL:
                out = Fm(W[:, :-1], W[:, 1:], h, P, D[:, :-1], D[:, 1:])
            else:
                out = Fm(
                    W[:, 0:-1:2], W[:, 1::2], W[:, 2::2], h, P, D[:, 0:-1:2], D[:, 1::2], D[:, 2::2]
                )
            defect, cons, Jint = out
            add("defect", ph.name, defect, np.zeros(1), np.zeros(1))
            c_lo = np.concatenate([np.zeros(ph.n_g), ph.h_lb / ph.hs])
            c_hi = np.concatenate([np.zeros(ph.n_g), ph.h_ub / ph.hs])
            per = 1 if self.scheme == TRAPEZOIDAL else 2
            add("path", ph.name, cons, np.tile(c_lo, per * N), np.tile(c_hi, per * N))
            end = self._end_function(lay)(W[:, -1], P, D[:, -1])
            add("path_end", ph.name, end, c_lo, c_hi)
            if ph.lagrange is not None:  # else Jint ≡ 0; keeping it costs a reverse sweep
                J = J + ca.sum2(Jint)  # through every interval per gradient (measured 8 %)
            xs = ca.DM(ph.xs)
            x0, xf = W[: ph.nx, 0] * xs, W[: ph.nx, -1] * xs
            M, b = ph.fun["endpoint"](x0, xf, T, P * ca.DM(self.p_scale))
            J = J + M / ocp.objective_scale
            add("boundary", ph.name, b, ph.b_lb, ph.b_ub)
            x0s.append(x0)
            xfs.append(xf)
            Ts.append(T)
        for lk, fun in zip(ocp.links, ocp.link_funs, strict=True):
            ia, ib = ocp.phase_index(lk.src), ocp.phase_index(lk.dst)
            r = (x0s[ib] - fun(xfs[ia], P * ca.DM(self.p_scale))) / ca.DM(ocp.phases[ib].xs)
            add("link", f"{lk.src}->{lk.dst}", r, np.zeros(1), np.zeros(1))
        self.f = J
        self.g = ca.vertcat(*g) if g else ca.MX(0, 1)
        self.lbg = np.concatenate(lbg) if lbg else np.zeros(0)
        self.ubg = np.concatenate(ubg) if ubg else np.zeros(0)

    # ------------------------------------------------------------------ vectors
    @property
    def n_w(self) -> int:
        return self.w.numel()

    def pack(self, phases: list[dict[str, np.ndarray]], p: np.ndarray) -> np.ndarray:
        """Scaled decision vector from unscaled per-phase {W (nw x npts), T} and p."""
        w = np.zeros(self.n_w)
        for lay, sol in zip(self.layouts, phases, strict=True):
            w[lay.w_slice] = (sol["W"] / lay.ws[:, None]).ravel(order="F")
            if lay.T_index is not None:
                w[lay.T_index] = sol["T"] / lay.T_scale
        p = np.asarray(p, float)
        w[self.p_slice] = p[self._p_free] / self.ocp.ps[self._p_free]
        return np.clip(w, self.lbw, self.ubw)

    def unpack(self, w: np.ndarray) -> tuple[list[dict[str, np.ndarray]], np.ndarray]:
        """Unscaled per-phase {W, X, U, Z, T, t0, t} and parameters from a decision vector."""
        w = np.asarray(w, float).reshape(-1)
        out, t0 = [], 0.0
        for lay in self.layouts:
            ph = lay.phase
            W = w[lay.w_slice].reshape(lay.nw, lay.npts, order="F") * lay.ws[:, None]
            T = w[lay.T_index] * lay.T_scale if lay.T_index is not None else ph.duration_initial
            out.append(
                {
                    "W": W,
                    "X": W[: ph.nx],
                    "U": W[ph.nx : ph.nx + ph.nu],
                    "Z": W[ph.nx + ph.nu :],
                    "T": float(T),
                    "t0": t0,
                    "t": t0 + lay.tau_points * T,
                }
            )
            t0 += float(T)
        p = np.empty(self.ocp.np)
        p[self.p_fixed] = self.p_values
        p[self._p_free] = w[self.p_slice] * self.ocp.ps[self._p_free]
        return out, p
