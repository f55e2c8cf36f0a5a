"""Ergometer data tracking (thesis Sec. 4.2.2, eq. 4.2) with the free-hip model.

    J = (1/T) ∫ [ W_θ (θ_C - θ_C,exp)²/σ²_θ + W_T (T_C - T_C,exp)²/σ²_T
                  + Σ_{hip,knee,ankle (right)} W_q (q_i - q_i,exp)²/σ²_q,i + W_M Σ_9 M_i² ] dt

σ² are the variances of the measured signals (thesis), except where `settings.sigma` gives a
standard deviation: by default the crank angle uses σ = 0.1 rad, because the variance of a
monotonically rising crank angle is its trend (~500 rad² over 5.5 s), which makes an offset of
the whole crank trajectory nearly free (the fit then shifts the crank and the leg angles and
trades the inertia against them; ocp README, "Findings"). W are the weights,
M_i the nine active joint torques; the time average (1/T) only rescales J. The effective
crank inertia is a free static parameter (Sec. 4.2.1) with `inertia_from="fit"`; by default
it is taken from the crank's momentum balance of the measured torque and crank angle when
the trial determines it (`inertia_evidence`) and held: a free inertia is traded against the
rider model's torque, 9 % low on a sprint of a faster rider (bench/bench_independent_fit.py).
With `fit_load` the ergometer's brake (constant + viscous) is fitted too, with `fit_grip`
the bars. The crank torque T_C is the model's
derived crank torque (pedal forces about the bottom bracket, from the loop-closure
multipliers). Knee and ankle angles are in the Table 3.2 convention. The hip angle is the
Table 3.2 hip flexion (thigh relative to the trunk) with `hip_reference="trunk"`, or the
thigh angle from the downward vertical (the model's `thigh_angle_r`) with
`hip_reference="vertical"`: Sec. 4.1's measured hip angle and StartLab's measured
`right_hip`. The model's trunk leans ~50° forward, so the two differ by that much and
cannot be mixed. Bounds of the right-leg joint angles: measured range ± joint_margin
(0.25 rad, Sec. 4.2.2), intersected with Table A.1 (for a hip angle from the vertical the
hip coordinate keeps Table A.1's bounds). The initial state is free (the trial does not
start at rest necessarily).
"""

from __future__ import annotations

import dataclasses
from typing import get_args

import casadi as ca
import numpy as np

from worker.ocp import OCP, Guess, PhaseGuess
from worker.sim.bicycle import HANDLEBAR_RANGE
from worker.sim.multibody import MultibodyModel

from .audit import derived_frame
from .contract import ErgometerTrackingSettings, TrialData
from .contract.problems import SIGNALS
from .guess import follow_crank, inverse_dynamics, motion_values, pose_table, project_guess
from .phase import PhaseSpec, applied_torque, build_phase, rate_bounds
from .points import FPS, frame_times, measured_frame
from .runner import BuiltProblem, ProblemDefinition, check_model, settings_model

PHASE = "ride"
OBJECTIVE_SCALE = 1.0
HIP_REFERENCES = get_args(ErgometerTrackingSettings.model_fields["hip_reference"].annotation)
MODELS = get_args(ErgometerTrackingSettings.model_fields["model"].annotation)
# simulated output tracked per signal besides the crank angle, by hip_reference
TRACKED = {
    "trunk": ("crank_torque", "joint_angle_hip_r", "joint_angle_knee_r", "joint_angle_ankle_r"),
    "vertical": ("crank_torque", "thigh_angle_r", "joint_angle_knee_r", "joint_angle_ankle_r"),
}


def trial_arrays(trial: dict | TrialData) -> tuple[np.ndarray, np.ndarray]:
    """(t, values[n_t, 5]) in SIGNALS order from a trial; t starts at 0."""
    if isinstance(trial, TrialData):
        trial = trial.series()
    missing = [k for k in ("t", *SIGNALS) if k not in trial]
    if missing:
        raise ValueError(f"trial is missing columns {missing} (need t, {', '.join(SIGNALS)})")
    t = np.asarray(trial["t"], float)
    vals = np.column_stack([np.asarray(trial[k], float) for k in SIGNALS])
    if len(t) < 3 or np.any(np.diff(t) <= 0) or not np.all(np.isfinite(vals)):
        raise ValueError("trial time must increase and values must be finite")
    return t - t[0], vals


