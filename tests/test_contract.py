"""The one settings contract (worker/problems/contract): every bound and default it publishes
is what the API enforces at submission, and everything the API accepts the worker can build
and start solving: no accepted job fails on its settings."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from backend.jobs.schemas import JOB_IN
from tests.contract_schema import bounds, settings_strategy, with_value
from worker.problems.contract import SIMULATIONS

KINDS = sorted(SIMULATIONS)


def _schema(kind: str) -> dict:
    return SIMULATIONS[kind].model_json_schema()


def _pedalling_trial() -> dict:
    """1 s of the synthetic ergometer rider's right leg (StartLab's generator, not the
    code under test), at 100 Hz."""
    from backend.ingest.synth import make_truth

    tr = make_truth(4.0, np.random.default_rng(0))
    sel = (tr.t >= 3.0) & (tr.t < 4.0)
    cols = {
        "crank": tr.theta,
        "crank_torque": tr.left_torque + tr.right_torque,
        "hip": tr.joints["right_hip"],
        "knee": tr.joints["right_knee"],
        "ankle": tr.joints["right_ankle"],
    }
    out = {"t": (tr.t[sel][::10] - 3.0).tolist()}
    out.update({k: v[sel][::10].tolist() for k, v in cols.items()})
    return out


TRIAL = _pedalling_trial()
BASE = {"ergometer-tracking": {"trial": TRIAL, "hip_reference": "vertical"}}


@pytest.mark.parametrize("kind", KINDS)
def test_the_api_refuses_every_out_of_range_setting_naming_the_field(client, coach, kind):
    schema = _schema(kind)
    defaults = SIMULATIONS[kind]().model_dump(mode="json")
    found = list(bounds(schema))
    assert len(found) > 60  # the walk reaches athlete, bicycle, tyre, solver, ipopt_extra
    for b in found:
        if b.path[0] == "trial":
            continue
        body = with_value(BASE.get(kind, {}), b.path, b.outside(), defaults)
        r = client.post("/api/jobs", headers=coach.headers, json={"kind": kind, "settings": body})
        assert r.status_code == 422, (b, r.text)
        field = "settings." + ".".join(str(p) for p in b.path if not isinstance(p, int))
        assert field in r.json()["detail"], (b, r.json()["detail"])
    assert client.get("/api/jobs", headers=coach.headers).json()["total"] == 0


@pytest.mark.parametrize("kind", KINDS)
def test_defaults_are_the_contracts(client, coach, kind):
    """A job with no settings runs exactly the contract's defaults (stored in full)."""
    r = client.post(
        "/api/jobs", headers=coach.headers, json={"kind": kind, "settings": BASE.get(kind, {})}
    )
    assert r.status_code == 202, r.text
    client.post(f"/api/jobs/{r.json()['id']}/cancel", headers=coach.headers)
    expected = SIMULATIONS[kind].model_validate(BASE.get(kind, {})).model_dump(mode="json")
    assert r.json()["settings"] == expected


def test_the_issues_examples_are_refused_at_submission(client, coach):
    athlete = {"name": "A", "sex": "male", "height_m": 1.80, "mass_kg": 80.0}
    cases = [
        ({**athlete, "height_m": 1.1}, "height_m"),
        ({**athlete, "height_m": 2.4}, "height_m"),
        ({**athlete, "strength": {"left": {"knee": -5}}}, "strength.left.knee"),
        ({**athlete, "strength": {"right": {"hip": 1e308}}}, "strength.right.hip"),
        ({**athlete, "strength": {"c1": {"hip_ext": 0}}}, "strength.c1.hip_ext"),
        ({**athlete, "segments": {"thigh": {"mass": 39.0}}}, "segments"),  # 78 kg of thighs
        ({**athlete, "notes": "x" * 10_001}, "notes"),
    ]
    for body, field in cases:
        r = client.post("/api/athletes", headers=coach.headers, json=body)
        assert r.status_code == 422, (body, r.text)
        assert field in r.json()["detail"], r.json()["detail"]
    for job_settings, field in [
        ({"duration": "abc"}, "settings.duration"),
        ({"duration": -5}, "settings.duration"),
        ({"bicycle": "x"}, "settings.bicycle"),
        ({"initial_crank": [2.0, 1.0]}, "initial_crank"),
        ({"solver": {"mesh": 1000, "max_meshes": 6}}, "settings.solver"),
    ]:
        r = client.post(
            "/api/jobs",
            headers=coach.headers,
            json={"kind": "ergometer-predictive", "settings": job_settings},
        )
        assert r.status_code == 422 and field in r.json()["detail"], (job_settings, r.text)
    # NaN cannot travel as JSON; the contract refuses it wherever it comes from
    with pytest.raises(ValidationError, match="finite"):
        SIMULATIONS["ergometer-predictive"].model_validate({"duration": float("nan")})


