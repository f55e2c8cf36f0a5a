"""One solve: transcribe, guess, IPOPT, package a `Solution`."""

from __future__ import annotations

import os
import time
from dataclasses import replace

import numpy as np
import pandas as pd

from .compiled import build_directory
from .diagnostics import assess, point_values
from .guess import Guess, initial_vector, solution_sampler
from .interpolation import HERMITE_SIMPSON
from .ipopt import IpoptOptions, IpoptSolver, NlpSolution, ProgressCallback
from .problem import OCP
from .result import PhaseTrajectory, Solution
from .transcription import Transcription

# BLAS threads cost far more than they give on 2 cores (issue 4); set before casadi spawns any.
os.environ.setdefault("OMP_NUM_THREADS", "1")


class Solver:
    """Reusable solver for one OCP and scheme: keeps the last mesh's transcription and IPOPT
    instance, so repeated solves on the same mesh (multi-start, dual warm start, parameter
    continuation) pay the build (derivative generation) once."""

    def __init__(
        self,
        ocp: OCP,
        scheme: str = HERMITE_SIMPSON,
        options: IpoptOptions | None = None,
        callback: ProgressCallback | None = None,
        map_mode: str = "serial",
        n_threads: int = 2,
        n_check: int = 8,
        jit: bool = False,
    ) -> None:
        self.ocp, self.scheme, self.options, self.callback = ocp, scheme, options, callback
        self.map_mode, self.n_threads, self.n_check = map_mode, n_threads, n_check
        self.jit = jit
        self._key: tuple | None = None
        self._built: tuple[Transcription, IpoptSolver] | None = None

    def _mesh_key(self, mesh) -> tuple:
        if isinstance(mesh, dict):
            return tuple((k, np.asarray(v, float).tobytes()) for k, v in sorted(mesh.items()))
        return (np.asarray(mesh, float).tobytes(),)

    def build(self, mesh, mesh_index: int = 0) -> tuple[Transcription, IpoptSolver]:
        key = self._mesh_key(mesh)
        if self._key != key or self._built is None:
            self._built = None  # release the previous mesh's NLP before building the next
            t0 = time.perf_counter()
            with build_directory(self.jit):
                tr = Transcription(
                    self.ocp, mesh, self.scheme, self.map_mode, self.n_threads, jit=self.jit
                )
                ip = IpoptSolver(
                    tr, self.options, self.callback, mesh_index, time.perf_counter() - t0
                )
            self._key, self._built = key, (tr, ip)
        tr, ip = self._built
        if ip.cb is not None:
            ip.cb.mesh_index = mesh_index
        return tr, ip

    def solve(
        self,
        mesh: int | np.ndarray | dict = 20,
        guess: Guess | None = None,
        mesh_index: int = 0,
        settings: dict | None = None,
    ) -> Solution:
        tr, ip = self.build(mesh, mesh_index)
        w0, lam = initial_vector(tr, guess)
        return package(tr, ip.solve(w0, lam), settings, self.n_check)


def solve(
    ocp: OCP,
    mesh: int | np.ndarray | dict = 20,
    scheme: str = HERMITE_SIMPSON,
    guess: Guess | None = None,
    options: IpoptOptions | None = None,
    callback: ProgressCallback | None = None,
    map_mode: str = "serial",
    n_threads: int = 2,
    mesh_index: int = 0,
    n_check: int = 8,
    settings: dict | None = None,
    jit: bool = False,
) -> Solution:
    """Solve `ocp` on `mesh` (intervals per phase, or breakpoints in [0, 1]) and return a
    `Solution` whose `accuracy` holds the fine-sampled (n_check points per interval) maxima.
    jit: compiled interval functions (`compiled.py`)."""
    s = Solver(ocp, scheme, options, callback, map_mode, n_threads, n_check, jit)
    return s.solve(mesh, guess, mesh_index, settings)


def adopt(
    ocp: OCP,
    mesh,
    scheme: str,
    answer: NlpSolution,
    signature: str,
    settings: dict | None = None,
    n_check: int = 8,
    jit: bool = False,
) -> Solution:
    """The Solution of `ocp` on `mesh` from an NLP solution found by another process (the
    refinement loop's forked children, worker/ocp/mesh.py) of the NLP with this `signature`,
    without solving it again: the same point, multipliers and objective, so the same answer
    as solving it here, and stats that count no iterations here."""
    t0 = time.perf_counter()
    with build_directory(jit):
        tr = Transcription(ocp, mesh, scheme, jit=jit)
    if tr.signature != signature:
        raise ValueError("the answer belongs to another NLP")
    t_build = time.perf_counter() - t0
    here = replace(answer.stats, iterations=0, t_build=t_build, t_solve=0.0, timings={})
    return package(tr, replace(answer, stats=here), settings, n_check)


def package(
    tr: Transcription, sol: NlpSolution, settings: dict | None = None, n_check: int = 8
) -> Solution:
    phases, p = tr.unpack(sol.w)
    derivs = []
    trajs: dict[str, PhaseTrajectory] = {}
    for lay, ph_sol in zip(tr.layouts, phases, strict=True):
        ph = lay.phase
        F, _, _, _ = point_values(lay, ph_sol["X"], ph_sol["U"], ph_sol["Z"], p, lay.data)
        derivs.append(F)
        step = 1 if tr.scheme == "trapezoidal" else 2
        idx = np.arange(lay.npts)
        cols = {
            "t": ph_sol["t"],
            "tau": lay.tau_points,
            "interval": np.minimum(idx // step, lay.n_intervals - 1),
            "is_node": idx % step == 0,
        }
        for names, M in (
            (ph.states, ph_sol["X"]),
            (ph.controls, ph_sol["U"]),
            (ph.algebraics, ph_sol["Z"]),
        ):
            for i, n in enumerate(names):
                cols[n] = M[i]
        trajs[ph.name] = PhaseTrajectory(
            ph.name,
            list(ph.states),
            list(ph.controls),
            list(ph.algebraics),
            pd.DataFrame(cols),
            ph_sol["T"],
            lay.tau_nodes.copy(),
        )
    acc = assess(tr, phases, p, n_check)
    accuracy = {
        "max_defect": float(max(a.defect.max(initial=0.0) for a in acc)),
        "max_path_violation": float(max(a.path_violation.max(initial=0.0) for a in acc)),
        "max_algebraic_residual": float(max(a.algebraic.max(initial=0.0) for a in acc)),
        "per_phase": {
            a.name: {"defect": a.defect.tolist(), "path_violation": a.path_violation.tolist()}
            for a in acc
        },
    }
    return Solution(
        scheme=tr.scheme,
        phases=trajs,
        parameters={n: float(v) for n, v in zip(tr.ocp.parameters, p, strict=True)},
        objective=sol.f,
        stats=sol.stats.to_dict(),
        settings=dict(settings or {}),
        accuracy=accuracy,
        _sampler=solution_sampler(tr, phases, derivs),
        _lam=(sol.lam_x, sol.lam_g),
        _nlp={"signature": tr.signature, "w": sol.w, "lam_x": sol.lam_x, "lam_g": sol.lam_g},
    )
