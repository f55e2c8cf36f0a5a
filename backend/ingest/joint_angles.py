"""2-D sagittal joint angles from right-side markers exactly as Sec. 4.1 defines them:
hip = thigh (hip->knee) vs the vertical, knee = angle between thigh and shank
(knee->ankle), ankle = foot (heel->toe) vs shank. Signs and zeros per Table 3.2:
flexion positive, 0 = straight limb; ankle 0 = foot perpendicular to the shank,
dorsiflexion positive.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from backend.ingest.parsed import TIME

AXES = {"x": 0, "y": 1, "z": 2}


def _xy(df: pd.DataFrame, marker: str, forward: str, up: str) -> np.ndarray:
    f, u = forward.lstrip("-"), up.lstrip("-")
    sf = -1.0 if forward.startswith("-") else 1.0
    su = -1.0 if up.startswith("-") else 1.0
    return np.column_stack(
        [sf * df[f"{marker}_{f}_m"].to_numpy(), su * df[f"{marker}_{u}_m"].to_numpy()]
    )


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
