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


def test_a_partial_solver_keeps_the_problems_own_solver_defaults():
    """Submitting one solver setting changes that setting only: the standing start keeps its
    200-interval launch mesh and two meshes, the sprint its 50-interval first mesh, the
    tracking fit its error refinement (these differ from SolverSettings' generic 100 x 3)."""
    standing = settings_for("standing-start", {"solver": {"tol": 1e-5}})
    assert (standing.solver.mesh, standing.solver.max_meshes, standing.solver.tol) == (200, 2, 1e-5)
    sprint = settings_for("ergometer-predictive", {"solver": {"second_start": False}})
    assert (sprint.solver.mesh, sprint.solver.second_start) == (50, False)
    trial = {k: [0.05 * i for i in range(12)] for k in ("t", *SIGNALS)}
    fit = settings_for("ergometer-tracking", {"trial": trial, "solver": {"max_meshes": 2}})
    assert (fit.solver.refinement, fit.solver.max_meshes, fit.solver.threads) == ("error", 2, 2)
    asked = settings_for("standing-start", {"solver": {"mesh": 100, "refinement": "error"}})
    assert (asked.solver.mesh, asked.solver.max_meshes, asked.solver.refinement) == (
        100,
        2,
        "error",
    )


def test_solve_command_needs_a_trial_for_tracking(tmp_path):
    with pytest.raises(ValueError, match="--trial"):
        solve_command("ergometer-tracking", None, None, 10, tmp_path)
    with pytest.raises(ValueError, match="only used"):
        solve_command("standing-start", None, tmp_path / "t.csv", 10, tmp_path)
