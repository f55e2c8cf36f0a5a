"""IPOPT (+ MUMPS, exact Hessian) wrapper around a `Transcription`, with progress callback."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import casadi as ca
import numpy as np

from .pardiso import ipopt_options as pardiso_options
from .transcription import Transcription

TIMED_FUNCTIONS = (
    "nlp_f",
    "nlp_g",
    "nlp_grad",
    "nlp_grad_f",
    "nlp_jac_g",
    "nlp_hess_l",
    "callback_fun",
)


class Cancelled(Exception):  # noqa: N818 - the job service's name for the signal
    """Raise from (or return False in) the progress callback to stop the solve."""


@dataclass
class IpoptOptions:
    """Defaults suit scaled collocation NLPs; `extra` passes any other ipopt.* option."""

    tol: float = 1e-6
    constr_viol_tol: float = 1e-6
    max_iter: int = 3000
    mu_strategy: str = "adaptive"
    mu_init: float | None = None
    print_level: int = 0
    # HSL is not available here; "pardiso": MKL through worker/ocp/pardiso.py
    linear_solver: str = "mumps"
    # MUMPS's own (permuting) scaling of the KKT matrix. Off by default: the transcription is
    # already scaled, and MUMPS's scaling on top of it cost iterations and time per iteration
    # (ocp README, "Findings").
    mumps_scaling: bool = False
    max_cpu_time: float | None = None
    # Use supplied multipliers (same-mesh re-solve); IPOPT needs warm_start_init_point for it.
    warm_start: bool = False
    # How far IPOPT pushes a warm start's point and multipliers off their bounds
    # (warm_start_bound_push, warm_start_mult_bound_push): 1e-9 keeps a stored solution's
    # active set; multipliers carried onto a refined mesh use CARRIED_PUSH (ocp README).
    warm_start_push: float = 1e-9
    extra: dict = field(default_factory=dict)

    def casadi_options(self) -> dict:
        o = {
            "tol": self.tol,
            "constr_viol_tol": self.constr_viol_tol,
            "max_iter": self.max_iter,
            "mu_strategy": self.mu_strategy,
            "print_level": self.print_level,
            "linear_solver": self.linear_solver,
            "hessian_approximation": "exact",
            "sb": "yes",
        }
        if self.linear_solver == "mumps" and not self.mumps_scaling:
            o.update(mumps_permuting_scaling=0, mumps_scaling=0)
        o.update(pardiso_options(self.linear_solver))  # library path (worker/ocp/pardiso.py)
        if self.mu_init is not None:
            o["mu_init"] = self.mu_init
        if self.max_cpu_time is not None:
            o["max_cpu_time"] = self.max_cpu_time
        if self.warm_start:
            o.update(
                warm_start_init_point="yes",
                warm_start_bound_push=self.warm_start_push,
                warm_start_mult_bound_push=self.warm_start_push,
                mu_init=self.mu_init if self.mu_init is not None else 1e-6,
            )
        o.update(self.extra)
        return {f"ipopt.{k}": v for k, v in o.items()}


@dataclass
class IterationInfo:
    """What the progress callback receives after every IPOPT iteration."""

    iteration: int  # IPOPT iteration number (0 = initial point)
    objective: float  # objective in problem units (NLP objective * OCP.objective_scale)
    inf_pr: float  # IPOPT primal infeasibility (scaled constraints)
    inf_du: float  # IPOPT dual infeasibility
    mesh_index: int  # which mesh of a refinement sequence (0 = first)
    n_intervals: int  # total number of collocation intervals of the current mesh


ProgressCallback = Callable[[IterationInfo], bool | None]


@dataclass
class SolverStats:
    status: str
    success: bool
    iterations: int
    t_build: float  # s, transcription + nlpsol construction (derivatives included)
    t_solve: float  # s, IPOPT wall time
    cancelled: bool = False
    linear_solver: str = "mumps"  # IPOPT's, which the answer's last digits depend on
    timings: dict = field(default_factory=dict)  # t_wall_* and n_call_* of IPOPT functions

    def to_dict(self) -> dict:
        return asdict(self)


class IterationCallback(ca.Callback):
    """casadi iteration_callback: reads IPOPT's per-iteration record from the solver's stats
    (live during the solve) and returns 1 to make IPOPT stop (User_Requested_Stop)."""

    def __init__(
        self,
        nx: int,
        ng: int,
        user: ProgressCallback,
        mesh_index: int,
        n_int: int,
        f_scale: float,
        n_p: int = 0,
    ):
        ca.Callback.__init__(self)
        self.nx, self.ng, self.user, self.f_scale = nx, ng, user, f_scale
        self.n_p = n_p
        self.mesh_index, self.n_int = mesh_index, n_int
        self.solver: ca.Function | None = None
        self.cancelled = False
        self.error: BaseException | None = None
        self.construct("startlab_iteration_callback", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return ca.nlpsol_out(i)

    def get_name_out(self, i: int) -> str:
        return "ret"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = ca.nlpsol_out(i)
        if n == "f":
            return ca.Sparsity.scalar()
        if n in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if n in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        if n == "lam_p":
            return ca.Sparsity.dense(self.n_p)
        return ca.Sparsity(0, 0)

    def eval(self, arg):
        if self.cancelled or self.error is not None:
            return [1]
        it = self.solver.stats().get("iterations", {}) if self.solver is not None else {}
        k = len(it.get("obj", [])) - 1
        info = IterationInfo(
            iteration=max(k, 0),
            objective=float(arg[1]) * self.f_scale,
            inf_pr=float(it["inf_pr"][-1]) if it.get("inf_pr") else float("nan"),
            inf_du=float(it["inf_du"][-1]) if it.get("inf_du") else float("nan"),
            mesh_index=self.mesh_index,
            n_intervals=self.n_int,
        )
        try:
            if self.user(info) is False:
                self.cancelled = True
        except Cancelled:
            self.cancelled = True
        except BaseException as e:  # re-raised after IPOPT returns
            self.error = e
        return [1 if (self.cancelled or self.error is not None) else 0]


@dataclass
class NlpSolution:
    w: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    f: float  # unscaled objective
    stats: SolverStats


class IpoptSolver:
    """Builds the IPOPT solver once for a transcription; `solve` may be called repeatedly."""

    def __init__(
        self,
        tr: Transcription,
        options: IpoptOptions | None = None,
        callback: ProgressCallback | None = None,
        mesh_index: int = 0,
        t_transcription: float = 0.0,
    ) -> None:
        t = time.perf_counter()
        self.tr, self.options = tr, options or IpoptOptions()
        nlp = {"x": tr.w, "p": tr.c, "f": tr.f, "g": tr.g}
        # expand=False: the graph is MX over mapped SX functions; expanding it whole would make
        # memory grow with the mesh (ocp README, "Measured").
        opts = {"print_time": False, "expand": False, **self.options.casadi_options()}
        self.cb = None
        if callback is not None:
            n_int = sum(lay.n_intervals for lay in tr.layouts)
            self.cb = IterationCallback(
                tr.n_w,
                len(tr.lbg),
                callback,
                mesh_index,
                n_int,
                tr.ocp.objective_scale,
                n_p=len(tr.p_values),
            )
            opts["iteration_callback"] = self.cb
        self.solver = ca.nlpsol("startlab_nlp", "ipopt", nlp, opts)
        if self.cb is not None:
            self.cb.solver = self.solver
        self.t_build = t_transcription + time.perf_counter() - t

    def solve(self, w0: np.ndarray, lam: dict | None = None) -> NlpSolution:
        lam = lam or {}
        args = {
            "x0": w0,
            "p": self.tr.p_values,
            "lbx": self.tr.lbw,
            "ubx": self.tr.ubw,
            "lbg": self.tr.lbg,
            "ubg": self.tr.ubg,
        }
        args.update(lam)
        if self.cb is not None:
            self.cb.cancelled, self.cb.error = False, None
        t = time.perf_counter()
        r = self.solver(**args)
        t_solve = time.perf_counter() - t
        if self.cb is not None and self.cb.error is not None:
            raise self.cb.error
        st = self.solver.stats()
        timings = {
            k: st[k]
            for name in TIMED_FUNCTIONS
            for k in (f"t_wall_{name}", f"n_call_{name}")
            if k in st
        }
        stats = SolverStats(
            status=str(st.get("return_status", "unknown")),
            success=bool(st.get("success", False)),
            iterations=int(st.get("iter_count", -1)),
            t_build=self.t_build,
            t_solve=t_solve,
            cancelled=bool(self.cb is not None and self.cb.cancelled),
            linear_solver=self.options.linear_solver,
            timings=timings,
        )
        return NlpSolution(
            w=np.asarray(r["x"]).ravel(),
            lam_x=np.asarray(r["lam_x"]).ravel(),
            lam_g=np.asarray(r["lam_g"]).ravel(),
            f=float(r["f"]) * self.tr.ocp.objective_scale,
            stats=stats,
        )
