"""StartLab science core: athlete, actuators, tyre, bicycle and the cyclist models.

NumPy, CasADi and pydantic (the parameter models) only: no web, database or Celery imports.
Entry points:

    from worker.sim import AthleteBody, Bicycle, build_model
    model = build_model("track", AthleteBody(height_m=1.83, mass_kg=92.0), Bicycle())
    r = model.residual(q, qd, qdd, tau, lam, s, p)     # implicit dynamics, see multibody.py

Models: "ergometer" (fixed hip, 3 DOF), "ergometer-free" (6 DOF), "track" (10 DOF),
"track-gate" (bicycle clamped, 5 DOF). Coordinates, parameter vectors and extra states are
listed in each model's module docstring (ergometer.py, track.py) and on the returned
MultibodyModel (q_names, p_names, s_names, tau_names, c_names).
"""

from worker.lazy import lazy_exports

# Imported on first use: the CasADi-free modules (units, names, anthropometry) serve the API
# process, which must not load CasADi.
_EXPORTS = {
    "AthleteBody": "worker.sim.anthropometry",
    "SegmentOverride": "worker.sim.anthropometry",
    "Bicycle": "worker.sim.bicycle",
    "MODEL_NAMES": "worker.sim.models",
    "build_model": "worker.sim.models",
    "MultibodyModel": "worker.sim.multibody",
}
__all__ = sorted(_EXPORTS)

__getattr__ = lazy_exports(__name__, _EXPORTS)
