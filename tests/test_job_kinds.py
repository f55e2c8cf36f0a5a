"""The API's view of the simulation job kinds stays equal to the worker's settings classes."""

from __future__ import annotations

from dataclasses import fields

import pytest

from backend.athletes.service import SEGMENTS, athlete_settings
from backend.db.models import Athlete, Sex
from backend.jobs.kinds import PROBLEM_FIELDS, SolverSettingsIn


@pytest.mark.parametrize("kind", sorted(PROBLEM_FIELDS))
def test_problem_fields_match_the_worker_settings(kind):
    from worker.problems.entry import KINDS

    worker_fields = {f.name for f in fields(KINDS[kind][0])} - {"solver"}
    assert set(PROBLEM_FIELDS[kind]) == worker_fields


def test_solver_fields_match():
    from worker.problems.settings import SolverSettings

    assert set(SolverSettingsIn.model_fields) == {f.name for f in fields(SolverSettings)}


def test_segments_match_the_anthropometry_tables():
    from worker.sim.anthropometry import SEGMENTS as SIM_SEGMENTS

    assert tuple(SEGMENTS) == tuple(SIM_SEGMENTS)


def test_athlete_row_becomes_a_valid_simulation_athlete():
    from worker.sim import Athlete as SimAthlete

    row = Athlete(
        team_id=1,
        name="X",
        sex=Sex.female,
        height_m=1.70,
        mass_kg=68.0,
        segments={"thigh": {"length": 0.42, "mass": 8.1}},
        strength={"left": {"knee": 0.9}, "right": {}, "c1": {"hip_ext": 300.0}},
    )
    sim = SimAthlete.from_dict(athlete_settings(row))
    assert sim.sex == "female" and sim.mass_kg == 68.0
    assert sim.overrides["thigh"].length == 0.42
    assert sim.strength_left == {"knee": 0.9} and sim.c1_overrides == {"hip_ext": 300.0}


def test_submission_refuses_unknown_problem_settings(client, coach):
    r = client.post(
        "/api/jobs",
        json={"kind": "ergometer-predictive", "settings": {"durration": 5.5}},
        headers=coach.headers,
    )
    assert r.status_code == 422 and "durration" in r.json()["detail"]
    r = client.post(
        "/api/jobs",
        json={"kind": "standing-start", "settings": {"solver": {"mesh": 1}}},
        headers=coach.headers,
    )
    assert r.status_code == 422 and "settings.solver.mesh" in r.json()["detail"]


def test_athlete_id_fills_the_problem_athlete(client, coach):
    aid = client.post(
        "/api/athletes",
        headers=coach.headers,
        json={
            "name": "A",
            "sex": "male",
            "height_m": 1.83,
            "mass_kg": 92.0,
            "strength": {"left": {"knee": 0.93}},
        },
    ).json()["id"]
    both = client.post(
        "/api/jobs",
        headers=coach.headers,
        json={"kind": "ergometer-predictive", "athlete_id": aid, "settings": {"athlete": {}}},
    )
    assert both.status_code == 422
    bad = client.post(
        "/api/athletes",
        headers=coach.headers,
        json={
            "name": "B",
            "sex": "male",
            "height_m": 1.8,
            "mass_kg": 80,
            "segments": {"tail": {"length": 0.3}},
        },
    )
    assert bad.status_code == 422 and "segments" in bad.json()["detail"]
    job = client.post(
        "/api/jobs",
        headers=coach.headers,
        json={"kind": "ergometer-predictive", "athlete_id": aid, "settings": {"duration": 2.0}},
    )
    assert job.status_code == 202, job.text
    client.post(f"/api/jobs/{job.json()['id']}/cancel", headers=coach.headers)  # not needed
    athlete = job.json()["settings"]["athlete"]
    assert athlete["height_m"] == 1.83 and athlete["strength_left"] == {"knee": 0.93}
    assert job.json()["settings"]["duration"] == 2.0


def test_openapi_job_examples_are_valid_submissions():
    """The examples a scientist copies from /docs must pass the same validation as a real
    submission (kind known, settings accepted by the kind's schema)."""
    from backend.jobs.kinds import clean_settings
    from backend.jobs.schemas import JobIn
    from backend.jobs.sweep import SweepSettings

    examples = JobIn.model_json_schema()["examples"]
    assert {e["kind"] for e in examples} >= {"ergometer-predictive", "ergometer-tracking", "sweep"}
    for ex in examples:
        job = JobIn.model_validate(ex)
        if job.kind == "sweep":
            sweep = SweepSettings.model_validate(job.settings)
            clean_settings(sweep.kind, sweep.base)
        else:
            clean_settings(job.kind, job.settings)


def test_closed_value_sets_are_refused_at_submission():
    """A torque model the worker does not know is a 422 before any job exists."""
    from pydantic import ValidationError

    from backend.jobs.kinds import clean_settings
    from worker.problems.phase import TORQUE_MODELS

    for kind in PROBLEM_FIELDS:
        for tm in TORQUE_MODELS:
            assert clean_settings(kind, {"torque_model": tm})["torque_model"] == tm
        with pytest.raises(ValidationError, match="torque_model"):
            clean_settings(kind, {"torque_model": "bogus"})


def test_model_names_are_refused_at_submission_and_by_the_worker():
    """A model the problem cannot use (e.g. the track model for the ergometer) is a 422 at
    submission; the worker refuses it too, naming the allowed ones."""
    from typing import get_args

    from pydantic import ValidationError

    from backend.jobs.kinds import KIND_TYPED_FIELDS, clean_settings
    from worker.problems import ergometer_predictive as ep
    from worker.problems import ergometer_tracking as et
    from worker.problems import standing_start as ss
    from worker.problems.settings import ErgometerPredictiveSettings

    worker_models = {
        "ergometer-predictive": ep.MODELS,
        "ergometer-tracking": et.MODELS,
        "standing-start": tuple(ss.GATE_MODELS),
    }
    for kind, allowed in worker_models.items():
        literal = get_args(KIND_TYPED_FIELDS[kind]["model"])[0]
        assert set(get_args(literal)) == set(allowed)
        assert clean_settings(kind, {"model": allowed[0]})["model"] == allowed[0]
        with pytest.raises(ValidationError, match="model"):
            clean_settings(kind, {"model": "track-gate"})
    with pytest.raises(ValueError, match="model must be one of"):
        ep.build(ErgometerPredictiveSettings(model="track"))