def fitted_window(s: ErgometerTrackingSettings) -> tuple[np.ndarray, np.ndarray, float]:
    """(t, values, T): the trial's samples the fit covers (through the first at or after T)
    and its duration T: `revolutions` whole crank revolutions from the start, else
    `duration`, else the whole trial."""
    t, vals = trial_arrays(s.trial)
    if s.revolutions is not None:
        crank = vals[:, 0]
        end = int(np.argmax(crank >= crank[0] + 2 * np.pi * s.revolutions))
        a, b = crank[end - 1], crank[end]
        T = float(
            t[end - 1]
            + (t[end] - t[end - 1]) * (crank[0] + 2 * np.pi * s.revolutions - a) / (b - a)
        )
    else:
        T = float(t[-1]) if s.duration is None else float(s.duration)
    n = min(int(np.searchsorted(t, T - 1e-12)) + 1, len(t))
    return t[:n], vals[:n], T


def build(s: ErgometerTrackingSettings, model=None, loop_tol: float | None = None) -> BuiltProblem:
    """The OCP of `s` for `model` (default: the settings' own) with loop band `loop_tol`
    (default: LOOP_TOL)."""
    if s.trial is None:
        raise ValueError("ergometer-tracking needs a trial")
    check_model(s.model, MODELS)
    model = model or settings_model(s)
    if s.hip_reference not in HIP_REFERENCES:
        raise ValueError(f"hip_reference must be one of {HIP_REFERENCES}, not {s.hip_reference!r}")
    from_vertical = s.hip_reference == "vertical"
    if from_vertical and "thigh_angle_r" not in model.derived.name_out():
        raise ValueError(f"model {model.name} has no thigh angle for hip_reference='vertical'")
    t, vals, T = fitted_window(s)
    var = vals.var(axis=0)
    for k, sd in (s.sigma or {}).items():
        var[SIGNALS.index(k)] = float(sd) ** 2
    var = np.where(var > 0, var, 1.0)
    w = np.array([s.weights.get(k, 0.0) for k in SIGNALS], float)
    jt = [model.tau_names.index(n) for n in ("hip_r", "knee_r", "ankle_r")]
    ic = model.q_names.index("crank")
    nq, nt, n_model = model.n_q, model.n_tau, len(model.p_names)
    # The objective's weights (w_k / (var_k T) per signal, torque_weight / T) are fixed OCP
    # parameters after the model's: trial and settings values stay out of the compiled code,
    # so a new trial reuses it (worker/sim/constants.py).
    weights = {f"weight_{k}": float(w[i] / (var[i] * T)) for i, k in enumerate(SIGNALS)}
    weights["weight_torque"] = float(s.torque_weight / T)

    def model_p(p):
        return p[:n_model]

    def lagrange(x, u, z, p, d):
        q, qd, tau = x[:nq], x[nq : 2 * nq], x[2 * nq : 2 * nq + nt]
        qdd, lam = z[:nq], z[nq:]
        pm = model_p(p)
        t_s = applied_torque(spec, q, qd, tau, pm)  # `spec` (below) exists when this is called
        out = model.derived(q=q, qd=qd, qdd=qdd, tau=t_s, lam=lam, s=ca.SX(0, 1), p=pm)
        th = out["joint_angle"]
        hip = out["thigh_angle_r"] if from_vertical else th[jt[0]]
        sim = ca.vertcat(q[ic], out["crank_torque"], hip, th[jt[1]], th[jt[2]])
        c = p[n_model:]
        return ca.dot(c[: len(SIGNALS)], (sim - d) ** 2) + c[len(SIGNALS)] * ca.sumsqr(tau)

    qb = {"crank": (0.0, s.crank_upper), **rate_bounds(s)}
    for k, name in zip(("hip", "knee", "ankle"), ("hip_r", "knee_r", "ankle_r"), strict=True):
        if k == "hip" and from_vertical:
            continue  # the data bound the thigh angle, not the hip coordinate (vs the trunk)
        col = vals[:, SIGNALS.index(k)]
        # joint angle = the parent coordinate of that name (Table 3.2 convention): a state
        # of the joint-coordinate model, a limit row of the minimal-coordinate one
        q_lo, q_hi = coordinate_bounds(model, name)
        qb[name] = (max(q_lo, col.min() - s.joint_margin), min(q_hi, col.max() + s.joint_margin))
    spec = PhaseSpec(
        name=PHASE,
        model=model,
        duration=T,
        p_map=model_p,
        q_bounds=qb,
        lagrange=lagrange,
        data_names=[f"{k}_exp" for k in SIGNALS],
        data=(t, vals),
        capacity_eps=s.capacity_eps,
        torque_model=s.torque_model,
        **({} if loop_tol is None else {"loop_tol": loop_tol}),
    )
    p_def = model.p_default
    p_names = [*model.p_names, *weights]
    p_guess = {**dict(zip(model.p_names, p_def, strict=True)), **weights}
    p_bounds = {n: (v, v) for n, v in p_guess.items()}
    _, measured_inertia = inertia_choice(s, t, vals)
    if measured_inertia is None:
        p_bounds["crank_inertia"] = tuple(s.inertia_bounds)
        p_guess["crank_inertia"] = s.inertia_guess
    else:  # the ergometer's own measurements tell it: the rider model does not move it
        p_bounds["crank_inertia"] = (measured_inertia, measured_inertia)
        p_guess["crank_inertia"] = measured_inertia
    p_scale = {"crank_inertia": 10.0}
    if s.fit_grip:
        for name, bounds in zip(("bar_x", "bar_z"), HANDLEBAR_RANGE, strict=True):
            p_bounds[name] = bounds
            p_scale[name] = 0.1
    if s.fit_load:
        # guess: the brake holds the mean measured torque (steady pedalling), no viscous part
        mean_torque = float(np.mean(vals[:, SIGNALS.index("crank_torque")]))
        for (name, bounds, scale), g in zip(fitted_load(s), (mean_torque, 0.0), strict=True):
            p_bounds[name] = bounds
            p_guess[name] = float(np.clip(g, *bounds))
            p_scale[name] = scale
    ocp = OCP(
        [build_phase(spec)],
        parameters=p_names,
        p_bounds=p_bounds,
        p_guess=p_guess,
        p_scale=p_scale,
        objective_scale=OBJECTIVE_SCALE,
    )
    p_num = np.array([p_guess[n] for n in model.p_names])
    guess = tracking_guess(model, p_num, t, vals, T)
    guess.p = p_guess
    return BuiltProblem("ergometer-tracking", ocp, {PHASE: spec}, guess, {PHASE: p_num})


