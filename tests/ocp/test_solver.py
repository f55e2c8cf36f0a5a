"""IPOPT wrapper: progress callback, cancel, warm start, statistics."""

from __future__ import annotations

import numpy as np
import pytest

from tests.ocp import problems as pr
from worker.ocp import Cancelled, IpoptOptions, solve


def test_callback_reports_increasing_iterations():
    seen = []
    r = solve(pr.brachistochrone(), mesh=20, callback=seen.append)
    assert r.success
    its = [i.iteration for i in seen]
    assert its[0] == 0 and its == sorted(its) and len(set(its)) == len(its)
    assert its[-1] == r.stats["iterations"]
    assert all(np.isfinite(i.inf_pr) and np.isfinite(i.inf_du) for i in seen)
    assert seen[-1].inf_pr < 1e-6
    assert seen[-1].objective == pytest.approx(r.objective, rel=1e-6)
    assert all(i.mesh_index == 0 and i.n_intervals == 20 for i in seen)


@pytest.mark.parametrize("how", ["false", "raise"])
def test_cancel_stops_solve(how):
    def cb(info):
        if info.iteration >= 3:
            if how == "raise":
                raise Cancelled
            return False
        return True

    r = solve(pr.pendulum_dae(), mesh=20, callback=cb)
    assert r.stats["cancelled"] and not r.success
    assert r.stats["status"] == "User_Requested_Stop"
    assert r.stats["iterations"] <= 5


def test_callback_error_propagates():
    def cb(info):
        raise RuntimeError("boom")

    with pytest.raises(RuntimeError, match="boom"):
        solve(pr.brachistochrone(), mesh=10, callback=cb)


def test_stats_contents():
    r = solve(pr.brachistochrone(), mesh=10)
    st = r.stats
    assert st["status"] == "Solve_Succeeded" and st["success"]
    assert st["t_build"] > 0 and st["t_solve"] > 0 and st["iterations"] > 0
    for name in ("nlp_f", "nlp_g", "nlp_grad_f", "nlp_jac_g", "nlp_hess_l"):
        assert f"t_wall_{name}" in st["timings"]
    assert st["timings"]["n_call_nlp_hess_l"] >= 1


def test_max_iter_reported_as_failure():
    r = solve(pr.brachistochrone(), mesh=20, options=IpoptOptions(max_iter=2))
    assert not r.success and r.stats["status"] == "Maximum_Iterations_Exceeded"


def test_warm_start_onto_finer_mesh_reduces_iterations():
    ocp = pr.brachistochrone()
    coarse = solve(ocp, mesh=20)
    cold = solve(ocp, mesh=40)
    warm = solve(ocp, mesh=40, guess=coarse.to_guess())
    assert warm.success and cold.success
    assert warm.objective == pytest.approx(cold.objective, rel=1e-7)
    assert warm.stats["iterations"] < cold.stats["iterations"]


def test_dual_warm_start_same_mesh():
    ocp = pr.brachistochrone()
    first = solve(ocp, mesh=30)
    again = solve(
        ocp, mesh=30, guess=first.to_guess(with_duals=True), options=IpoptOptions(warm_start=True)
    )
    assert again.success
    assert again.objective == pytest.approx(first.objective, rel=1e-8)
    assert again.stats["iterations"] <= 3


@pytest.mark.parametrize("scheme", ["trapezoidal", "hermite-simpson"])
def test_hessian_sparsity_is_exact_and_graph_size_mesh_independent(scheme):
    import casadi as ca

    from worker.ocp import Transcription
    from worker.ocp.ipopt import IpoptSolver

    sizes = []
    for n in (10, 40):
        tr = Transcription(pr.pendulum_dae(), n, scheme)
        # The NLP is a fixed handful of MX nodes whatever the mesh (mapped SX inside).
        sizes.append(ca.Function("g", [tr.w, tr.c], [tr.f, tr.g]).n_nodes())
    assert sizes[0] == sizes[1]
    H = IpoptSolver(tr).solver.get_function("nlp_hess_l").sparsity_out(0)
    # Reference: Hessian of the fully expanded SX Lagrangian (structural zeros removed).
    w = ca.SX.sym("w", tr.n_w)
    f, g = ca.Function("nlp", [tr.w, tr.c], [tr.f, tr.g]).expand()(w, tr.p_values)
    lam = ca.SX.sym("lam", g.numel())
    ref = ca.triu(ca.hessian(f + ca.dot(lam, g), w)[0]).sparsity()
    assert H.nnz() == ref.nnz()
    assert H.get_triplet() == ref.get_triplet()