def test_a_patch_is_checked_as_a_whole(client, coach):
    aid = client.post(
        "/api/athletes",
        headers=coach.headers,
        json={"name": "P", "sex": "female", "height_m": 1.70, "mass_kg": 64.0},
    ).json()["id"]
    r = client.patch(f"/api/athletes/{aid}", headers=coach.headers, json={"mass_kg": 150.0})
    assert r.status_code == 422 and "body-mass index" in r.json()["detail"]
    ok = client.patch(f"/api/athletes/{aid}", headers=coach.headers, json={"mass_kg": 66.0})
    assert ok.status_code == 200 and ok.json()["mass_kg"] == 66.0 and ok.json()["problems"] == []


# -- everything the API accepts, the worker builds and starts solving -------------------------

OK_STATUSES = {"Maximum_Iterations_Exceeded", "Solve_Succeeded", "Solved_To_Acceptable_Level"}


def _tiny(kind: str, s: dict) -> dict:
    """The accepted settings on the smallest mesh, one IPOPT iteration."""
    s["solver"] = {**s["solver"], "mesh": 4, "max_meshes": 1, "max_iter": 1, "jit": False}
    if kind == "standing-start":
        s["mesh_gate"] = 2
    return s


def _candidates(kind: str) -> st.SearchStrategy:
    schema = _schema(kind)
    props = dict(schema["properties"])
    props.pop("trial", None)
    return settings_strategy(schema, {**schema, "properties": props})


@pytest.mark.slow
@pytest.mark.parametrize("kind", KINDS)
def test_every_accepted_job_builds_and_starts_solving(kind, tmp_path_factory):
    from worker.problems.entry import run_problem

    @settings(
        max_examples=6,
        deadline=None,
        derandomize=True,
        suppress_health_check=[HealthCheck.filter_too_much, HealthCheck.too_slow],
    )
    @given(_candidates(kind))
    def accepted_builds(candidate: dict) -> None:
        try:
            job = JOB_IN.validate_python(
                {"kind": kind, "settings": {**BASE.get(kind, {}), **candidate}}
            )
        except ValidationError:
            assume(False)  # refused at submission: not a job
        summary = run_problem(
            kind,
            _tiny(kind, job.settings.model_dump(mode="json")),
            None,
            tmp_path_factory.mktemp(kind),
        )
        assert summary["status"] in OK_STATUSES, summary["status"]
        assert np.isfinite(summary["objective"])
        assert isinstance(summary["bounds_active"], list)  # every kind says what it rides

    accepted_builds()


def test_docs_show_every_job_settings_field_with_unit_default_and_bounds(client):
    from backend.jobs.schemas import JOB_MODELS
    from worker.problems.contract import JOB_KINDS

    spec = client.get("/openapi.json").json()
    body = spec["paths"]["/api/jobs"]["post"]["requestBody"]["content"]["application/json"]
    assert set(body["schema"]["discriminator"]["mapping"]) == set(JOB_KINDS)
    schemas = spec["components"]["schemas"]
    for kind, model in JOB_KINDS.items():
        job = schemas[JOB_MODELS[kind].__name__]["properties"]
        assert job["settings"]["$ref"].endswith(f"/{model.__name__}")
        assert set(schemas[model.__name__]["properties"]) == set(model.model_fields)
    duration = schemas["ErgometerPredictiveSettings"]["properties"]["duration"]
    assert (duration["description"], duration["default"], duration["minimum"]) == ("s", 5.5, 0.5)
    assert schemas["SolverSettings"]["properties"]["mesh"]["maximum"] > 0
    assert set(schemas["SweepSettings"]["properties"]) == {"kind", "base", "grid"}
    assert "height_m" in schemas["AthleteBody"]["properties"]
    assert client.get("/docs").status_code == 200


@pytest.mark.slow
@pytest.mark.parametrize("offset", [(0.0, 0.1), (-0.016, 0.068), (0.1, -0.1), (-0.1, 0.1)])
def test_a_guess_hip_the_legs_cannot_reach_from_still_builds(offset, tmp_path):
    """Found by the property test: a guess hip raised within the hip box put the pedals out of
    the legs' reach and the pose projection failed. The guess now moves the hip back towards
    the default until the pose exists."""
    from worker.problems.entry import run_problem

    s = {"guess_hip_offset": list(offset), "model": "ergometer"}
    summary = run_problem(
        "ergometer-predictive",
        _tiny(
            "ergometer-predictive",
            SIMULATIONS["ergometer-predictive"].model_validate(s).model_dump(mode="json"),
        ),
        None,
        tmp_path,
    )
    assert summary["status"] in OK_STATUSES
