"""Ergometer predictive simulation (thesis Sec. 4.3.2): maximal crank angle in 5.5 s from rest.

Fixed-hip model ("ergometer"). Decision freedom: the hip joint centre (static parameters
hip_x, hip_z within a box), the initial pose (crank angle within `initial_crank`, legs on the
pedal circle, φ within ±0.05 mm), zero initial velocities, initial torques within ±20 N m,
torques within the velocity- and angle-dependent capacity and torque rates within the
activation bound (Sec. 3.4.1).

Objective: J = -θ_c,f (scaled by OBJECTIVE_SCALE) instead of the thesis's J = 1/θ_c,f
(eq. 4.3). Both have the same maximiser (1/θ is strictly decreasing for θ > 0) but -θ is
linear, so it adds nothing to the Hessian of the Lagrangian and its gradient does not shrink
as θ grows; `Solution.objective` is therefore -θ_c,f [rad] and the summary reports θ_c,f.
θ_c,f is the total crank angle, initial angle included, as in the thesis.
"""

from __future__ import annotations

from typing import get_args

import numpy as np

from worker.ocp import OCP, Guess, PhaseGuess
from worker.sim.multibody import MultibodyModel

from .contract import ErgometerPredictiveSettings
from .guess import (
    angle_at_cadence,
    follow_crank,
    inverse_dynamics,
    motion_values,
    pose_table,
    project_guess,
    rising_cadence,
)
from .phase import PhaseSpec, build_phase, names, rate_bounds
from .runner import BuiltProblem, ProblemDefinition, check_model, settings_model

OBJECTIVE_SCALE = 10.0
PHASE = "ride"
# settings.model: the fixed-hip model in either formulation, or the free-hip one (synthetic
# tracking data); the first is the default
MODELS = get_args(ErgometerPredictiveSettings.model_fields["model"].annotation)


def build(
    s: ErgometerPredictiveSettings, model=None, loop_tol: float | None = None
) -> BuiltProblem:
    """The OCP of `s` for `model` (default: the settings' own) with loop band `loop_tol`
    (default: s.loop_tol)."""
    check_model(s.model, MODELS)
    model = model or settings_model(s)
    p_names = list(model.p_names)
    default = dict(zip(p_names, model.p_default, strict=True))
    p_guess = dict(default)
    p_guess.update(
        crank_inertia=s.crank_inertia, crank_load=s.crank_load, passive_scale=s.passive_scale
    )
    p_bounds = {n: (v, v) for n, v in p_guess.items()}
    if "hip_x" in p_names:  # fixed-hip model: the hip joint centre is free within the box
        hip = (default["hip_x"], default["hip_z"])
        box = s.hip_box
        p_bounds["hip_x"] = (hip[0] - box, hip[0] + box)
        p_bounds["hip_z"] = (hip[1] - box, hip[1] + box)
    theta_f = s.guess_final_angle
    if theta_f is None:
        theta_f = angle_at_cadence(s.guess_crank0, s.guess_final_cadence, s.duration)
    guess = _guess_with_reachable_hip(model, s, p_guess, default, theta_f)
    x_names, _, _ = names(model)
    ic = x_names.index("crank")

    start = {f"{n}_dot": (0.0, 0.0) for n in model.q_names}
    start.update(
        {f"tau_{n}": (-s.initial_torque_max, s.initial_torque_max) for n in model.tau_names}
    )
    start["crank"] = tuple(s.initial_crank)
    spec = PhaseSpec(
        name=PHASE,
        model=model,
        duration=s.duration,
        p_map=lambda p: p,
        q_bounds={"crank": (0.0, s.crank_upper), **rate_bounds(s)},
        x0_bounds=start,
        mayer=lambda _x0, xf, T, p: -xf[ic],
        capacity_eps=s.capacity_eps,
        loop_tol=s.loop_tol if loop_tol is None else loop_tol,
        baumgarte=s.baumgarte,
        torque_model=s.torque_model,
    )
    ocp = OCP(
        [build_phase(spec)],
        parameters=p_names,
        p_bounds=p_bounds,
        p_guess=p_guess,
        p_scale={"hip_x": 0.3, "hip_z": 1.0} if "hip_x" in p_names else None,
        objective_scale=OBJECTIVE_SCALE,
    )
    p_num = np.array([p_guess[n] for n in p_names])
    return BuiltProblem("ergometer-predictive", ocp, {PHASE: spec}, guess, {PHASE: p_num})


