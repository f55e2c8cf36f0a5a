"""Compile the thesis problems' interval functions once, in the background, before the first
job needs them: `python -m worker.problems.warmup` (the worker starts it, niced, when it is
ready; backend-free).

Why: the compiled objects serve every athlete and bicycle of a model structure
(worker/sim/constants.py), but their first build costs gcc 23 s (ergometer predictive) to
~3 min (tracking) on this project's 2-core machine (bench/bench_build.py, bench_answers.py).
Done once per cache, at the lowest priority; a second warm-up (another worker) waits for the
first one's lock and then finds the objects cached. Nothing happens with compiled code off
(STARTLAB_JIT=0) or without a C compiler.
"""

from __future__ import annotations

import fcntl
import logging
import time

from worker.ocp.compiled import cache_dir, jit_enabled, prepare_cache
from worker.ocp.solve import Solver

from .entry import PROBLEMS, settings_for

log = logging.getLogger(__name__)


def warm_up(kinds: tuple[str, ...] = tuple(PROBLEMS)) -> list[tuple[str, float]]:
    """Build each problem's first-mesh NLP at its default settings with compiled code;
    (kind, seconds) per problem built."""
    if not jit_enabled() or prepare_cache() is None:
        return []
    lock_path = cache_dir() / "warmup.lock"
    lock_path.parent.mkdir(parents=True, exist_ok=True)
    done = []
    with open(lock_path, "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)  # one warm-up at a time per cache
        for kind in kinds:
            t = time.perf_counter()
            problem = PROBLEMS[kind]
            s = settings_for(kind, _defaults(kind))
            built = problem.build(s, problem.models(s), None)
            mesh = s.solver.mesh if problem.mesh is None else problem.mesh(s, s.solver.mesh)
            Solver(built.ocp, s.solver.scheme, jit=True).build(mesh)
            done.append((kind, time.perf_counter() - t))
            log.info("compiled %s's interval functions in %.0f s", kind, done[-1][1])
    return done


def _defaults(kind: str) -> dict:
    if kind != "ergometer-tracking":
        return {}
    # the tracking problem needs a trial; its values do not enter the compiled code
    t = [0.01 * i for i in range(551)]
    return {"trial": {"t": t, **{k: [0.1] * len(t) for k in TRIAL_SIGNALS}}}


TRIAL_SIGNALS = ("crank", "crank_torque", "hip", "knee", "ankle")


if __name__ == "__main__":
    logging.basicConfig(level=logging.INFO)
    for kind, seconds in warm_up():
        print(f"{kind}: {seconds:.0f} s")
