"""High-frequency cadence and power from an SRM-style ergometer (Sec. 4.1): total crank
torque at ~200 Hz plus crank-angle events every 5 deg (Jensen's modification), both on the
ergometer clock. Also crank torque from instrumented-crank tangential forces.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from backend.ingest.parsed import TIME, ParsedStream


def crank_kinematics(
    event_t: np.ndarray, event_angle: np.ndarray, t: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Total crank angle and angular velocity at times ``t`` from angle events.

    Angle: piecewise-linear between events (exact at every 5 deg). Cadence: 5 deg / interval,
    placed at interval midpoints and interpolated; before the first / after the last event
    the crank is taken as still / at the last cadence respectively.
    """
    ang = np.interp(t, event_t, event_angle)
    mid = 0.5 * (event_t[1:] + event_t[:-1])
    w = np.diff(event_angle) / np.diff(event_t)
    omega = np.interp(t, mid, w, left=0.0, right=w[-1])
    omega = np.where(t < event_t[0], 0.0, omega)
    return ang, omega


def ergometer_power(torque: ParsedStream, crank_events: ParsedStream) -> pd.DataFrame:
    """Per torque sample: crank angle, cadence and power P = T * omega (SI)."""
    t = torque.time
    ang, omega = crank_kinematics(
        crank_events.time, crank_events.data["crank_angle_rad"].to_numpy(), t
    )
    tq = torque.data["crank_torque_Nm"].to_numpy()
    return pd.DataFrame(
        {
            TIME: t,
            "crank_torque_Nm": tq,
            "crank_angle_rad": ang,
            "cadence_rad_s": omega,
            "power_W": tq * omega,
        }
    )
