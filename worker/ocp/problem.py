"""Optimal-control problem definition, independent of transcription and solver.

A problem (`OCP`) is a sequence of `Phase`s sharing static parameters `p`, linked by `Link`s.
Each phase is a semi-explicit DAE

    xdot = f(x, u, z, p, d)        dynamics
    0    = g(x, u, z, p, d)        algebraic residual (e.g. implicit inverse dynamics)
    lb  <= h(x, u, z, p, d) <= ub  path constraints (e.g. loop closure within +-0.05 mm)

with cost  sum_phases [ integral L(x, u, z, p, d) dt + Mayer(x0, xf, T, p) ].
`d` is known, time-varying data (e.g. measured signals to track) interpolated onto the mesh;
it is empty unless the phase declares `data_names`.

Every point function may be given as a casadi.Function with inputs (x, u, z, p[, d]) or as a
Python callable taking casadi SX symbols (x, u, z, p[, d]); either way it is re-traced into a
single SX Function so the transcription can `expand` and `map` it.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

BoundSpec = Mapping[str, tuple[float, float]] | tuple[Sequence[float], Sequence[float]] | None
FunctionSpec = ca.Function | Callable[..., object] | None


def bounds_array(names: Sequence[str], spec: BoundSpec, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Normalise a bound spec (dict name -> (lb, ub), or (lb array, ub array), or None=free)."""
    n = len(names)
    lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    if spec is None:
        return lb, ub
    if isinstance(spec, Mapping):
        unknown = set(spec) - set(names)
        if unknown:
            raise KeyError(f"{what}: unknown names {sorted(unknown)}")
        for i, name in enumerate(names):
            if name in spec:
                lo, hi = spec[name]
                lb[i] = -np.inf if lo is None else float(lo)
                ub[i] = np.inf if hi is None else float(hi)
    else:
        lb = np.broadcast_to(np.asarray(spec[0], float), (n,)).copy()
        ub = np.broadcast_to(np.asarray(spec[1], float), (n,)).copy()
    if np.any(lb > ub):
        raise ValueError(f"{what}: lower bound above upper bound")
    return lb, ub


def scale_array(
    names: Sequence[str],
    spec: Mapping[str, float] | Sequence[float] | None,
    lb: np.ndarray,
    ub: np.ndarray,
) -> np.ndarray:
    """Variable scale: user value, else max(|lb|, |ub|) over finite bounds, else 1.

    Purely multiplicative (no shift) so that zero stays zero, which keeps bounds such as
    'zero initial velocity' exact in scaled space.
    """
    n = len(names)
    s = np.ones(n)
    for i in range(n):
        m = max([abs(v) for v in (lb[i], ub[i]) if np.isfinite(v)], default=0.0)
        s[i] = m if m > 0 else 1.0
    if spec is not None:
        if isinstance(spec, Mapping):
            for i, name in enumerate(names):
                if name in spec:
                    s[i] = float(spec[name])
        else:
            s = np.broadcast_to(np.asarray(spec, float), (n,)).copy()
    if np.any(s <= 0):
        raise ValueError("scales must be positive")
    return s


def _trace(fun: FunctionSpec, args: list[ca.SX], name: str) -> ca.SX | None:
    """Evaluate a Function or callable on SX symbols, accepting 4-input (no data) forms."""
    if fun is None:
        return None
    if isinstance(fun, ca.Function):
        n_in = fun.n_in()
        out = fun(*args[:n_in])
    else:
        n_par = len(inspect.signature(fun).parameters)
        out = fun(*args[:n_par])
    if isinstance(out, list | tuple):
        out = ca.vertcat(*out)
    out = ca.SX(out) if not isinstance(out, ca.SX) else out
    if out.size2() != 1:
        out = ca.vec(out)
    return out


def _count(names: str) -> property:
    """Read-only property: the length of the attribute `names`."""
    return property(lambda self: len(getattr(self, names)))


