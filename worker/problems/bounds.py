"""The bounds a solved thesis problem rides (summary["bounds_active"], issue 17 item 6).

Per phase, every bound of the OCP the problem built is checked at the collocation points with
the engine's rule (worker/ocp/bounds.py: on the bound within 1e-3 of its range, a stretch of
>= 3 points and >= 2 % of the phase's duration):
* state and control bounds (Table A.1 angles and rates, e.g. the crank rate's 20 rad/s; the
  torque-rate bound of the activation dynamics, Sec. 3.4.1; the prescaled model's T_pre
  within the isometric maxima);
* path rows: a minimal-coordinate model's joint angles and rates (Table A.1, worker/sim/
  reduced.py), problem constraints (the standing start's seat clearance) and the torque
  capacity: with torque_model "capacity" the applied joint torque τ is bounded by
  -cap_ext(θ, θ̇) <= τ <= cap_flex(θ, θ̇) (eq. 3.8/3.9), two path inequalities per joint, so
  it is checked as τ within those time-varying bounds and reported as a fraction of the
  capacity. The loop-closure band (±0.05 mm) is a tolerance, not a bound, and is left out.

Each entry names the phase, the variable (as the trajectory's column), the side, the bound
in the unit a coach reads (rpm, deg, deg/s, N·m, km/h) and in SI, the time on it (s), its
fraction of the phase's duration, the first and last time on it, and the setting that moves
the bound when there is one (crank_rate_max, joint_rate_max.<joint>, crank_upper,
seat_clearance, and a tracking fit's joint_margin: its right-leg angles are bounded by the
measured range ± joint_margin, Sec. 4.2.2).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
import pandas as pd

from worker.ocp import OCP, Phase, Solution
from worker.ocp.bounds import Bounded, Riding, riding
from worker.ocp.evaluate import evaluate
from worker.sim.limits import JOINT_BOUNDS
from worker.sim.names import ARM_JOINTS, LEG_JOINTS
from worker.sim.units import DEG, KMH, RPM

if TYPE_CHECKING:
    from .runner import BuiltProblem

# kind of bound -> what it says about the answer (the dashboard words it)
LIMIT, CAPACITY, ACTIVATION = "limit", "capacity", "activation"
SIDE_NAMES = {"r": "right", "l": "left"}
# frame and wheel coordinates of the track model: label, unit shown, SI per unit shown
FRAME = {
    "x": ("distance", "m", 1.0),
    "x_dot": ("speed", "km/h", KMH),
    "z": ("frame height", "m", 1.0),
    "z_dot": ("frame vertical speed", "m/s", 1.0),
    "pitch": ("frame pitch", "deg", DEG),
    "pitch_dot": ("frame pitch rate", "deg/s", DEG),
    "front_wheel": ("front wheel angle", "rad", 1.0),
    "front_wheel_dot": ("front wheel rate", "rpm", RPM),
    "crank": ("crank angle", "rad", 1.0),
    "crank_dot": ("crank rate", "rpm", RPM),
    "slip_rear": ("rear tyre slip", "", 1.0),
    "slip_front": ("front tyre slip", "", 1.0),
    "hip_seat": ("hip clearance above the saddle line", "m", 1.0),
}


def joint_label(name: str) -> str:
    """'knee_r' -> 'right knee', 'foot_l' -> 'left foot', 'elbow' -> 'elbow'."""
    base, _, tag = name.rpartition("_")
    if base and tag in SIDE_NAMES:
        return f"{SIDE_NAMES[tag]} {base}"
    return name


def describe(name: str) -> tuple[str, str, float]:
    """(label, unit a coach reads, SI value of one such unit) of a trajectory column."""
    if name in FRAME:
        return FRAME[name]
    if name.startswith("dtau_"):
        return f"{joint_label(name[5:])} torque rate", "N·m/s", 1.0
    if name.startswith("tau_"):
        return f"{joint_label(name[4:])} torque", "N·m", 1.0
    if name.endswith("_dot"):
        return f"{joint_label(name[:-4])} angular velocity", "deg/s", DEG
    return f"{joint_label(name)} angle", "deg", DEG


def setting_of(name: str, side: str, settings: Any, bound: float) -> str | None:
    """The settings field that moves this bound (of value `bound`), if it is one."""
    if name == "crank_dot" and side == "upper":
        return "crank_rate_max"
    if name == "crank" and side == "upper" and hasattr(settings, "crank_upper"):
        return "crank_upper"
    if name == "hip_seat" and hasattr(settings, "seat_clearance"):
        return "seat_clearance"
    if name.endswith("_dot"):
        joint = name[:-4].removesuffix("_r").removesuffix("_l")
        if joint in LEG_JOINTS + ARM_JOINTS:
            return f"joint_rate_max.{joint}"
    joint = name.removesuffix("_r")
    if hasattr(settings, "joint_margin") and name.endswith("_r") and joint in LEG_JOINTS:
        # a tracked right-leg angle: measured range ± joint_margin where inside Table A.1
        table = JOINT_BOUNDS[joint][0 if side == "lower" else 1]
        return None if np.isclose(bound, table) else "joint_margin"
    return None


def _kind(name: str) -> str:
    if name.startswith("dtau_"):
        return ACTIVATION
    # |τ| within the larger isometric maximum: with torque_model "capacity" the capacity
    # equals it where the eq. 3.8/3.9 factors are 1; "prescaled": T_pre at full capacity
    return CAPACITY if name.startswith("tau_") else LIMIT


def _box_variables(ph: Phase, frame: pd.DataFrame) -> list[tuple[str, Bounded]]:
    """States, controls and algebraics with at least one finite, not fixed, bound."""
    out = []
    groups = (
        (ph.states, ph.xlb, ph.xub, ph.xs),
        (ph.controls, ph.ulb, ph.uub, ph.us),
        (ph.algebraics, ph.zlb, ph.zub, ph.zs),
    )
    for names, lbs, ubs, scales in groups:
        for n, lo, hi, sc in zip(names, lbs, ubs, scales, strict=True):
            if lo == hi or not (np.isfinite(lo) or np.isfinite(hi)):
                continue
            var = Bounded(n, frame[n].to_numpy(), float(lo), float(hi), float(sc))
            out.append((_kind(n), var))
    return out


def _path_variables(
    ocp: OCP, solution: Solution, name: str, frame: pd.DataFrame
) -> list[tuple[str, Bounded]]:
    """The phase's named path rows as variables: the torque capacity as τ within
    [-cap_neg, cap_pos] (cap_pos = τ - h_pos, cap_neg = -τ - h_neg), the others as the row
    value within its bounds; loop-closure rows left out."""
    ph = ocp.phase(name)
    names = list(ph.path_names)
    if not names:
        return []
    point = ph.fun["point"]
    h = evaluate(ocp, solution, name, lambda x, u, z, p, d: point(x, u, z, p, d)[2])
    out = []
    for i, row in enumerate(names):
        if row.startswith("loop_") or row.startswith("capacity_neg_"):
            continue
        if row.startswith("capacity_pos_"):
            joint = row.removeprefix("capacity_pos_")
            tau = frame[f"tau_{joint}"].to_numpy()
            cap_pos = tau - h[i]
            cap_neg = -tau - h[names.index(f"capacity_neg_{joint}")]
            out.append((CAPACITY, Bounded(f"tau_{joint}", tau, -cap_neg, cap_pos)))
            continue
        var = Bounded(row, h[i], float(ph.h_lb[i]), float(ph.h_ub[i]), float(ph.hs[i]))
        out.append((_kind(row), var))
    return out


def _entry(phase: str, kind: str, var: Bounded, r: Riding, settings: Any) -> dict:
    label, unit, per_unit = describe(var.name)
    bound = np.broadcast_to(var.upper if r.side == "upper" else var.lower, var.values.shape)
    on = bound[r.points]
    entry = {
        "phase": phase,
        "variable": var.name,
        "label": label,
        "kind": kind,
        "side": r.side,
        "time_s": r.time,
        "fraction": r.fraction,
        "first_s": r.first,
        "last_s": r.last,
        "stretches": r.stretches,
        "setting": setting_of(var.name, r.side, settings, float(on[0])),
    }
    if kind == CAPACITY:  # time-varying: full capacity (either sign), its range on the stretch
        entry.update(bound=1.0, unit="capacity")
        entry.update(bound_si=[float(on.min()), float(on.max())], unit_si="N·m")
    else:
        entry.update(bound=float(on[0]) / per_unit, unit=unit)
        entry.update(bound_si=float(on[0]), unit_si=_si_unit(unit))
    return entry


def _si_unit(unit: str) -> str:
    return {"rpm": "rad/s", "deg": "rad", "deg/s": "rad/s", "km/h": "m/s"}.get(unit, unit)


def bounds_active(built: BuiltProblem, solution: Solution, settings: Any) -> list[dict]:
    """Every bound `solution` of `built` (runner.BuiltProblem) rides, longest first."""
    out = []
    for name in built.specs:
        ph = built.ocp.phase(name)
        tr = solution.phases[name]
        variables = _box_variables(ph, tr.frame)
        variables += _path_variables(built.ocp, solution, name, tr.frame)
        for kind, var in variables:
            for r in riding(tr.t, var, tr.duration):
                out.append(_entry(name, kind, var, r, settings))
    return sorted(out, key=lambda e: -e["time_s"])
