"""A solution moved onto a finer mesh gets algebraic variables that satisfy g = 0 at the new
points (the models' implicit dynamics are linear in z, so one Newton step is exact)."""

from __future__ import annotations

import numpy as np

from worker.ocp import solve
from worker.ocp.diagnostics import point_values
from worker.ocp.guess import initial_vector
from worker.ocp.transcription import Transcription
from worker.problems import ErgometerPredictiveSettings
from worker.problems import ergometer_predictive as ep


def max_algebraic_residual(tr: Transcription, w0: np.ndarray) -> float:
    phases, p = tr.unpack(w0)
    lay, sol = tr.layouts[0], phases[0]
    _, g, _, _ = point_values(lay, sol["X"], sol["U"], sol["Z"], p, lay.data)
    return float(np.abs(g).max())


def test_warm_start_onto_a_finer_mesh_has_consistent_algebraics(monkeypatch):
    built = ep.build(ErgometerPredictiveSettings(duration=0.5, guess_final_angle=2.5))
    coarse = solve(built.ocp, 8, guess=built.guess)
    assert coarse.success
    tr = Transcription(built.ocp, 16, "hermite-simpson")
    w_new, _ = initial_vector(tr, coarse.to_guess())
    import worker.ocp.guess as guess_module

    monkeypatch.setattr(guess_module, "consistent_algebraics", lambda lay, W, p: W)
    w_raw, _ = initial_vector(tr, coarse.to_guess())
    raw, new = max_algebraic_residual(tr, w_raw), max_algebraic_residual(tr, w_new)
    assert raw > 1.0  # N m: interpolated accelerations do not satisfy the dynamics
    assert new < 1e-3  # N m (round-off through the variable scaling)