@dataclass
class Phase:
    """One phase of a multi-phase OCP. Names must be unique across x, u, z within the phase.

    duration: a fixed float, or (lb, ub) for a free duration (guess: `duration_guess`).
    x0_bounds / xf_bounds default to the path bounds `x_bounds` (free within bounds).
    boundary: optional b(x0, xf, T, p) with `boundary_bounds` (event constraint on one phase).
    mayer: optional M(x0, xf, T, p) -> scalar.
    data: optional (t, values[n_t, n_d]) time series of known signals, phase-local time.
    algebraic_scale / path_scale: divide residuals for conditioning (default 1 / from bounds).
    path_names: optional names of the path rows (e.g. for reports of active bounds).
    """

    name: str
    states: Sequence[str]
    controls: Sequence[str]
    dynamics: FunctionSpec
    duration: float | tuple[float, float]
    algebraics: Sequence[str] = ()
    data_names: Sequence[str] = ()
    algebraic: FunctionSpec = None
    path: FunctionSpec = None
    path_bounds: tuple[Sequence[float], Sequence[float]] | None = None
    path_names: Sequence[str] = ()  # optional, one per path row (reports name them)
    lagrange: FunctionSpec = None
    mayer: FunctionSpec = None
    boundary: FunctionSpec = None
    boundary_bounds: tuple[Sequence[float], Sequence[float]] | None = None
    x_bounds: BoundSpec = None
    u_bounds: BoundSpec = None
    z_bounds: BoundSpec = None
    x0_bounds: BoundSpec = None
    xf_bounds: BoundSpec = None
    x_scale: Mapping[str, float] | Sequence[float] | None = None
    u_scale: Mapping[str, float] | Sequence[float] | None = None
    z_scale: Mapping[str, float] | Sequence[float] | None = None
    algebraic_scale: Sequence[float] | float | None = None
    path_scale: Sequence[float] | float | None = None
    duration_guess: float | None = None
    data: tuple[Sequence[float], np.ndarray] | None = None

    # Filled by finalize().
    fun: dict[str, ca.Function] = field(default_factory=dict, init=False, repr=False)

    # numbers of states, controls, algebraic variables and data signals
    nx = _count("states")
    nu = _count("controls")
    nz = _count("algebraics")
    nd = _count("data_names")

    @property
    def free_duration(self) -> bool:
        return not isinstance(self.duration, int | float)

    @property
    def duration_bounds(self) -> tuple[float, float]:
        if self.free_duration:
            lo, hi = self.duration
            return float(lo), float(hi)
        return float(self.duration), float(self.duration)

    @property
    def duration_initial(self) -> float:
        if not self.free_duration:
            return float(self.duration)
        if self.duration_guess is not None:
            return float(self.duration_guess)
        lo, hi = self.duration_bounds
        return 0.5 * (lo + hi) if np.isfinite(hi) else max(lo, 1.0)

    def finalize(self, np_: int) -> None:
        """Check dimensions and trace all user functions into SX Functions."""
        names = [*self.states, *self.controls, *self.algebraics]
        if len(set(names)) != len(names):
            raise ValueError(f"phase {self.name}: duplicate variable names")
        x = ca.SX.sym("x", self.nx)
        u = ca.SX.sym("u", self.nu)
        z = ca.SX.sym("z", self.nz)
        p = ca.SX.sym("p", np_)
        d = ca.SX.sym("d", self.nd)
        args = [x, u, z, p, d]
        f = _trace(self.dynamics, args, "f")
        if f is None or f.numel() != self.nx:
            raise ValueError(f"phase {self.name}: dynamics must return {self.nx} values")
        g = _trace(self.algebraic, args, "g")
        g = ca.SX(0, 1) if g is None else g
        h = _trace(self.path, args, "h")
        h = ca.SX(0, 1) if h is None else h
        L = _trace(self.lagrange, args, "L")
        L = ca.SX(0) if L is None else L
        if L.numel() != 1:
            raise ValueError(f"phase {self.name}: Lagrange term must be scalar")
        # common-subexpression elimination across the outputs: model functions called
        # separately (residual, capacity, limits) each rebuild e.g. the legs' inverse
        # kinematics (gain: ocp README, "Findings")
        f, g, h, L = ca.cse([f, g, h, L])
        self.fun["point"] = ca.Function(
            f"{self.name}_point",
            args,
            [f, g, h, L],
            ["x", "u", "z", "p", "d"],
            ["f", "g", "h", "L"],
        )
        if g.numel() == self.nz > 0:
            # one Newton step on 0 = g(z) (exact when g is linear in z, as for the implicit
            # inverse dynamics): consistent algebraics for a guess moved onto a new mesh
            step = ca.solve(ca.jacobian(g, z), g)
            self.fun["z_consistent"] = ca.Function(
                f"{self.name}_z_consistent", args, [z - step], ["x", "u", "z", "p", "d"], ["z_new"]
            )
        x0, xf, T = ca.SX.sym("x0", self.nx), ca.SX.sym("xf", self.nx), ca.SX.sym("T")
        eargs = [x0, xf, T, p]
        M = _trace(self.mayer, eargs, "M")
        M = ca.SX(0) if M is None else M
        b = _trace(self.boundary, eargs, "b")
        b = ca.SX(0, 1) if b is None else b
        self.fun["endpoint"] = ca.Function(
            f"{self.name}_endpoint", eargs, [M, b], ["x0", "xf", "T", "p"], ["M", "b"]
        )
        self.n_g, self.n_h, self.n_b = g.numel(), h.numel(), b.numel()
        self.h_lb, self.h_ub = self._pair(self.path_bounds, self.n_h, "path_bounds")
        if self.path_names and len(self.path_names) != self.n_h:
            raise ValueError(
                f"phase {self.name}: {self.n_h} path rows, path_names has {len(self.path_names)}"
            )
        self.b_lb, self.b_ub = self._pair(self.boundary_bounds, self.n_b, "boundary_bounds")
        self.xlb, self.xub = bounds_array(self.states, self.x_bounds, "x_bounds")
        self.ulb, self.uub = bounds_array(self.controls, self.u_bounds, "u_bounds")
        self.zlb, self.zub = bounds_array(self.algebraics, self.z_bounds, "z_bounds")
        x0lb, x0ub = bounds_array(self.states, self.x0_bounds, "x0_bounds")
        xflb, xfub = bounds_array(self.states, self.xf_bounds, "xf_bounds")
        # Endpoint bounds are intersected with path bounds.
        self.x0lb, self.x0ub = np.maximum(x0lb, self.xlb), np.minimum(x0ub, self.xub)
        self.xflb, self.xfub = np.maximum(xflb, self.xlb), np.minimum(xfub, self.xub)
        self.xs = scale_array(self.states, self.x_scale, self.xlb, self.xub)
        self.us = scale_array(self.controls, self.u_scale, self.ulb, self.uub)
        self.zs = scale_array(self.algebraics, self.z_scale, self.zlb, self.zub)
        self.gs = self._res_scale(self.algebraic_scale, self.n_g, None, None)
        self.hs = self._res_scale(self.path_scale, self.n_h, self.h_lb, self.h_ub)

    @staticmethod
    def _pair(spec, n: int, what: str) -> tuple[np.ndarray, np.ndarray]:
        if n == 0:
            return np.zeros(0), np.zeros(0)
        if spec is None:
            raise ValueError(f"{what} required for {n} constraints")
        lb = np.broadcast_to(np.asarray(spec[0], float), (n,)).copy()
        ub = np.broadcast_to(np.asarray(spec[1], float), (n,)).copy()
        return lb, ub

    @staticmethod
    def _res_scale(spec, n: int, lb, ub) -> np.ndarray:
        if spec is not None:
            return np.broadcast_to(np.asarray(spec, float), (n,)).copy()
        if lb is None:
            return np.ones(n)
        # Path constraints: scale by the width of the feasible band when it is finite and
        # non-degenerate, else by the magnitude of the bounds; this keeps a +-0.05 mm loop
        # constraint at O(1) in scaled space.
        s = np.ones(n)
        for i in range(n):
            w = ub[i] - lb[i]
            m = max([abs(v) for v in (lb[i], ub[i]) if np.isfinite(v)], default=0.0)
            s[i] = w / 2 if np.isfinite(w) and w > 0 else (m if m > 0 else 1.0)
        return s


