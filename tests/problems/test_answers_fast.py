"""Issue 16: one compiled object per model structure, the solution store, preliminary answers
and the same answer twice."""

from __future__ import annotations

import json

import casadi as ca
import numpy as np
import pytest

from worker.ocp import Transcription
from worker.problems import ErgometerPredictiveSettings, SolverSettings, run, run_problem
from worker.problems import ergometer_predictive as ep
from worker.problems.store import SolutionStore, distance, features, structure
from worker.sim.anthropometry import AthleteBody
from worker.sim.bicycle import Bicycle


def short(**kw) -> ErgometerPredictiveSettings:
    solver = SolverSettings(mesh=12, max_meshes=2, jit=False)
    return ErgometerPredictiveSettings(duration=0.6, guess_final_angle=3.0, solver=solver, **kw)


def interval_source(settings: ErgometerPredictiveSettings) -> str:
    """The C source CasADi generates for the first mesh's interval function (what the JIT
    cache keys its objects on)."""
    tr = Transcription(ep.build(settings).ocp, 12)
    cg = ca.CodeGenerator("interval")
    cg.add(tr._interval_function(tr.layouts[0]))
    return cg.dump()


def test_new_athlete_and_crank_length_reuse_the_compiled_code():
    base = interval_source(short())
    other = short(
        athlete=AthleteBody(height_m=1.70, mass_kg=70.0, sex="female"),
        bicycle=Bicycle(crank_length=0.165),
    )
    assert interval_source(other) == base
    # the athlete still matters: the numbers reach the NLP as its parameter vector
    a, b = (Transcription(ep.build(s).ocp, 12) for s in (short(), other))
    assert a.signature == b.signature
    assert not np.allclose(a.p_values, b.p_values)


def test_features_ignore_how_the_answer_is_sought_and_see_what_changes_it():
    a = short().to_dict()
    b = short(athlete=AthleteBody(mass_kg=93.0)).to_dict()
    b["solver"]["max_iter"] = 17
    assert structure(a) == structure(b)
    assert distance(features(a), features(b)) == pytest.approx(3.0 / 93.0)
    c = short(model="ergometer").to_dict()
    assert structure(c) != structure(a)


def test_store_gives_the_nearest_entry_within_the_distance_limit(tmp_path):
    store = SolutionStore([tmp_path], writable=tmp_path, max_distance=0.05)
    nlp = {"w": np.arange(3.0), "lam_x": np.zeros(3), "lam_g": np.ones(2)}
    store.put("sig", {"mass": 90.0}, nlp, -1.0)
    store.put("sig", {"mass": 94.0}, {**nlp, "w": np.arange(3.0) + 10}, -2.0)
    hit = store.nearest("sig", {"mass": 93.0})
    assert hit.objective == -2.0 and hit.w[0] == 10.0
    assert hit.distance == pytest.approx(1.0 / 94.0)
    assert store.nearest("sig", {"mass": 120.0}) is None  # > 5 % from both
    assert store.nearest("other", {"mass": 93.0}) is None
    SolutionStore([tmp_path]).put("sig", {"mass": 93.0}, nlp, 0.0)  # read-only: no entry
    assert len(list((tmp_path / "sig").glob("*.npz"))) == 2


def test_a_neighbour_in_the_store_starts_each_mesh_with_its_multipliers(tmp_path):
    store = SolutionStore([tmp_path], writable=tmp_path)
    first = run(ep.PROBLEM, short(), store=store)
    assert first.convergence["meshes"][0]["warm_start"] is None
    assert len(list(tmp_path.rglob("*.npz"))) == len(first.convergence["meshes"])
    near = short(athlete=AthleteBody(mass_kg=91.0))
    cold = run(ep.PROBLEM, near)
    warm = run(ep.PROBLEM, near, store=store)
    for mesh in warm.convergence["meshes"]:
        assert mesh["warm_start"]["distance"] == pytest.approx(1.0 / 91.0)
    it_cold = sum(m["iterations"] for m in cold.convergence["meshes"])
    it_warm = sum(m["iterations"] for m in warm.convergence["meshes"])
    assert it_warm < 0.5 * it_cold
    assert warm.result.objective == pytest.approx(cold.result.objective, rel=0.02)


def test_the_first_mesh_is_published_as_preliminary_then_replaced(tmp_path):
    seen = []

    def progress(event):
        if event.get("stage") == "preliminary":
            meta = json.loads((tmp_path / "preliminary" / "problem.json").read_text())
            seen.append((event, meta["summary"], meta["convergence"]))

    summary = run_problem("ergometer-predictive", short().to_dict(), progress, tmp_path)
    assert len(seen) == 1
    event, prelim, conv = seen[0]
    assert event["preliminary"] is True and prelim["preliminary"] is True
    assert conv["converged"] is False and prelim["mesh"] == {"ride": 12}
    assert event["objective"] == pytest.approx(prelim["objective"])
    assert not (tmp_path / "preliminary").exists()
    assert "preliminary" not in summary and summary["mesh"] == {"ride": 24}


