"""Benchmark: the 3D viewer's recording of a 5 s standing start at 50 frames/s.

The points file comes from the standing-start problem (1 s in the gate + 4 s launch; a few
IPOPT iterations are enough, the points are the model's kinematics at the iterate), then
the `.viser` recording is composed from it as the API does (no CasADi), N times.
Targets (issue 15): <= 2 MB and <= 2 s per recording.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_viewer.py [--runs 5]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    args = ap.parse_args()
    from worker.problems import SolverSettings, StandingStartSettings, run
    from worker.problems import standing_start as ss

    solver = SolverSettings(mesh=40, max_meshes=1, max_iter=3, jit=False)
    pr = run(ss.PROBLEM, StandingStartSettings(prelaunch=1.0, launch=4.0, solver=solver))
    frame = pr.points["points"]
    from backend.viewer.scene import Figure, record

    times, size = [], 0
    for _ in range(args.runs):
        t0 = time.perf_counter()
        size = len(record([Figure(frame)]))
        times.append(time.perf_counter() - t0)
    print(f"points: {len(frame)} frames over {frame['t'].iloc[-1]:.2f} s")
    print(
        f"recording: {size / 1e6:.3f} MB (target <= 2 MB);"
        f" build median {statistics.median(times):.3f} s, min {min(times):.3f} s"
        f" over {args.runs} runs (target <= 2 s)"
    )
    t0 = time.perf_counter()
    two = len(record([Figure(frame), Figure(frame.assign(bb_x=frame["bb_x"] + 0.1))]))
    print(f"two results overlaid: {two / 1e6:.3f} MB in {time.perf_counter() - t0:.3f} s")


if __name__ == "__main__":
    main()
