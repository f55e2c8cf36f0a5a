"""Can an a posteriori error estimate replace the doubled mesh? (issue 16, item 4)

The ergometer predictive problem at its defaults, solved on 50 -> 100 -> 200 -> 400 intervals
(each mesh warm-started from the previous one, the refinement loop's own sequence, no early
stop): per mesh the estimate the engine already computes (`max_defect`: the largest relative
local error of the collocation polynomials against the dynamics at 8 points per interval,
h * max|x'_poly - f| / (1 + max|x|), worker/ocp/diagnostics.py; Betts' and GPOPS-II's
measure is of this kind), the objective change to the next mesh (today's rule), and the
objective's distance from the 400-interval answer (the reference). Then the same problem with
error refinement (`solver.refinement = "error"`) at each `--tol`: a mesh is accepted when its
largest local error is within the tolerance, and the next mesh splits only the intervals over
it (worker/ocp/refine.py): meshes, iterations, time and distance from the reference, beside
today's doubling rule (the reference sequence's first meshes up to where that rule stops).

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_mesh_error.py [--tol 1e-2 5e-3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from worker.ocp import refine  # noqa: E402
from worker.problems import ErgometerPredictiveSettings, run  # noqa: E402
from worker.problems import ergometer_predictive as ep  # noqa: E402


def _mesh_time(m: dict) -> float:
    return m["t_build"] + m["t_solve"]


def _error_refinement(tol: float, ref: float) -> None:
    s = ErgometerPredictiveSettings()
    s.solver.refinement, s.solver.defect_tol = "error", tol
    s.solver.max_meshes, s.solver.second_start = 4, False
    t = time.perf_counter()
    pr = run(ep.PROBLEM, s)
    c = pr.convergence
    obj = c["meshes"][-1]["objective"]
    steps = ", ".join(
        f"N {sum(m['n_intervals'].values())} defect {m['max_defect']:.1e} "
        f"{m['iterations']} it {_mesh_time(m):.0f} s"
        for m in c["meshes"]
    )
    print(
        f"error refinement, defect_tol {tol:g}: converged {c['converged']}  objective {obj:.4f}"
        f"  from reference {abs(obj - ref) / abs(ref):.2e}  meshes {steps}"
        f"  wall {time.perf_counter() - t:.0f} s"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--tol", type=float, nargs="*", default=[1e-2, 5e-3])
    ap.add_argument("--safety", type=float, default=refine.SAFETY, help="refine.SAFETY")
    ap.add_argument(
        "--reference", type=float, help="the 400-interval objective of an earlier run: skip it"
    )
    args = ap.parse_args()
    refine.SAFETY = args.safety
    print(f"error refinement: ORDER {refine.ORDER:g}, SAFETY {refine.SAFETY:g}")
    ref = args.reference if args.reference is not None else _reference()
    for tol in args.tol:
        _error_refinement(tol, ref)


def _reference() -> float:
    """The doubling sequence to 400 intervals; prints it and today's rule; its last objective."""
    s = ErgometerPredictiveSettings()
    s.solver.max_meshes = 4
    s.solver.objective_rtol = 1e-9  # no early stop: every mesh of the sequence is solved
    s.solver.second_start = False
    t = time.perf_counter()
    pr = run(ep.PROBLEM, s)
    meshes = pr.convergence["meshes"]
    ref = meshes[-1]["objective"]
    print(f"{time.strftime('%Y-%m-%d %H:%M')}  solved in {time.perf_counter() - t:.0f} s")
    per_phase = pr.result.accuracy["per_phase"]
    for i, m in enumerate(meshes):
        nxt = meshes[i + 1]["objective"] if i + 1 < len(meshes) else None
        change = abs(nxt - m["objective"]) / abs(nxt) if nxt is not None else float("nan")
        err = abs(m["objective"] - ref) / abs(ref)
        print(
            f"N {sum(m['n_intervals'].values()):4d}  objective {m['objective']:9.4f}  "
            f"max_defect {m['max_defect']:.2e}  change to next {change:.2e}  "
            f"from reference {err:.2e}  iterations {m['iterations']}"
        )
    d = np.asarray(next(iter(per_phase.values()))["defect"])
    q = np.quantile(d, [0.5, 0.9, 1.0])
    print(f"last mesh's per-interval defect: median {q[0]:.1e}, 90 % {q[1]:.1e}, max {q[2]:.1e}")
    rtol = ErgometerPredictiveSettings().solver.objective_rtol
    changes = [
        abs(b["objective"] - a["objective"]) / abs(b["objective"])
        for a, b in zip(meshes, meshes[1:], strict=False)
    ]
    stop = next((i + 1 for i, c in enumerate(changes) if c < rtol), len(meshes) - 1)
    today = meshes[stop]["objective"]
    print(
        f"doubling (today's rule, objective change < {rtol:g}): stops at N "
        f"{sum(meshes[stop]['n_intervals'].values())}, objective {today:.4f}, from reference "
        f"{abs(today - ref) / abs(ref):.2e}, {sum(_mesh_time(m) for m in meshes[: stop + 1]):.0f} s"
        " of build + solve"
    )
    return ref


if __name__ == "__main__":
    main()
