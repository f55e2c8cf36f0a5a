"""Error-based mesh refinement (worker/ocp/refine.py, issue 16 item 4), with the doubled-mesh
rule as the reference."""

from __future__ import annotations

import numpy as np
import pytest

from tests.ocp import problems as pr
from worker.ocp import solve_refined
from worker.ocp.refine import (
    SAFETY,
    cap_counts,
    doubled_mesh,
    refined_mesh,
    split,
    split_counts,
)
from worker.problems.contract import SolverSettings


def test_an_interval_is_split_by_how_far_its_error_is_over_tolerance():
    # in units of the target tol / SAFETY: within -> 1; 1.5 and 7 -> 2 pieces (7 / 2**3 < 1);
    # 9 -> 4 (9 / 8 > 1); 1000 -> 4 (at most 2**MAX_LEVELS)
    tol = 1e-3
    target = tol / SAFETY
    counts = split_counts(np.array([0.5, 1.5, 7.0, 9.0, 1000.0]) * target, tol)
    assert counts.tolist() == [1, 2, 2, 4, 4]


def test_splits_are_equal_pieces_and_keep_every_old_breakpoint():
    nodes = np.array([0.0, 0.5, 0.75, 1.0])
    new = split(nodes, np.array([1, 2, 4]))
    assert new == pytest.approx([0.0, 0.5, 0.625, 0.75, 0.8125, 0.875, 0.9375, 1.0])
    assert doubled_mesh({"a": nodes}, 100)["a"] == pytest.approx(split(nodes, np.full(3, 2)))


def test_the_interval_cap_drops_the_splits_of_the_smallest_errors_first():
    err = np.array([5.0, 1.2, 3.0, 9.0])
    capped = cap_counts(np.array([4, 2, 4, 4]), err, max_intervals=10)
    assert capped.tolist() == [4, 1, 1, 4]
    assert capped.sum() <= 10


def test_nothing_over_tolerance_asks_for_no_new_mesh():
    within = {"a": np.array([0.1, 0.9]) / SAFETY}  # errors in units of their tolerance
    assert refined_mesh({"a": np.array([0.0, 0.5, 1.0])}, within, 100) is None


def _solve(refinement: str, **kw):  # noqa: ANN202
    rs = SolverSettings(
        mesh=10,
        max_meshes=5,
        jit=False,
        second_start=False,
        refinement=refinement,
        **kw,
    )
    return solve_refined(pr.double_integrator_time(), rs)


def test_error_refinement_is_denser_at_the_switch_and_as_accurate_as_doubling():
    """Minimum-time double integrator: bang-bang control switching at t = T/2 = 1. Error
    refinement accepts one mesh whose local error is within tolerance, with its smallest
    intervals at the switch; the doubled-mesh rule (reference) reaches the same time."""
    reference = _solve("doubling", objective_rtol=1e-7)
    assert reference.convergence["converged"], reference.convergence["reason"]
    by_error = _solve("error", defect_tol=1e-5)
    c = by_error.convergence
    assert c["converged"], c["reason"]
    assert c["refinement"] == "error" and "local error <= 1e-05" in c["rule"]
    last = c["meshes"][-1]
    assert last["max_defect"] <= 1e-5
    # the same answer as the reference, and the analytic T = 2
    assert by_error.objective == pytest.approx(reference.objective, rel=5e-6)
    assert by_error.objective == pytest.approx(2.0, rel=5e-6)
    # non-uniform: the finest intervals hold the switch, far finer than the coarsest
    mesh = by_error.phase().mesh
    h = np.diff(mesh)
    at_switch = np.searchsorted(mesh, 0.5, side="right") - 1
    assert h[at_switch] == pytest.approx(h.min())
    assert h.max() >= 8 * h.min()
    # a uniform mesh as fine as its finest intervals would have 4x as many or more
    assert 4 * len(h) <= round(1 / h.min())


def test_a_mesh_within_tolerance_from_the_start_is_accepted_without_a_second_solve():
    by_error = solve_refined(
        pr.brachistochrone(),
        SolverSettings(mesh=10, max_meshes=3, jit=False, refinement="error", defect_tol=1e-3),
    )
    c = by_error.convergence
    assert c["converged"] and len(c["meshes"]) == 1
    assert by_error.objective == pytest.approx(pr.brachistochrone_time(), rel=1e-4)
