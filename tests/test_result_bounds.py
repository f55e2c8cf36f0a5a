"""A result that rides a model bound says so (issue 17, item 6): a real small solve whose
crank-rate bound is set below the cadence the sprint reaches reports it in its summary (and
its preliminary answer), the API returns it and the result page shows it."""

from __future__ import annotations

import json
import math
import shutil

import pandas as pd
import pytest

from backend.db.engine import session_scope
from backend.db.models import Job, JobStatus, Result
from backend.storage import result_dir
from frontend.pages.results import bound_notices
from worker.problems import run_problem

BOUND = 6.0  # rad/s: the 1 s sprint from rest reaches ~8 rad/s with the default 20 rad/s
LOW_BOUND = {  # the 1 s start of tests/test_simulation_jobs.py SMALL, VM, one start
    "duration": 1.0,
    "guess_final_angle": 4.0,
    "crank_rate_max": BOUND,
    "solver": {"mesh": 15, "max_meshes": 2, "jit": False, "second_start": False},
}


@pytest.fixture(scope="module")
def solved(tmp_path_factory):  # noqa: ANN001, ANN201
    out = tmp_path_factory.mktemp("low-bound")
    seen = {}

    def progress(event: dict) -> None:
        if event.get("stage") == "preliminary":
            seen["preliminary"] = json.loads((out / "preliminary" / "problem.json").read_text())

    summary = run_problem("ergometer-predictive", LOW_BOUND, progress, out)
    return summary, seen["preliminary"]["summary"], out


def _crank_rate(entries: list[dict]) -> dict:
    (entry,) = [e for e in entries if e["variable"] == "crank_dot"]
    return entry


def test_the_summary_reports_the_crank_rate_bound_it_rides(solved):
    summary, _, out = solved
    assert summary["success"] and summary["converged"]
    traj = pd.read_parquet(out / "trajectory_ride.parquet")
    t, rate = traj["t"].to_numpy(), traj["crank_dot"].to_numpy()
    assert rate.max() <= BOUND * (1 + 1e-6)  # the bound held ...
    at = t[rate >= BOUND * 0.999]  # ... and the sprint reached it, then stayed there
    assert at[-1] == pytest.approx(1.0) and at[0] > 0.3
    e = _crank_rate(summary["bounds_active"])
    assert (e["kind"], e["side"], e["setting"], e["phase"]) == (
        "limit",
        "upper",
        "crank_rate_max",
        "ride",
    )
    assert e["bound_si"] == pytest.approx(BOUND) and e["unit_si"] == "rad/s"
    assert e["unit"] == "rpm" and e["bound"] == pytest.approx(BOUND * 60 / (2 * math.pi))
    assert e["first_s"] == pytest.approx(at[0], abs=0.04)  # within a collocation step
    assert e["last_s"] == pytest.approx(1.0)
    assert e["time_s"] == pytest.approx(e["last_s"] - e["first_s"])  # one stretch
    assert e["fraction"] == pytest.approx(e["time_s"] / 1.0)


def test_the_preliminary_answer_reports_it_too(solved):
    _, preliminary, _ = solved
    assert preliminary["preliminary"] is True and preliminary["mesh"] == {"ride": 15}
    e = _crank_rate(preliminary["bounds_active"])
    assert e["bound_si"] == pytest.approx(BOUND) and e["time_s"] > 0.1


@pytest.mark.slow
def test_a_standing_start_reports_each_phase_on_the_result_clock(tmp_path):
    """Two phases (pre-launch 0-0.2 s, launch 0.2-0.8 s) with the legs' joint rates bounded
    at 2 rad/s: a start pushes the knees faster, so both phases ride those bounds."""
    s = {
        "prelaunch": 0.2,
        "launch": 0.6,
        "mesh_gate": 4,
        "guess_distance": 1.0,
        "joint_rate_max": {"hip": 2.0, "knee": 2.0, "ankle": 2.0},
        "solver": {"mesh": 12, "max_meshes": 1, "jit": False, "second_start": False},
    }
    summary = run_problem("standing-start", s, None, tmp_path)
    assert summary["success"]
    knee = pd.read_parquet(tmp_path / "derived_launch.parquet")["knee_r_dot"].abs()
    assert knee.max() <= 2.0 * (1 + 1e-6) and knee.max() >= 2.0 * 0.999
    spans = {"prelaunch": (0.0, 0.2), "launch": (0.2, 0.8)}
    entries = summary["bounds_active"]
    for e in entries:
        start, end = spans[e["phase"]]
        assert start - 1e-9 <= e["first_s"] <= e["last_s"] <= end + 1e-9, e
        assert e["fraction"] == pytest.approx(e["time_s"] / (end - start)), e
    knees = [e for e in entries if e["setting"] == "joint_rate_max.knee"]
    assert {e["phase"] for e in knees} == {"prelaunch", "launch"}
    assert all(e["bound_si"] == pytest.approx(2.0 if e["side"] == "upper" else -2.0) for e in knees)
    assert all(
        e["unit"] == "deg/s" and abs(e["bound"]) == pytest.approx(2.0 * 180 / math.pi)
        for e in knees
    )


