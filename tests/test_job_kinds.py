"""The job kinds the API accepts are the contract's models; an athlete row is the
simulation's athlete (one shape)."""

from __future__ import annotations

from typing import get_args

import pytest

from backend.athletes.service import athlete_settings
from backend.db.models import Athlete, Sex
from backend.jobs.schemas import EXAMPLES, JOB_IN, JOB_MODELS
from worker.problems.contract import JOB_KINDS, SIMULATIONS


def test_the_api_job_bodies_carry_the_contracts_settings_models():
    assert set(JOB_MODELS) == set(JOB_KINDS)
    for kind, model in JOB_MODELS.items():
        assert model.model_fields["settings"].annotation is JOB_KINDS[kind]


def test_names_are_defined_once():
    from worker.sim import anthropometry, names
    from worker.sim.active_torque import ANDERSON, UPPER_T_ISO_ONE_ARM

    assert tuple(anthropometry._DE_LEVA_MALE) == names.SEGMENTS
    assert set(ANDERSON) | set(UPPER_T_ISO_ONE_ARM) == set(names.C1_GROUPS)
    assert set(get_args(anthropometry.JointName)) == set(names.JOINTS)


def test_athlete_row_becomes_a_valid_simulation_athlete():
    from worker.sim import AthleteBody

    row = Athlete(
        team_id=1,
        name="X",
        sex=Sex.female,
        height_m=1.70,
        mass_kg=68.0,
        segments={"thigh": {"length": 0.42, "mass": 8.1}},
        strength={"left": {"knee": 0.9}, "right": {}, "c1": {"hip_ext": 300.0}},
    )
    sim = AthleteBody.model_validate(athlete_settings(row))
    assert sim.sex == "female" and sim.mass_kg == 68.0
    assert sim.segment_parameters()["thigh"].length == 0.42
    assert sim.strength_scale("left", "knee") == 0.9 and sim.c1_torque("hip_ext", 380) == 300.0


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
    assert athlete["height_m"] == 1.83 and athlete["strength"]["left"] == {"knee": 0.93}
    assert job.json()["settings"]["duration"] == 2.0


def test_openapi_job_examples_are_valid_submissions(client):
    """The examples a scientist copies from /docs pass the same validation as a real
    submission."""
    assert {e["kind"] for e in EXAMPLES} >= {"ergometer-predictive", "ergometer-tracking", "sweep"}
    for ex in EXAMPLES:
        job = JOB_IN.validate_python(ex)
        if job.kind == "sweep":
            job.settings.expand()
    body = client.get("/openapi.json").json()["paths"]["/api/jobs"]["post"]["requestBody"]
    assert set(body["content"]["application/json"]["examples"]) == {e["kind"] for e in EXAMPLES}


@pytest.mark.parametrize("kind", sorted(SIMULATIONS))
def test_closed_value_sets_are_refused_at_submission(client, coach, kind):
    """A torque model or a model the problem cannot use is a 422 before any job exists."""
    for field in ("torque_model", "model"):
        allowed = get_args(SIMULATIONS[kind].model_fields[field].annotation)
        assert SIMULATIONS[kind].model_validate({field: allowed[-1]})
        r = client.post(
            "/api/jobs",
            headers=coach.headers,
            json={"kind": kind, "settings": {field: "track-gate"}},
        )
        assert r.status_code == 422 and f"settings.{field}" in r.json()["detail"], r.text
