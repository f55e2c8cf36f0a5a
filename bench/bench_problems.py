"""Benchmark of the thesis's three simulations (issue 4): prints build/solve time,
iterations, objective, mesh, peak RSS, loop error, energy-audit gap and the thesis figures.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_problems.py [--problem NAME|all]
        [--mesh N] [--max-meshes K] [--no-jit] [--out DIR] [--starts N] [--model NAME]
        [--source DIR] [--threads N]

Problems: ergometer-predictive (5.5 s, Sec. 4.3), standing-start (1 s + 4 s, Sec. 5.2),
tracking-synthetic (predictive solve at 33.5 kg m² -> noisy synthetic trial -> tracking fit),
multistart (N ergometer-predictive starts from perturbed initial crank angle and pose).
Full size by default; figures go to stdout (no timed asserts anywhere).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from worker.problems import (  # noqa: E402
    ErgometerPredictiveSettings,
    ErgometerTrackingSettings,
    SolverSettings,
    StandingStartSettings,
    run,
)
from worker.problems import ergometer_predictive as ep  # noqa: E402
from worker.problems import ergometer_tracking as et  # noqa: E402
from worker.problems import standing_start as ss  # noqa: E402
from worker.problems.multistart import problem_multistart  # noqa: E402


def peak_rss_mb() -> tuple[float, float]:
    me = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    kids = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return me, kids


def progress_printer(label: str):
    t0 = time.perf_counter()

    def cb(d: dict) -> None:
        if d.get("stage") == "building":
            print(
                f"  [{label}] mesh {d['mesh_step']} ({d['n_intervals']} int) building"
                f" t {time.perf_counter() - t0:.0f}s",
                flush=True,
            )
        elif d["iteration"] % 50 == 0:
            print(
                f"  [{label}] mesh {d['mesh_step']} ({d['n_intervals']} int) it {d['iteration']:4d}"
                f" obj {d['objective']:.5g} inf_pr {d['inf_pr']:.2e}"
                f" t {time.perf_counter() - t0:.0f}s",
                flush=True,
            )

    return cb


def report(label: str, pr, wall: float) -> None:
    s, a = pr.summary, pr.audit
    me, kids = peak_rss_mb()
    print(f"== {label}")
    print(
        f"  wall {wall:.1f} s (model+transcription build {s['t_build']:.1f} s, IPOPT "
        f"{s['t_solve']:.1f} s); iterations last mesh {s['iterations']}, all meshes "
        f"{s['iterations_total']}; status {s['status']}"
    )
    print(f"  objective {s['objective']:.6g}; mesh {s['mesh']} ({s['scheme']})")
    print(f"  converged (refinement rule): {s['converged']} - {pr.convergence['reason']}")
    for m in pr.convergence["meshes"]:
        print(
            f"    mesh {m['mesh_index']}: {m['n_intervals']} loop band {m['loop_tol']:.0e} m, "
            f"obj {m['objective']:.6g}, {m['iterations']} it, {m['status']}, "
            f"loop err {m['max_loop_error']:.2e} m, build {m['t_build']:.1f} s, "
            f"solve {m['t_solve']:.1f} s, audit positive gap {m['audit_positive_gap']:.1f} J"
            f" (flagged {m['audit_flagged']})"
        )
        if m.get("guard"):
            print(f"      guard: {m['guard']}")
    print(f"  peak RSS {me:.0f} MB (children, e.g. jit compiler: {kids:.0f} MB)")
    print(f"  max loop-constraint error (fine sampling) {s['max_loop_error']:.3e} m")
    print(
        f"  energy audit: total gap {a['total_gap']:.3f} J, positive gap {a['positive_gap']:.3f}"
        f" J = {100 * a['relative_positive_gap']:.3f} % of {a['work_abs']:.0f} J work;"
        f" flagged {a['flagged']}"
    )
    tm = {k[7:]: round(v, 1) for k, v in s["timings"].items() if k.startswith("t_wall_")}
    print(f"  last-mesh function times (s): {tm}")


def solver_settings(args, default_mesh: int, default_meshes: int) -> SolverSettings:
    return SolverSettings(
        mesh=args.mesh or default_mesh,
        max_meshes=args.max_meshes or default_meshes,
        jit=not args.no_jit,
        warm_mu_init=args.warm_mu,
        threads=args.threads,
    )


def bench_predictive(args):
    s = ErgometerPredictiveSettings(solver=solver_settings(args, 50, 3))
    if args.model:
        s.model = args.model
    t = time.perf_counter()
    pr = run(ep.PROBLEM, s, progress_printer("ergometer"))
    wall = time.perf_counter() - t
    report("ergometer predictive (Sec. 4.3.2, 5.5 s)", pr, wall)
    m = pr.summary
    fa = m["final_crank_angle"]
    print(
        f"  final crank angle {fa:.2f} rad (thesis 79.4; {100 * (fa / 79.4 - 1):+.1f} %, "
        f"within 15 %: {abs(fa / 79.4 - 1) <= 0.15})"
    )
    pk = m["first_stroke_peak_crank_torque"]
    print(
        f"  first-stroke peak crank torque {pk:.0f} N m (thesis range 300-500: {300 <= pk <= 500})"
    )
    print(f"  initial crank angle {m['initial_crank_angle_deg']:.1f} deg (thesis 46.2)")
    print(f"  final cadence {m['final_cadence_rpm']:.0f} rpm; hip {np.round(m['hip_position'], 3)}")
    if args.out:
        pr.save(Path(args.out) / "ergometer-predictive")
    return pr


def bench_standing(args):
    s = StandingStartSettings(solver=solver_settings(args, 100, 2))
    t = time.perf_counter()
    pr = run(ss.PROBLEM, s, progress_printer("standing"))
    wall = time.perf_counter() - t
    report("standing start (Sec. 5.2.1, 1 s + 4 s)", pr, wall)
    m = pr.summary
    print(f"  distance at {m['duration']:.1f} s: {m['distance']:.2f} m")
    print(
        f"  speed at release (rider + bicycle centre of mass) {m['release_speed']:.2f} m/s, "
        f"final (bicycle) {m['final_speed']:.2f} m/s"
    )
    print(f"  initial crank angle {m['initial_crank_angle_deg']:.1f} deg (thesis 83)")
    print(
        f"  pre-launch hips rock back {m['prelaunch_hip_rock_back']}, forward at release "
        f"{m['prelaunch_hip_forward_at_release']} (hip x start/min/end "
        f"{np.round(m['prelaunch_hip_x_start_min_end'], 3)} m)"
    )
    print(
        f"  resets (hips back as a crank passes TDC) at t = {np.round(m['reset_times_at_tdc'], 2)}"
    )
    if args.out:
        pr.save(Path(args.out) / "standing-start")
    return pr


def bench_tracking(args):
    """Synthetic check: predictive solve of the free-hip model (the tracking model, so the
    data are reachable) at 33.5 kg m², noisy 100 Hz 'measurement' (crank 0.005 rad, torque
    5 N m, joints 1 deg), tracking fit starting from 25 kg m²."""
    t = time.perf_counter()
    if args.source:  # a saved synthetic source (ProblemResult directory) instead of solving
        from worker.problems import ProblemResult

        ppr = ProblemResult.load(args.source)
    else:
        pred = ErgometerPredictiveSettings(
            model="ergometer-free-minimal", solver=solver_settings(args, 50, 3)
        )
        ppr = run(ep.PROBLEM, pred, progress_printer("synthetic predictive"))
        if args.out:
            ppr.save(Path(args.out) / "tracking-source")
    tf = ppr.summary["final_crank_angle"]
    print(f"  synthetic source: predictive {time.perf_counter() - t:.0f} s, theta_f {tf:.2f}")
    trial = et.synthetic_trial(ppr, hip_offset=0.0)
    ts = ErgometerTrackingSettings(trial=trial, solver=solver_settings(args, 100, 2))
    t = time.perf_counter()
    pr = run(et.PROBLEM, ts, progress_printer("tracking"))
    wall = time.perf_counter() - t
    report("ergometer tracking, synthetic trial (Sec. 4.2.2)", pr, wall)
    m = pr.summary
    err = 100 * (m["crank_inertia"] / 33.5 - 1)
    ci = m["crank_inertia"]
    print(f"  recovered crank inertia {ci:.3f} kg m^2 ({err:+.2f} %, within 2 %: {abs(err) <= 2})")
    rr = json.dumps({k: round(v, 4) for k, v in m["R"].items()})
    print(f"  R (eq. 4.1) {rr}; all > 0.99: {m['R_min_tracked'] > 0.99}")
    return pr


def bench_multistart(args):
    s = ErgometerPredictiveSettings(solver=solver_settings(args, 100, 1))
    t = time.perf_counter()
    rep = problem_multistart("ergometer-predictive", s.to_dict(), n_starts=args.starts, seed=1)
    dt = time.perf_counter() - t
    print(f"== multi-start ergometer predictive ({args.starts} starts, {dt:.0f} s)")
    print(json.dumps(rep, indent=1, default=float))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--problem", default="all")
    ap.add_argument("--mesh", type=int, default=None)
    ap.add_argument("--max-meshes", type=int, default=None)
    ap.add_argument("--no-jit", action="store_true", help="CasADi VM instead of compiled C")
    ap.add_argument("--warm-mu", type=float, default=None)
    ap.add_argument("--starts", type=int, default=4)
    ap.add_argument("--model", default=None, help="ergometer predictive model (default: settings)")
    ap.add_argument("--source", default=None, help="tracking: saved synthetic source directory")
    ap.add_argument("--threads", type=int, default=1, help="function-evaluation threads")
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    todo = {
        "ergometer-predictive": bench_predictive,
        "standing-start": bench_standing,
        "tracking-synthetic": bench_tracking,
        "multistart": bench_multistart,
    }
    names = list(todo)[:3] if args.problem == "all" else [args.problem]
    for n in names:
        todo[n](args)


if __name__ == "__main__":
    main()
