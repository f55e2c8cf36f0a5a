"""Ergometer predictive simulation (thesis Sec. 4.3.2): maximal crank angle in 5.5 s from rest.

Fixed-hip model ("ergometer"). Decision freedom: the hip joint centre (static parameters
hip_x, hip_z within a box), the initial pose (crank angle within `initial_crank`, legs on the
pedal circle, φ within ±0.05 mm), zero initial velocities, initial torques within ±20 N m,
torques within the velocity- and angle-dependent capacity and torque rates within the
activation bound (Sec. 3.4.1).

Objective: J = -θ_c,f (scaled by OBJECTIVE_SCALE) instead of the thesis's J = 1/θ_c,f
(eq. 4.3). Both have the same maximiser (1/θ is strictly decreasing for θ > 0) but -θ is
linear, so it adds nothing to the Hessian of the Lagrangian and its gradient does not shrink
as θ grows; `Result.objective` is therefore -θ_c,f [rad] and the summary reports θ_c,f.
θ_c,f is the total crank angle, initial angle included, as in the thesis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from worker.ocp import OCP, Guess, PhaseGuess
from worker.sim import build_model
from worker.sim.multibody import MultibodyModel

from .guess import (
    angle_at_cadence,
    follow_crank,
    inverse_dynamics,
    pose_table,
    project_guess,
    rising_cadence,
)
from .phase import PhaseSpec, build_phase, names, prescale_guess_torques
from .settings import ErgometerPredictiveSettings

OBJECTIVE_SCALE = 10.0
PHASE = "ride"
# settings.model: the fixed-hip model in either formulation, or the free-hip one (synthetic
# tracking data); the first is the default
MODELS = ("ergometer-minimal", "ergometer", "ergometer-free-minimal", "ergometer-free")


def check_model(name: str, allowed: tuple[str, ...]) -> None:
    if name not in allowed:
        raise ValueError(f"model must be one of {allowed}, not {name!r}")


@dataclass
class BuiltProblem:
    """An engine OCP with what the result layer needs to interpret it."""

    kind: str
    ocp: OCP
    specs: dict[str, PhaseSpec]  # phase name -> spec (model, p_map)
    guess: Guess
    p_model: dict[str, np.ndarray]  # default model parameter vectors (for p_map numerics)
    crank_state: dict[str, str]  # phase -> name of the crank state

    def __post_init__(self) -> None:
        # generated guesses carry applied torques (inverse dynamics); the torque state of the
        # thesis's pre-scaled model is T_pre (phase.prescale_guess_torques)
        for name, pg in self.guess.phases.items():
            values = dict(pg.values)
            prescale_guess_torques(values, self.specs[name], self.p_model[name], pg.t)
            pg.values = values


def build(
    settings: ErgometerPredictiveSettings,
    model: MultibodyModel | None = None,
    loop_tol: float | None = None,
) -> BuiltProblem:
    s = settings
    check_model(s.model, MODELS)
    model = model or build_model(s.model, s.make_athlete(), s.make_bicycle())
    p_def = model.p_default.copy()
    p_names = list(model.p_names)
    p_guess = dict(zip(p_names, p_def, strict=True))
    p_guess.update(
        crank_inertia=s.crank_inertia, crank_load=s.crank_load, passive_scale=s.passive_scale
    )
    p_bounds = {n: (v, v) for n, v in p_guess.items()}
    if "hip_x" in p_names:  # fixed-hip model: the hip joint centre is free within the box
        hx, hz = (float(p_def[0]), float(p_def[1])) if s.guess_hip is None else s.guess_hip
        box = s.hip_box
        p_bounds["hip_x"] = (p_def[0] - box, p_def[0] + box)
        p_bounds["hip_z"] = (p_def[1] - box, p_def[1] + box)
        p_guess.update(hip_x=hx, hip_z=hz)
    x_names, _, _ = names(model)
    ic = x_names.index("crank")

    x0 = {f"{n}_dot": (0.0, 0.0) for n in model.q_names}
    x0.update({f"tau_{n}": (-s.initial_torque_max, s.initial_torque_max) for n in model.tau_names})
    x0["crank"] = tuple(s.initial_crank)
    spec = PhaseSpec(
        name=PHASE,
        model=model,
        duration=s.duration,
        p_map=lambda p: p,
        q_bounds={"crank": (0.0, s.crank_upper)},
        x0_bounds=x0,
        mayer=lambda x0_, xf, T, p: -xf[ic],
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
    theta_f = s.guess_final_angle
    if theta_f is None:
        theta_f = angle_at_cadence(s.guess_crank0, s.guess_final_cadence, s.duration)
    guess = ergometer_guess(model, p_num, s.duration, s.guess_crank0, theta_f)
    guess.p = p_guess
    return BuiltProblem(
        "ergometer-predictive", ocp, {PHASE: spec}, guess, {PHASE: p_num}, {PHASE: "crank"}
    )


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


def motion_values(model: MultibodyModel, t, q, qd, qdd, tau=None, lam=None) -> dict:
    """Guess time series by variable name from sampled motion (rows = samples)."""
    v = {}
    for i, n in enumerate(model.q_names):
        v[n], v[f"{n}_dot"], v[f"{n}_ddot"] = q[:, i], qd[:, i], qdd[:, i]
    if tau is not None:
        dtau = np.gradient(tau, t, axis=0)
        for i, n in enumerate(model.tau_names):
            v[f"tau_{n}"], v[f"dtau_{n}"] = tau[:, i], dtau[:, i]
    if lam is not None:
        for i, n in enumerate(model.c_names):
            v[f"lam_{n}"] = lam[:, i]
    return v


def summarize(result, derived) -> dict:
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


def run(settings: ErgometerPredictiveSettings, progress=None, model=None):
    """Solve with mesh continuation, audit, summarise -> ProblemResult."""
    from .runner import finish, solve_continuation

    model = model or build_model(settings.model, settings.make_athlete(), settings.make_bicycle())
    result, built, report = solve_continuation(
        lambda tol: build(settings, model, tol),
        settings.solver,
        progress,
        settings=settings.to_dict(),
        continuation_loop_tol=settings.continuation_loop_tol,
    )
    return finish(
        "ergometer-predictive",
        result,
        built,
        report,
        settings.solver,
        settings.to_dict(),
        summarize,
    )


__all__ = ["BuiltProblem", "build", "ergometer_guess", "run", "summarize"]