def fitted_load(s: ErgometerTrackingSettings) -> list[tuple[str, tuple[float, float], float]]:
    """(model parameter, bounds, scale) of the ergometer brake a `fit_load` fit frees."""
    return [
        ("crank_load", tuple(s.load_constant_bounds), 10.0),
        ("crank_viscous", tuple(s.load_viscous_bounds), 1.0),
    ]


def coordinate_bounds(model: MultibodyModel, name: str) -> tuple[float, float]:
    """Table A.1 bounds of a joint coordinate of the model or of its parent (limit rows of a
    minimal-coordinate model, worker.sim.reduced)."""
    if name in model.q_names:
        i = model.q_names.index(name)
        return float(model.q_lower[i]), float(model.q_upper[i])
    i = model.limit_names.index(name)
    return float(model.limit_lower[i]), float(model.limit_upper[i])


def tracking_guess(model, p, t, vals, T) -> Guess:
    """The measured crank angle drives the limbs through a pose table of the free-hip model
    (hip joint centre held at its default position); torques by inverse dynamics. A
    minimal-coordinate model gets its parent's guess, projected."""
    if model.parent is not None:
        g = tracking_guess(model.parent, p, t, vals, T)
        g.phases[PHASE].values = project_guess(model, g.phases[PHASE].values, p)
        return g
    th_m = vals[:, 0]
    theta0 = float(th_m[0])
    seed = model.q_default.copy()
    hip = np.asarray(model.points(q=seed, p=p)["hip_r"]).ravel()
    angles, qs = pose_table(
        model, p, "crank", theta0, seed, hold=[], n=36, hip_target=(float(hip[0]), float(hip[1]))
    )
    tg = np.linspace(0.0, T, 301)
    th = np.interp(tg, t, th_m)
    w = np.gradient(th, tg)
    wd = np.gradient(w, tg)
    q, qd, qdd = follow_crank(angles, qs, model.q_names.index("crank"), th, w, wd)
    tau, lam = inverse_dynamics(model, q, qd, qdd, None, p)
    return Guess(phases={PHASE: PhaseGuess(tg, motion_values(model, tg, q, qd, qdd, tau, lam), T)})


