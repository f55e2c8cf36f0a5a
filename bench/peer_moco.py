"""Peer benchmark (issue 4): the same simplified ergometer problem solved by OpenSim Moco and
by StartLab's engine (worker/ocp) in one run; prints both objectives and the time ratio.

    OMP_NUM_THREADS=1 .venv/bin/python bench/peer_moco.py [--intervals 50] [--duration 2]
        [--tol 1e-6] [--max-iter 1000] [--effort-weight 1e-3] [--guess-final-angle 15]
        [--kcm Bordalba2023|Posa2016] [--moco-hessian limited-memory|exact]
        [--moco-parallel 1] [--moco-dynamics explicit|implicit] [--only startlab|moco]
        [--moco-log FILE] [--json FILE]

Prints a model check (q̈ of Simbody vs StartLab at 5 states on the constraint manifold), a
table per engine (status, iterations, setup / build / solve / total wall time, process CPU
time, objective and its two terms, loop-closure error of the solution measured with StartLab's
constraint function), the time ratio, the largest difference of the two crank-angle (and all
coordinate) trajectories at the common collocation points, Moco self-checks, and, when the
objectives differ, a StartLab solve started from Moco's solution (is Moco's point a local
optimum of StartLab's NLP too, or did Moco stop short?).

Needs `pip install -e ".[peer]"` (opensim==4.6, which ships Moco) for the Moco half; without
it the StartLab half still runs and the Moco column says why it is missing.

The simplified problem (both halves)
------------------------------------
* Model: StartLab's fixed-hip "ergometer" (worker/sim/ergometer.py) with its defaults: de Leva
  segments for the default athlete (1.80 m, 90 kg), thigh/shank/foot per leg, both hips pinned
  at the default hip position, crank 0.1725 m with the effective crank inertia 33.5 kg m²
  (ErgometerPredictiveSettings.crank_inertia), pedal spindles pinned to the feet (4 loop
  constraints), gravity 9.81 m/s². Coordinates q = [crank, hip_r, knee_r, ankle_r, hip_l,
  knee_l, ankle_l] in StartLab's conventions (crank forward +, knee flexion +).
* Actuators: ideal joint torques at the six leg joints, constant bounds |τ| <= τ_max with
  τ_max = StartLab's |τ| bound (worker.problems.phase.torque_bound: the larger isometric
  maximum C1 of each joint). No force-velocity/angle capacity, no passive torques
  (passive_scale = 0), no activation dynamics (τ is the control), no crank load.
* Bounds: Table A.1 joint and joint-rate bounds of the model (crank 0..55 rad, 0..20 rad/s).
* Start: at rest, crank at the model's default 75°, both ankles at the default pose's angles,
  hips and knees free (fixed by the loop constraints).
* Objective (minimised): J = -θ_crank(T) + w ∫ Σ_j (τ_j/τ_max,j)² dt, w = --effort-weight
  (default 1e-3 rad per unit² s: a small regulariser so the torques are unique; the
  maximisation alone leaves bang-bang/singular controls). Units: rad. Moco:
  MocoFinalOutputGoal on /jointset/crank/crank|value (weight -1) + MocoControlGoal (weight w;
  controls are τ/τ_max of CoordinateActuators with optimal force τ_max and bounds ±1).
* Mesh: --intervals uniform intervals, Hermite-Simpson (separated) in both, midpoint controls
  free in both (Moco: interpolate_control_mesh_interior_points = false), same IPOPT tol and
  constraint tolerance, same initial guess (StartLab's rising-cadence guess of
  worker.problems.guess, torques by inverse dynamics, clipped to ±τ_max).

What differs (each engine's own way of doing the same thing)
------------------------------------------------------------
* Loop closure: StartLab keeps q̈, λ as algebraic variables (implicit dynamics), imposes the
  Baumgarte-stabilised acceleration constraint and the position constraint within ±0.05 mm at
  every collocation point (worker/problems/phase.py). Moco uses Simbody (explicit forward
  dynamics by default) with the position-level constraint and its derivatives at mesh points
  and the --kcm method (Bordalba et al. 2023 projection, or Posa et al. 2016 velocity
  correction) between them.
* Derivatives: StartLab gives IPOPT an exact Hessian from CasADi SX; Moco differentiates
  Simbody callbacks by finite differences and (by default) uses IPOPT's limited-memory BFGS
  Hessian. Threads: StartLab serial; Moco its default `parallel` = all cores (2 here), so
  compare the process CPU times too.
* Multipliers: free in StartLab; Moco bounds them (default ±1000, which StartLab's optimum,
  with pedal forces up to ~2.8 kN, violates: evaluated at that optimum, Moco's acceleration-
  level constraint errors were ~1e3 m/s²). Set here to ±MULTIPLIER_BOUND, and the multiplier
  guess is Simbody's forward-dynamics λ at the guess (Moco's default guess is 0).
* Moco's final-angle goal needs a no-op Position-stage goal (see `run_moco`): without it the
  MocoFinalOutputGoal of opensim 4.6 read a stale state (it reported -θ(0) for the guess).
* The OpenSim crank body has 1 kg at the bottom bracket (OpenSim refuses a massless body with
  inertia); its COM is on the fixed axis, so this changes nothing in the dynamics.
* OpenSim is 3-D: the pedal pins are PointOnLineConstraints along the lateral axis (2
  equations each, as in the planar model), all joints are pins about that axis.

Process layout: opensim 4.6 bundles its own libcasadi.so.3.7 (a 3.6.5-era build) which clashes
with the casadi wheel StartLab uses (3.7.x): whichever is imported first, the other fails with
an undefined symbol. So this script runs the StartLab half in its own process and the Moco
half in a child process (`--moco-child`), exchanging the problem numbers, guess and results as
JSON. Times are measured inside each process and exclude the Python imports.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

PHASE = "ride"
MULTIPLIER_BOUND = 2e4  # N, Moco's multiplier bounds (its default ±1000 N is active here)
LEG_Q = ["hip_r", "knee_r", "ankle_r", "hip_l", "knee_l", "ankle_l"]


def cpu_seconds() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


# --------------------------------------------------------------------------- shared problem
def make_spec(args) -> dict:
    """Every number of the simplified problem, from StartLab's model defaults (JSON-able)."""
    from worker.problems.contract import ErgometerPredictiveSettings
    from worker.problems.ergometer_predictive import ergometer_guess
    from worker.problems.phase import torque_bound
    from worker.sim import build_model
    from worker.sim.cyclist import FOOT_COM_IN_FOOT, PEDAL_IN_FOOT
    from worker.sim.multibody import GRAVITY

    s = ErgometerPredictiveSettings()
    athlete, bike = s.make_athlete(), s.make_bicycle()
    t0 = time.perf_counter()
    model = build_model("ergometer", athlete, bike)
    t_model = time.perf_counter() - t0
    p = model.param(crank_inertia=s.crank_inertia, crank_load=0.0, passive_scale=0.0)
    segs = athlete.segment_parameters()
    q0 = np.asarray(model.q_default, float)
    T = float(args.duration)
    g = ergometer_guess(model, p, T, float(q0[0]), args.guess_final_angle, n_t=201)
    pg = g.phases["ride"]
    tau_max = torque_bound(model)
    tau = np.column_stack([pg.values[f"tau_{n}"] for n in model.tau_names])
    tau = np.clip(tau, -tau_max, tau_max)
    return {
        "gravity": GRAVITY,
        "crank_inertia": float(s.crank_inertia),
        "crank_length": float(bike.crank_length),
        "hip": [float(p[model.p_names.index("hip_x")]), float(p[model.p_names.index("hip_z")])],
        "segments": {
            k: {
                "length": segs[k].length,
                "mass": segs[k].mass,
                "com": segs[k].com,
                "inertia": segs[k].inertia,
            }
            for k in ("thigh", "shank", "foot")
        },
        "pedal_in_foot": list(PEDAL_IN_FOOT),
        "foot_com_in_foot": list(FOOT_COM_IN_FOOT),
        "q_names": list(model.q_names),
        "tau_names": list(model.tau_names),
        "q_lower": model.q_lower.tolist(),
        "q_upper": model.q_upper.tolist(),
        "qd_lower": model.qd_lower.tolist(),
        "qd_upper": model.qd_upper.tolist(),
        "tau_max": tau_max.tolist(),
        "q0": q0.tolist(),
        "fixed_initial": ["crank", "ankle_r", "ankle_l"],
        "duration": T,
        "intervals": int(args.intervals),
        "tol": float(args.tol),
        "max_iter": int(args.max_iter),
        "effort_weight": float(args.effort_weight),
        "multiplier_bound": MULTIPLIER_BOUND,
        "guess": {
            "t": pg.t.tolist(),
            "q": np.column_stack([pg.values[n] for n in model.q_names]).tolist(),
            "qd": np.column_stack([pg.values[f"{n}_dot"] for n in model.q_names]).tolist(),
            "tau": tau.tolist(),
        },
        "moco": {
            "kcm": args.kcm,
            "hessian": args.moco_hessian,
            "parallel": int(args.moco_parallel),
            "dynamics": args.moco_dynamics,
            "log": args.moco_log,
        },
        "_model": model,
        "_t_model": t_model,
        "_p": p,
        "_guess": g,
    }


