"""How many IPOPT iterations the converged mesh costs from the best starts there are (issue 4's
speed targets): the ergometer predictive problem solved cold on mesh N/4, then warm-started
(primal, sampled from the coarser mesh's polynomials) on N/2 and N, then re-solved on N from
its *own* solution, once primal only and once with its multipliers (IPOPT warm_start), and on N
straight from the N/4 solution.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_restart.py [--mesh N] [--no-jit]

Prints per solve: objective (-theta_f, rad), iterations, status, build and IPOPT time, time per
iteration and the part spent in NLP evaluations. The primal-only restart from the solution
itself bounds what any better primal warm start (interpolation, projection) could save; only
the exact multipliers, which exist after the mesh has been solved, make the restart short.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from worker.ocp import IpoptOptions, solve  # noqa: E402
from worker.problems import ErgometerPredictiveSettings  # noqa: E402
from worker.problems import ergometer_predictive as ep  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mesh", type=int, default=200, help="final mesh N (intervals)")
    ap.add_argument("--no-jit", action="store_true", help="CasADi's VM instead of compiled C")
    args = ap.parse_args()
    built = ep.build(ErgometerPredictiveSettings())
    n = args.mesh

    def run(label: str, mesh: int, guess, warm: bool = False):
        t = time.perf_counter()
        r = solve(
            built.ocp, mesh, guess=guess, options=IpoptOptions(warm_start=warm), jit=not args.no_jit
        )
        st = r.stats
        evals = sum(v for k, v in st["timings"].items() if k.startswith("t_wall"))
        print(
            f"{label:<34} N {mesh:4d}  obj {r.objective:9.4f}  it {st['iterations']:4d}"
            f"  {st['status']:<16} build {st['t_build']:5.1f} s  IPOPT {st['t_solve']:6.1f} s"
            f"  {1000 * st['t_solve'] / max(st['iterations'], 1):6.1f} ms/it"
            f"  evaluations {evals:5.1f} s  (wall {time.perf_counter() - t:5.1f} s)",
            flush=True,
        )
        return r

    r4 = run("cold (generated guess)", n // 4, built.guess)
    r2 = run("warm from N/4 (primal)", n // 2, r4.to_guess())
    r1 = run("warm from N/2 (primal)", n, r2.to_guess())
    run("restart from own solution (primal)", n, r1.to_guess())
    run("restart from own solution + duals", n, r1.to_guess(with_duals=True), warm=True)
    run("warm from N/4 (primal, skips N/2)", n, r4.to_guess())


if __name__ == "__main__":
    main()