@dataclass
class Link:
    """Event constraint linking the end of phase `src` to the start of phase `dst`:

        x0[dst] = mapping(xf[src], p)     (identity when mapping is None; needs equal n_x)

    and time is continuous (dst starts when src ends). `mapping` is a casadi Function or a
    callable on SX (xf, p), e.g. inserting clamped bicycle states for a pre-launch phase.
    """

    src: str
    dst: str
    mapping: FunctionSpec = None


@dataclass
class OCP:
    """Multi-phase optimal-control problem with static parameters shared by all phases."""

    phases: Sequence[Phase]
    parameters: Sequence[str] = ()
    p_bounds: BoundSpec = None
    p_guess: Mapping[str, float] | Sequence[float] | None = None
    p_scale: Mapping[str, float] | Sequence[float] | None = None
    links: Sequence[Link] = ()
    objective_scale: float = 1.0

    def __post_init__(self) -> None:
        names = [ph.name for ph in self.phases]
        if len(set(names)) != len(names):
            raise ValueError("phase names must be unique")
        for ph in self.phases:
            ph.finalize(self.np)
        self.plb, self.pub = bounds_array(self.parameters, self.p_bounds, "p_bounds")
        self.ps = scale_array(self.parameters, self.p_scale, self.plb, self.pub)
        self.p0 = self._p_initial()
        self.link_funs = [self._link_fun(lk) for lk in self.links]

    @property
    def np(self) -> int:
        return len(self.parameters)

    def phase(self, name: str) -> Phase:
        for ph in self.phases:
            if ph.name == name:
                return ph
        raise KeyError(name)

    def phase_index(self, name: str) -> int:
        return [ph.name for ph in self.phases].index(name)

    def _p_initial(self) -> np.ndarray:
        mid = np.where(
            np.isfinite(self.plb) & np.isfinite(self.pub),
            0.5 * (self.plb + self.pub),
            np.clip(0.0, self.plb, self.pub),
        )
        if self.p_guess is None:
            return mid
        if isinstance(self.p_guess, Mapping):
            return np.array(
                [self.p_guess.get(n, m) for n, m in zip(self.parameters, mid, strict=True)]
            )
        return np.asarray(self.p_guess, float).reshape(-1)

    def _link_fun(self, lk: Link) -> ca.Function:
        a, b = self.phase(lk.src), self.phase(lk.dst)
        if self.phase_index(lk.dst) != self.phase_index(lk.src) + 1:
            raise ValueError("links must join consecutive phases (src then dst)")
        xf, p = ca.SX.sym("xf", a.nx), ca.SX.sym("p", self.np)
        if lk.mapping is None:
            if a.nx != b.nx:
                raise ValueError(f"link {lk.src}->{lk.dst}: state sizes differ, give a mapping")
            out = xf
        else:
            out = _trace(lk.mapping, [xf, p], "link")
        if out.numel() != b.nx:
            raise ValueError(f"link {lk.src}->{lk.dst}: mapping must return {b.nx} values")
        return ca.Function(f"link_{lk.src}_{lk.dst}", [xf, p], [out])