def public(spec: dict) -> dict:
    return {k: v for k, v in spec.items() if not k.startswith("_")}


# --------------------------------------------------------------------------- StartLab half
def startlab_ocp(spec: dict):
    """The simplified problem as a worker.ocp OCP: x = [q, q̇], u = τ, z = [q̈, λ]; the loop
    closure exactly as worker/problems/phase.py does it (Baumgarte-stabilised acceleration
    constraint as algebraic equations, φ(q) within ±LOOP_TOL as a path constraint)."""
    import casadi as ca

    from worker.ocp import OCP, Phase
    from worker.problems.ergometer_predictive import OBJECTIVE_SCALE
    from worker.problems.phase import (
        ACC_SCALE,
        BAUMGARTE_ALPHA,
        LAM_SCALE,
        LOOP_TOL,
        QDD_SCALE,
        RESIDUAL_SCALE,
    )

    m, p = spec["_model"], ca.DM(spec["_p"])
    nq, nt, nc = m.n_q, m.n_tau, m.n_c
    qn = m.q_names
    x_names = [*qn, *[f"{n}_dot" for n in qn]]
    u_names = [f"tau_{n}" for n in m.tau_names]
    z_names = [*[f"{n}_ddot" for n in qn], *[f"lam_{c}" for c in m.c_names]]
    tau_max = np.asarray(spec["tau_max"])
    w = spec["effort_weight"]
    a = BAUMGARTE_ALPHA
    s0 = ca.SX(0, 1)

    def algebraic(x, u, z):
        q, qd, qdd, lam = x[:nq], x[nq:], z[:nq], z[nq:]
        acc = (
            m.constraint_acceleration(q, qd, qdd, p)
            + 2 * a * m.constraint_velocity(q, qd, p)
            + a**2 * m.constraints(q, p)
        )
        return ca.vertcat(m.residual(q, qd, qdd, u, lam, s0, p), acc)

    xb = {}
    for i, n in enumerate(qn):
        xb[n] = (spec["q_lower"][i], spec["q_upper"][i])
        xb[f"{n}_dot"] = (spec["qd_lower"][i], spec["qd_upper"][i])
    x0 = {f"{n}_dot": (0.0, 0.0) for n in qn}
    for n in spec["fixed_initial"]:
        v = spec["q0"][qn.index(n)]
        x0[n] = (v, v)
    x_scale = {k: max(abs(lo), abs(hi), 1e-3) for k, (lo, hi) in xb.items()}
    for n in qn:
        lo, hi = xb[n]
        x_scale[n] = max(1.0, min(abs(lo), abs(hi), 0.5 * (hi - lo)))
    ic = qn.index("crank")
    phase = Phase(
        name=PHASE,
        states=x_names,
        controls=u_names,
        algebraics=z_names,
        dynamics=lambda x, u, z: ca.vertcat(x[nq:], z[:nq]),
        algebraic=algebraic,
        algebraic_scale=[RESIDUAL_SCALE] * nq + [ACC_SCALE] * nc,
        path=lambda x, u, z: m.constraints(x[:nq], p),
        path_bounds=([-LOOP_TOL] * nc, [LOOP_TOL] * nc),
        lagrange=lambda x, u, z: w * ca.sumsqr(u / ca.DM(tau_max)),
        mayer=lambda x0_, xf: -xf[ic],
        duration=spec["duration"],
        x_bounds=xb,
        u_bounds={n: (-t, t) for n, t in zip(u_names, tau_max, strict=True)},
        x0_bounds=x0,
        x_scale=x_scale,
        z_scale=[QDD_SCALE] * nq + [LAM_SCALE] * nc,
    )
    assert nt == len(u_names)
    return OCP([phase], objective_scale=OBJECTIVE_SCALE)


