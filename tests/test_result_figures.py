"""The result page's figures: each simulated signal with the trial's measured one overlaid,
lined up on the simulation's clock (frontend/pages/results.py)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from frontend.pages.results import result_figures


def _frames():
    t = np.linspace(0.0, 2.0, 201)
    crank = 0.5 * 10.0 * t**2  # rad, from rest
    sim = pd.DataFrame(
        {
            "t": t,
            "crank": crank,
            "crank_torque": 300.0 - 50.0 * t,
            "joint_angle_knee_r": np.radians(90.0 + 30.0 * np.sin(crank)),
        }
    )
    tm = np.linspace(0.0, 3.0, 301)  # the trial starts moving 0.5 s after its clock's zero
    moving = np.clip(tm - 0.5, 0.0, None)
    angle = 0.5 * 10.0 * moving**2
    measured = pd.DataFrame(
        {
            "t": tm,
            "crank_angle": angle,
            "travelled": angle,
            "crank_torque": 290.0 - 50.0 * moving,
            "right_knee": 90.0 + 30.0 * np.sin(angle),
        }
    )
    return sim, measured


def _trace(figs, title: str, name: str) -> dict:
    fig = next(f for f in figs if f["layout"]["title"]["text"] == title)
    return next(tr for tr in fig["data"] if tr["name"] == name)


def test_measured_signals_are_overlaid_at_the_simulated_motion_onset():
    sim, measured = _frames()
    figs = result_figures(sim, measured, None, same_angle=False)
    torque = _trace(figs, "Crank torque vs time", "measured")
    knee = _trace(figs, "Knee angle vs time", "measured right")
    # the trial's onset (0.5 s on its clock) lands on the simulation's (its first samples)
    for tr in (torque, knee):
        assert min(tr["x"]) < -0.4
    first_moving = np.flatnonzero(np.asarray(knee["y"]) != knee["y"][0])[0]
    assert abs(knee["x"][first_moving]) < 0.05
    assert _trace(figs, "Crank torque vs crank angle", "measured")["y"][-1] < 300


def test_without_a_trial_only_the_simulation_is_drawn():
    sim, _ = _frames()
    figs = result_figures(sim, None, None, same_angle=False)
    names = {tr["name"] for f in figs for tr in f["data"]}
    assert not any(n.startswith("measured") for n in names)
