"""Model bounds a simulation's settings move, and the measured data a tracking fit cannot
follow because they lie beyond one.

Settings (every simulation, defaults = thesis Table A.1, worker/sim/limits.py):
* `crank_rate_max` (rad/s): upper bound of the crank's angular velocity (Table A.1: 20 rad/s =
  191 rpm). Issue 17: a measured sprint passed it from 4.17 s on, the tracking fit rode it,
  its crank torque dropped to ~0 and the fitted inertia fell by 37 %, reported "optimal".
* `joint_rate_max.<joint>` (rad/s): |angular velocity| bound of each joint (Table A.1; both
  legs alike, the arm pair is one chain, Sec. 3.3).

`trial_beyond_bounds` compares a tracking job's trial with those bounds and with Table A.1's
joint angles, without the models (the API never loads CasADi).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from pydantic import Field

from worker.sim.limits import CRANK_RATE_BOUNDS, JOINT_BOUNDS, JOINT_RATE_BOUNDS
from worker.sim.units import DEG, RPM

from .base import Contract

if TYPE_CHECKING:
    from .problems import ErgometerTrackingSettings

_LEG = ("hip", "knee", "ankle")  # the tracked right-leg joints (TrialData)
JOINT_RATE_RANGE = (2.0, 40.0)  # rad/s accepted for a joint-rate bound (115-2292 deg/s)


def _joint_rate(joint: str) -> Any:
    lo, hi = JOINT_RATE_RANGE
    return Field(
        JOINT_RATE_BOUNDS[joint],
        ge=lo,
        le=hi,
        description=f"rad/s, |angular velocity| bound of the {joint} (Table A.1: "
        f"{JOINT_RATE_BOUNDS[joint]:g} rad/s)",
    )


class JointRateLimits(Contract):
    """|angular velocity| bounds of the joints, rad/s (Table A.1 by default)."""

    hip: float = _joint_rate("hip")
    knee: float = _joint_rate("knee")
    ankle: float = _joint_rate("ankle")
    shoulder: float = _joint_rate("shoulder")
    elbow: float = _joint_rate("elbow")
    wrist: float = _joint_rate("wrist")


CRANK_RATE_MAX = Field(
    CRANK_RATE_BOUNDS[1],
    ge=5.0,
    le=40.0,
    description="rad/s, upper bound of the crank rate (Table A.1: 20 rad/s = 191 rpm); raise "
    "it when the athlete pedals faster",
)
JOINT_RATE_MAX = Field(
    default_factory=JointRateLimits,
    description="rad/s per joint, |angular velocity| bounds (Table A.1)",
)

# Rates of the measured angles: centred differences over ±RATE_HALF_WINDOW (the neighbouring
# samples of a trial at 100 Hz). The cadence rises and falls twice per revolution (stroke
# modulation; 157 ms apart at 191 rpm) and its peaks meet the bound first: a 20 ms difference
# keeps 97 % of that modulation (a 40 ms one 90 %, which put the first crossing of a
# synthetic sprint one stroke late). A gyro-integrated crank angle is smooth enough for it.
RATE_HALF_WINDOW = 0.01  # s


def measured_rate(t: np.ndarray, x: np.ndarray, half: float = RATE_HALF_WINDOW) -> np.ndarray:
    """dx/dt at every sample by a centred difference over [t - half, t + half] (at least the
    neighbouring samples; one-sided at the ends)."""
    i = np.arange(len(t))
    lo = np.minimum(np.searchsorted(t, t - half, side="left"), i - 1).clip(0)
    hi = np.maximum(np.searchsorted(t, t + half, side="right") - 1, i + 1).clip(max=len(t) - 1)
    return (x[hi] - x[lo]) / (t[hi] - t[lo])


def _sample_widths(t: np.ndarray) -> np.ndarray:
    """The time each sample stands for (half the gaps to its neighbours)."""
    gaps = np.diff(t)
    return 0.5 * (np.r_[0.0, gaps] + np.r_[gaps, 0.0])


def _show(unit: str, v: float) -> str:
    if unit == "rpm":
        return f"{v / RPM:.0f} rpm"
    if unit == "deg/s":
        return f"{v / DEG:.0f}°/s"
    return f"{v / DEG:.1f}°"


@dataclass(frozen=True)
class _Measured:
    """A signal of the trial as the warning names it."""

    signal: str  # warning["signal"]
    label: str  # in the message
    shown: str  # unit of the message: "rpm", "deg/s" or "deg"
    si: str  # warning["unit"] (of measured_peak and bound)
    setting: str | None  # the settings field that moves the bound


def _warnings(m: _Measured, t: np.ndarray, v: np.ndarray, bounds: tuple[float, float]) -> list:
    """One warning per side of `bounds` that the measured `v` passes."""
    out = []
    for side, bound in zip(("lower", "upper"), bounds, strict=True):
        mask = v > bound if side == "upper" else v < bound
        if mask.any():
            out.append(_warning(m, t, v, side, float(bound), mask))
    return out


def _warning(
    m: _Measured, t: np.ndarray, v: np.ndarray, side: str, bound: float, mask: np.ndarray
) -> dict:
    peak = float(v.max() if side == "upper" else v.min())
    first = float(t[np.argmax(mask)])
    time_beyond = float(_sample_widths(t)[mask].sum())
    word = "above" if side == "upper" else "below"
    change = (
        f"raise settings.{m.setting} (rad/s) to let the model follow it"
        if m.setting
        else "a bound of the model (Table A.1), not a setting"
    )
    message = (
        f"measured {m.label} reaches {_show(m.shown, peak)}, {word} the model's bound of "
        f"{_show(m.shown, bound)} from {first:.2f} s ({time_beyond:.2f} s of the "
        f"{t[-1]:.2f} s tracked): the fit will ride the bound there; {change}"
    )
    return {
        "signal": m.signal,
        "label": m.label,
        "side": side,
        "measured_peak": peak,
        "bound": bound,
        "unit": m.si,
        "first_exceeded_s": first,
        "time_beyond_s": time_beyond,
        "setting": m.setting,
        "message": message,
    }


def trial_beyond_bounds(s: ErgometerTrackingSettings) -> list[dict]:
    """Where the tracked part of `s.trial` (its first `s.duration` s) lies beyond a bound of
    the model: the cadence above crank_rate_max, the right hip (only when measured against
    the trunk, hip_reference "trunk": a thigh angle from the vertical is not the model's hip
    coordinate), knee and ankle angular velocities beyond joint_rate_max, their angles
    beyond Table A.1. Times from the start of the tracked window (the fit's clock)."""
    if s.trial is None:
        return []
    t = np.asarray(s.trial.t, float)
    t = t - t[0]
    keep = t <= (s.duration if s.duration is not None else t[-1]) + 1e-9
    t = t[keep]
    if len(t) < 2:
        return []
    series = {k: np.asarray(getattr(s.trial, k), float)[keep] for k in ("crank", *_LEG)}
    cadence = _Measured("cadence", "cadence", "rpm", "rad/s", "crank_rate_max")
    out = _warnings(cadence, t, measured_rate(t, series["crank"]), (-np.inf, s.crank_rate_max))
    for joint in _LEG if s.hip_reference == "trunk" else _LEG[1:]:
        x, vmax = series[joint], getattr(s.joint_rate_max, joint)
        label = f"right {joint}"
        rate = _Measured(
            f"{joint}_rate",
            f"{label} angular velocity",
            "deg/s",
            "rad/s",
            f"joint_rate_max.{joint}",
        )
        out += _warnings(rate, t, measured_rate(t, x), (-vmax, vmax))
        angle = _Measured(joint, f"{label} angle", "deg", "rad", None)
        out += _warnings(angle, t, x, JOINT_BOUNDS[joint])
    return out
