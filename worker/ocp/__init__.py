"""Generic direct-collocation optimal-control engine (CasADi + IPOPT/MUMPS).

Problem definition (`problem`), transcription (`transcription`), NLP solver (`ipopt`),
mesh refinement (`mesh`), solutions (`result`) and multi-start (`multistart`) are separate.
"""

from .evaluate import evaluate, integrate_intervals
from .guess import Guess, PhaseGuess, generated_guess
from .interpolation import HERMITE_SIMPSON, TRAPEZOIDAL
from .ipopt import Cancelled, IpoptOptions, IterationInfo, SolverStats
from .mesh import (
    DualBlowupGuard,
    MeshCheck,
    RefinementHooks,
    RefinementSettings,
    Stage,
    solve_refined,
)
from .multistart import MultiStartReport, multistart
from .problem import OCP, Link, Phase
from .result import Solution
from .solve import Solver, solve
from .transcription import Transcription

__all__ = [
    "HERMITE_SIMPSON",
    "OCP",
    "TRAPEZOIDAL",
    "Cancelled",
    "DualBlowupGuard",
    "Guess",
    "IpoptOptions",
    "IterationInfo",
    "Link",
    "MeshCheck",
    "MultiStartReport",
    "Phase",
    "PhaseGuess",
    "RefinementHooks",
    "RefinementSettings",
    "Solution",
    "Solver",
    "SolverStats",
    "Stage",
    "Transcription",
    "evaluate",
    "generated_guess",
    "integrate_intervals",
    "multistart",
    "solve",
    "solve_refined",
]
