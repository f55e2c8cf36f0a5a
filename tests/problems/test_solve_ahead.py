"""Issue 16: with a stored neighbour, the finest mesh is solved on the second core while the
coarser ones are solved here (worker/ocp/mesh.py, "Solved ahead"); on a cold job the refined
meshes are solved there while the second start runs. The answer is the sequential loop's,
the same fast or slow, and a cancel while waiting stops the child."""

from __future__ import annotations

import copy
import shutil
import time

import pytest

from worker.ocp import Cancelled
from worker.ocp import mesh as mesh_module
from worker.ocp.ipopt import IterationInfo
from worker.problems import ErgometerPredictiveSettings, SolverSettings, run
from worker.problems import ergometer_predictive as ep
from worker.problems.store import SolutionStore
from worker.proc import ForkedCall, pid_alive

NEIGHBOUR = {"height_m": 1.80, "mass_kg": 80.0}
ATHLETE = {"height_m": 1.81, "mass_kg": 81.5}  # within the store's 10 %


def settings(athlete: dict, **solver) -> ErgometerPredictiveSettings:
    """A 1 s sprint on 12, 24, 48 intervals: the objective tolerance is tight enough that
    every mesh is solved (these meshes agree to ~1e-3)."""
    solver = {"mesh": 12, "max_meshes": 3, "jit": False, "objective_rtol": 1e-8, **solver}
    sv = SolverSettings(**solver)
    return ErgometerPredictiveSettings(
        duration=1.0, guess_final_angle=4.0, athlete=athlete, solver=sv
    )


@pytest.fixture(scope="module")
def team_store(tmp_path_factory):
    """A team store holding the neighbour's three solved meshes."""
    root = tmp_path_factory.mktemp("team")
    run(ep.PROBLEM, settings(NEIGHBOUR), store=SolutionStore([root], writable=root))
    assert len(list(root.glob("*/*.npz"))) == 3
    return root


def store_copy(team_store, tmp_path, name: str) -> SolutionStore:
    """The team's store as it is before the job (each run writes its own meshes into it)."""
    root = shutil.copytree(team_store, tmp_path / name)
    return SolutionStore([root], writable=root)


def slow_child(monkeypatch, seconds: float) -> None:
    solve = mesh_module.SolveAhead._solve

    def slow(self):
        time.sleep(seconds)
        return solve(self)

    monkeypatch.setattr(mesh_module.SolveAhead, "_solve", slow)


def assert_same_answer(a, b) -> None:
    assert a.result.objective == b.result.objective
    assert a.result.phase().frame.equals(b.result.phase().frame)
    assert a.convergence["converged"] == b.convergence["converged"]


def test_the_finest_mesh_solved_ahead_gives_the_sequential_answer(team_store, tmp_path):
    seq = run(
        ep.PROBLEM,
        settings(ATHLETE, solve_ahead=False),
        store=store_copy(team_store, tmp_path, "a"),
    )
    ahead = run(ep.PROBLEM, settings(ATHLETE), store=store_copy(team_store, tmp_path, "b"))
    last_seq, last = seq.convergence["meshes"][-1], ahead.convergence["meshes"][-1]
    assert last_seq["solved_ahead"] is None
    done = last["solved_ahead"]
    assert done["used"] and done["reason"] is None
    assert last["warm_start"]["distance"] > 0  # both started from the neighbour
    # the child did the work; this process adopted its answer
    assert last["iterations"] == 0 < done["iterations"]
    assert_same_answer(seq, ahead)


def test_a_slow_child_gives_the_same_answer(team_store, tmp_path, monkeypatch):
    a = run(ep.PROBLEM, settings(ATHLETE), store=store_copy(team_store, tmp_path, "a"))
    slow_child(monkeypatch, 5.0)
    b = run(ep.PROBLEM, settings(ATHLETE), store=store_copy(team_store, tmp_path, "b"))
    assert b.convergence["meshes"][-1]["solved_ahead"]["t_wait"] > 1.0
    assert_same_answer(a, b)


def test_a_cold_job_and_error_refinement_solve_nothing_ahead(team_store, tmp_path):
    cold = run(ep.PROBLEM, settings(ATHLETE, warm_start_store=False, second_start=False))
    assert all(m["solved_ahead"] is None for m in cold.convergence["meshes"])
    error = settings(ATHLETE, refinement="error", max_meshes=2)
    pr = run(ep.PROBLEM, error, store=store_copy(team_store, tmp_path, "a"))
    assert all(m["solved_ahead"] is None for m in pr.convergence["meshes"])