def pearson_r(a: np.ndarray, b: np.ndarray) -> float:
    """Thesis eq. 4.1 (Pearson correlation coefficient)."""
    a, b = np.asarray(a, float) - np.mean(a), np.asarray(b, float) - np.mean(b)
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 0 else float("nan")


# coach units of the tracked signals: name, factor from SI
UNITS = {"crank": ("deg", np.degrees(1.0)), "crank_torque": ("N·m", 1.0)}
JOINT_UNIT = ("deg", np.degrees(1.0))


def summarize(settings: ErgometerTrackingSettings, result, derived) -> dict:
    """Fitted parameters (crank inertia, and the brake with `fit_load`) with their bounds, the
    correlation (eq. 4.1) and RMS error of every signal with the trial, the joint torques
    the fit needed, and whether the trial itself can tell the inertia (`inertia_evidence`)."""
    t_trial, vals, _ = fitted_window(settings)
    evidence, measured_inertia = inertia_choice(settings, t_trial, vals)
    hip_reference = settings.hip_reference
    fr, d = result.phase(PHASE).frame, derived[PHASE]
    tt = fr["t"].to_numpy()
    sim = {"crank": fr["crank"].to_numpy()}
    for k, col in zip(SIGNALS[1:], TRACKED[hip_reference], strict=True):
        sim[k] = d[col].to_numpy()
    r, rms = {}, {}
    for i, k in enumerate(SIGNALS):
        measured = np.interp(tt, t_trial, vals[:, i])
        r[k] = pearson_r(sim[k], measured)
        unit, factor = UNITS.get(k, JOINT_UNIT)
        rms[k] = {"value": rms_error(sim[k], measured, tt) * factor, "unit": unit}
    fitted = (
        {}
        if measured_inertia is not None
        else {"crank_inertia": (tuple(settings.inertia_bounds), "kg·m²")}
    )
    if settings.fit_grip:
        fitted.update(
            {n: (b, "m") for n, b in zip(("bar_x", "bar_z"), HANDLEBAR_RANGE, strict=True)}
        )
    if settings.fit_load:
        units = {"crank_load": "N·m", "crank_viscous": "N·m·s/rad"}
        fitted.update({n: (b, units[n]) for n, b, _ in fitted_load(settings)})
    return {
        "crank_inertia": result.parameters["crank_inertia"],
        "fitted": {n: fitted_parameter(result.parameters[n], *v) for n, v in fitted.items()},
        "R": r,
        "R_min_tracked": float(min(r.values())),
        "rms": rms,
        "joint_torques": joint_torques(fr, tt),
        "rider_torque": rider_torque(sim["crank_torque"], vals, t_trial, tt),
        **(
            {"load": brake_summary(result.parameters, t_trial, vals, fr)}
            if settings.fit_load
            else {}
        ),
        "torque_source": settings.trial.torque_source,
        "inertia_evidence": evidence,
        "inertia_source": "fit" if measured_inertia is None else "momentum balance",
        "hip_reference": hip_reference,
        "thesis": {"crank_inertia": 33.5, "R_tracked_min": 0.995},
    }


