"""The thesis's three simulations on the worker.ocp engine (issue 4).

    from worker.problems import run_problem, solve_command
    summary = run_problem("ergometer-predictive", {"solver": {"mesh": 100}}, progress, out)

Problems ("kind"): "ergometer-predictive" (Sec. 4.3.2), "ergometer-tracking" (Sec. 4.2.2),
"standing-start" (Sec. 5.2.1). Settings: `ErgometerPredictiveSettings`,
`ErgometerTrackingSettings`, `StandingStartSettings` (JSON round-trip). Each run returns a
`ProblemResult` (engine Result + derived outputs + work-energy audit + convergence report +
summary) saved as Parquet + JSON.
"""

from importlib import import_module
from typing import Any

# Imported on first use, so `worker.problems.contract` (CasADi-free) can be imported by the
# API without loading the problems, the engine and CasADi.
_EXPORTS = {
    "KINDS": ".entry",
    "run_problem": ".entry",
    "settings_for": ".entry",
    "solve_command": ".entry",
    "Cancelled": ".runner",
    "ProblemResult": ".runner",
    "ErgometerPredictiveSettings": ".settings",
    "ErgometerTrackingSettings": ".settings",
    "SolverSettings": ".settings",
    "StandingStartSettings": ".settings",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(import_module(_EXPORTS[name], __name__), name)