def startlab_guess_from(spec: dict, res: dict):
    """A StartLab guess from another solution's (t, q, q̇, τ), with q̈ and λ from the
    model's equations at each point (`kkt_solve`)."""
    from worker.ocp import Guess, PhaseGuess

    m = spec["_model"]
    t, q, qd, tau = (np.asarray(res[k]) for k in ("t", "q", "qd", "tau"))
    qdd, lam = kkt_solve(spec, {"q": q, "qd": qd, "tau": tau})
    vals = {}
    for i, n in enumerate(m.q_names):
        vals[n], vals[f"{n}_dot"], vals[f"{n}_ddot"] = q[:, i], qd[:, i], qdd[:, i]
    for i, n in enumerate(m.tau_names):
        vals[f"tau_{n}"] = tau[:, i]
    for i, c in enumerate(m.c_names):
        vals[f"lam_{c}"] = lam[:, i]
    return Guess(phases={PHASE: PhaseGuess(t, vals, spec["duration"])})


def run_startlab(spec: dict, guess=None) -> dict:
    from worker.ocp import Guess, IpoptOptions, PhaseGuess, Solver

    m = spec["_model"]
    t0, c0 = time.perf_counter(), cpu_seconds()
    ocp = startlab_ocp(spec)
    t_setup = spec.get("_t_model", 0.0) + time.perf_counter() - t0
    if guess is None:
        g = spec["_guess"].phases[PHASE]
        vals = {k: v for k, v in g.values.items() if not k.startswith("dtau_")}
        tau = np.asarray(spec["guess"]["tau"])
        for i, n in enumerate(m.tau_names):
            vals[f"tau_{n}"] = tau[:, i]
        guess = Guess(phases={PHASE: PhaseGuess(g.t, vals, spec["duration"])})
    opts = IpoptOptions(tol=spec["tol"], constr_viol_tol=spec["tol"], max_iter=spec["max_iter"])
    solver = Solver(ocp, "hermite-simpson", opts)
    t1 = time.perf_counter()
    r = solver.solve(spec["intervals"], guess)
    wall = time.perf_counter() - t1
    cpu = cpu_seconds() - c0
    fr = r.phase(PHASE).frame
    q = fr[m.q_names].to_numpy()
    qd = fr[[f"{n}_dot" for n in m.q_names]].to_numpy()
    tau = fr[[f"tau_{n}" for n in m.tau_names]].to_numpy()
    st = r.stats
    return {
        "engine": "StartLab",
        "status": st["status"],
        "success": bool(st["success"]),
        "iterations": int(st["iterations"]),
        "t_setup": t_setup,
        "t_build": float(st["t_build"]),
        "t_solve": float(st["t_solve"]),
        "t_total": t_setup + wall,
        "cpu": cpu,
        "objective": float(r.objective),
        "t": fr["t"].tolist(),
        "q": q.tolist(),
        "qd": qd.tolist(),
        "tau": tau.tolist(),
    }


