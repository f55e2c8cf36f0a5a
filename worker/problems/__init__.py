"""The thesis's three simulations on the worker.ocp engine (issue 4).

    from worker.problems import run_problem, solve_command
    summary = run_problem("ergometer-predictive", {"solver": {"mesh": 100}}, progress, out)

Problems ("kind"): "ergometer-predictive" (Sec. 4.3.2), "ergometer-tracking" (Sec. 4.2.2),
"standing-start" (Sec. 5.2.1). Settings: `ErgometerPredictiveSettings`,
`ErgometerTrackingSettings`, `StandingStartSettings` (JSON round-trip). Each run returns a
`ProblemResult` (engine Solution + derived outputs + work-energy audit + convergence report +
summary) saved as Parquet + JSON.
"""

from worker.lazy import lazy_exports

# Imported on first use, so `worker.problems.contract` (CasADi-free) can be imported by the
# API without loading the problems, the engine and CasADi.
_EXPORTS = {
    "KINDS": ".entry",
    "run_problem": ".entry",
    "settings_for": ".entry",
    "solve_command": ".entry",
    "Cancelled": ".runner",
    "ProblemResult": ".runner",
    "run": ".runner",
    "ErgometerPredictiveSettings": ".contract",
    "ErgometerTrackingSettings": ".contract",
    "SolverSettings": ".contract",
    "StandingStartSettings": ".contract",
}

__all__ = sorted(_EXPORTS)

__getattr__ = lazy_exports(__name__, _EXPORTS)
