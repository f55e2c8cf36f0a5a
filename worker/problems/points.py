"""Point positions per frame of a solved problem (`points.parquet`, issue 15).

The viewer draws a moving cyclist from these files alone (no CasADi on the API side), so the
worker evaluates the model's own kinematics (`MultibodyModel.points`: joint centres, heel,
toe, pedals, BB, grip, hubs) at a uniform frame rate on the scheme's interpolating
polynomials, and adds what the scene needs besides:

- frame points in world coordinates: saddle, handlebar and (gate model) the nominal hubs,
  placed on the frame pose (BB origin, pitch) with the bicycle's geometry;
- wheel angles (absolute, CCW, rad) as the track model defines them (worker/sim/track.py):
  rear = pitch - gear_ratio * crank (ideal fixed gear, Sec. 3.1), front = pitch - front_wheel;
- the crank angle (model convention: 0 = right crank up, forward pedalling +) and the
  distance the BB has covered, for the viewer's readout;
- active joint torques and pedal forces (radial, propulsive) for the live viewer's arcs and
  vectors.

Columns: t (s), phase, crank (rad), distance (m), pitch (rad), <point>_x, <point>_z (m),
rear_wheel_angle, front_wheel_angle (rad), active_torque_<joint> (N m),
pedal_force_{radial,propulsive}_{r,l} (N). Static facts (model, wheel radius, crank length,
gear ratio) go in the frame's attrs (kept by Parquet).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from worker.ocp import Solution
from worker.sim.bicycle import Bicycle

from .audit import derived_frame, p_model
from .phase import PhaseSpec

FPS = 50.0  # frames per second of points.parquet (a 5 s start: 251 frames)
FORCE_COLUMNS = ("pedal_force_radial_r", "pedal_force_propulsive_r")
FORCE_COLUMNS += ("pedal_force_radial_l", "pedal_force_propulsive_l")


def _rot(angle: np.ndarray, v: tuple[float, float]) -> np.ndarray:
    """(2, n): v rotated by `angle` (CCW, rad) per sample."""
    c, s = np.cos(angle), np.sin(angle)
    return np.vstack([c * v[0] - s * v[1], s * v[0] + c * v[1]])


def coordinate(spec: PhaseSpec, q: np.ndarray, pm: np.ndarray, name: str) -> np.ndarray:
    """Coordinate `name` per sample: a state of the model, else a model parameter, else 0."""
    m = spec.model
    if name in m.q_names:
        return q[m.q_names.index(name)]
    key = "crank_angle" if name == "crank" else name
    if key in m.p_names:
        return np.full(q.shape[1], pm[m.p_names.index(key)])
    return np.zeros(q.shape[1])


def model_points(spec: PhaseSpec, q: np.ndarray, pm: np.ndarray) -> dict[str, np.ndarray]:
    """{point: (2, n)} of the model's kinematics at coordinates q (n_q, n)."""
    n = q.shape[1]
    out = spec.model.points.map(n)(q=q, p=pm)
    return {k: np.asarray(v).reshape(2, n) for k, v in out.items()}


def pose_columns(
    spec: PhaseSpec, q: np.ndarray, pm: np.ndarray, bike: Bicycle
) -> dict[str, np.ndarray]:
    """Points, frame points, wheel angles and the crank angle at coordinates q."""
    pts = model_points(spec, q, pm)
    pitch = coordinate(spec, q, pm, "pitch")
    crank = coordinate(spec, q, pm, "crank")
    bb = pts["bb"]
    frame = {"saddle": bike.saddle, "bar": bike.handlebar}
    if not spec.model.name.startswith("ergometer"):
        frame |= {"hub_rear": bike.rear_hub, "hub_front": bike.front_hub}
    for name, offset in frame.items():
        pts.setdefault(name, bb + _rot(pitch, offset))
    cols: dict[str, np.ndarray] = {"crank": crank, "pitch": pitch}
    for name, xz in pts.items():
        cols[f"{name}_x"], cols[f"{name}_z"] = xz[0], xz[1]
    if "hub_rear" in pts:
        cols["rear_wheel_angle"] = pitch - bike.gear_ratio * crank
        cols["front_wheel_angle"] = pitch - coordinate(spec, q, pm, "front_wheel")
    return cols


def frame_times(t0: float, t1: float, fps: float) -> np.ndarray:
    n = max(int(np.floor((t1 - t0) * fps + 1e-9)), 1)
    return np.append(t0 + np.arange(n) / fps, t1)


def points_frame(
    specs: dict[str, PhaseSpec], solution: Solution, bike: Bicycle, fps: float = FPS
) -> pd.DataFrame:
    """points.parquet of an in-memory solution (module docstring), phases in time order."""
    p_ocp = np.array(list(solution.parameters.values()), float)
    parts, t0 = [], 0.0
    for name, spec in specs.items():
        tr = solution.phases[name]
        T = tr.duration
        t = frame_times(t0, t0 + T, fps)
        W, _ = solution.sample(name, (t - t0) / T)
        pm = p_model(spec, p_ocp)
        q = W[: spec.model.n_q]
        d = derived_frame(spec, W, p_ocp, t)
        cols = {"t": t, **pose_columns(spec, q, pm, bike)}
        extra = [c for c in d.columns if c.startswith("active_torque_") or c in FORCE_COLUMNS]
        part = pd.DataFrame(cols).assign(**{c: d[c].to_numpy() for c in extra})
        parts.append(part.assign(phase=name))
        t0 += T
    df = pd.concat(parts, ignore_index=True)
    df = df.drop_duplicates("t", keep="last").reset_index(drop=True)  # shared phase ends
    df["distance"] = df["bb_x"] - df["bb_x"].iloc[0]
    return finish_frame(df, specs, bike)


def finish_frame(df: pd.DataFrame, specs: dict[str, PhaseSpec], bike: Bicycle) -> pd.DataFrame:
    """The frame with its static facts (float64 kept: segment lengths hold to 1e-9 m)."""
    df.attrs = {
        "models": [s.model.name for s in specs.values()],
        "wheel_radius": bike.wheel_radius,
        "crank_length": bike.crank_length,
        "gear_ratio": bike.gear_ratio,
        "bb_height": bike.bb_height,
        "fps": FPS,
    }
    return df


def measured_frame(
    spec: PhaseSpec,
    q_measured: np.ndarray,
    t: np.ndarray,
    p_ocp: np.ndarray,
    bike: Bicycle,
) -> pd.DataFrame:
    """The model posed at measured coordinates (a ghost figure): the same columns as
    `points_frame` for the points, at the measured samples t."""
    pm = p_model(spec, p_ocp)
    df = pd.DataFrame({"t": t, **pose_columns(spec, q_measured, pm, bike)})
    df["distance"] = 0.0
    df["phase"] = spec.name
    return finish_frame(df, {spec.name: spec}, bike)
