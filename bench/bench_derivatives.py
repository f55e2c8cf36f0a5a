"""Per-call cost of the NLP derivative functions IPOPT calls every iteration (nlp_jac_g,
nlp_hess_l), by derivative strategy (worker/ocp/compiled.py), on a thesis problem at full mesh:

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_derivatives.py [--problem NAME] [--mesh N]
        [--repeat K] [--whole-nlp-jit]

Variants: "vm-forward" (CasADi's default: forward sweeps, VM), "vm-jacobian" (enable_forward
off: sparse symbolic Jacobians of the interval function and its adjoint, VM), "compiled" (the
same, gcc -O1, on an empty cache so build includes the compiler), "compiled-cached" (second
build, objects from the cache); with --whole-nlp-jit also nlpsol's own jit of the whole NLP.
Evaluated at the problem's initial guess with multipliers 0.1; every variant must give the same
matrices (checked, max abs difference printed).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import casadi as ca  # noqa: E402
import numpy as np  # noqa: E402
from scipy import sparse  # noqa: E402

from worker.ocp import compiled  # noqa: E402
from worker.ocp import transcription as trmod  # noqa: E402
from worker.ocp.guess import initial_vector  # noqa: E402
from worker.ocp.ipopt import IpoptOptions, IpoptSolver  # noqa: E402
from worker.problems.entry import settings_for  # noqa: E402

BUILDERS = {
    "ergometer-predictive": "worker.problems.ergometer_predictive",
    "standing-start": "worker.problems.standing_start",
}
FUNCTIONS = ("nlp_jac_g", "nlp_hess_l")


def build_problem(name: str):
    import importlib

    mod = importlib.import_module(BUILDERS[name])
    return mod.build(settings_for(name, {}))


def as_scipy(m: ca.DM) -> sparse.csc_matrix:
    rows, cols = m.sparsity().get_triplet()
    return sparse.csc_matrix((np.asarray(m.nonzeros()), (rows, cols)), shape=m.shape)


def timed_calls(solver: ca.Function, w0: np.ndarray, p: np.ndarray, n_g: int, repeat: int) -> dict:
    args = {"x": w0, "p": p, "lam_f": 1.0, "lam_g": np.full(n_g, 0.1)}
    out = {}
    for name in FUNCTIONS:
        f = solver.get_function(name)
        a = [args.get(n, 0) for n in f.name_in()]
        f(*a)  # first call allocates work memory
        t = time.perf_counter()
        for _ in range(repeat):
            r = f(*a)
        out[name] = ((time.perf_counter() - t) / repeat, as_scipy(r[-1]))
    return out


def run_variant(variant: str, built, mesh, repeat: int) -> dict:
    original = trmod.derivative_options
    if variant == "vm-forward":
        trmod.derivative_options = lambda jit: {}
    jit = variant.startswith("compiled")
    t = time.perf_counter()
    try:
        with compiled.build_directory(jit):
            tr = trmod.Transcription(built.ocp, mesh, jit=jit)
            if variant == "whole-nlp-jit":
                nlp = {"x": tr.w, "p": tr.c, "f": tr.f, "g": tr.g}
                opts = {
                    "print_time": False,
                    "expand": False,
                    "jit": True,
                    "compiler": "shell",
                    "jit_options": {"flags": ["-O1"]},
                    **IpoptOptions().casadi_options(),
                }
                solver = ca.nlpsol("whole", "ipopt", nlp, opts)
            else:
                solver = IpoptSolver(tr).solver
    finally:
        trmod.derivative_options = original
    build = time.perf_counter() - t
    w0, _ = initial_vector(tr, built.guess)
    return {"build": build, **timed_calls(solver, w0, tr.p_values, len(tr.lbg), repeat)}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--problem", default="ergometer-predictive", choices=sorted(BUILDERS))
    ap.add_argument("--mesh", type=int, default=200, help="intervals (standing start: launch)")
    ap.add_argument("--repeat", type=int, default=10)
    ap.add_argument("--whole-nlp-jit", action="store_true")
    a = ap.parse_args()
    built = build_problem(a.problem)
    mesh = {"prelaunch": a.mesh // 5, "launch": a.mesh} if a.problem == "standing-start" else a.mesh
    variants = ["vm-forward", "vm-jacobian", "compiled", "compiled-cached"]
    if a.whole_nlp_jit:
        variants.append("whole-nlp-jit")
    os.environ[compiled.SWITCH_ENV] = "1"
    with tempfile.TemporaryDirectory() as cache:
        os.environ[compiled.CACHE_ENV] = cache  # empty: "compiled" pays gcc, "-cached" not
        print(f"{a.problem}, mesh {mesh}, per call over {a.repeat} calls (ms); build in s")
        print(f"{'variant':16s} {'build':>7s} {'jac_g':>8s} {'hess_l':>8s} {'max|diff|':>10s}")
        ref = None
        for v in variants:
            r = run_variant(v, built, mesh, a.repeat)
            vals = [r[n][1] for n in FUNCTIONS]
            if ref is None:
                ref = vals
            diff = max(float(abs(x - y).max()) for x, y in zip(vals, ref, strict=True))
            print(
                f"{v:16s} {r['build']:7.1f} {1e3 * r['nlp_jac_g'][0]:8.1f} "
                f"{1e3 * r['nlp_hess_l'][0]:8.1f} {diff:10.1e}",
                flush=True,
            )


if __name__ == "__main__":
    main()