def test_a_changed_bound_is_a_nearby_problem_for_the_solution_store():
    """The bounds are numeric settings: features by their dotted path, so a changed bound is
    a distance (never the stored problem itself), and the NLP's layout does not change with
    them, so a neighbour's solution still starts it."""
    from worker.ocp.transcription import nlp_signature
    from worker.problems import ErgometerPredictiveSettings
    from worker.problems import ergometer_predictive as ep
    from worker.problems.store import distance, features, structure

    base = ErgometerPredictiveSettings()
    raised = ErgometerPredictiveSettings(crank_rate_max=21.0, joint_rate_max={"knee": 10.5})
    fa, fb = features(base.to_dict()), features(raised.to_dict())
    assert (fa["crank_rate_max"], fa["joint_rate_max.knee"]) == (20.0, 10.0)
    assert (fb["crank_rate_max"], fb["joint_rate_max.knee"]) == (21.0, 10.5)
    assert distance(fa, fb) == pytest.approx(1.0 / 21.0)
    assert structure(base.to_dict()) == structure(raised.to_dict())
    for s in (base, raised):
        bounds = ep.build(s).ocp.phase(ep.PHASE)
        i = list(bounds.states).index("crank_dot")
        assert bounds.xub[i] == s.crank_rate_max
    signature = [nlp_signature(ep.build(s).ocp, 10, "hermite-simpson") for s in (base, raised)]
    assert signature[0] == signature[1]


def _stored_job(deployment, coach, summary: dict, folder) -> int:  # noqa: ANN001
    """A succeeded job with the solve's result, as a worker stores it."""
    with session_scope(deployment.effective_database_url) as db:
        job = Job(
            team_id=coach.team_id,
            kind="ergometer-predictive",
            status=JobStatus.succeeded,
            settings=LOW_BOUND,
        )
        db.add(job)
        db.flush()
        out = result_dir(deployment.files_dir, coach.team_id, job.id)
        shutil.copytree(folder, out, ignore=shutil.ignore_patterns("preliminary"))
        db.add(
            Result(
                team_id=coach.team_id,
                job_id=job.id,
                kind=job.kind,
                summary=summary,
                storage_path=str(out.relative_to(deployment.files_dir)),
            )
        )
        return job.id


def test_the_api_and_the_result_page_show_it(solved, client, coach, deployment, app):
    from fastapi.testclient import TestClient

    summary, _, folder = solved
    job_id = _stored_job(deployment, coach, summary, folder)
    body = client.get(f"/api/jobs/{job_id}/result", headers=coach.headers).json()
    assert _crank_rate(body["summary"]["bounds_active"])["setting"] == "crank_rate_max"

    browser = TestClient(app)
    r = browser.post("/login", data={"email": coach.email, "password": coach.password})
    assert r.status_code in (200, 303), r.text
    page = browser.get(f"/results/{job_id}").text
    assert 'class="warning" role="status" id="bounds-notice"' in page
    rpm = f"{BOUND * 60 / (2 * math.pi):.1f}"
    assert f"Crank rate at its upper bound {rpm} rpm" in page
    assert "the model could not pedal faster" in page
    assert "raise crank rate max (advanced settings: settings.crank_rate_max)" in page
    assert "Joint torques at the athlete&#39;s capacity" in page  # a maximal effort: a note


def _entry(**over) -> dict:
    e = {
        "phase": "ride",
        "variable": "crank_dot",
        "label": "crank rate",
        "kind": "limit",
        "side": "upper",
        "time_s": 1.3,
        "fraction": 0.236,
        "first_s": 4.17,
        "last_s": 5.5,
        "stretches": 1,
        "setting": "crank_rate_max",
        "bound": 190.986,
        "unit": "rpm",
    }
    return {**e, **over}


def test_the_notice_words_each_bound_and_leaves_efforts_to_a_note():
    knee = _entry(
        variable="knee_r_dot",
        label="right knee angular velocity",
        side="lower",
        bound=-573.0,
        unit="deg/s",
        setting="joint_rate_max.knee",
        time_s=0.2,
        fraction=0.04,
        first_s=2.0,
    )
    capacity = _entry(variable="tau_knee_r", label="right knee torque", kind="capacity")
    words = bound_notices({"bounds_active": [_entry(), knee, capacity]})
    crank, knee_line = words["limits"]
    assert crank == (
        "Crank rate at its upper bound 191 rpm for 1.3 s (24 %) from 4.2 s: the model could "
        "not pedal faster; raise crank rate max (advanced settings: settings.crank_rate_max) "
        "if the athlete did."
    )
    assert knee_line.startswith("Right knee angular velocity at its lower bound -573 deg/s")
    assert "raise joint rate max.knee (settings, API: settings.joint_rate_max.knee)" in knee_line
    assert words["effort"] == [
        "Joint torques at the athlete's capacity (eq. 3.8/3.9): right knee torque 24 % of the time."
    ]
    assert bound_notices({"bounds_active": []}) == {"limits": [], "effort": []}
    assert bound_notices({}) == {"limits": [], "effort": []}  # solved before bounds were kept


def test_the_convergence_table_counts_the_iterations_solved_ahead(
    solved, client, coach, deployment, app, tmp_path
):
    """A mesh solved ahead on the second core (worker/ocp/mesh.py): the job's own iterations
    there are its short re-solve, so the table adds the child's."""
    from fastapi.testclient import TestClient

    summary, _, folder = solved
    copy = shutil.copytree(
        folder, tmp_path / "result", ignore=shutil.ignore_patterns("preliminary")
    )
    meta = json.loads((copy / "problem.json").read_text())
    ahead = {"used": True, "iterations": 148, "t": 30.1, "t_wait": 12.0, "reason": None}
    meta["convergence"]["meshes"][-1]["solved_ahead"] = ahead
    (copy / "problem.json").write_text(json.dumps(meta))
    job_id = _stored_job(deployment, coach, summary, copy)

    browser = TestClient(app)
    r = browser.post("/login", data={"email": coach.email, "password": coach.password})
    assert r.status_code in (200, 303), r.text
    page = browser.get(f"/results/{job_id}").text
    assert page.count("solved ahead on the second core") == 1
    assert "+ 148 solved ahead on the second core (30.1 s)" in page
