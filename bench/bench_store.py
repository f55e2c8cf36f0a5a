"""How far a stored neighbour pays as a warm start (issue 16, item 2: decide "close enough"
from measurements): the ergometer predictive problem at its default settings solved once into
a store, then athletes d % taller and heavier solved cold and warm-started from that store.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_store.py [--deltas 0.01,0.03,0.06,0.1]

Both solves of each athlete run without the second start (solver.second_start off), so the
figures are the store's alone; the store is read-only after the first solve, so every athlete
starts from the same neighbour. Prints per solve: wall time, iterations per mesh, objective,
converged, and warm/cold ratios.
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

from worker.problems import ErgometerPredictiveSettings, run  # noqa: E402
from worker.problems import ergometer_predictive as ep  # noqa: E402
from worker.problems.store import SolutionStore  # noqa: E402
from worker.sim.anthropometry import AthleteBody  # noqa: E402


def settings(delta: float) -> ErgometerPredictiveSettings:
    base = AthleteBody()
    athlete = AthleteBody(height_m=base.height_m * (1 + delta), mass_kg=base.mass_kg * (1 + delta))
    s = ErgometerPredictiveSettings(athlete=athlete)
    s.solver.second_start = False
    return s


def solve(s: ErgometerPredictiveSettings, store: SolutionStore | None) -> dict:
    t = time.perf_counter()
    pr = run(ep.PROBLEM, s, store=store)
    meshes = pr.convergence["meshes"]
    return {
        "wall": time.perf_counter() - t,
        "its": [m["iterations"] for m in meshes],
        "iterations": sum(m["iterations"] for m in meshes),
        "objective": pr.summary["objective"],
        "converged": pr.convergence["converged"],
    }


def line(label: str, r: dict) -> str:
    return (
        f"{label:<24} {r['wall']:6.1f} s  iterations {r['iterations']:4d} {r['its']}  "
        f"obj {r['objective']:9.4f}  converged {r['converged']}"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--deltas", default="0.01,0.03,0.06,0.1")
    args = ap.parse_args()
    print(time.strftime("%Y-%m-%d %H:%M"), flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        r = solve(settings(0.0), SolutionStore([tmp], writable=tmp))
        print(line("default athlete (stored)", r), flush=True)
        store = SolutionStore([tmp], max_distance=1.0)  # read-only; any distance
        for d in (float(x) for x in args.deltas.split(",")):
            cold = solve(settings(d), None)
            warm = solve(settings(d), store)
            print(line(f"+{100 * d:g} %: cold", cold), flush=True)
            print(
                line(f"+{100 * d:g} %: warm", warm)
                + f"  warm/cold: time {warm['wall'] / cold['wall']:.2f},"
                f" iterations {warm['iterations'] / cold['iterations']:.2f}",
                flush=True,
            )


if __name__ == "__main__":
    main()