def test_the_same_job_twice_gives_the_same_answer():
    a, b = (run(ep.PROBLEM, short()) for _ in range(2))
    assert a.result.objective == b.result.objective
    fa, fb = a.result.phase().frame, b.result.phase().frame
    assert fa.equals(fb)


def test_the_better_of_two_starts_is_refined_and_both_are_reported():
    pr = run(ep.PROBLEM, short())
    first = pr.convergence["meshes"][0]
    rob = first["second_start"]
    assert pr.summary["robustness"] == rob
    a, b = rob["objectives"]
    assert rob["iterations_second"] > 0 and rob["t_second"] > 0
    assert rob["spread"] == pytest.approx(abs(a - b) / max(abs(a), abs(b)))
    best = min(o for o, ok in zip(rob["objectives"], rob["ok"], strict=True) if ok)
    assert rob["objectives"][rob["chosen"]] == pytest.approx(best, rel=1e-8)
    assert first["objective"] == pytest.approx(best, rel=1e-6)
    assert pr.convergence["meshes"][1]["second_start"] is None


def test_no_second_start_when_switched_off():
    s = short()
    s.solver.second_start = False
    assert run(ep.PROBLEM, s).summary["robustness"] is None


def test_sweep_points_leave_the_second_core_to_the_next_point():
    from worker.problems.contract import SweepSettings

    sweep = SweepSettings(
        kind="ergometer-predictive", base={"duration": 2.0}, grid={"crank_load": [0.0, 5.0]}
    )
    assert [s.solver.second_start for _, s in sweep.expand()] == [False, False]
    asked = SweepSettings(
        kind="ergometer-predictive",
        base={"solver": {"second_start": True}},
        grid={"crank_load": [0.0]},
    )
    assert asked.expand()[0][1].solver.second_start is True


def test_a_repeated_job_starts_from_its_stored_answer_and_ends_there(tmp_path):
    store = SolutionStore([tmp_path], writable=tmp_path)
    first = run(ep.PROBLEM, short(), store=store)
    again = run(ep.PROBLEM, short(), store=store)
    assert all(m["warm_start"]["distance"] == 0.0 for m in again.convergence["meshes"])
    assert again.result.objective == pytest.approx(first.result.objective, rel=1e-6)
    n_first = sum(m["iterations"] for m in first.convergence["meshes"])
    assert sum(m["iterations"] for m in again.convergence["meshes"]) < n_first / 3


@pytest.mark.parametrize("kind", ["ergometer-predictive", "standing-start"])
def test_the_shipped_library_starts_every_mesh_of_the_default_problems(kind):
    """The library (worker/problems/library) holds the default athlete's solved meshes for
    this code's NLP layout, so a new athlete near the default starts every mesh from them: a
    change of layout or scaling that orphans it fails here (rebuild: python -m
    worker.problems.store KIND)."""
    from worker.ocp.transcription import nlp_signature
    from worker.problems.entry import PROBLEMS, settings_for
    from worker.problems.store import LIBRARY, store_key

    problem = PROBLEMS[kind]
    s = settings_for(kind, {"athlete": {"height_m": 1.84, "mass_kg": 95.0}})
    raw = s.to_dict()
    ocp = problem.build(s).ocp
    library = SolutionStore([LIBRARY])
    for k in range(s.solver.max_meshes):
        n = s.solver.mesh * 2**k
        mesh = n if problem.mesh is None else problem.mesh(s, n)
        key = store_key(kind, structure(raw), nlp_signature(ocp, mesh, s.solver.scheme))
        hit = library.nearest(key, features(raw))
        assert hit is not None, f"no library start for mesh {k} ({mesh} intervals)"
        assert hit.distance == pytest.approx(5.0 / 95.0)


def _trial(scale: float) -> dict:
    t = np.linspace(0.0, 1.0, 101)
    return {
        "t": t.tolist(),
        "crank": (scale * 4.0 * t**2).tolist(),
        "crank_torque": (scale * (300.0 - 100.0 * t)).tolist(),
        "hip": (0.8 + 0.3 * scale * np.sin(6 * t)).tolist(),
        "knee": (1.2 + 0.5 * scale * np.sin(6 * t)).tolist(),
        "ankle": (0.1 * scale * np.cos(6 * t)).tolist(),
    }


def test_a_new_trial_reuses_the_tracking_problems_compiled_code():
    """What the worker's warm-up compiles (worker/problems/warmup.py) serves real trials."""
    from worker.problems import ErgometerTrackingSettings
    from worker.problems import ergometer_tracking as et

    def source(scale: float) -> str:
        s = ErgometerTrackingSettings(trial=_trial(scale), duration=1.0)
        tr = Transcription(et.build(s).ocp, 12)
        cg = ca.CodeGenerator("interval")
        cg.add(tr._interval_function(tr.layouts[0]))
        return cg.dump()

    assert source(1.0) == source(0.7)
