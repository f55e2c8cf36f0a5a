"""Answers in seconds (issue 16): wall time from the start of a job's process to its first
(preliminary) answer and to its stored result, build included, for the thesis problems at
their default settings; with `--old CHECKOUT`, the same jobs in an older checkout of StartLab
(today's default before this work) in the same run, and the ratio.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_answers.py predictive [--old ../old]
    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_answers.py tracking --source DIR [--old ..]
    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_answers.py standing [--old ..]
    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_answers.py sweep [--old ..]
    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_answers.py linear-solver

Each job runs in a fresh process (as the worker's child per solve) through
`worker.problems.entry.run_problem`, the job service's own entry; the queue's own overhead is
bench/bench_job_roundtrip.py's (~50 ms). The compiled-object cache is a new directory per run,
shared by the run's jobs (an install compiles once); the solution store is a new directory
per "team"; the shipped library of default-athlete solutions (worker/problems/library) is
read as in a deployment, and "no stored start" turns the store off (`warm_start_store`:
false), the cold solve. Each problem's docstring below names its scenarios.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(ROOT))

from worker.ocp.pardiso import find_mkl  # noqa: E402

CHILD = r"""
import json, sys, time
from pathlib import Path
t0 = time.perf_counter()
root, kind, settings, out, store = sys.argv[1:6]
sys.path.insert(0, root)
from worker.problems.entry import run_problem
first = {}
def progress(e):
    if e.get("stage") == "preliminary" and not first:
        first.update(t=time.perf_counter() - t0, objective=e.get("objective"))
kw = {"store_dir": Path(store)} if store else {}
summary = run_problem(kind, json.loads(settings), progress, Path(out), **kw)
print(json.dumps({"t_total": time.perf_counter() - t0, "first": first}))
"""

PARDISO = {"STARTLAB_LINEAR_SOLVER": "pardiso"}  # worker/ocp/pardiso.py, when MKL is installed
MUMPS = {"STARTLAB_LINEAR_SOLVER": "mumps"}
NEW_ATHLETE = {"height_m": 1.82, "mass_kg": 92.0}  # +1.1 % height, +2.2 % mass
EXTRA: dict = {}  # --settings: merged into every job of this checkout (not the old one's)


def with_extra(settings: dict) -> dict:
    """`settings` with EXTRA's keys; nested dicts (solver) merged one level deep."""
    out = dict(settings)
    for key, value in EXTRA.items():
        both = isinstance(value, dict) and isinstance(out.get(key), dict)
        out[key] = {**out[key], **value} if both else value
    return out


def job(
    checkout: Path, kind: str, settings: dict, cache: Path, store: Path | None, **env_extra: str
) -> dict:
    """Run one job in a fresh process; its timings and the stored result's headline."""
    if checkout == ROOT:
        settings = with_extra(settings)
    with tempfile.TemporaryDirectory() as out:
        env = {**os.environ, "STARTLAB_JIT_CACHE": str(cache), "PYTHONPATH": str(checkout)}
        env.update(env_extra)
        args = [str(checkout), kind, json.dumps(settings), out, str(store or "")]
        r = subprocess.run(
            [sys.executable, "-c", CHILD, *args],
            env=env,
            cwd=checkout,
            capture_output=True,
            text=True,
        )
        if r.returncode != 0:
            raise RuntimeError(f"{kind} in {checkout} failed:\n{r.stderr[-2000:]}")
        timing = json.loads(r.stdout.strip().splitlines()[-1])
        meta = json.loads((Path(out) / "problem.json").read_text())
    s, conv = meta["summary"], meta["convergence"]
    return {
        **timing,
        "objective": s["objective"],
        "converged": conv["converged"],
        "optimal": s.get("optimal"),
        "flagged": s.get("audit_flagged"),
        "meshes": [
            (
                sum(m["n_intervals"].values())
                if isinstance(m["n_intervals"], dict)
                else m["n_intervals"],
                m["iterations"],
                round(m["t_build"] + m["t_solve"], 1),
                (m.get("warm_start") or {}).get("distance"),
                (m.get("solved_ahead") or {}).get("iterations"),
            )
            for m in conv["meshes"]
        ],
    }


