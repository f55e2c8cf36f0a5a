"""Job kinds and their settings models: what the API accepts, the worker runs and /docs
shows (one definition for all three)."""

from __future__ import annotations

import copy
import itertools
from typing import Any

from pydantic import BaseModel, Field, field_validator

from .base import Contract
from .problems import (
    ErgometerPredictiveSettings,
    ErgometerTrackingSettings,
    StandingStartSettings,
)


class NlpDemoSettings(Contract):
    """The chained Rosenbrock NLP solved by IPOPT: an end-to-end check of the job pipeline.
    size 2 is Rosenbrock's banana (optimum at all ones, ~20 iterations); larger sizes give
    long solves (size 1000: ~1500 iterations, a few seconds) with iteration progress."""

    x0: float = Field(-1.2, ge=-100, le=100, description="initial guess of the odd coordinates")
    y0: float = Field(1.0, ge=-100, le=100, description="initial guess of the even coordinates")
    size: int = Field(2, ge=2, le=5000, description="number of variables (chained Rosenbrock)")
    max_iter: int = Field(3000, ge=1, le=100_000, description="IPOPT iteration limit")


SIMULATIONS: dict[str, type[Contract]] = {
    "ergometer-predictive": ErgometerPredictiveSettings,
    "ergometer-tracking": ErgometerTrackingSettings,
    "standing-start": StandingStartSettings,
}
SWEEP = "sweep"
# sub-folder of a running simulation's result folder holding its first mesh's answer
# (summary.preliminary = true) until the final answer replaces it (issue 16, item 3)
PRELIMINARY_DIR = "preliminary"
MAX_SWEEP_POINTS = 200


class SweepSettings(Contract):
    """One job fanned out over a grid of settings: every point of the Cartesian product of
    `grid` is `base` with the point's values, run as a job of `kind`. A simulation point runs
    without the second core (`solver.second_start` and `solve_ahead` false unless base or
    grid sets them): the points already keep every worker core busy, and each starts from its
    solved neighbours in the team's solution store."""

    kind: str = Field(description="job kind of every grid point", examples=["standing-start"])
    base: dict[str, Any] = Field(
        default_factory=dict, description="settings of `kind` shared by every point"
    )
    grid: dict[str, list[Any]] = Field(
        description="setting -> values; dotted paths reach nested settings "
        "(e.g. 'bicycle.crank_length', 'solver.mesh'); the grid is the Cartesian product, "
        f"at most {MAX_SWEEP_POINTS} points",
        examples=[{"initial_crank": [[1.0, 1.0], [1.2, 1.2]], "passive_scale": [0.8, 1.0]}],
    )

    @field_validator("kind")
    @classmethod
    def _kind(cls, v: str) -> str:
        if v not in JOB_KINDS or v == SWEEP:
            raise ValueError(f"must be one of {sorted(set(JOB_KINDS) - {SWEEP})}")
        return v

    @field_validator("grid")
    @classmethod
    def _grid(cls, v: dict[str, list[Any]]) -> dict[str, list[Any]]:
        if not v or any(len(values) == 0 for values in v.values()):
            raise ValueError("give at least one setting with at least one value")
        n = 1
        for values in v.values():
            n *= len(values)
        if n > MAX_SWEEP_POINTS:
            raise ValueError(f"{n} grid points; at most {MAX_SWEEP_POINTS}")
        return v

    def points(self) -> list[dict[str, Any]]:
        """The grid points, in the order their jobs are created."""
        names = list(self.grid)
        return [dict(zip(names, v, strict=True)) for v in itertools.product(*self.grid.values())]

    def expand(self) -> list[tuple[dict[str, Any], BaseModel]]:
        """(grid point, validated settings of `kind`) for every point; a point that the
        kind's contract refuses raises its ValidationError (or ValueError for a bad path)."""
        out = []
        for point in self.points():
            child = copy.deepcopy(self.base)
            if self.kind in SIMULATIONS:  # the points run side by side on the workers' cores
                for core_use in ("second_start", "solve_ahead"):
                    child.setdefault("solver", {}).setdefault(core_use, False)
            for path, value in point.items():
                _set(child, path, value)
            out.append((point, JOB_KINDS[self.kind].model_validate(child)))
        return out


def _set(d: dict[str, Any], path: str, value: Any) -> None:
    keys = path.split(".")
    for k in keys[:-1]:
        d = d.setdefault(k, {})
        if not isinstance(d, dict):
            raise ValueError(f"{path}: {k} is not a group of settings")
    d[keys[-1]] = value


JOB_KINDS: dict[str, type[BaseModel]] = {
    "nlp-demo": NlpDemoSettings,
    **SIMULATIONS,
    SWEEP: SweepSettings,
}
