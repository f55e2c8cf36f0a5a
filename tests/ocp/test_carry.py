"""Multipliers carried onto a refined mesh (worker/ocp/carry.py, issue 16)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.ocp import problems as pr
from worker.ocp import solve, solve_refined
from worker.ocp.carry import carried_multipliers, point_weights, refines
from worker.ocp.ipopt import IpoptOptions
from worker.ocp.refine import split
from worker.ocp.transcription import Transcription
from worker.problems.contract import SolverSettings

SCHEMES = ("hermite-simpson", "trapezoidal")
COUNTS = np.array([1, 1, 2, 4, 1, 1, 1, 2, 1, 1, 1, 1])  # an error refinement of 12 intervals


def _solved(ocp, scheme: str):  # noqa: ANN202
    a = solve(ocp, len(COUNTS), scheme)
    nodes = a.breakpoints
    return a, nodes, {name: split(m, COUNTS) for name, m in nodes.items()}


def test_quadrature_weights_sum_to_the_phase():
    nodes = np.array([0.0, 0.1, 0.5, 1.0])
    for scheme in SCHEMES:
        assert point_weights(scheme, nodes).sum() == pytest.approx(1.0)
    assert point_weights("hermite-simpson", nodes)[:3] == pytest.approx([0.1 / 6, 0.4 / 6, 0.5 / 6])


@pytest.mark.parametrize("scheme", SCHEMES)
def test_on_the_same_mesh_the_multipliers_are_kept_exactly(scheme):
    ocp = pr.two_phase_energy(False)
    a, nodes, _ = _solved(ocp, scheme)
    lam = carried_multipliers(Transcription(ocp, nodes, scheme), nodes, *a._lam)
    assert np.array_equal(lam["lam_x0"], a._lam[0])
    assert np.array_equal(lam["lam_g0"], a._lam[1])


@pytest.mark.parametrize("scheme", SCHEMES)
def test_carried_multipliers_approximate_the_refined_meshs_own(scheme):
    # the two-phase minimum-energy double integrator: smooth costates, a phase link
    ocp = pr.two_phase_energy(False)
    a, nodes, new = _solved(ocp, scheme)
    tr = Transcription(ocp, new, scheme)
    lam = carried_multipliers(tr, nodes, *a._lam)["lam_g0"]
    refined = solve(ocp, new, scheme, a.to_guess())._lam[1]
    assert len(lam) == len(refined)
    assert np.abs(lam - refined).max() <= 0.05 * np.abs(refined).max()


@pytest.mark.parametrize("scheme", SCHEMES)
def test_a_refined_mesh_warm_started_with_them_needs_fewer_iterations(scheme):
    ocp = pr.two_phase_energy(False)
    a, _, new = _solved(ocp, scheme)
    point_only = solve(ocp, new, scheme, a.to_guess())
    carried = solve(ocp, new, scheme, a.to_guess(carry=True), IpoptOptions(warm_start=True))
    assert carried.success and point_only.success
    assert carried.objective == pytest.approx(point_only.objective, rel=1e-8)
    assert carried.stats["iterations"] < point_only.stats["iterations"]


def test_a_mesh_that_does_not_refine_the_old_one_is_refused():
    ocp = pr.double_integrator_energy()
    a = solve(ocp, 10)
    tr = Transcription(ocp, 15)  # 0.1 is no breakpoint of 15 equal intervals
    with pytest.raises(ValueError, match="does not refine"):
        carried_multipliers(tr, a.breakpoints, *a._lam)


def test_only_a_mesh_refining_every_phase_takes_them():
    old = {"gate": np.linspace(0, 1, 11), "launch": np.linspace(0, 1, 101)}
    assert refines(old, {"gate": 20, "launch": 200})
    assert refines(old, {"gate": split(old["gate"], COUNTS[:10]), "launch": 100})
    # a gate phase rounded from a ratio (standing start: round(n * 15 / 100)) need not nest
    assert not refines(old, {"gate": 21, "launch": 200})


def test_the_refinement_loop_carries_them_to_the_same_answer_in_fewer_iterations():
    def run(carry: bool):  # noqa: ANN202
        rs = SolverSettings(
            mesh=10,
            max_meshes=3,
            jit=False,
            second_start=False,
            refinement="doubling",
            objective_rtol=1e-12,  # three meshes whatever their objectives
            carry_multipliers=carry,
        )
        return solve_refined(pr.brachistochrone(), rs)

    with_, without = run(True), run(False)
    later = [[m["iterations"] for m in s.convergence["meshes"][1:]] for s in (with_, without)]
    carried = [
        [m["multipliers_carried"] for m in s.convergence["meshes"]] for s in (with_, without)
    ]
    assert carried == [[False, True, True], [False, False, False]]
    assert len(later[0]) == len(later[1]) == 2
    assert sum(later[0]) < sum(later[1])
    assert with_.objective == pytest.approx(without.objective, rel=1e-8)