def show(label: str, r: dict, ref: dict | None = None, ref_name: str = "old") -> None:
    """One job's line; with `ref`, the ratio of its result time to this job's (and, against
    the old checkout, of its result time to this job's first answer)."""
    first = r["first"].get("t")
    ratio = ""
    if ref is not None:
        ratio = f"  {ref_name}/new: converged {ref['t_total'] / r['t_total']:.2f}x"
        if first and ref_name == "old":
            ratio += f", first answer {ref['t_total'] / first:.1f}x"
    first_s = f"{first:6.1f} s" if first else "   (none)"
    print(
        f"{label:<46} first {first_s}  result {r['t_total']:6.1f} s  obj {r['objective']:9.4f}"
        f"  converged {r['converged']!s:<5} flagged {r['flagged']!s:<5}"
        f"  meshes (N, it, s, warm distance, it ahead) {r['meshes']}{ratio}",
        flush=True,
    )


def old_pair(args, kind: str, first: dict, then: dict, tmp: Path, label1: str, label2: str):  # noqa: ANN001
    """With --old: `first` on the old checkout's empty cache (shown), then `then` on the
    same cache, returned as the reference of the ratios; None without --old."""
    if not args.old:
        return None
    old = Path(args.old).resolve()
    show(f"old: {label1}, empty cache", job(old, kind, first, tmp / "jit-old", None))
    ref = job(old, kind, then, tmp / "jit-old", None)
    show(f"old: {label2}", ref)
    return ref


# no stored start: neither the team's nor the library's
COLD = {"solver": {"warm_start_store": False}}
# refined meshes from the last mesh's point alone (the way before multipliers were carried)
POINT_ONLY = {"carry_multipliers": False}


def predictive(args) -> None:
    """The default athlete on an empty cache and team store (the shipped library holds its
    meshes: distance 0); a new athlete with the default athlete's result in the team's store,
    with its meshes solved in turn (`solve_ahead` off, the way before the finest mesh was
    solved ahead on the second core) and as by default; the same new athlete with an empty
    team store (the library's default athlete is its neighbour) and with no stored start at
    all (cold), its refined meshes also from the last mesh's point alone (multipliers not
    carried) and solved in turn after the second start (`solve_ahead` off), the references
    of those two levers' ratios; with MKL installed, the library and
    cold jobs with PARDISO on the refined meshes."""
    kind, base = "ergometer-predictive", {}
    new = {"athlete": NEW_ATHLETE}
    cold = {**new, **COLD}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        team = tmp / "store-team"
        r0 = job(ROOT, kind, base, tmp / "jit", team)
        show("new: default athlete, empty cache and team store", r0)
        in_turn = {**new, "solver": {"solve_ahead": False}}
        runs = {
            "new athlete, team's neighbour, meshes in turn": job(
                ROOT, kind, in_turn, tmp / "jit", shutil.copytree(team, tmp / "team-in-turn")
            ),
            "new athlete, team's stored neighbour": job(ROOT, kind, new, tmp / "jit", team),
            "new athlete, empty team store (library)": job(
                ROOT, kind, new, tmp / "jit", tmp / "s2"
            ),
            "new athlete, no stored start (cold)": job(ROOT, kind, cold, tmp / "jit", None),
        }
        point_only = {**new, "solver": {**COLD["solver"], **POINT_ONLY}}
        carried_ref = job(ROOT, kind, point_only, tmp / "jit", None)
        show("new: new athlete, cold, multipliers not carried", carried_ref)
        cold_in_turn = {**new, "solver": {**COLD["solver"], "solve_ahead": False}}
        in_turn_ref = job(ROOT, kind, cold_in_turn, tmp / "jit", None)
        show("new: new athlete, cold, meshes in turn after the first", in_turn_ref)
        if find_mkl() is not None:
            runs["new athlete, library, MKL PARDISO"] = job(
                ROOT, kind, new, tmp / "jit", tmp / "s3", **PARDISO
            )
            runs["new athlete, cold, MKL PARDISO"] = job(
                ROOT, kind, cold, tmp / "jit", None, **PARDISO
            )
        ref = old_pair(args, kind, base, new, tmp, "default athlete", "new athlete (+2 cm, +2 kg)")
        for label, r in runs.items():
            show(f"new: {label}", r, ref)
        cold_run = runs["new athlete, no stored start (cold)"]
        show("new: new athlete, cold", cold_run, carried_ref, "not carried")
        show("new: new athlete, cold", cold_run, in_turn_ref, "in turn")


