"""MKL PARDISO through IPOPT's runtime PARDISO interface (worker/ocp/pardiso.py): chosen only
by the worker's configuration, on the first mesh only for a problem with one natural start,
MUMPS whenever it is unavailable; and, where MKL is installed, the same optimum as MUMPS,
each mesh's record naming its solver."""

from __future__ import annotations

import pytest

from worker.ocp import pardiso
from worker.problems import ErgometerPredictiveSettings, SolverSettings, run
from worker.problems import ergometer_predictive as ep


@pytest.fixture(autouse=True)
def fresh_library_lookup():
    pardiso.pardiso_library.cache_clear()
    yield
    pardiso.pardiso_library.cache_clear()


def test_mumps_unless_the_worker_asks_for_pardiso(monkeypatch):
    monkeypatch.delenv(pardiso.SOLVER_ENV, raising=False)
    assert [pardiso.linear_solver(k) for k in range(3)] == ["mumps"] * 3
    monkeypatch.setenv(pardiso.SOLVER_ENV, "hsl")
    assert pardiso.linear_solver(1) == "mumps"


def test_no_mkl_means_mumps(monkeypatch, tmp_path):
    monkeypatch.setenv(pardiso.SOLVER_ENV, "pardiso")
    monkeypatch.setenv(pardiso.MKL_ENV, str(tmp_path / "libmkl_rt.so.missing"))
    assert pardiso.pardiso_library() is None
    assert pardiso.linear_solver(1) == "mumps"
    assert pardiso.linear_solver(0, first_mesh_too=True) == "mumps"


def test_only_a_problem_with_one_natural_start_may_solve_its_first_mesh_with_pardiso():
    """The sprints' first mesh picks one of many optima (their second start says how far
    apart): it stays on MUMPS; a tracking fit starts from its trial."""
    from worker.problems.entry import PROBLEMS, settings_for
    from worker.problems.runner import ProblemHooks

    one_start = {
        kind: ProblemHooks(PROBLEMS[kind], settings_for(kind, {}), None, None).one_start
        for kind in ("ergometer-predictive", "standing-start", "ergometer-tracking")
    }
    assert one_start == {
        "ergometer-predictive": False,
        "standing-start": False,
        "ergometer-tracking": True,
    }


@pytest.mark.skipif(pardiso.find_mkl() is None, reason="MKL (pip install --no-deps mkl) absent")
def test_pardiso_refines_to_the_optimum_mumps_finds(monkeypatch):
    solver = SolverSettings(mesh=15, max_meshes=3, jit=False, second_start=False)
    s = ErgometerPredictiveSettings(duration=1.0, guess_final_angle=4.0, solver=solver)
    monkeypatch.setenv(pardiso.SOLVER_ENV, "mumps")
    ref = run(ep.PROBLEM, s)
    assert {m["linear_solver"] for m in ref.convergence["meshes"]} == {"mumps"}
    monkeypatch.setenv(pardiso.SOLVER_ENV, "pardiso")
    assert pardiso.linear_solver(0) == "mumps" and pardiso.linear_solver(1) == "pardiso"
    assert pardiso.linear_solver(0, first_mesh_too=True) == "pardiso"
    got = run(ep.PROBLEM, s)
    assert got.summary["success"] and got.convergence["converged"]
    solvers = [m["linear_solver"] for m in got.convergence["meshes"]]  # the record says which
    assert solvers[0] == "mumps" and set(solvers[1:]) == {"pardiso"}
    assert got.summary["objective"] == pytest.approx(ref.summary["objective"], rel=1e-4)


@pytest.mark.skipif(pardiso.find_mkl() is None, reason="MKL (pip install --no-deps mkl) absent")
@pytest.mark.parametrize("second_start", [False, True], ids=["meshes in turn", "child ahead"])
def test_a_failed_pardiso_mesh_is_solved_again_with_mumps(monkeypatch, second_start):
    """PARDISO is not robust on every mesh (ocp README, Findings): a PARDISO solve that
    fails leaves the mesh to MUMPS from the same start, so the answer is MUMPS's and the
    mesh's record says what happened, also when a child solved it while the second start
    ran. The failure is forced: PARDISO's solves are given two iterations."""
    from worker.ocp import ipopt

    solver = SolverSettings(mesh=15, max_meshes=3, jit=False, second_start=second_start)
    s = ErgometerPredictiveSettings(duration=1.0, guess_final_angle=4.0, solver=solver)
    monkeypatch.setenv(pardiso.SOLVER_ENV, "mumps")
    ref = run(ep.PROBLEM, s)
    real = ipopt.pardiso_options
    monkeypatch.setattr(
        ipopt,
        "pardiso_options",
        lambda name: {**real(name), "max_iter": 2} if name == "pardiso" else real(name),
    )
    monkeypatch.setenv(pardiso.SOLVER_ENV, "pardiso")
    got = run(ep.PROBLEM, s)
    assert got.summary["success"] and got.convergence["converged"]
    later = got.convergence["meshes"][1:]
    assert later and all(m["linear_solver"] == "mumps" for m in later)
    assert all(
        "PARDISO Maximum_Iterations_Exceeded after 2 iterations" in m["guard"] for m in later
    )
    assert got.summary["objective"] == pytest.approx(ref.summary["objective"], rel=1e-9)
    if second_start:
        assert all(m["solved_ahead"]["used"] for m in later)


def test_a_pardiso_solve_is_stopped_once_it_leaves_the_optimum_it_had_nearly_reached():
    """The divergence seen with PARDISO (ocp README, Findings: within 1e-3 of an optimum,
    then steps of norm 1e3 and more) stops the solve, so MUMPS takes over early; a warm
    start's own infeasibility, a healthy path's rise (MUMPS's near an optimum: ~5e-6 to
    ~3e-3) and a cold path's jump after a feasible but far from optimal iterate (the tracking
    fit's: 7e-5 at a dual infeasibility of 4e6, then 8.3) do not."""
    from worker.ocp.ipopt import IterationInfo
    from worker.ocp.mesh import PardisoDivergence

    def path(iterates):
        watch, seen = PardisoDivergence(), []
        cb = watch.around(lambda info: seen.append(info.iteration))
        for k, (inf_pr, inf_du) in enumerate(iterates):
            if cb(IterationInfo(k, 0.0, inf_pr, inf_du, 1, 200)) is False:
                break
        return watch.tripped_at, seen

    healthy = [
        (0.54, 0.47),
        (0.3, 0.2),
        (5e-6, 1e-4),
        (2.5e-4, 3.7e-2),
        (2.9e-3, 4e-4),
        (1e-7, 1e-9),
    ]
    assert path(healthy) == (None, [0, 1, 2, 3, 4, 5])
    diverging = [(0.54, 0.47), (5e-6, 1e-4), (1e-3, 3e-3), (1.8, 0.37), (7.3, 56.0)]
    assert path(diverging) == (3, [0, 1, 2])
    cold = [(8.1, 1.9), (7e-5, 4e6), (8.3, 0.8), (2.0, 0.1), (1e-8, 1e-7)]
    assert path(cold) == (None, [0, 1, 2, 3, 4])
