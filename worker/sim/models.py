"""Model registry: build a model by name."""

from __future__ import annotations

from collections.abc import Callable

from worker.sim.anthropometry import AthleteBody
from worker.sim.bicycle import Bicycle
from worker.sim.ergometer import (
    build_ergometer_fixed_hip,
    build_ergometer_free_hip,
    build_ergometer_free_minimal,
    build_ergometer_minimal,
)
from worker.sim.multibody import MultibodyModel
from worker.sim.track import (
    build_track,
    build_track_gate,
    build_track_gate_minimal,
    build_track_minimal,
)

_BUILDERS: dict[str, Callable[[AthleteBody, Bicycle], MultibodyModel]] = {
    "ergometer": build_ergometer_fixed_hip,
    "ergometer-minimal": build_ergometer_minimal,
    "ergometer-free": build_ergometer_free_hip,
    "ergometer-free-minimal": build_ergometer_free_minimal,
    "track": build_track,
    "track-gate": build_track_gate,
    "track-minimal": build_track_minimal,
    "track-gate-minimal": build_track_gate_minimal,
}
MODEL_NAMES = tuple(_BUILDERS)


def build_model(
    name: str, athlete: AthleteBody | None = None, bike: Bicycle | None = None
) -> MultibodyModel:
    if name not in _BUILDERS:
        raise ValueError(f"unknown model {name!r}; choose from {', '.join(MODEL_NAMES)}")
    return _BUILDERS[name](athlete or AthleteBody(), bike or Bicycle())