def tracking(args) -> None:
    from worker.problems import ErgometerPredictiveSettings, ProblemResult, run
    from worker.problems import ergometer_predictive as ep
    from worker.problems import ergometer_tracking as et

    src = Path(args.source) if args.source else None
    if src is not None and (src / "problem.json").is_file():
        source = ProblemResult.load(src)
    else:  # the free-hip model's own optimum at 33.5 kg m^2 (bench_problems.py's source)
        t = time.perf_counter()
        source = run(ep.PROBLEM, ErgometerPredictiveSettings(model="ergometer-free-minimal"))
        print(f"synthetic source solved in {time.perf_counter() - t:.0f} s")
        if src is not None:
            source.save(src)
    settings = {"trial": et.synthetic_trial(source, hip_offset=0.0)}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        kind = "ergometer-tracking"
        r0 = job(ROOT, kind, settings, tmp / "jit", tmp / "store")
        show("new: tracking, empty cache and store", r0)
        r1 = job(ROOT, kind, settings, tmp / "jit", tmp / "store2")
        ref = old_pair(args, kind, settings, settings, tmp, "tracking", "tracking, cached objects")
        if ref is None:  # the mesh rule before error refinement became tracking's default
            doubling = {**settings, "solver": {"refinement": "doubling"}}
            ref = job(ROOT, kind, doubling, tmp / "jit", tmp / "store3")
            show("new: tracking, cached objects, doubling rule", ref)
        show(
            "new: tracking, cached objects, empty store", r1, ref, "old" if args.old else "doubling"
        )
        point_only = job(ROOT, kind, {**settings, "solver": POINT_ONLY}, tmp / "jit", tmp / "s4")
        show("new: tracking, cached objects, multipliers not carried", point_only)
        show("new: tracking, cached objects", r1, point_only, "not carried")


def standing(args) -> None:
    """The default athlete on an empty cache and team store (an install's first job: the
    shipped library holds its solved meshes); a new athlete within 3 % with an empty team
    store (the library's default athlete is its neighbour), its meshes solved in turn
    (`solve_ahead` off) and as by default; the same new athlete with no
    stored start at all (warm_start_store off: today's cold solve), as the ratio's
    reference. With --old, the old checkout's default athlete on its own empty cache."""
    kind = "standing-start"
    new = {"athlete": NEW_ATHLETE}
    cold = {**new, **COLD}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        r0 = job(ROOT, kind, {}, tmp / "jit", tmp / "store")
        show("new: default athlete, empty cache and team store", r0)
        in_turn = {**new, "solver": {"solve_ahead": False}}
        r2 = job(ROOT, kind, in_turn, tmp / "jit", tmp / "store-in-turn")
        show("new athlete, cached objects, library neighbour, meshes in turn", r2)
        r1 = job(ROOT, kind, new, tmp / "jit", tmp / "store-new")
        ref = job(ROOT, kind, cold, tmp / "jit", None)
        show("new athlete, cached objects, no stored start (cold)", ref)
        show("new athlete, cached objects, library neighbour", r1, ref)
        if args.old:
            show(
                "old: default athlete, empty cache",
                job(Path(args.old).resolve(), kind, {}, tmp / "jit-old", None),
            )


ATHLETES = [(1.82, 92.0), (1.77, 88.0), (1.83, 88.0), (1.78, 92.5)]  # m, kg: 1.1-2.8 % off


def linear_solver(args) -> None:
    """Four new athletes 1.1-2.8 % from the default one, cold (no stored start): every mesh
    on MUMPS (the default) against MKL PARDISO on the refined meshes (opt-in, a failed or
    diverging PARDISO mesh solved again with MUMPS), the same run, cached objects."""
    if find_mkl() is None:
        raise SystemExit("MKL is not installed: pip install --no-deps mkl==2026.2.2")
    kind = "ergometer-predictive"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        job(ROOT, kind, {}, tmp / "jit", tmp / "warm")  # compiles once, outside the figures
        totals = {"mumps": 0.0, "pardiso": 0.0}
        for height, mass in ATHLETES:
            s = {"athlete": {"height_m": height, "mass_kg": mass}, **COLD}
            mumps = job(ROOT, kind, s, tmp / "jit", None, **MUMPS)
            pardiso = job(ROOT, kind, s, tmp / "jit", None, **PARDISO)
            show(f"{height} m, {mass} kg, every mesh MUMPS", mumps)
            show(f"{height} m, {mass} kg, PARDISO on refined meshes", pardiso, mumps, "MUMPS")
            totals["mumps"] += mumps["t_total"]
            totals["pardiso"] += pardiso["t_total"]
        print(
            f"four athletes: MUMPS {totals['mumps']:.1f} s, PARDISO {totals['pardiso']:.1f} s "
            f"({totals['mumps'] / totals['pardiso']:.2f}x)"
        )