def rms_error(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> float:
    """Time-weighted RMS of a − b over the samples t (trapezoidal: the collocation points
    are not evenly spaced)."""
    e2 = (np.asarray(a, float) - np.asarray(b, float)) ** 2
    return float(np.sqrt(np.trapezoid(e2, t) / (t[-1] - t[0])))


def rider_torque(fit: np.ndarray, vals: np.ndarray, t: np.ndarray, tt: np.ndarray) -> dict:
    """Mean crank torque of the fit's rider model against the measured (N·m) over the fit: a
    rider model weaker or slower than the rider (activation time, hip position) gives less,
    and a fitted inertia shrinks with it (bench/bench_independent_fit.py)."""
    measured = np.interp(tt, t, vals[:, SIGNALS.index("crank_torque")])
    fit_mean = float(np.trapezoid(fit, tt) / (tt[-1] - tt[0]))
    measured_mean = float(np.trapezoid(measured, tt) / (tt[-1] - tt[0]))
    ratio = fit_mean / measured_mean if measured_mean else None
    return {"fit_mean": fit_mean, "measured_mean": measured_mean, "ratio": ratio, "unit": "N·m"}


def fitted_parameter(value: float, bounds: tuple[float, float], unit: str) -> dict:
    """A fitted parameter with its bounds; at_bound when it ends within 0.1 % of the range of
    either bound (the fit wanted more than the bounds allow)."""
    lo, hi = bounds
    tol = 1e-3 * (hi - lo)
    at = "lower" if value <= lo + tol else "upper" if value >= hi - tol else None
    return {"value": float(value), "bounds": [lo, hi], "unit": unit, "at_bound": at}


def joint_torques(frame, t: np.ndarray) -> dict[str, dict]:
    """RMS and peak |τ| (N·m) of each active joint torque of the fit."""
    out = {}
    for col in (c for c in frame.columns if c.startswith("tau_")):
        v = frame[col].to_numpy()
        out[col.removeprefix("tau_")] = {
            "rms": rms_error(v, 0.0, t),
            "peak": float(np.abs(v).max()),
            "unit": "N·m",
        }
    return out


# a cadence steadier than this (coefficient of variation over the window) cannot tell the
# constant part of the brake from its viscous part
STEADY_CADENCE_CV = 0.1


def brake_summary(parameters: dict, t: np.ndarray, vals: np.ndarray, frame=None) -> dict:
    """The fitted brake at the trial's mean cadence against the measured mean crank torque
    (steady pedalling: the brake takes what the pedals give, less the fit's inertial share
    I·(ω(T) − ω(0))/T, `inertial_share`). At a steady cadence only that sum is determined,
    not its split into constant and viscous parts."""
    w = np.gradient(vals[:, 0], t)
    mean_w = float(np.mean(w))
    at_mean = parameters["crank_load"] + parameters["crank_viscous"] * mean_w
    cv = float(np.std(w) / abs(mean_w)) if mean_w else float("inf")
    out = {
        "at_mean_cadence": float(at_mean),
        "measured_mean_torque": float(np.mean(vals[:, SIGNALS.index("crank_torque")])),
        "mean_cadence_rpm": mean_w * 60.0 / (2 * np.pi),
        "unit": "N·m",
        "split_determined": cv >= STEADY_CADENCE_CV,
    }
    if frame is not None:
        tt, wf = frame["t"].to_numpy(), frame["crank_dot"].to_numpy()
        out["inertial_share"] = float(parameters["crank_inertia"] * (wf[-1] - wf[0]) / tt[-1])
    if cv < STEADY_CADENCE_CV:
        out["reason"] = (
            f"the cadence varies by {100 * cv:.0f} % over the window: the constant and the "
            "viscous part of the brake are not separable, only their sum at the mean cadence"
        )
    return out


# Savitzky–Golay window for the measured cadence (s): smooths a crank angle sampled at
# ~100 Hz with its noise (a 0.09-s window left the estimate below half its truth on a noisy
# sprint, bench/bench_independent_fit.py), keeps a half-revolution ripple up to ~6 Hz
ACCEL_WINDOW_S = 0.15
# below this share of the brake-only misfit removed by the inertia term, the trial does not
# tell the inertia
INERTIA_EVIDENCE_SHARE = 0.9


def inertia_choice(
    s: ErgometerTrackingSettings, t: np.ndarray, vals: np.ndarray
) -> tuple[dict, float | None]:
    """The trial's inertia evidence (with the brake when the fit frees one) and the inertia
    the fit holds: the momentum balance's when `inertia_from` is "momentum", the trial
    determines it and it lies within inertia_bounds; else None (a free parameter)."""
    evidence = inertia_evidence(t, vals, brake=s.fit_load)
    lo, hi = s.inertia_bounds
    inertia = evidence.get("inertia")
    held = s.inertia_from == "momentum" and evidence.get("determined") and lo <= inertia <= hi
    return evidence, (float(inertia) if held else None)


def inertia_evidence(t: np.ndarray, vals: np.ndarray, brake: bool = True) -> dict:
    """Does the trial itself determine the crank inertia? The crank's momentum balance,
    ∫₀ᵗ T dt = I·ω(t) − I·ω(0) + c0·t + c1·(θ(t) − θ(0)) (the fit's crank equation, eq. of
    `worker.sim.ergometer` integrated: only ω is differentiated from the measured angle, θ
    enters as measured; without `brake`, the flywheel alone: c0 = c1 = 0), fitted by least
    squares to the measured torque and crank angle: the
    inertia it implies and `share`, the part of the brake-only misfit that the inertia term
    removes. A low share (the cadence does not follow the torque: a speed-controlled,
    isokinetic ergometer, or an angle too coarse to differentiate) means no fit can recover
    the inertia from this trial: the fitted inertia is set by the bounds, the guess and the
    other signals, not measured."""
    from scipy.signal import savgol_filter

    dt = float(np.median(np.diff(t)))
    n = max(5, int(round(ACCEL_WINDOW_S / dt)) | 1)
    if len(t) < 2 * n:
        return {"share": None, "inertia": None, "reason": "trial too short to differentiate"}
    grid = np.arange(t[0], t[-1], dt)
    crank = np.interp(grid, t, vals[:, 0])
    torque = np.interp(grid, t, vals[:, SIGNALS.index("crank_torque")])
    w = savgol_filter(crank, n, 3, deriv=1, delta=dt)
    impulse = np.concatenate([[0.0], np.cumsum(0.5 * (torque[1:] + torque[:-1]) * dt)])
    # columns: inertia, I·ω(0) (an unknown: the filter's derivative is least accurate at the
    # trial's edge: ω(0) from it moved the inertia by up to 4.5 % on the noisy sprints of
    # tests/problems/test_tracking_window.py, within 0.6 % with it free), then the brake's
    # constant and viscous parts (with a brake)
    ones = np.ones_like(grid)
    A = np.column_stack([w, ones, grid - grid[0], crank - crank[0]][: 4 if brake else 2])
    x, *_ = np.linalg.lstsq(A, impulse, rcond=None)
    misfit = float(np.sum((A @ x - impulse) ** 2))
    brake_only, *_ = np.linalg.lstsq(A[:, 1:], impulse, rcond=None)
    without = float(np.sum((A[:, 1:] @ brake_only - impulse) ** 2))
    share = 1.0 - misfit / without if without > 0 else 0.0
    out = {
        "inertia": float(x[0]),
        "unit": "kg·m²",
        "share": share,
        "determined": share >= INERTIA_EVIDENCE_SHARE,
    }
    if not out["determined"]:
        out["reason"] = (
            f"the crank's cadence does not follow the measured torque (the inertia term "
            f"explains {100 * share:.0f} % of the crank's momentum balance beyond the brake): "
            "the inertia is not measurable from this trial (a speed-controlled ergometer, or "
            "a crank angle too coarse to differentiate)"
        )
    return out


def synthetic_trial(
    predictive_result,
    hip_offset: float,
    noise: dict | None = None,
    rate: float = 100.0,
    seed: int = 0,
) -> dict:
    """A "measured" trial from a predictive ProblemResult (fixed-hip model): crank angle,
    crank torque and right-leg joint angles sampled at `rate` Hz with Gaussian noise
    (std per signal in `noise`; defaults: crank 0.005 rad, torque 5 N m, joints 1°).
    hip_offset converts the fixed-hip thigh angle (from the vertical) to the Table 3.2 hip
    angle (thigh vs trunk, the trunk leaning hip_offset forward)."""
    noise = noise or {
        "crank": 0.005,
        "crank_torque": 5.0,
        "hip": np.radians(1.0),
        "knee": np.radians(1.0),
        "ankle": np.radians(1.0),
    }
    pr = predictive_result
    fr, d = pr.result.phase().frame, pr.derived[next(iter(pr.derived))]
    t0 = fr["t"].to_numpy()
    T = float(t0[-1])
    t = np.arange(0.0, T + 1e-9, 1.0 / rate)
    src = {
        "crank": fr["crank"].to_numpy(),
        "crank_torque": d["crank_torque"].to_numpy(),
        "hip": d["joint_angle_hip_r"].to_numpy() + hip_offset,
        "knee": d["joint_angle_knee_r"].to_numpy(),
        "ankle": d["joint_angle_ankle_r"].to_numpy(),
    }
    rng = np.random.default_rng(seed)
    out = {"t": t.tolist()}
    for k in SIGNALS:
        v = np.interp(t, t0, src[k]) + rng.normal(0.0, noise.get(k, 0.0), len(t))
        out[k] = v.tolist()
    return out


# kind, settings class, models, build, summary fields (runner.ProblemDefinition)
def ghost(settings: ErgometerTrackingSettings, solution, built: BuiltProblem):
    """The model posed at the trial's measured crank angle and right-leg joint angles (the
    left leg as simulated at the same time), at the viewer's frame rate over the fitted
    window. A minimal-coordinate model is posed through its joint-coordinate parent (same
    points and parameters), whose coordinates are the joint angles (Table 3.2)."""
    spec = built.specs[PHASE]
    T = solution.phases[PHASE].duration
    t = frame_times(0.0, T, FPS)
    W, _ = solution.sample(PHASE, t / T)
    p = np.array(list(solution.parameters.values()), float)
    d = derived_frame(spec, W, p, t)
    joints = dataclasses.replace(spec, model=spec.model.parent or spec.model)
    m = joints.model
    q = np.vstack([d[f"joint_angle_{n}"].to_numpy() for n in m.q_names if n != "crank"])
    crank = W[spec.model.q_names.index("crank")]
    q = np.insert(q, m.q_names.index("crank"), crank, axis=0)
    t_trial, vals, _ = fitted_window(settings)
    measured = {k: np.interp(t, t_trial, vals[:, i]) for i, k in enumerate(SIGNALS)}
    for k, name in (("crank", "crank"), ("hip", "hip_r"), ("knee", "knee_r"), ("ankle", "ankle_r")):
        q[m.q_names.index(name)] = measured[k]
    if settings.hip_reference == "vertical":  # measured: thigh vs vertical; q: hip vs trunk
        i = m.q_names.index("hip_r")
        q[i] += (d["joint_angle_hip_r"] - d["thigh_angle_r"]).to_numpy()
    return measured_frame(joints, q, t, p, settings.make_bicycle())


PROBLEM = ProblemDefinition(
    "ergometer-tracking", ErgometerTrackingSettings, settings_model, build, summarize, ghost=ghost
)
