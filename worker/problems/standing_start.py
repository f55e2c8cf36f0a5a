"""Standing start (thesis Sec. 5.2.1): pre-launch with the bicycle clamped, then launch.

Phase "prelaunch" (model "track-gate", `prelaunch` s): the frame, wheels and crank are fixed
(the crank angle is the static parameter `crank_angle`, free within `initial_crank`); the
rider starts at rest. Phase "launch" (model "track", `launch` s): x0 = the gate state mapped
into track coordinates: x = 0, z = `z_release` (a static parameter within Table A.1's frame-z
bounds, so the optimiser can release the bicycle at its static tyre deflection instead of
dropping it; the thesis notes that a wrong initial height made the tyre oscillate), pitch 0,
front wheel 0, crank = crank_angle, all frame/wheel/crank rates 0, tyre slips 0, rider
coordinates, rates and joint torques continuous. Objective: maximise the distance at the
end, J = -x_f (same maximiser as eq. 5.1's 1/x_f, linear, see ergometer_predictive).

Hip path constraint (both phases, Sec. 5.2.1 "not through the seat or seat post"): with the
hip joint centre (hx, hz) in frame coordinates (BB origin) and the saddle top (sx, sz),
allowed is  hz >= sz + seat_clearance  OR  hx >= nose_x (in front of the saddle nose),
written as the smooth max  smax(hz - sz - clearance, hx - nose_x) >= 0  (width HIP_EPS).
The saddle nose is SADDLE_NOSE m ahead of the saddle reference point (assumption).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from worker.ocp import OCP, Guess, Link, PhaseGuess
from worker.sim import build_model
from worker.sim.multibody import MultibodyModel
from worker.sim.pose import solve_pose

from .ergometer_predictive import BuiltProblem, check_model, motion_values
from .guess import inverse_dynamics, project_guess, rising_cadence
from .phase import PhaseSpec, build_phase, names
from .settings import StandingStartSettings

SADDLE_NOSE = 0.13  # m, saddle nose ahead of the saddle reference point, assumption
HIP_EPS = 0.01  # m, smooth-max width of the hip path constraint
STANDING_HIP = (-0.02, 0.80)  # m, hip joint centre vs BB of the guess pose (out of the saddle)
OBJECTIVE_SCALE = 10.0
GATE, LAUNCH = "prelaunch", "launch"
P_NAMES = ["crank_angle", "z_release", "k_z", "c_z", "c_rr", "tyre_mu", "cda", "passive_scale"]


def _smax(a, b, eps=HIP_EPS):
    return 0.5 * (a + b + ca.sqrt((a - b) ** 2 + eps**2))


GATE_MODELS = {"track-minimal": "track-gate-minimal", "track": "track-gate"}


def build_models(s: StandingStartSettings) -> tuple[MultibodyModel, MultibodyModel]:
    """(pre-launch, launch) models of `s.model`: the minimal-coordinate pair (default) or the
    joint-coordinate pair with pedal-pin constraints."""
    check_model(s.model, tuple(GATE_MODELS))
    athlete, bike = s.make_athlete(), s.make_bicycle()
    return build_model(GATE_MODELS[s.model], athlete, bike), build_model(s.model, athlete, bike)


def hip_margin_fun(model: MultibodyModel, bike, clearance: float):
    """f(q, qd, p_model) -> smooth margin (m), >= 0 where the hip is allowed."""
    sx, sz = bike.saddle
    nose = sx + SADDLE_NOSE
    n_in = model.derived.n_in()

    def f(q, qd, pm):
        zeros = {
            "q": q,
            "qd": ca.SX.zeros(model.n_q),
            "qdd": ca.SX.zeros(model.n_q),
            "tau": ca.SX.zeros(model.n_tau),
            "lam": ca.SX.zeros(model.n_c),
            "s": ca.SX.zeros(model.n_s),
            "p": pm,
        }
        assert n_in == 7
        h = model.derived(**zeros)["hip_rel_bb"]
        return _smax(h[1] - sz - clearance, h[0] - nose)

    return f


def build(
    settings: StandingStartSettings,
    models: tuple[MultibodyModel, MultibodyModel] | None = None,
    loop_tol: float | None = None,
) -> BuiltProblem:
    s = settings
    bike = s.make_bicycle()
    models = models or build_models(s)
    gate, track = models
    assert gate.tau_names == track.tau_names
    tp = bike.tyre
    z_static = float(track.q_default[1])
    p_guess = {
        "crank_angle": s.guess_crank0,
        "z_release": z_static,
        "k_z": tp.k_z,
        "c_z": tp.c_z,
        "c_rr": tp.c_rr,
        "tyre_mu": tp.D,
        "cda": s.cda,
        "passive_scale": s.passive_scale,
    }
    zb = (track.q_lower[1], track.q_upper[1])
    p_bounds = {n: (v, v) for n, v in p_guess.items()}
    p_bounds["crank_angle"] = tuple(s.initial_crank)
    p_bounds["z_release"] = zb
    tol = {} if loop_tol is None else {"loop_tol": loop_tol}

    gx, _, _ = names(gate)
    tx, _, _ = names(track)
    ix = tx.index("x")
    nqg, nt = gate.n_q, gate.n_tau
    gate_spec = PhaseSpec(
        name=GATE,
        model=gate,
        duration=s.prelaunch,
        p_map=lambda p: ca.vertcat(p[0], p[7]),
        x0_bounds={f"{n}_dot": (0.0, 0.0) for n in gate.q_names},
        extra_path=[("hip_seat", hip_margin_fun(gate, bike, s.seat_clearance), 0.0, np.inf, 0.05)],
        capacity_eps=s.capacity_eps,
        torque_model=s.torque_model,
        **tol,
    )
    launch_spec = PhaseSpec(
        name=LAUNCH,
        model=track,
        duration=s.launch,
        p_map=lambda p: p[2:8],
        extra_path=[("hip_seat", hip_margin_fun(track, bike, s.seat_clearance), 0.0, np.inf, 0.05)],
        mayer=lambda x0, xf, T, p: -xf[ix],
        capacity_eps=s.capacity_eps,
        torque_model=s.torque_model,
        **tol,
    )

    def release(xf, p):
        qg, qdg, taug = xf[:nqg], xf[nqg : 2 * nqg], xf[2 * nqg : 2 * nqg + nt]
        return ca.vertcat(0.0, p[1], 0.0, 0.0, p[0], qg, ca.SX.zeros(5), qdg, taug, ca.SX.zeros(2))

    ocp = OCP(
        [build_phase(gate_spec), build_phase(launch_spec)],
        parameters=P_NAMES,
        p_bounds=p_bounds,
        p_guess=p_guess,
        p_scale={"crank_angle": 1.0, "z_release": 0.01, "k_z": 1e5, "c_z": 1e3},
        links=[Link(GATE, LAUNCH, release)],
        objective_scale=OBJECTIVE_SCALE,
    )
    guess = standing_guess(gate, track, bike, s, p_guess)
    p_gate = np.array([s.guess_crank0, s.passive_scale])
    p_track = np.array([p_guess[n] for n in P_NAMES[2:]])
    return BuiltProblem(
        "standing-start",
        ocp,
        {GATE: gate_spec, LAUNCH: launch_spec},
        guess,
        {GATE: p_gate, LAUNCH: p_track},
        {LAUNCH: "crank"},
    )


def rider_table(gate: MultibodyModel, bb_height: float, theta0: float, n: int = 36):
    """Standing rider poses (gate model) over one crank revolution from theta0."""
    angles = theta0 + np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    target = (STANDING_HIP[0], bb_height + STANDING_HIP[1])
    qs = np.zeros((n, gate.n_q))
    q = gate.q_default.copy()
    for k, a in enumerate(angles):
        q = solve_pose(gate, np.array([a, 1.0]), q, point_targets={"hip_r": target})
        qs[k] = q
    return angles, qs


def standing_guess(gate, track, bike, s: StandingStartSettings, p_guess: dict) -> Guess:
    """Static standing pose in the pre-launch, rising cadence in the launch (minimal-
    coordinate models: their parents' guess, projected)."""
    if gate.parent is not None:
        g = standing_guess(gate.parent, track.parent, bike, s, p_guess)
        p_gate = np.array([s.guess_crank0, s.passive_scale])
        p_track = np.array([p_guess[n] for n in P_NAMES[2:]])
        for name, model, p in ((GATE, gate, p_gate), (LAUNCH, track, p_track)):
            g.phases[name].values = project_guess(model, g.phases[name].values, p)
        return g
    th0 = s.guess_crank0
    angles, qs = rider_table(gate, bike.bb_height, th0)
    # pre-launch: static standing pose at the initial crank angle
    tg = np.linspace(0.0, s.prelaunch, 21)
    qg = np.tile(qs[0], (len(tg), 1))
    zg = np.zeros_like(qg)
    pg = np.array([th0, s.passive_scale])
    taug, lamg = inverse_dynamics(gate, qg, zg, zg, None, pg)
    gv = motion_values(gate, tg, qg, zg, zg, taug, lamg)
    # launch: rising cadence, rider following the crank, bicycle rolling without slip
    tl = np.linspace(0.0, s.launch, 401)
    gear_r = bike.gear_ratio * bike.wheel_radius
    th_f = th0 + s.guess_distance / gear_r
    th, w, wd = rising_cadence(tl, th0, th_f)
    from .guess import follow_crank

    aug = np.column_stack([angles, qs])  # crank as column 0 for follow_crank
    qr, qdr, qddr = follow_crank(angles, aug, 0, th, w, wd)
    nt_ = len(tl)
    q = np.zeros((nt_, track.n_q))
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    x = gear_r * (th - th0)
    q[:, 0], qd[:, 0], qdd[:, 0] = x, gear_r * w, gear_r * wd
    q[:, 1] = p_guess["z_release"]
    r0 = bike.wheel_radius
    q[:, 3], qd[:, 3], qdd[:, 3] = x / r0, qd[:, 0] / r0, qdd[:, 0] / r0
    q[:, 4:], qd[:, 4:], qdd[:, 4:] = qr, qdr, qddr
    pt = np.array([p_guess[n] for n in P_NAMES[2:]])
    tau, lam = inverse_dynamics(track, q, qd, qdd, np.zeros((nt_, 2)), pt)
    lv = motion_values(track, tl, q, qd, qdd, tau, lam)
    lv["slip_rear"] = np.zeros(nt_)
    lv["slip_front"] = np.zeros(nt_)
    return Guess(
        phases={
            GATE: PhaseGuess(tg, gv, s.prelaunch),
            LAUNCH: PhaseGuess(tl, lv, s.launch),
        },
        p=p_guess,
    )


def summarize(result, derived) -> dict:
    """Distance at the end, initial crank angle, pre-launch hip rock and the reset."""
    g, launch = result.phase(GATE).frame, result.phase(LAUNCH).frame
    dg, dl = derived[GATE], derived[LAUNCH]
    hx = dg["hip_rel_bb_x"].to_numpy()
    k_min = int(np.argmin(hx))
    rock_back = bool(hx[k_min] < hx[0] - 0.01)
    forward = bool(hx[-1] > hx[k_min] + 0.02)
    # reset: hips move back relative to the bike while a crank passes top dead centre
    crank = launch["crank"].to_numpy()
    hxl = dl["hip_rel_bb_x"].to_numpy()
    vhx = np.gradient(hxl, launch["t"].to_numpy())
    half = np.floor(crank / np.pi)
    tdc = np.flatnonzero(np.diff(half) > 0) + 1  # a crank passes TDC (angle multiple of π)
    resets = [float(launch["t"].iloc[k]) for k in tdc if vhx[max(k - 3, 0) : k + 4].min() < -0.05]
    return {
        "distance": float(launch["x"].iloc[-1]),
        "duration": float(g["t"].iloc[-1] + result.phase(LAUNCH).duration),
        "initial_crank_angle_deg": float(np.degrees(result.parameters["crank_angle"])),
        "release_speed": float(launch["x_dot"].iloc[-1]),
        "final_speed": float(launch["x_dot"].iloc[-1]),
        "prelaunch_hip_rock_back": rock_back,
        "prelaunch_hip_forward_at_release": forward,
        "prelaunch_hip_x_start_min_end": [float(hx[0]), float(hx[k_min]), float(hx[-1])],
        "reset_times_at_tdc": resets,
        "z_release": result.parameters["z_release"],
        "thesis": {"initial_crank_angle_deg": 83.0},
    }


def run(settings: StandingStartSettings, progress=None, models=None):
    from .runner import finish, solve_continuation

    models = models or build_models(settings)
    result, built, report = solve_continuation(
        lambda tol: build(settings, models, tol),
        settings.solver,
        progress,
        settings=settings.to_dict(),
        continuation_loop_tol=settings.continuation_loop_tol,
        mesh_of=lambda n: {
            GATE: max(2, round(n * settings.mesh_gate / settings.solver.mesh)),
            LAUNCH: n,
        },
    )
    return finish(
        "standing-start", result, built, report, settings.solver, settings.to_dict(), summarize
    )
