"""The viewer's scene from a points frame (no solver): the recording plays the motion at real
time, the ghost re-timed to the same crank angle, the live view's torque arcs and pedal force
vectors point the way the physics says."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from backend.viewer.scene import Figure, align_by_crank, pedal_forces, record, torque_arcs

CRANK = 0.165


def pedalling(seconds: float = 2.0, rate: float = 2 * np.pi, fps: float = 50.0) -> pd.DataFrame:
    """A rigid crank turning at `rate` (rad/s) on a BB at (0, 0.28), with a fixed hip."""
    t = np.arange(0.0, seconds + 1e-9, 1 / fps)
    crank = rate * t
    up = np.array([np.sin(crank), np.cos(crank)]) * CRANK
    df = pd.DataFrame({"t": t, "crank": crank, "bb_x": 0.0, "bb_z": 0.28, "phase": "ride"})
    df = df.assign(
        pedal_r_x=up[0], pedal_r_z=0.28 + up[1], pedal_l_x=-up[0], pedal_l_z=0.28 - up[1]
    )
    df = df.assign(hip_r_x=-0.2, hip_r_z=1.0, knee_r_x=0.1, knee_r_z=0.7, distance=0.0)
    df.attrs = {"wheel_radius": 0.34, "bb_height": 0.28}
    return df


def test_a_recording_plays_the_motion_at_real_time():
    import msgspec
    import zstandard

    data = record([Figure(pedalling(2.0))])
    raw = zstandard.ZstdDecompressor().decompress(
        data[8:], max_output_size=int.from_bytes(data[:8], "little")
    )
    meta = msgspec.msgpack.decode(raw[8 : 8 + int.from_bytes(raw[:8], "little")])
    assert meta["durationSeconds"] == pytest.approx(2.0 + 1 / 50)
    assert meta["viserVersion"] == "1.1.1"  # the client served under /viewer/ is this one


def test_the_ghost_at_the_same_crank_angle_is_re_timed():
    sim = pedalling(2.0, rate=2 * np.pi)  # one revolution per second
    measured = pedalling(4.0, rate=np.pi)  # half as fast
    aligned = align_by_crank(measured, sim)
    np.testing.assert_allclose(aligned["t"], sim["t"])
    np.testing.assert_allclose(aligned["crank"], sim["crank"], atol=1e-9)


def test_arcs_and_force_vectors_point_as_the_physics_says():
    row = pedalling().iloc[0]  # right crank straight up
    row = pd.concat(
        [row, pd.Series({"pedal_force_radial_r": 0.0, "pedal_force_propulsive_r": 400.0})]
    )
    (force,) = pedal_forces(row)
    assert force[1, 0] - force[0, 0] == pytest.approx(400 * 0.0005)  # forward at the top
    assert force[1, 2] == pytest.approx(force[0, 2])
    row = pd.concat([row, pd.Series({"active_torque_knee_r": -75.0})])
    points, colours = torque_arcs(row)
    assert len(points) == 12 and tuple(colours[0, 0]) == (214, 39, 40)  # negative: red
    spans = np.arctan2(points[:, 1, 2] - 0.7, points[:, 1, 0] - 0.1)
    assert spans[-1] == pytest.approx(-0.75 * np.pi)  # half of full scale: 3/8 of a turn
