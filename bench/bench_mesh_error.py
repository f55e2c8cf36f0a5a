"""Can an a posteriori error estimate replace the doubled mesh? (issue 16, item 4)

The ergometer predictive problem at its defaults, solved on 50 -> 100 -> 200 -> 400 intervals
(each mesh warm-started from the previous one, the refinement loop's own sequence, no early
stop): per mesh the estimate the engine already computes (`max_defect`: the largest relative
local error of the collocation polynomials against the dynamics at 8 points per interval,
h * max|x'_poly - f| / (1 + max|x|), worker/ocp/diagnostics.py; Betts' and GPOPS-II's
measure is of this kind), the objective change to the next mesh (today's rule), and the
objective's distance from the 400-interval answer (the reference).

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_mesh_error.py
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from worker.problems import ErgometerPredictiveSettings, run  # noqa: E402
from worker.problems import ergometer_predictive as ep  # noqa: E402


def main() -> None:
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


if __name__ == "__main__":
    main()