SWEEP_BASE = {"duration": 2.0, "solver": {"second_start": False}}
SWEEP_GRID = [  # 4 initial crank angles x 4 crank lengths, in the order a sweep creates them
    {"initial_crank": [a, a], "bicycle": {"crank_length": c}}
    for a in (1.1, 1.2, 1.3, 1.4)
    for c in (0.165, 0.1675, 0.17, 0.1725)
]


def _merged(point: dict) -> dict:
    out = json.loads(json.dumps(SWEEP_BASE))
    for k, v in point.items():
        out[k] = {**out.get(k, {}), **v} if isinstance(v, dict) else v
    return out


def sweep(args) -> None:
    """16 ergometer predictive points (2 s sprints: initial crank angle x crank length; the
    ergometer has no gear, the standing start's 10-minute points would take hours here) as
    16 cold solves in a row, then as a sweep on 2 workers (two job processes at a time, in
    grid order, the team's store shared, as the job service runs a sweep's points)."""
    from concurrent.futures import ThreadPoolExecutor

    kind = "ergometer-predictive"
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        job(ROOT, kind, _merged(SWEEP_GRID[0]), tmp / "jit", None)  # compile once, untimed
        old = Path(args.old).resolve() if args.old else ROOT
        cold_settings = [_merged(p) for p in SWEEP_GRID]
        for c in cold_settings:
            if args.old:  # a setting the old contract does not know
                c["solver"].pop("second_start")
            else:  # the new code without its store and second start
                c["solver"]["warm_start_store"] = False
        cache = tmp / ("jit-old" if args.old else "jit")
        if args.old:
            job(old, kind, cold_settings[0], cache, None)  # compile once, untimed
        t = time.perf_counter()
        cold = [job(old, kind, c, cache, None) for c in cold_settings]
        t_cold = time.perf_counter() - t
        store = tmp / "store"
        t = time.perf_counter()
        with ThreadPoolExecutor(2) as pool:
            warm = list(
                pool.map(lambda p: job(ROOT, kind, _merged(p), tmp / "jit", store), SWEEP_GRID)
            )
        t_warm = time.perf_counter() - t
        label = "old checkout" if args.old else "new code, no store, no second start"
        it_cold = sum(m[1] for r in cold for m in r["meshes"])
        it_warm = sum(m[1] for r in warm for m in r["meshes"])
        n_warm = sum(1 for r in warm for m in r["meshes"] if m[3] is not None)
        conv = sum(r["converged"] for r in warm), sum(r["converged"] for r in cold)
        print(
            f"16 cold solves in a row ({label}): {t_cold:.1f} s, {it_cold} iterations; "
            f"sweep on 2 workers with the store: {t_warm:.1f} s, {it_warm} iterations, "
            f"{n_warm} meshes warm-started; speed-up {t_cold / t_warm:.2f}x; converged "
            f"{conv[0]}/16 vs {conv[1]}/16",
            flush=True,
        )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument(
        "problem", choices=["predictive", "tracking", "standing", "sweep", "linear-solver"]
    )
    ap.add_argument("--old", help="an older StartLab checkout to time the same jobs in")
    ap.add_argument("--source", help="tracking: directory of the synthetic source result")
    ap.add_argument(
        "--settings",
        default="{}",
        help='JSON merged into this checkout\'s jobs, e.g. \'{"solver": {"refinement": "error"}}\'',
    )
    args = ap.parse_args()
    EXTRA.update(json.loads(args.settings))
    print(
        f"{time.strftime('%Y-%m-%d %H:%M')}  {os.cpu_count()} cores  settings {EXTRA}", flush=True
    )
    run = {
        "predictive": predictive,
        "tracking": tracking,
        "standing": standing,
        "sweep": sweep,
        "linear-solver": linear_solver,
    }
    run[args.problem](args)


if __name__ == "__main__":
    main()