# --------------------------------------------------------------------------- Moco half
def build_osim_model(spec: dict):
    """OpenSim model of the simplified ergometer (x forward, y up, z lateral; StartLab's x-z
    plane is OpenSim's x-y plane, its counter-clockwise angles are rotations about +z)."""
    import opensim as osim

    model = osim.Model()
    model.setName("ergometer_simplified")
    model.setGravity(osim.Vec3(0.0, -spec["gravity"], 0.0))
    ground = model.getGround()
    zero = osim.Vec3(0.0)
    # Frames rotated by pi about x have their z axis along -z: a pin between two such frames
    # turns its child by -q about +z, which gives StartLab's crank (clockwise +) and knee
    # (phi_shank = phi_thigh - knee) sign conventions, so every coordinate and bound is the same.
    flip = osim.Vec3(math.pi, 0.0, 0.0)
    ic = spec["crank_inertia"]
    crank = osim.Body("crank", 1.0, zero, osim.Inertia(ic, ic, ic))
    model.addBody(crank)
    joints = {"crank": osim.PinJoint("crank", ground, zero, flip, crank, zero, flip)}
    sg = spec["segments"]
    lf = sg["foot"]["length"]
    pedal = osim.Vec3(spec["pedal_in_foot"][0] * lf, spec["pedal_in_foot"][1] * lf, 0.0)
    foot_com = osim.Vec3(spec["foot_com_in_foot"][0] * lf, spec["foot_com_in_foot"][1] * lf, 0.0)
    hx, hz = spec["hip"]
    lc = spec["crank_length"]
    for side, z_side, sign in (("r", 0.15, 1.0), ("l", -0.15, -1.0)):

        def body(name, seg, com, side=side):
            i = sg[seg]["inertia"]
            b = osim.Body(f"{name}_{side}", sg[seg]["mass"], com, osim.Inertia(i, i, i))
            model.addBody(b)
            return b

        thigh = body("thigh", "thigh", osim.Vec3(0.0, -sg["thigh"]["com"], 0.0))
        shank = body("shank", "shank", osim.Vec3(0.0, -sg["shank"]["com"], 0.0))
        foot = body("foot", "foot", foot_com)
        joints[f"hip_{side}"] = osim.PinJoint(
            f"hip_{side}", ground, osim.Vec3(hx, hz, z_side), zero, thigh, zero, zero
        )
        joints[f"knee_{side}"] = osim.PinJoint(
            f"knee_{side}",
            thigh,
            osim.Vec3(0.0, -sg["thigh"]["length"], 0.0),
            flip,
            shank,
            zero,
            flip,
        )
        joints[f"ankle_{side}"] = osim.PinJoint(
            f"ankle_{side}",
            shank,
            osim.Vec3(0.0, -sg["shank"]["length"], 0.0),
            zero,
            foot,
            zero,
            zero,
        )
        # right pedal spindle at (0, +lc) in the crank frame (crank 0 = right crank up)
        c = osim.PointOnLineConstraint(
            crank, osim.Vec3(0.0, 0.0, 1.0), osim.Vec3(0.0, sign * lc, z_side), foot, pedal
        )
        c.setName(f"pedal_{side}")
        model.addConstraint(c)
    qn = spec["q_names"]
    for n in qn:
        j = joints[n]
        co = j.updCoordinate()
        co.setName(n)
        i = qn.index(n)
        co.setRangeMin(spec["q_lower"][i])
        co.setRangeMax(spec["q_upper"][i])
        co.setDefaultValue(spec["q0"][i])
        co.setDefaultSpeedValue(0.0)
        model.addJoint(j)
    for n, tmax in zip(spec["tau_names"], spec["tau_max"], strict=True):
        a = osim.CoordinateActuator(n)
        a.setName(f"tau_{n}")
        a.setOptimalForce(tmax)
        a.setMinControl(-1.0)
        a.setMaxControl(1.0)
        model.addForce(a)
    model.finalizeConnections()
    return model


def coordinate_paths(spec: dict) -> dict[str, str]:
    return {n: f"/jointset/{n}/{n}" for n in spec["q_names"]}


