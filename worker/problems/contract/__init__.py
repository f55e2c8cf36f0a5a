"""The settings contract: every job kind's settings (athlete, bicycle, solver, the three
problems, sweeps) as pydantic models with units, defaults and bounds.

CasADi-free, so the API, the worker, the CLI and the tests import the same definitions and
refuse the same requests. Bounds live with the physics that needs them: the athlete's in
worker/sim/anthropometry.py, the bicycle's and tyre's in worker/sim/bicycle.py and tyre.py,
the solver's and problems' here, the model bounds a simulation may move (crank and joint
rates, Table A.1) in bounds.py.
"""

from worker.sim.anthropometry import AthleteBody, SegmentOverride, Strength
from worker.sim.bicycle import Bicycle
from worker.sim.tyre import TyreParams

from .bounds import JointRateLimits, trial_beyond_bounds
from .ipopt import IpoptNumericOptions
from .jobs import (
    JOB_KINDS,
    PRELIMINARY_DIR,
    SIMULATIONS,
    SWEEP,
    NlpDemoSettings,
    SweepSettings,
)
from .problems import (
    ErgometerPredictiveSettings,
    ErgometerTrackingSettings,
    StandingStartSettings,
    TrialData,
)
from .solver import LOOP_TOL, MAX_INTERVALS, SolverSettings

__all__ = [
    "JOB_KINDS",
    "LOOP_TOL",
    "MAX_INTERVALS",
    "PRELIMINARY_DIR",
    "SIMULATIONS",
    "SWEEP",
    "AthleteBody",
    "Bicycle",
    "ErgometerPredictiveSettings",
    "ErgometerTrackingSettings",
    "IpoptNumericOptions",
    "JointRateLimits",
    "NlpDemoSettings",
    "SegmentOverride",
    "StandingStartSettings",
    "Strength",
    "SolverSettings",
    "SweepSettings",
    "TrialData",
    "TyreParams",
    "trial_beyond_bounds",
]
