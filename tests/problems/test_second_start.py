"""Issue 16 item 5: the second start of the first mesh (worker/ocp/mesh.py) gives the same
answer however loaded the machine is. Its child is bounded by iterations, not wall time; the
main process waits for it (a hung child aside) and still hears a cancel while it waits."""

from __future__ import annotations

import time

import pytest

from worker.ocp import Cancelled
from worker.ocp import mesh as mesh_module
from worker.problems import ErgometerPredictiveSettings, SolverSettings, run
from worker.problems import ergometer_predictive as ep
from worker.proc import pid_alive

# longer than the old wait for the second start (max(main solve, 5 s)) and than the main solve
SLOW_S = 6.0
# the record's fields that must not depend on the load (t_second is a wall time)
SAME = ("objectives", "ok", "chosen", "stopped", "stop_reason", "iterations_second", "spread")


def settings(
    max_meshes: int = 1, mesh: int = 15, final_angle: float = 4.0
) -> ErgometerPredictiveSettings:
    """A 1 s sprint on a coarse mesh (the child takes ~30-45 iterations)."""
    solver = SolverSettings(mesh=mesh, max_meshes=max_meshes, jit=False)
    return ErgometerPredictiveSettings(duration=1.0, guess_final_angle=final_angle, solver=solver)


# Cases where the two starts end within ~1e-7 of each other: which one is better depends on
# the machine's floating point (mesh 15 on the CI machine of d4f27b8, mesh 14 / 20 / 10 on
# another of the same kind, 2026-12-25), so the test takes the first that replaces.
REPLACING_CASES = [(15, 4.0), (14, 4.0), (20, 3.5), (10, 4.0), (16, 3.5), (12, 3.5)]


def replacing_case():
    """(settings, result) of the first case whose second start's answer is kept."""
    for mesh, angle in REPLACING_CASES:
        s = settings(mesh=mesh, final_angle=angle)
        pr = run(ep.PROBLEM, s)
        if pr.summary["robustness"]["chosen"] == 1:
            return s, pr
    pytest.fail(f"the second start's answer was kept in none of {REPLACING_CASES}")


def slow_child(monkeypatch, seconds: float) -> None:
    """The child sleeps `seconds` before it solves (a loaded machine, at its worst)."""
    solve = mesh_module.SecondStart._solve

    def slow(self, guess):
        time.sleep(seconds)
        return solve(self, guess)

    monkeypatch.setattr(mesh_module.SecondStart, "_solve", slow)


def assert_same_answer(a, b) -> None:
    ra, rb = a.summary["robustness"], b.summary["robustness"]
    assert {k: ra.get(k) for k in SAME} == {k: rb.get(k) for k in SAME}
    assert a.result.objective == b.result.objective
    assert a.result.stats["iterations"] == b.result.stats["iterations"]
    assert a.result.phase().frame.equals(b.result.phase().frame)
    assert a.result.parameters == b.result.parameters


def test_a_slow_second_start_gives_the_same_answer(monkeypatch):
    s, a = replacing_case()  # the case exercises the replacement
    slow_child(monkeypatch, SLOW_S)
    b = run(ep.PROBLEM, s)
    assert_same_answer(a, b)
    assert not b.summary["robustness"]["stopped"]


def test_the_kept_second_start_is_its_own_answer_not_solved_again():
    _, pr = replacing_case()
    first = pr.convergence["meshes"][0]
    rob = first["second_start"]
    assert first["objective"] == rob["objectives"][1]  # the child's, to the last bit
    assert first["iterations"] == 0 < rob["iterations_second"]
    assert first["success"]


def test_the_child_over_its_iteration_bound_is_stopped_the_same_way_fast_or_slow(monkeypatch):
    """Bound 5 iterations: the fast child is past it when the main solve ends (it stops
    late), the slow one learns it before its first iteration; the records are the same."""
    monkeypatch.setattr(mesh_module, "SECOND_START_MIN_ITER", 5)
    monkeypatch.setattr(mesh_module, "SECOND_START_ITER_FACTOR", 0)
    a = run(ep.PROBLEM, settings())
    slow_child(monkeypatch, 3.0)
    b = run(ep.PROBLEM, settings())
    rob = a.summary["robustness"]
    assert rob["stopped"] and rob["iteration_bound"] == 5
    assert "5 iterations" in rob["stop_reason"]
    assert rob["chosen"] == 0 and rob["objectives"][1] is None and rob["ok"] == [True, False]
    assert_same_answer(a, b)


def test_a_hung_child_is_stopped_and_reported(monkeypatch, forked_calls):
    monkeypatch.setattr(mesh_module, "HUNG_MIN_S", 1.0)
    monkeypatch.setattr(mesh_module, "HUNG_FACTOR", 0.0)
    made = forked_calls
    slow_child(monkeypatch, 60.0)
    t = time.perf_counter()
    pr = run(ep.PROBLEM, settings())
    assert time.perf_counter() - t < 30
    rob = pr.summary["robustness"]
    assert rob["stopped"] and rob["chosen"] == 0 and rob["objectives"][1] is None
    assert "wall time" in rob["stop_reason"]
    assert pr.result.success
    assert made and not pid_alive(made[0].pid)


def test_a_cancel_while_waiting_for_the_child_stops_both_within_seconds(monkeypatch, forked_calls):
    made = forked_calls
    slow_child(monkeypatch, 60.0)
    announced: list[float] = []  # when the first mesh's answer was announced

    def progress(info: dict) -> None:
        if announced:
            raise Cancelled("cancelled by request")

    with pytest.raises(Cancelled):
        run(
            ep.PROBLEM,
            settings(max_meshes=2),
            progress,
            preliminary=lambda pr: announced.append(time.perf_counter()),
        )
    assert announced, "the first answer is announced before the wait"
    assert time.perf_counter() - announced[0] < 3.0
    assert made and not pid_alive(made[0].pid)