def test_a_child_that_fails_leaves_the_mesh_to_the_job(team_store, tmp_path, monkeypatch):
    def broken(self):
        raise MemoryError("no room for the finest mesh")

    monkeypatch.setattr(mesh_module.SolveAhead, "_solve", broken)
    pr = run(ep.PROBLEM, settings(ATHLETE), store=store_copy(team_store, tmp_path, "a"))
    done = pr.convergence["meshes"][-1]["solved_ahead"]
    assert not done["used"] and "no room for the finest mesh" in done["reason"]
    assert pr.result.success


def test_a_cancel_while_waiting_for_the_child_stops_both(
    team_store, tmp_path, monkeypatch, forked_calls
):
    made = forked_calls
    slow_child(monkeypatch, 60.0)
    seen: list[tuple] = []

    def progress(event: dict) -> None:
        key = (event.get("mesh_step"), event.get("iteration"))
        if event.get("iteration") is not None and seen and seen[-1] == key:
            raise Cancelled("cancelled by request")  # a repeated report: the job is waiting
        seen.append(key)

    t = time.perf_counter()
    with pytest.raises(Cancelled):
        run(ep.PROBLEM, settings(ATHLETE), progress, store=store_copy(team_store, tmp_path, "a"))
    assert time.perf_counter() - t < 30
    assert made and not pid_alive(made[0].pid)


def test_a_child_s_progress_reaches_its_parent():
    shared = mesh_module.ChildProgress()
    assert shared.latest() is None  # nothing reported yet
    info = IterationInfo(7, -1.5, 1e-3, 2e-4, 2, 48)
    ForkedCall(lambda: shared.write(info)).result()
    assert shared.latest() == info


def cold(**solver) -> ErgometerPredictiveSettings:
    """No stored start: the first mesh has its second start on the other core."""
    return settings(ATHLETE, warm_start_store=False, **solver)


def test_while_the_second_start_runs_the_next_meshes_are_solved_ahead(monkeypatch):
    def no_answer(self, guess):  # noqa: ANN202 - a second start that ends without one
        time.sleep(2.0)
        return {
            "objective": None,
            "ok": False,
            "iterations": 0,
            "iterations_total": 0,
            "t": 2.0,
            "solution": None,
            "signature": None,
        }

    monkeypatch.setattr(mesh_module.SecondStart, "_solve", no_answer)  # the main one is kept
    seq = run(ep.PROBLEM, cold(solve_ahead=False))
    events: list[dict] = []
    ahead = run(ep.PROBLEM, cold(), events.append)
    # while this process waited, its progress followed the child's iterations on the refined
    # meshes (this process iterates on the first mesh only)
    assert any(e.get("mesh_step", 0) >= 1 and e.get("iteration", 0) > 0 for e in events)
    assert seq.convergence["meshes"][0]["second_start"] is not None
    assert all(m["solved_ahead"] is None for m in seq.convergence["meshes"])
    later = ahead.convergence["meshes"][1:]
    assert len(later) == 2  # the objective tolerance leaves no mesh out
    for m in later:  # the child refined the main first answer; this process adopted each
        done = m["solved_ahead"]
        assert done["used"] and done["reason"] is None
        assert m["iterations"] == 0 < done["iterations"]
    assert ahead.convergence["meshes"][0]["second_start"]["chosen"] == 0
    assert_same_answer(seq, ahead)


def test_when_the_second_start_is_kept_the_mesh_ahead_is_dropped(monkeypatch, forked_calls):
    # the second start's answer taken instead of the main one (here a copy of it, so that
    # the loop refines another Solution than the one the child started from)
    better = mesh_module._better_start

    def other_kept(*args, **kw):  # noqa: ANN202
        chosen, check, robust = better(*args, **kw)
        return copy.copy(chosen), check, robust

    seq = run(ep.PROBLEM, cold(solve_ahead=False))
    monkeypatch.setattr(mesh_module, "_better_start", other_kept)
    n_before = len(forked_calls)
    pr = run(ep.PROBLEM, cold())
    assert all(m["solved_ahead"] is None for m in pr.convergence["meshes"])
    made = forked_calls[n_before:]
    assert len(made) == 2  # the second start and the mesh ahead, which was stopped
    assert not pid_alive(made[1].pid)
    assert_same_answer(seq, pr)
