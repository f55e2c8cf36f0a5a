"""What a new athlete, crank length or gear costs before IPOPT starts (issue 16, item 1): the
NLP build of each thesis problem on an empty compiled-object cache, then for other athletes and
bicycles of the same model structure.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_build.py [--problems ergometer-predictive,...]

Each build runs in its own process (a fresh process, as a worker's child per solve is), with
$STARTLAB_JIT_CACHE a new temporary directory per problem. Prints the model + NLP build time
(the first mesh of the default sequence), the C objects in the cache after it, and the ratio of
the first build (what every new athlete paid while the athlete's numbers were constants in the
generated C) to each later one.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("OMP_NUM_THREADS", "1")

VARIANTS = {  # label -> settings overrides
    "default athlete": {},
    "athlete +3 kg": {"athlete": {"mass_kg": 93.0}},
    "athlete +2 cm +2 kg": {"athlete": {"height_m": 1.82, "mass_kg": 92.0}},
    "athlete 1.65 m 62 kg, female": {
        "athlete": {"sex": "female", "height_m": 1.65, "mass_kg": 62.0}
    },
    "crank 0.165 m": {"bicycle": {"crank_length": 0.165}},
}
PROBLEMS = ("ergometer-predictive", "standing-start")

CHILD = """
import json, sys, time
sys.path.insert(0, {root!r})
t0 = time.perf_counter()
from worker.ocp.solve import Solver
from worker.problems.entry import PROBLEMS, settings_for
kind, overrides = sys.argv[1], json.loads(sys.argv[2])
problem = PROBLEMS[kind]
s = settings_for(kind, overrides)
t1 = time.perf_counter()
models = problem.models(s)
built = problem.build(s, models, None)
mesh = s.solver.mesh if problem.mesh is None else problem.mesh(s, s.solver.mesh)
Solver(built.ocp, s.solver.scheme, jit=True).build(mesh)
print(json.dumps({{"import": t1 - t0, "build": time.perf_counter() - t1}}))
"""


def one(kind: str, overrides: dict, cache: Path) -> dict:
    env = {**os.environ, "STARTLAB_JIT_CACHE": str(cache), "STARTLAB_JIT": "1"}
    t = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", CHILD.format(root=str(ROOT)), kind, json.dumps(overrides)],
        env=env,
        capture_output=True,
        text=True,
        check=True,
    )
    r = json.loads(out.stdout.strip().splitlines()[-1])
    r["wall"] = time.perf_counter() - t
    r["objects"] = sum(1 for _ in cache.rglob("*.o"))
    return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--problems", default=",".join(PROBLEMS))
    args = ap.parse_args()
    for kind in args.problems.split(","):
        with tempfile.TemporaryDirectory() as tmp:
            first = None
            for label, overrides in VARIANTS.items():
                r = one(kind, overrides, Path(tmp))
                first = first or r["build"]
                print(
                    f"{kind:<22} {label:<30} build {r['build']:6.2f} s  "
                    f"(import {r['import']:.1f} s, process {r['wall']:5.1f} s)  "
                    f"objects {r['objects']:3d}  first/this {first / r['build']:5.1f}x",
                    flush=True,
                )


if __name__ == "__main__":
    main()