def model_check(model, spec: dict, samples: dict) -> list[list[float]]:
    """Simbody's q̈ at sample states and torques (for the StartLab process to compare)."""
    import opensim as osim

    state = model.initSystem()
    cs = model.getCoordinateSet()
    out = []
    tau_max = np.asarray(spec["tau_max"])
    for q, qd, tau in zip(samples["q"], samples["qd"], samples["tau"], strict=True):
        for i, n in enumerate(spec["q_names"]):
            cs.get(n).setValue(state, q[i], False)
            cs.get(n).setSpeedValue(state, qd[i])
        model.realizeVelocity(state)
        u = np.asarray(tau) / tau_max
        ctrl = osim.Vector(len(u), 0.0)
        for i, v in enumerate(u):
            ctrl.set(i, float(v))
        model.setControls(state, ctrl)
        model.realizeAcceleration(state)
        out.append([cs.get(n).getAccelerationValue(state) for n in spec["q_names"]])
    return out


def set_multiplier_guess(model, spec, guess, tm, tg, gq, gqd, gtau) -> None:
    """Guess the constraint multipliers as Simbody's forward dynamics gives them at the guess
    states and torques (StartLab's guess has λ from inverse dynamics; Moco's default would be
    zero). Moco names them lambda_cid<c>_p<k> (constraint c, holonomic equation k), which is
    Simbody's multiplier order; its convention M u̇ + Gᵀλ = f is Simbody's."""
    import opensim as osim

    names = list(guess.getMultiplierNames())
    if not names:
        return
    state = model.initSystem()
    cs = model.getCoordinateSet()
    tau_max = np.asarray(spec["tau_max"])
    lam = np.zeros((len(tm), len(names)))
    for k, t in enumerate(tm):
        for i, n in enumerate(spec["q_names"]):
            cs.get(n).setValue(state, float(np.interp(t, tg, gq[:, i])), False)
            cs.get(n).setSpeedValue(state, float(np.interp(t, tg, gqd[:, i])))
        model.realizeVelocity(state)
        u = [float(np.interp(t, tg, gtau[:, j])) / tau_max[j] for j in range(len(tau_max))]
        ctrl = osim.Vector(len(u), 0.0)
        for j, v in enumerate(u):
            ctrl.set(j, v)
        model.setControls(state, ctrl)
        model.realizeAcceleration(state)
        mult = state.getMultipliers()
        lam[k] = [mult.get(i) for i in range(len(names))]
    for i, n in enumerate(names):
        guess.setMultiplier(n, osim.Vector(lam[:, i].tolist()))


