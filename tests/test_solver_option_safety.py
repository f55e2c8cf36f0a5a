"""Issue 18, item 1: no solver option a request carries reaches the worker's file system or
process. `solver.ipopt_extra` is an allow-list of numerical IPOPT options with IPOPT's ranges,
checked at submission (422, nothing stored) and again by the worker."""

from __future__ import annotations

import pytest

from worker.problems.contract.ipopt import IpoptNumericOptions

# Options that name a file, a library, a plug-in or only print: each could write or load
# anything as the worker's user (root in the image).
DANGEROUS = {
    "output_file": "/tmp/startlab-pwned.log",
    "option_file_name": "/etc/passwd",
    "linear_solver": "pardiso",
    "pardisolib": "/tmp/evil.so",
    "hsllib": "/tmp/evil.so",
    "file_print_level": 12,
    "print_level": 12,
    "print_options_documentation": "yes",
    "print_user_options": "yes",
    "max_iter": 10**9,  # a typed solver setting with its own bound, not a back door
}


def _jobs(client, headers) -> int:  # noqa: ANN001
    return len(client.get("/api/jobs", headers=headers).json())


@pytest.mark.parametrize("option", sorted(DANGEROUS))
def test_submission_refuses_options_outside_the_allow_list(client, coach, option):
    before = _jobs(client, coach.headers)
    for kind in ("ergometer-predictive", "ergometer-tracking", "standing-start"):
        r = client.post(
            "/api/jobs",
            headers=coach.headers,
            json={
                "kind": kind,
                "settings": {"solver": {"ipopt_extra": {option: DANGEROUS[option]}}},
            },
        )
        assert r.status_code == 422, r.text
        assert f"settings.solver.ipopt_extra.{option}" in r.json()["detail"]
    assert _jobs(client, coach.headers) == before  # nothing queued


def test_a_sweep_cannot_smuggle_an_option_in(client, coach):
    before = _jobs(client, coach.headers)
    evil = {"output_file": DANGEROUS["output_file"]}
    for settings in (
        {
            "kind": "ergometer-predictive",
            "base": {"solver": {"ipopt_extra": evil}},
            "grid": {"duration": [1.0, 2.0]},
        },
        {"kind": "ergometer-predictive", "grid": {"solver.ipopt_extra": [{}, evil]}},
        {"kind": "ergometer-predictive", "grid": {"solver.ipopt_extra.output_file": ["/x"]}},
    ):
        r = client.post(
            "/api/jobs", headers=coach.headers, json={"kind": "sweep", "settings": settings}
        )
        assert r.status_code == 422, r.text
        assert "output_file" in r.json()["detail"]
    assert _jobs(client, coach.headers) == before


@pytest.mark.parametrize(
    "extra",
    [
        {"mu_max": -1.0},
        {"mu_max": 0},
        {"mu_strategy": "sometimes"},
        {"perturb_dec_fact": 1.5},
        {"max_soc": 10**6},
        {"bound_frac": 0.9},
        {"mu_init": "1e-3; rm -rf /"},
    ],
)
def test_allowed_options_are_checked_against_ipopts_ranges(client, coach, extra):
    r = client.post(
        "/api/jobs",
        headers=coach.headers,
        json={"kind": "ergometer-predictive", "settings": {"solver": {"ipopt_extra": extra}}},
    )
    assert r.status_code == 422, r.text
    (name,) = extra
    assert f"settings.solver.ipopt_extra.{name}" in r.json()["detail"]


def test_numerical_options_are_accepted_and_stored(client, coach):
    extra = {"mu_strategy": "monotone", "mu_init": 1e-3, "bound_push": 1e-6, "max_soc": 2}
    r = client.post(
        "/api/jobs",
        headers=coach.headers,
        json={
            "kind": "ergometer-predictive",
            "settings": {"duration": 1.0, "solver": {"ipopt_extra": extra}},
        },
    )
    assert r.status_code == 202, r.text
    assert r.json()["settings"]["solver"]["ipopt_extra"] == extra
    client.post(f"/api/jobs/{r.json()['id']}/cancel", headers=coach.headers)


@pytest.mark.parametrize("option", sorted(DANGEROUS))
def test_the_worker_refuses_them_too(tmp_path, option):
    """A job row that did not come through today's API (an old row, a hand-made one) is
    refused by the worker's own settings before anything is built; nothing is written."""
    from worker.jobs.handlers import HANDLERS
    from worker.problems import SolverSettings

    target = tmp_path / "ipopt.log"
    value = str(target) if option == "output_file" else DANGEROUS[option]
    with pytest.raises(
        ValueError, match=rf"ipopt_extra.{option}\n  Extra inputs are not permitted"
    ):
        SolverSettings(ipopt_extra={option: value})
    raw = {"duration": 1.0, "solver": {"mesh": 4, "max_meshes": 1, "ipopt_extra": {option: value}}}
    with pytest.raises(ValueError, match=option):
        HANDLERS["ergometer-predictive"](raw, lambda _: None, tmp_path / "out")
    assert not target.exists()


def test_every_allowed_option_is_a_bounded_number_or_a_closed_choice():
    """No free-form string can pass: in the published schema every option is an enum or a
    number with a lower and an upper bound."""
    props = IpoptNumericOptions.model_json_schema()["properties"]
    for name, prop in props.items():
        (value,) = [a for a in prop["anyOf"] if a.get("type") != "null"]
        if "enum" in value or "const" in value:
            continue
        assert value["type"] in ("number", "integer"), name
        assert {"minimum", "exclusiveMinimum"} & set(value), f"{name}: no lower bound"
        assert {"maximum", "exclusiveMaximum"} & set(value), f"{name}: no upper bound"
    assert IpoptNumericOptions(mu_max=1.0).model_dump(exclude_none=True) == {"mu_max": 1.0}
