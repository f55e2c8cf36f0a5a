"""An athlete row as the simulation's athlete settings (worker.sim.Athlete fields)."""

from __future__ import annotations

from typing import Any

from backend.db.models import Athlete

# worker.sim.anthropometry.SEGMENTS (kept equal by a test; the API must not import CasADi).
SEGMENTS = (
    "head",
    "upper_trunk",
    "mid_trunk",
    "lower_trunk",
    "upper_arm",
    "forearm",
    "hand",
    "thigh",
    "shank",
    "foot",
)
SEGMENT_FIELDS = ("length", "mass", "com", "inertia")


def athlete_settings(athlete: Athlete) -> dict[str, Any]:
    strength = athlete.strength or {}
    return {
        "sex": athlete.sex.value,
        "height_m": athlete.height_m,
        "mass_kg": athlete.mass_kg,
        "overrides": dict(athlete.segments or {}),
        "strength_left": dict(strength.get("left", {})),
        "strength_right": dict(strength.get("right", {})),
        "c1_overrides": dict(strength.get("c1", {})),
    }