def run_moco(spec: dict) -> dict:
    import opensim as osim

    osim.Logger.setLevelString("error")
    mo = spec["moco"]
    t0, c0 = time.perf_counter(), cpu_seconds()
    model = build_osim_model(spec)
    paths = coordinate_paths(spec)
    qn = spec["q_names"]
    study = osim.MocoStudy()
    study.setName("peer_ergometer")
    problem = study.updProblem()
    problem.setModelAsCopy(model)
    T = spec["duration"]
    problem.setTimeBounds(0.0, T)
    for i, n in enumerate(qn):
        init = spec["q0"][i] if n in spec["fixed_initial"] else []
        problem.setStateInfo(f"{paths[n]}/value", [spec["q_lower"][i], spec["q_upper"][i]], init)
        problem.setStateInfo(f"{paths[n]}/speed", [spec["qd_lower"][i], spec["qd_upper"][i]], 0.0)
    for n in spec["tau_names"]:
        problem.setControlInfo(f"/forceset/tau_{n}", [-1.0, 1.0])
    # Moco bounds the constraint multipliers to ±1000 by default; the pedal forces of StartLab's
    # optimum reach ~2.8 kN (λ is free in StartLab), which that default makes infeasible.
    lam_b = spec["multiplier_bound"]
    problem.setMultiplierBounds(osim.MocoBounds(-lam_b, lam_b))
    final = osim.MocoFinalOutputGoal("final_crank_angle", -1.0)
    final.setOutputPath(f"{paths['crank']}|value")
    problem.addGoal(final)
    # Work-around (observed with opensim 4.6): a MocoFinalOutputGoal on a Coordinate's `value`
    # output (a Model-stage output) reads a stale final state unless some goal needs the
    # Position stage: it reported -θ(0) (or another point's angle) instead of -θ(T). This
    # Position-stage goal is identically zero (the crank body's origin is the fixed bottom
    # bracket, x = 0 whatever q), so it changes nothing but makes the final state current.
    # `run_moco` checks the reported term against the solution's own final crank angle.
    anchor = osim.MocoFinalOutputGoal("position_stage_anchor", 1.0)
    anchor.setOutputPath("/bodyset/crank|position")
    anchor.setOutputIndex(0)
    problem.addGoal(anchor)
    problem.addGoal(osim.MocoControlGoal("effort", spec["effort_weight"]))
    solver = study.initCasADiSolver()
    solver.set_num_mesh_intervals(spec["intervals"])
    solver.set_transcription_scheme("hermite-simpson")
    solver.set_interpolate_control_mesh_interior_points(False)
    solver.set_kinematic_constraint_method(mo["kcm"])
    solver.set_multibody_dynamics_mode(mo["dynamics"])
    solver.set_optim_hessian_approximation(mo["hessian"])
    solver.set_optim_convergence_tolerance(spec["tol"])
    solver.set_optim_constraint_tolerance(spec["tol"])
    solver.set_optim_max_iterations(spec["max_iter"])
    solver.set_parallel(mo["parallel"])
    solver.set_verbosity(2 if mo.get("log") else 0)
    solver.set_optim_ipopt_print_level(5 if mo.get("log") else 0)
    guess = solver.createGuess()
    g = spec["guess"]
    tg = np.asarray(g["t"])
    tm = np.asarray(guess.getTimeMat()).ravel()
    gq, gqd, gtau = (np.asarray(g[k]) for k in ("q", "qd", "tau"))
    for i, n in enumerate(qn):
        guess.setState(f"{paths[n]}/value", osim.Vector(np.interp(tm, tg, gq[:, i]).tolist()))
        guess.setState(f"{paths[n]}/speed", osim.Vector(np.interp(tm, tg, gqd[:, i]).tolist()))
    for j, n in enumerate(spec["tau_names"]):
        u = np.interp(tm, tg, gtau[:, j]) / spec["tau_max"][j]
        guess.setControl(f"/forceset/tau_{n}", osim.Vector(u.tolist()))
    set_multiplier_guess(model, spec, guess, tm, tg, gq, gqd, gtau)
    solver.setGuess(guess)
    t_setup = time.perf_counter() - t0
    t1 = time.perf_counter()
    sol = study.solve()
    wall = time.perf_counter() - t1
    cpu = cpu_seconds() - c0
    success = bool(sol.success())
    status = sol.getStatus()
    if sol.isSealed():
        sol.unseal()
    t = np.asarray(sol.getTimeMat()).ravel()
    q = np.column_stack([np.asarray(sol.getStateMat(f"{paths[n]}/value")).ravel() for n in qn])
    qd = np.column_stack([np.asarray(sol.getStateMat(f"{paths[n]}/speed")).ravel() for n in qn])
    u = np.column_stack(
        [np.asarray(sol.getControlMat(f"/forceset/tau_{n}")).ravel() for n in spec["tau_names"]]
    )
    lam = np.asarray(sol.getMultipliersTrajectoryMat()) if sol.getNumMultipliers() else [0.0]
    terms = {
        sol.getObjectiveTermNames()[k]: sol.getObjectiveTermByIndex(k)
        for k in range(sol.getNumObjectiveTerms())
    }
    # self-check of the work-around above: the goal's value must be -θ of the last point
    final_goal_error = abs(terms.get("final_crank_angle", np.nan) + q[-1, 0])
    return {
        "engine": "Moco",
        "final_goal_error": float(final_goal_error),
        "status": status,
        "success": success,
        "iterations": int(sol.getNumIterations()),
        "t_setup": t_setup,
        "t_build": None,  # inside study.solve()
        "t_solve": wall,
        "t_total": t_setup + wall,
        "t_moco_solver_duration": float(sol.getSolverDuration()),
        "cpu": cpu,
        "objective": float(sol.getObjective()),
        "objective_terms": terms,
        "max_abs_multiplier": float(np.max(np.abs(lam))),
        "t": t.tolist(),
        "q": q.tolist(),
        "qd": qd.tolist(),
        "tau": (u * np.asarray(spec["tau_max"])).tolist(),
        "version": osim.GetVersionAndDate(),
    }


def moco_child(spec_file: str, out_file: str) -> None:
    spec = json.loads(Path(spec_file).read_text())
    out: dict = {}
    try:
        model = build_osim_model(spec)
        out["model_check"] = model_check(model, spec, spec["check_samples"])
        out.update(run_moco(spec))
    except Exception as e:  # report to the parent rather than die silently
        out.update(engine="Moco", error=f"{type(e).__name__}: {e}")
    Path(out_file).write_text(json.dumps(out))


def run_moco_process(spec: dict, timeout: float) -> dict:
    with tempfile.TemporaryDirectory(prefix="peer_moco_") as d:
        sf, of = Path(d, "spec.json"), Path(d, "out.json")
        sf.write_text(json.dumps(public(spec)))
        env = dict(os.environ, OMP_NUM_THREADS="1")
        cmd = [sys.executable, str(Path(__file__).resolve()), "--moco-child", str(sf), str(of)]
        log = spec["moco"].get("log")
        with open(log or os.devnull, "w") as fh:
            try:
                p = subprocess.run(
                    cmd, env=env, cwd=d, stdout=fh, stderr=subprocess.STDOUT, timeout=timeout
                )
            except subprocess.TimeoutExpired:
                return {"engine": "Moco", "error": f"timed out after {timeout:.0f} s"}
        if not of.exists():
            where = f" (log: {log})" if log else " (rerun with --moco-log FILE)"
            return {"engine": "Moco", "error": f"child exited {p.returncode}{where}"}
        return json.loads(of.read_text())