def _guess_with_reachable_hip(
    model: MultibodyModel,
    s: ErgometerPredictiveSettings,
    p_guess: dict,
    default: dict,
    theta_f: float,
) -> Guess:
    """The rising-cadence guess with the hip at default + guess_hip_offset; where the legs
    cannot reach the pedals from there (the pose projection fails), the offset is halved
    towards the default hip, which the model's own pose reaches. Sets p_guess's hip."""
    dx, dz = s.guess_hip_offset or (0.0, 0.0)
    shrinks = (1.0, 0.5, 0.25, 0.0) if (dx, dz) != (0.0, 0.0) else (0.0,)
    for shrink in shrinks:
        if "hip_x" in p_guess:
            hip = {"hip_x": default["hip_x"] + shrink * dx, "hip_z": default["hip_z"] + shrink * dz}
            p_guess.update(hip)
        p_num = np.array([p_guess[n] for n in model.p_names])
        try:
            guess = ergometer_guess(model, p_num, s.duration, s.guess_crank0, theta_f)
        except RuntimeError:
            if shrink == shrinks[-1]:
                raise
            continue
        guess.p = p_guess
        return guess
    raise AssertionError("the default hip is always tried last")


def ergometer_guess(
    model: MultibodyModel,
    p: np.ndarray,
    duration: float,
    theta0: float,
    theta_f: float,
    n_t: int = 401,
) -> Guess:
    """Rising-cadence guess (see `worker.problems.guess`) for the fixed-hip ergometer (a
    minimal-coordinate model gets its parent's guess, projected)."""
    if model.parent is not None:
        g = ergometer_guess(model.parent, p, duration, theta0, theta_f, n_t)
        pg = g.phases[PHASE]
        pg.values = project_guess(model, pg.values, p)
        return g
    seed = model.q_default.copy()
    if model.name == "ergometer":
        angles, qs = pose_table(model, p, "crank", theta0, seed, hold=["ankle_r", "ankle_l"])
    else:  # free hip: hold the hip joint centre at its default position
        hip = np.asarray(model.points(q=seed, p=p)["hip_r"]).ravel()
        angles, qs = pose_table(
            model, p, "crank", theta0, seed, hold=[], n=36, hip_target=(hip[0], hip[1])
        )
    t = np.linspace(0.0, duration, n_t)
    th, w, wd = rising_cadence(t, theta0, theta_f)
    q, qd, qdd = follow_crank(angles, qs, model.q_names.index("crank"), th, w, wd)
    tau, lam = inverse_dynamics(model, q, qd, qdd, None, p)
    return Guess(
        phases={PHASE: PhaseGuess(t, motion_values(model, t, q, qd, qdd, tau, lam), duration)}
    )


def summarize(settings: ErgometerPredictiveSettings, result, derived) -> dict:
    """Thesis comparisons (Sec. 4.3.3): final and initial crank angle, first-stroke peak
    crank torque (largest crank torque during the first half revolution from the start)."""
    fr = result.phase(PHASE).frame
    d = derived[PHASE]
    crank = fr["crank"].to_numpy()
    first = crank - crank[0] <= np.pi
    return {
        "final_crank_angle": float(crank[-1]),
        "initial_crank_angle_deg": float(np.degrees(crank[0])),
        "first_stroke_peak_crank_torque": float(d["crank_torque"].to_numpy()[first].max()),
        "peak_crank_torque": float(d["crank_torque"].max()),
        "final_cadence_rpm": float(fr["crank_dot"].iloc[-1] * 60 / (2 * np.pi)),
        "hip_position": (
            [result.parameters["hip_x"], result.parameters["hip_z"]]
            if "hip_x" in result.parameters
            else None
        ),
        "thesis": {"final_crank_angle": 79.4, "initial_crank_angle_deg": 46.2},
    }


# kind, settings class, models, build, summary fields (runner.ProblemDefinition)
# the second start (solver.second_start): initial crank angle and forward hip shift of its
# guess against the settings' (half the spreads of worker/problems/multistart.py)
SECOND_START_CRANK = 0.25  # rad
SECOND_START_HIP = 0.015  # m


def second_start(s: ErgometerPredictiveSettings) -> ErgometerPredictiveSettings:
    other = ErgometerPredictiveSettings.from_dict(s.to_dict())
    other.guess_crank0 = s.guess_crank0 + SECOND_START_CRANK
    hx, hz = s.guess_hip_offset or (0.0, 0.0)
    other.guess_hip_offset = (float(np.clip(hx + SECOND_START_HIP, -s.hip_box, s.hip_box)), hz)
    return other


PROBLEM = ProblemDefinition(
    "ergometer-predictive",
    ErgometerPredictiveSettings,
    settings_model,
    build,
    summarize,
    second_start=second_start,
)

__all__ = ["MODELS", "PROBLEM", "build", "ergometer_guess", "summarize"]
