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

from .contract import StandingStartSettings
from .guess import follow_crank, inverse_dynamics, motion_values, project_guess, rising_cadence
from .phase import PhaseSpec, build_phase, names, rate_bounds
from .runner import BuiltProblem, ProblemDefinition, check_model

SADDLE_NOSE = 0.13  # m, saddle nose ahead of the saddle reference point, assumption
HIP_EPS = 0.01  # m, smooth-max width of the hip path constraint
STANDING_HIP = (-0.02, 0.80)  # m, hip joint centre vs BB of the guess pose (out of the saddle)
OBJECTIVE_SCALE = 10.0
GATE, LAUNCH = "prelaunch", "launch"
# OCP parameters besides the launch model's own (tyre, drag, passive torques): the clamped crank
# angle (a parameter of the pre-launch model, as is passive_scale) and the release height
RELEASE_P = ("crank_angle", "z_release")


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


def ocp_parameters(gate: MultibodyModel, track: MultibodyModel) -> list[str]:
    """Names of the OCP's static parameters; every model parameter is one of them."""
    p_names = [*RELEASE_P, *track.p_names]
    missing = set(gate.p_names) - set(p_names)
    if missing:
        raise ValueError(f"pre-launch model parameters {sorted(missing)} have no OCP parameter")
    return p_names


def parameter_map(p_names: list[str], model: MultibodyModel):
    """p_map of a phase: the model's parameter vector picked by name from the OCP's."""
    idx = [p_names.index(n) for n in model.p_names]
    return lambda p: ca.vertcat(*[p[i] for i in idx])


def release_mapping(gate: MultibodyModel, track: MultibodyModel, p_names: list[str]):
    """Link mapping x0[launch] = release(xf[prelaunch], p): the rider's coordinates, rates and
    joint torques carried over by name; the bicycle as the gate held it: x = 0, z = z_release,
    pitch 0, front wheel 0, crank = crank_angle, all frame, wheel and crank rates 0, tyre
    slips 0."""
    gate_x, track_x = names(gate)[0], names(track)[0]
    lost = set(gate_x) - set(track_x)
    if lost:
        raise ValueError(f"pre-launch states {sorted(lost)} have no launch state")
    iz, ic = p_names.index("z_release"), p_names.index("crank_angle")

    def release(xf, p):
        at_gate = {"z": p[iz], "crank": p[ic]}
        return ca.vertcat(
            *[xf[gate_x.index(n)] if n in gate_x else at_gate.get(n, 0.0) for n in track_x]
        )

    return release


def build(s: StandingStartSettings, models=None, loop_tol: float | None = None) -> BuiltProblem:
    """The OCP of `s` for models = (pre-launch, launch) (default: `build_models(s)`) with loop
    band `loop_tol` (default: LOOP_TOL)."""
    bike = s.make_bicycle()
    models = models or build_models(s)
    gate, track = models
    assert gate.tau_names == track.tau_names
    p_names = ocp_parameters(gate, track)
    iz = track.q_names.index("z")
    p_guess = {
        "crank_angle": s.guess_crank0,
        "z_release": float(track.q_default[iz]),
        **{n: float(v) for n, v in zip(track.p_names, track.p_default, strict=True)},
        "cda": s.cda,
        "passive_scale": s.passive_scale,
    }
    p_bounds = {n: (v, v) for n, v in p_guess.items()}
    p_bounds["crank_angle"] = tuple(s.initial_crank)
    p_bounds["z_release"] = (track.q_lower[iz], track.q_upper[iz])
    tol = {} if loop_tol is None else {"loop_tol": loop_tol}
    ix = names(track)[0].index("x")
    gate_spec = PhaseSpec(
        name=GATE,
        model=gate,
        duration=s.prelaunch,
        p_map=parameter_map(p_names, gate),
        q_bounds=rate_bounds(s),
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
        p_map=parameter_map(p_names, track),
        q_bounds=rate_bounds(s),
        extra_path=[("hip_seat", hip_margin_fun(track, bike, s.seat_clearance), 0.0, np.inf, 0.05)],
        mayer=lambda x0, xf, T, p: -xf[ix],
        capacity_eps=s.capacity_eps,
        torque_model=s.torque_model,
        **tol,
    )
    ocp = OCP(
        [build_phase(gate_spec), build_phase(launch_spec)],
        parameters=p_names,
        p_bounds=p_bounds,
        p_guess=p_guess,
        p_scale={"crank_angle": 1.0, "z_release": 0.01, "k_z": 1e5, "c_z": 1e3},
        links=[Link(GATE, LAUNCH, release_mapping(gate, track, p_names))],
        objective_scale=OBJECTIVE_SCALE,
    )
    guess = standing_guess(gate, track, bike, s, p_guess)
    p_gate = np.array([p_guess[n] for n in gate.p_names])
    p_track = np.array([p_guess[n] for n in track.p_names])
    return BuiltProblem(
        "standing-start",
        ocp,
        {GATE: gate_spec, LAUNCH: launch_spec},
        guess,
        {GATE: p_gate, LAUNCH: p_track},
    )


def phase_mesh(settings: StandingStartSettings, n: int) -> dict[str, int]:
    """Intervals per phase when the launch has n: the pre-launch keeps its first-mesh ratio
    mesh_gate / solver.mesh."""
    return {GATE: max(2, round(n * settings.mesh_gate / settings.solver.mesh)), LAUNCH: n}


