"""2-D sagittal joint angles from markers exactly as Sec. 4.1 defines them:
hip = thigh (hip->knee) vs the vertical, knee = angle between thigh and shank
(knee->ankle), ankle = foot (heel->toe) vs shank. Signs and zeros per Table 3.2:
flexion positive, 0 = straight limb; ankle 0 = foot perpendicular to the shank,
dorsiflexion positive.

`lab_axes` finds a cycling trial's forward and vertical lab axes from its markers, and
`leg_angles` takes the joint centres of either leg from a known marker set
(`backend.athletes.markers`: e.g. the sit-stand lateral set, hip = greater trochanter,
knee = lateral femoral condyle, ankle = lateral malleolus, heel, toe).
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from backend.athletes.markers import MARKER_SETS, Located, MarkerTable, locate
from backend.ingest.parsed import TIME

AXES = {"x": 0, "y": 1, "z": 2}
LEG_POINTS = ("hip", "knee", "ankle", "heel", "toe")


def sagittal(xyz: np.ndarray, forward: str, up: str) -> np.ndarray:
    """(n, 2) (forward, up) coordinates of (n, 3) lab positions; an axis is "x", "y" or "z",
    prefixed "-" when it points backwards / down."""
    out = []
    for axis in (forward, up):
        sign = -1.0 if axis.startswith("-") else 1.0
        out.append(sign * np.asarray(xyz, float)[:, AXES[axis.lstrip("-")]])
    return np.column_stack(out)


def _xy(df: pd.DataFrame, marker: str, forward: str, up: str) -> np.ndarray:
    return sagittal(df[[f"{marker}_{a}_m" for a in "xyz"]].to_numpy(), forward, up)


def lab_axes(hip_xyz: np.ndarray, toe_xyz: np.ndarray) -> tuple[str, str]:
    """(forward, up) lab axes of a pedalling trial, as `sagittal_angles` takes them.

    Up: the axis (and sense) along which the hip sits highest above the toe on average.
    Forward: of the two others the one the foot circles in (the larger range of the toe's
    path; the third is across the bicycle), in the sense the toe moves over the top of its
    circle: pedalling forward carries the pedal forward at top dead centre. The sit-stand
    TRC: forward +x, up +y (pelvis 0.7-1.0 m above the toes)."""
    hip, toe = np.asarray(hip_xyz, float), np.asarray(toe_xyz, float)
    lift = np.nanmean(hip - toe, axis=0)
    v = int(np.argmax(np.abs(lift)))
    up = ("" if lift[v] > 0 else "-") + "xyz"[v]
    others = [k for k in range(3) if k != v]
    spread = [np.nanpercentile(toe[:, k], 95) - np.nanpercentile(toe[:, k], 5) for k in others]
    f = others[int(np.argmax(spread))]
    height = np.sign(lift[v]) * toe[:, v]
    top = height >= np.nanpercentile(height, 90)
    step = np.diff(toe[:, f], prepend=np.nan)
    forward_motion = float(np.nanmean(step[top]))
    return ("" if forward_motion > 0 else "-") + "xyz"[f], up


Points = dict[str, np.ndarray]  # point name -> (n, 3) positions, m
Markers = dict[str, tuple[str, ...]]  # point name -> the file's markers it is made of


def leg_points(
    frame: pd.DataFrame, side: str, points: tuple[str, ...] = LEG_POINTS
) -> tuple[Points, Markers] | None:
    """The (n, 3) positions of `points` of one leg ("left"/"right") from the first known
    marker set that has them all, with the markers used; None when no set has them."""
    table = MarkerTable(frame)
    for mset in MARKER_SETS:
        found = {p: locate(table, mset, p, side) for p in points}
        if all(isinstance(v, Located) for v in found.values()):
            return {p: v.xyz for p, v in found.items()}, {p: v.markers for p, v in found.items()}
    return None


def segment_angle(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Angle of p->q from the downward vertical, positive when q is forward of p."""
    d = q - p
    return np.arctan2(d[:, 0], -d[:, 1])


def sagittal_angles(
    markers: pd.DataFrame,
    *,
    hip: str,
    knee: str,
    ankle: str,
    heel: str,
    toe: str,
    forward: str = "x",
    up: str = "y",
) -> pd.DataFrame:
    """Hip, knee and ankle angles (rad) from a marker table with ``<name>_<axis>_m``.

    ``forward``/``up``: lab axes (prefix '-' to flip) of the cyclist's direction of travel
    and the vertical; the angles are sagittal-plane projections.
    """
    H, K, A = (_xy(markers, m, forward, up) for m in (hip, knee, ankle))
    He, T = _xy(markers, heel, forward, up), _xy(markers, toe, forward, up)
    thigh = segment_angle(H, K)
    shank = segment_angle(K, A)
    foot = segment_angle(He, T)
    return pd.DataFrame(
        {
            TIME: markers[TIME].to_numpy(),
            "hip_rad": thigh,
            "knee_rad": thigh - shank,
            "ankle_rad": foot - shank - np.pi / 2,
        }
    )


def leg_angles(frame: pd.DataFrame, side: str, forward: str, up: str) -> pd.DataFrame | None:
    """`sagittal_angles` of one leg from a marker table by the known marker sets (None: no
    set has that leg's hip, knee, ankle, heel and toe)."""
    found = leg_points(frame, side)
    if found is None:
        return None
    points, _ = found
    cols = {TIME: frame[TIME].to_numpy()}
    for name, xyz in points.items():
        cols.update({f"{name}_{a}_m": xyz[:, i] for i, a in enumerate("xyz")})
    return sagittal_angles(
        pd.DataFrame(cols),
        hip="hip",
        knee="knee",
        ankle="ankle",
        heel="heel",
        toe="toe",
        forward=forward,
        up=up,
    )
