"""What one solve's memory grows with, and which mesh this machine can hold (issue 18, item 2).

For each thesis problem the NLP is built and IPOPT run for a few iterations (memory is set by
the NLP's size and MUMPS' factorisation, not by the iteration count) on meshes of N intervals,
each in a forked child whose peak resident memory is read from wait4's rusage (after one
untimed run that compiles the problem's interval functions, whose gcc would dominate the
first peak). The standing start's pre-launch mesh is a fifth of its launch mesh. A straight
line through peak(N) gives the memory per interval; the largest mesh that fits the per-job
limit (JOB_MEMORY_LIMIT_MB: half this machine's memory by default) with a margin is compared
with the contract's MAX_INTERVALS.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_memory.py [--meshes 200 400 800 1600]
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from backend.settings import Settings  # noqa: E402
from worker.problems.contract.solver import MAX_INTERVALS  # noqa: E402
from worker.problems.entry import KINDS as PROBLEMS  # noqa: E402

KINDS = ("ergometer-predictive", "standing-start")
MARGIN = 0.5  # a mesh may use at most half the per-job limit: IPOPT's refactorisations and
# MUMPS' workspace growth (mumps_mem_percent) come on top of the first iterations' peak


def peak_mb(kind: str, n: int) -> tuple[float, float]:
    """(peak RSS in MB, wall s) of a child that builds `kind` on n intervals and iterates."""
    t = time.perf_counter()
    pid = os.fork()
    if pid == 0:  # the child: build and iterate, then leave without cleanup
        try:  # noqa: SIM105
            settings_cls, run = PROBLEMS[kind]
            s = settings_cls()
            sv = s.solver
            sv.max_meshes, sv.max_iter = 1, 3  # first: the contract checks the finest mesh
            sv.mesh = n
            sv.second_start, sv.warm_start_store = False, False
            if kind == "standing-start":
                s.mesh_gate = max(2, n // 5)
            run(s)
        except BaseException:
            import traceback

            traceback.print_exc()
            os._exit(1)
        os._exit(0)
    _, status, usage = os.wait4(pid, 0)
    if status != 0:
        raise RuntimeError(f"{kind} on {n} intervals: child ended with status {status}")
    return usage.ru_maxrss / 1024, time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--meshes", type=int, nargs="*", default=[200, 400, 800, 1600])
    ap.add_argument("--kinds", nargs="*", default=list(KINDS), choices=KINDS)
    args = ap.parse_args()
    limit_mb = Settings().job_memory_limit_bytes / 2**20
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(
        f"{time.strftime('%Y-%m-%d %H:%M')}  per-job limit {limit_mb:.0f} MB, "
        f"parent before fork {base:.0f} MB, contract MAX_INTERVALS {MAX_INTERVALS}"
    )
    for kind in args.kinds:
        peak_mb(kind, min(args.meshes))  # compiles the interval functions (gcc: ~1.3 GB)
        peaks = []
        for n in args.meshes:
            mb, wall = peak_mb(kind, n)
            peaks.append(mb)
            print(f"{kind:<22} N {n:5d}  peak {mb:7.0f} MB  ({wall:5.1f} s)", flush=True)
        slope, icpt = np.polyfit(args.meshes, peaks, 1)
        fits = int((MARGIN * limit_mb - icpt) / slope)
        at_max = icpt + slope * MAX_INTERVALS
        print(
            f"{kind:<22} {slope:.2f} MB per interval + {icpt:.0f} MB; MAX_INTERVALS "
            f"{MAX_INTERVALS} -> {at_max:.0f} MB ({at_max / limit_mb:.0%} of the limit); "
            f"{MARGIN:.0%} of the limit holds {fits} intervals"
        )


if __name__ == "__main__":
    main()