def model_parameters(model: MultibodyModel, values: dict) -> np.ndarray:
    """The model's parameter vector from values by name."""
    return np.array([values[n] for n in model.p_names])


def rider_table(gate: MultibodyModel, bb_height: float, theta0: float, n: int = 36):
    """Standing rider poses (gate model) over one crank revolution from theta0."""
    angles = theta0 + np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    target = (STANDING_HIP[0], bb_height + STANDING_HIP[1])
    qs = np.zeros((n, gate.n_q))
    q = gate.q_default.copy()
    for k, a in enumerate(angles):
        p = gate.param(crank_angle=a, passive_scale=1.0)
        q = solve_pose(gate, p, q, point_targets={"hip_r": target})
        qs[k] = q
    return angles, qs


def standing_guess(gate, track, bike, s: StandingStartSettings, p_guess: dict) -> Guess:
    """Static standing pose in the pre-launch, rising cadence in the launch (minimal-
    coordinate models: their parents' guess, projected)."""
    if gate.parent is not None:
        g = standing_guess(gate.parent, track.parent, bike, s, p_guess)
        for name, model in ((GATE, gate), (LAUNCH, track)):
            p = model_parameters(model, p_guess)
            g.phases[name].values = project_guess(model, g.phases[name].values, p)
        return g
    th0 = s.guess_crank0
    angles, qs = rider_table(gate, bike.bb_height, th0)
    # pre-launch: static standing pose at the initial crank angle
    tg = np.linspace(0.0, s.prelaunch, 21)
    qg = np.tile(qs[0], (len(tg), 1))
    zg = np.zeros_like(qg)
    pg = model_parameters(gate, p_guess)
    taug, lamg = inverse_dynamics(gate, qg, zg, zg, None, pg)
    gv = motion_values(gate, tg, qg, zg, zg, taug, lamg)
    # launch: rising cadence, rider following the crank, bicycle rolling without slip
    tl = np.linspace(0.0, s.launch, 401)
    gear_r = bike.gear_ratio * bike.wheel_radius
    th_f = th0 + s.guess_distance / gear_r
    th, w, wd = rising_cadence(tl, th0, th_f)
    aug = np.column_stack([angles, qs])  # crank as column 0 for follow_crank
    qr, qdr, qddr = follow_crank(angles, aug, 0, th, w, wd)
    nt_ = len(tl)
    col = {n: i for i, n in enumerate(track.q_names)}
    q = np.zeros((nt_, track.n_q))
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    ix, fw = col["x"], col["front_wheel"]
    x = gear_r * (th - th0)
    q[:, ix], qd[:, ix], qdd[:, ix] = x, gear_r * w, gear_r * wd
    q[:, col["z"]] = p_guess["z_release"]
    r0 = bike.wheel_radius
    q[:, fw], qd[:, fw], qdd[:, fw] = x / r0, qd[:, ix] / r0, qdd[:, ix] / r0
    rider = [col[n] for n in ("crank", *gate.q_names)]  # the columns of follow_crank's output
    q[:, rider], qd[:, rider], qdd[:, rider] = qr, qdr, qddr
    pt = model_parameters(track, p_guess)
    tau, lam = inverse_dynamics(track, q, qd, qdd, np.zeros((nt_, track.n_s)), pt)
    lv = motion_values(track, tl, q, qd, qdd, tau, lam)
    lv.update({n: np.zeros(nt_) for n in track.s_names})  # tyre slips
    return Guess(
        phases={
            GATE: PhaseGuess(tg, gv, s.prelaunch),
            LAUNCH: PhaseGuess(tl, lv, s.launch),
        },
        p=p_guess,
    )


def summarize(settings: StandingStartSettings, result, derived) -> dict:
    """Distance at the end, speeds at release and at the end, initial crank angle, pre-launch
    hip rock and the reset."""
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
        # the bicycle leaves the gate at rest (clamped until then, Sec. 5.2.1); what the
        # pre-launch gains is the forward speed of the rider + bicycle centre of mass at the
        # release (Sec. 1.2's first pre-launch goal, Fig. C.4): the launch's first point (the
        # pre-launch model's centre of mass is the rider's alone)
        "release_speed": float(dl["system_com_velocity_x"].iloc[0]),
        "final_speed": float(launch["x_dot"].iloc[-1]),
        "prelaunch_hip_rock_back": rock_back,
        "prelaunch_hip_forward_at_release": forward,
        "prelaunch_hip_x_start_min_end": [float(hx[0]), float(hx[k_min]), float(hx[-1])],
        "reset_times_at_tdc": resets,
        "z_release": result.parameters["z_release"],
        "thesis": {"initial_crank_angle_deg": 83.0},
    }


# kind, settings class, models, build, summary fields, mesh (runner.ProblemDefinition)
SECOND_START_CRANK = 0.25  # rad: the second start's initial crank angle against the guess


def second_start(s: StandingStartSettings) -> StandingStartSettings:
    other = StandingStartSettings.from_dict(s.to_dict())
    other.guess_crank0 = s.guess_crank0 + SECOND_START_CRANK
    return other


PROBLEM = ProblemDefinition(
    "standing-start",
    StandingStartSettings,
    build_models,
    build,
    summarize,
    phase_mesh,
    second_start=second_start,
)