# --------------------------------------------------------------------------- comparison
def objective_terms(spec: dict, res: dict) -> tuple[float, float]:
    """(final crank angle, effort integral by Simpson's rule on the HS points) of a result."""
    t, q, tau = (np.asarray(res[k]) for k in ("t", "q", "tau"))
    e = np.sum((tau / np.asarray(spec["tau_max"])) ** 2, axis=1)
    h = t[2::2] - t[0:-1:2]
    effort = float(np.sum(h / 6 * (e[0:-1:2] + 4 * e[1::2] + e[2::2])))
    return float(q[-1, 0]), spec["effort_weight"] * effort


def loop_error(spec: dict, q: np.ndarray) -> float:
    m, p = spec["_model"], spec["_p"]
    return float(max(np.max(np.abs(np.asarray(m.constraints(qk, p)))) for qk in q))


def kkt_solve(spec: dict, samples: dict) -> tuple[np.ndarray, np.ndarray]:
    """(q̈, λ) of the StartLab model at sample states and torques (forward dynamics):
    [M Φqᵀ; Φq 0][q̈; λ] = [-bias; -Φ̇q q̇]."""
    m, p = spec["_model"], spec["_p"]
    out = []
    for q, qd, tau in zip(samples["q"], samples["qd"], samples["tau"], strict=True):
        M = np.asarray(m.mass_matrix(q, p))
        b = np.asarray(m.bias(q, qd, tau, np.zeros(0), p)).ravel()
        J = np.asarray(m.constraint_jacobian(q, p))
        jdqd = np.asarray(m.constraint_acceleration(q, qd, np.zeros(m.n_q), p)).ravel()
        K = np.block([[M, J.T], [J, np.zeros((m.n_c, m.n_c))]])
        out.append(np.linalg.solve(K, np.concatenate([-b, -jdqd])))
    out = np.array(out)
    return out[:, : m.n_q], out[:, m.n_q :]


def check_samples(spec: dict, n: int = 5) -> dict:
    """n states along the guess, put on the constraint manifold (φ = 0, Φ_q q̇ = 0: the
    guess interpolates a pose table, and off the manifold two formulations of the same
    constraint may differ), with torques of mixed signs at all joints."""
    from worker.sim.pose import project_pose, project_velocity

    m, p = spec["_model"], spec["_p"]
    gq, gqd, gtau = (np.asarray(spec["guess"][k]) for k in ("q", "qd", "tau"))
    idx = np.linspace(0, len(gq) - 1, n).astype(int)
    q = [project_pose(m, gq[k], p, fixed=["crank", "ankle_r", "ankle_l"]) for k in idx]
    qd = [project_velocity(m, qk, gqd[k], p) for qk, k in zip(q, idx, strict=True)]
    tau = gtau[idx] + 0.5 * np.asarray(spec["tau_max"]) * np.linspace(-1, 1, m.n_tau)
    tau = np.clip(tau, -np.asarray(spec["tau_max"]), spec["tau_max"])
    return {"q": np.array(q).tolist(), "qd": np.array(qd).tolist(), "tau": tau.tolist()}


