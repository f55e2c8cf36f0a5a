"""points.parquet (the viewer's input) against the model: pedals on the crank circle, rigid
segments, the rear wheel turning at the gear ratio, the measured ghost at the trial's angles."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from worker.problems import (
    ErgometerPredictiveSettings,
    ErgometerTrackingSettings,
    SolverSettings,
    StandingStartSettings,
    run,
)
from worker.problems import ergometer_predictive as ep
from worker.problems import ergometer_tracking as et
from worker.problems import standing_start as ss
from worker.sim.bicycle import Bicycle

SMALL = SolverSettings(mesh=12, max_meshes=1, jit=False)
SEGMENTS = [("hip", "knee"), ("knee", "ankle"), ("ankle", "heel"), ("ankle", "toe")]


def _xy(df: pd.DataFrame, point: str) -> np.ndarray:
    return df[[f"{point}_x", f"{point}_z"]].to_numpy()


def _distance(df: pd.DataFrame, a: str, b: str) -> np.ndarray:
    return np.linalg.norm(_xy(df, a) - _xy(df, b), axis=1)


@pytest.fixture(scope="module")
def predictive():
    return run(ep.PROBLEM, ErgometerPredictiveSettings(duration=0.6, solver=SMALL))


@pytest.fixture(scope="module")
def start():
    """A few iterations only: the points are the model's kinematics at whatever coordinates
    the solver holds, converged or not."""
    solver = SolverSettings(mesh=10, max_meshes=1, max_iter=3, jit=False)
    return run(
        ss.PROBLEM, StandingStartSettings(prelaunch=0.3, launch=0.6, mesh_gate=4, solver=solver)
    )


def test_ergometer_points_pedals_on_the_crank_circle_and_rigid_segments(predictive, tmp_path):
    predictive.save(tmp_path)
    df = pd.read_parquet(tmp_path / "points.parquet")
    crank = Bicycle().crank_length
    assert df["t"].iloc[-1] == pytest.approx(0.6)
    assert np.diff(df["t"]).max() == pytest.approx(1 / 50, abs=1e-9)  # 50 frames/s
    for side in ("r", "l"):
        # the crank's own end, and the foot's pedal point of the leg chain (loop closure)
        assert np.abs(_distance(df, f"pedal_{side}", "bb") - crank).max() < 1e-4
        assert np.abs(_distance(df, f"foot_pedal_{side}", "bb") - crank).max() < 1e-4
        for a, b in SEGMENTS:
            lengths = _distance(df, f"{a}_{side}", f"{b}_{side}")
            assert lengths.max() - lengths.min() < 1e-9, (a, b, side)
    # the crank angle column is the model's: the right pedal at angle 0 is straight up
    up = np.array([np.sin(df["crank"]), np.cos(df["crank"])]).T * crank
    assert np.abs(_xy(df, "pedal_r") - _xy(df, "bb") - up).max() < 1e-9
    assert df.attrs["crank_length"] == crank


def test_standing_start_points_rear_wheel_turns_at_the_gear_ratio(start, tmp_path):
    start.save(tmp_path)
    df = pd.read_parquet(tmp_path / "points.parquet")
    bike = Bicycle()
    assert list(df["phase"].unique()) == ["prelaunch", "launch"]
    assert np.all(np.diff(df["t"]) > 0)
    # gate: the bicycle is held, the wheels do not turn
    gate = df[df["phase"] == "prelaunch"]
    assert np.ptp(gate["rear_wheel_angle"]) == 0.0 and np.ptp(gate["bb_x"]) == 0.0
    # launch: rear wheel turn (vs the frame) = gear ratio x crank turn, in the rolling sense
    ride = df[df["phase"] == "launch"]
    wheel = ride["rear_wheel_angle"] - ride["pitch"]
    crank = ride["crank"]
    assert np.ptp(crank) > 0.3
    np.testing.assert_allclose(
        wheel - wheel.iloc[0], -(50 / 14) * (crank - crank.iloc[0]), atol=1e-9
    )
    # the hubs are the model's own and stay a wheelbase apart; the BB moves forward
    wheelbase = bike.front_hub[0] - bike.rear_hub[0]
    assert np.abs(_distance(ride, "hub_rear", "hub_front") - wheelbase).max() < 1e-3
    assert df["distance"].iloc[-1] > 0.0
    for a, b in SEGMENTS[:2]:
        lengths = _distance(df, f"{a}_r", f"{b}_r")
        assert lengths.max() - lengths.min() < 1e-9


def test_tracking_ghost_is_posed_at_the_measured_angles(predictive, tmp_path):
    trial = et.synthetic_trial(predictive, hip_offset=0.0, noise={})
    fit = run(et.PROBLEM, ErgometerTrackingSettings(trial=trial, solver=SMALL))
    fit.save(tmp_path)
    ghost = pd.read_parquet(tmp_path / "points_measured.parquet")
    t = ghost["t"].to_numpy()
    crank = np.interp(t, trial["t"], trial["crank"])
    np.testing.assert_allclose(ghost["crank"], crank, atol=1e-9)
    # the ghost's right pedal sits where the measured crank angle puts it
    bike = Bicycle()
    up = np.array([np.sin(crank), np.cos(crank)]).T * bike.crank_length
    assert np.abs(_xy(ghost, "pedal_r") - _xy(ghost, "bb") - up).max() < 1e-9
