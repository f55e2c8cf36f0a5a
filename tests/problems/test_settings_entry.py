"""Settings JSON round-trip and entry-point input handling (no solves)."""

from __future__ import annotations

import json

import pytest

from worker.problems import (
    KINDS,
    ErgometerPredictiveSettings,
    ErgometerTrackingSettings,
    SolverSettings,
    StandingStartSettings,
    settings_for,
    solve_command,
)
from worker.problems.contract.problems import SIGNALS


@pytest.mark.parametrize(
    "settings",
    [
        ErgometerPredictiveSettings(
            athlete={"height_m": 1.75, "mass_kg": 80.0},
            bicycle={"crank_length": 0.17, "tyre": {"k_z": 1.9e5}},
            hip_box=0.05,
            solver=SolverSettings(mesh=40, scheme="trapezoidal"),
        ),
        ErgometerTrackingSettings(
            trial={k: [0.05 * i for i in range(12)] for k in ("t", *SIGNALS)},
            inertia_guess=20.0,
        ),
        StandingStartSettings(prelaunch=0.8, initial_crank=(0.5, 2.0), mesh_gate=12),
    ],
)
def test_settings_round_trip_through_json(settings):
    text = settings.to_json()
    json.loads(text)  # plain JSON
    back = type(settings).from_json(text)
    assert back == settings
    assert isinstance(back.solver, SolverSettings)
    back.make_athlete(), back.make_bicycle()  # valid athlete and bicycle


def test_bicycle_and_athlete_reach_the_model():
    s = ErgometerPredictiveSettings.from_dict(
        {"athlete": {"mass_kg": 70.0}, "bicycle": {"crank_length": 0.165}}
    )
    assert s.make_athlete().mass_kg == 70.0
    assert s.make_bicycle().crank_length == 0.165


def test_unknown_settings_are_rejected():
    with pytest.raises(ValueError, match="duraton"):
        settings_for("ergometer-predictive", {"duraton": 5.5})
    with pytest.raises(ValueError, match="unknown problem"):
        settings_for("sprint", {})
    assert set(KINDS) == {"ergometer-predictive", "ergometer-tracking", "standing-start"}


def test_solve_command_needs_a_trial_for_tracking(tmp_path):
    with pytest.raises(ValueError, match="--trial"):
        solve_command("ergometer-tracking", None, None, 10, tmp_path)
    with pytest.raises(ValueError, match="only used"):
        solve_command("standing-start", None, tmp_path / "t.csv", 10, tmp_path)