def fmt(v, f="{:.3f}") -> str:
    if v is None:
        return "-"
    if isinstance(v, str):
        return v
    return f.format(v)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--intervals", type=int, default=50)
    ap.add_argument("--duration", type=float, default=2.0)
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--max-iter", type=int, default=1000)
    ap.add_argument("--effort-weight", type=float, default=1e-3)
    ap.add_argument("--guess-final-angle", type=float, default=15.0)
    ap.add_argument("--kcm", default="Bordalba2023", choices=["Bordalba2023", "Posa2016"])
    ap.add_argument("--moco-hessian", default="limited-memory", choices=["limited-memory", "exact"])
    ap.add_argument(
        "--moco-parallel", type=int, default=1, help="Moco: 0 serial, 1 all cores (default), N jobs"
    )
    ap.add_argument("--moco-dynamics", default="explicit", choices=["explicit", "implicit"])
    ap.add_argument("--moco-log", default=None, help="write Moco's and IPOPT's log here")
    ap.add_argument("--only", choices=["startlab", "moco"], default=None)
    ap.add_argument("--timeout", type=float, default=3600.0, help="Moco child timeout, s")
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    ap.add_argument("--moco-child", nargs=2, metavar=("SPEC", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.moco_child:
        moco_child(*args.moco_child)
        return

    spec = make_spec(args)
    spec["check_samples"] = check_samples(spec)
    results: dict[str, dict] = {}
    if args.only in (None, "startlab"):
        results["StartLab"] = run_startlab(spec)
    if args.only in (None, "moco"):
        results["Moco"] = run_moco_process(spec, args.timeout)

    print(
        f"simplified ergometer: {spec['duration']:g} s from rest, {spec['intervals']} "
        f"Hermite-Simpson intervals, J = -theta_f + {spec['effort_weight']:g} * int sum "
        f"(tau/tau_max)^2 dt [rad], IPOPT tol {spec['tol']:g}"
    )
    mo = results.get("Moco", {})
    extra: dict = {}
    if "model_check" in mo:
        a = kkt_solve(spec, spec["check_samples"])[0]
        b = np.asarray(mo["model_check"])
        extra["model_check_max_diff"] = float(np.max(np.abs(a - b)))
        print(
            f"model check (5 states, q̈ StartLab vs Simbody): max |diff| "
            f"{extra['model_check_max_diff']:.2e} rad/s² (max |q̈| {np.max(np.abs(a)):.1f})"
        )
    cols = [k for k in ("StartLab", "Moco") if k in results]
    rows: list[tuple[str, list[str]]] = []
    for k in cols:
        r = results[k]
        if "error" in r:
            continue
        r["theta_f"], r["effort"] = objective_terms(spec, r)
        r["loop_error_mm"] = 1e3 * loop_error(spec, np.asarray(r["q"]))
    settings = {
        "StartLab": "exact Hessian, implicit DAE, Baumgarte + ±0.05 mm loop band, serial",
        "Moco": (
            f"{spec['moco']['hessian']} Hessian, {spec['moco']['dynamics']} dynamics, "
            f"{spec['moco']['kcm']}, parallel={spec['moco']['parallel']}"
        ),
    }

    def row(label, key, f="{:.3f}"):
        rows.append((label, [fmt(results[k].get(key), f) for k in cols]))

    rows.append(("settings", [settings[k] for k in cols]))
    for k in cols:
        if "error" in results[k]:
            print(f"{k}: not run: {results[k]['error']}")
    row("status", "status", "{}")
    row("iterations", "iterations", "{:d}")
    row("setup (model + problem) s", "t_setup", "{:.2f}")
    row("NLP build s", "t_build", "{:.2f}")
    row("solve s (Moco: incl. build)", "t_solve", "{:.2f}")
    row("total wall s", "t_total", "{:.2f}")
    row("process CPU s", "cpu", "{:.2f}")
    row("objective J [rad]", "objective", "{:.6f}")
    row("final crank angle [rad]", "theta_f", "{:.6f}")
    row("effort term [rad]", "effort", "{:.6f}")
    row("max loop error [mm]", "loop_error_mm", "{:.2e}")
    w0 = max(len(r[0]) for r in rows)
    w1 = [max(len(c), *(len(r[1][i]) for r in rows)) for i, c in enumerate(cols)]
    print(" | ".join([" " * w0, *[c.ljust(w1[i]) for i, c in enumerate(cols)]]))
    print("-+-".join(["-" * w0, *["-" * w for w in w1]]))
    for label, vals in rows:
        print(" | ".join([label.ljust(w0), *[v.ljust(w1[i]) for i, v in enumerate(vals)]]))
    sl, mc = results.get("StartLab", {}), results.get("Moco", {})
    if "objective" in sl and "objective" in mc:
        ratio, cpu_ratio = mc["t_total"] / sl["t_total"], mc["cpu"] / sl["cpu"]
        extra["time_ratio_wall"], extra["time_ratio_cpu"] = ratio, cpu_ratio
        print(
            f"time ratio Moco / StartLab: {ratio:.1f} (total wall), {cpu_ratio:.1f} (process CPU)"
        )
        ts, tm = np.asarray(sl["t"]), np.asarray(mc["t"])
        if len(ts) == len(tm) and np.allclose(ts, tm):
            dq = np.abs(np.asarray(sl["q"]) - np.asarray(mc["q"]))
            print(
                f"max |crank angle difference| over the {len(ts)} collocation points: "
                f"{dq[:, 0].max():.2e} rad; all coordinates: {dq.max():.2e} rad; final crank "
                f"angles differ by {abs(sl['theta_f'] - mc['theta_f']):.2e} rad, objectives "
                f"by {abs(sl['objective'] - mc['objective']):.2e} rad"
            )
        if not (sl["success"] and mc["success"]):
            print("note: at least one solver did not converge; the comparison is not final")
        if abs(sl["objective"] - mc["objective"]) > 1e-3 * (1 + abs(sl["objective"])):
            # Different optima: is Moco's point a local optimum of StartLab's NLP too?
            x = run_startlab(spec, startlab_guess_from(spec, mc))
            xt, _ = objective_terms(spec, x)
            extra["startlab_from_moco"] = {k: x[k] for k in ("status", "iterations", "objective")}
            print(
                f"StartLab started from Moco's solution: {x['status']} in {x['iterations']} "
                f"iterations, J = {x['objective']:.6f}, final crank angle {xt:.6f} rad"
            )
    if "final_goal_error" in mo:
        print(
            f"Moco self-checks: final-angle goal vs own trajectory {mo['final_goal_error']:.1e}"
            f" rad; max |multiplier| {mo['max_abs_multiplier']:.0f} N (bound "
            f"{spec['multiplier_bound']:.0f}); {mo.get('version', '')}"
        )
    if args.json:
        drop = ("t", "q", "qd", "tau", "model_check")
        out = {k: {a: b for a, b in r.items() if a not in drop} for k, r in results.items()}
        out.update(extra)
        Path(args.json).write_text(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
