"""Mesh refinement stopping rule, result persistence, multi-start."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

from tests.ocp import problems as pr
from worker.ocp import (
    DualBlowupGuard,
    Guess,
    IterationInfo,
    PhaseGuess,
    Solution,
    Transcription,
    generated_guess,
    multistart,
    solve,
    solve_refined,
)
from worker.ocp.guess import initial_vector
from worker.problems.contract import SolverSettings


def test_refinement_meets_stopping_rule():
    rs = SolverSettings(mesh=10, objective_rtol=1e-3, path_tol=5e-6, max_meshes=6, jit=False)
    g = Guess(
        phases={
            "swing": PhaseGuess(
                np.array([0.0, 2.0]),
                {"px": [np.sin(np.pi / 3)] * 2, "py": [-0.5] * 2, "lam": [pr.G * 0.5] * 2},
            )
        }
    )
    r = solve_refined(pr.pendulum_dae(tol=1e-6), rs, guess=g)
    rep = r.convergence
    assert rep["converged"], rep["reason"]
    last, prev = rep["meshes"][-1], rep["meshes"][-2]
    assert len(rep["meshes"]) >= 2
    assert last["objective_change"] < 1e-3
    assert last["max_path_violation"] <= 5e-6
    # The first mesh did not satisfy the rule (otherwise refinement proved nothing).
    assert rep["meshes"][0]["max_path_violation"] > 5e-6
    assert sum(last["n_intervals"].values()) > sum(prev["n_intervals"].values())
    assert all(m["iterations"] > 0 for m in rep["meshes"])
    # Fine-sampled rod-length error of the final solution, recomputed independently.
    fr = r.phase().frame
    assert np.max(np.abs(fr["px"] ** 2 + fr["py"] ** 2 - 1)) <= 1e-6 * (1 + 1e-6)


def test_refinement_callback_sees_mesh_index():
    seen = []
    solve_refined(
        pr.brachistochrone(),
        SolverSettings(mesh=5, max_meshes=3, objective_rtol=1e-12, jit=False),
        callback=seen.append,
    )
    assert sorted({i.mesh_index for i in seen}) == [0, 1, 2]
    assert {i.n_intervals for i in seen} == {5, 10, 20}


def test_dual_blowup_guard_trips_only_on_a_sustained_run():
    g = DualBlowupGuard(1e8, 3)

    def it(k, du):
        return IterationInfo(k, 0.0, 1.0, du, 0, 10)

    assert all(g(it(k, du)) for k, du in enumerate([1e9, 1e9, 1e3, 1e9, 1e9]))
    assert g.tripped_at is None
    assert g(it(5, 1e9)) is False and g.tripped_at == 5


def test_result_save_load_roundtrip(tmp_path):
    r = solve(pr.two_phase_energy(True), mesh=8)
    d = r.save(tmp_path / "res")
    meta = json.loads((d / "metadata.json").read_text())
    assert meta["format"] == "startlab-ocp-result/1" and meta["version"]
    assert [p["name"] for p in meta["phases"]] == ["first", "second"]
    df = pd.read_parquet(d / "trajectory_second.parquet")
    assert list(df.columns) == ["t", "tau", "interval", "is_node", "x", "v", "e", "u"]
    back = Solution.load(d)
    assert back.objective == r.objective and back.scheme == r.scheme
    pd.testing.assert_frame_equal(back.phases["second"].frame, r.phases["second"].frame)
    # In memory the scheme's polynomials reproduce the stored collocation points; a loaded
    # result has only the points and refuses to pretend otherwise.
    fr = r.phases["second"].frame
    W, T = r.sample("second", fr["tau"].to_numpy())
    np.testing.assert_allclose(W[:3], fr[["x", "v", "e"]].to_numpy().T, atol=1e-10)
    assert r.can_sample and not back.can_sample
    with pytest.raises(ValueError, match="in-memory"):
        back.sample("second", [0.5])
    # A loaded result still warm-starts (linear interpolation of stored points).
    again = solve(pr.two_phase_energy(True), mesh=8, guess=back.to_guess())
    assert again.success and again.stats["iterations"] <= r.stats["iterations"]


def test_guess_from_time_series_is_interpolated_onto_mesh():
    ocp = pr.double_integrator_energy(duration=2.0)
    t = np.linspace(0, 2, 5)  # coarser than the mesh; linear data interpolate exactly
    g = Guess(phases={"move": PhaseGuess(t, {"x": 0.5 * t, "u": 3 - t})})
    tr = Transcription(ocp, mesh=7)
    w0, lam = initial_vector(tr, g)
    (sol,), _ = tr.unpack(w0)
    tp = tr.layouts[0].tau_points * 2.0
    np.testing.assert_allclose(sol["X"][0, 1:-1], 0.5 * tp[1:-1], atol=1e-12)
    np.testing.assert_allclose(sol["U"][0], 3 - tp, atol=1e-12)
    # Endpoints are clipped into the fixed x0 / xf bounds; v was not given: generated (0).
    assert sol["X"][0, 0] == 0.0 and sol["X"][0, -1] == 1.0
    np.testing.assert_allclose(sol["X"][1], 0.0)
    assert lam == {}


def test_multistart_spread():
    ocp = pr.brachistochrone()

    def perturb(base, rng, i):
        g = generated_guess(ocp)
        ph = g.phases["slide"]
        ph.values["theta"] = np.clip(ph.values["theta"] + rng.uniform(-1, 1), 0.05, 3.0)
        ph.duration = 0.5 + 0.2 * i
        return g

    rep = multistart(ocp, 3, perturb, watch_states=[("slide", "x")], mesh=15)
    assert len({r.stats["t_build"] for r in rep.results}) == 1  # one NLP build shared
    sp = rep.spread()
    assert sp["n_success"] == 3 and sp["n_starts"] == 3
    T = pr.brachistochrone_time()
    assert sp["objective"]["min"] == pytest.approx(T, rel=1e-3)
    assert sp["objective"]["max"] - sp["objective"]["min"] < 1e-6
    assert sp["x0.slide.x"]["max"] == 0.0
    assert rep.best is not None and rep.best.objective == pytest.approx(T, rel=1e-3)
