"""A tracking job whose measured data lie beyond a bound of the model is accepted with a
warning that names the signal, its peak, the bound, when it is first passed and the setting
to change (issue 17, item 6); the job says so through the API and on its page."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from fastapi.testclient import TestClient

from backend.ingest.synth import make_truth
from tests.test_sync_api import synthetic, upload_trial  # noqa: F401 - fixture

TOP_RPM = 230.0  # the synthetic sprint's top cadence, above the model's 191 rpm
RELEASE = 0.5  # s


@pytest.fixture(scope="module")
def fast_sprint():  # noqa: ANN201
    """5.5 s of a synthetic ergometer sprint from its start, at 100 Hz (the generator's truth,
    not the code under test), with its true cadence at 1 kHz."""
    tr = make_truth(6.0, np.random.default_rng(0), RELEASE, TOP_RPM, on_track=False)
    sel = tr.t >= RELEASE
    t = tr.t[sel]
    rows = slice(None, None, 10)
    trial = {
        "t": (t[rows] - RELEASE).tolist(),
        "crank": tr.theta[sel][rows].tolist(),
        "crank_torque": (tr.left_torque + tr.right_torque)[sel][rows].tolist(),
        "hip": tr.joints["right_hip"][sel][rows].tolist(),
        "knee": tr.joints["right_knee"][sel][rows].tolist(),
        "ankle": tr.joints["right_ankle"][sel][rows].tolist(),
    }
    return trial, t - RELEASE, tr.omega[sel]


def _first_above(t: np.ndarray, v: np.ndarray, level: float) -> float:
    return float(t[np.argmax(v > level)])


@pytest.fixture
def idle_app(deployment):  # noqa: ANN001, ANN201
    """The API with a queue no worker listens to: jobs are accepted and stay queued."""
    from backend.app import create_app

    idle = deployment.model_copy(update={"queue": "nobody-listens-here"})
    with TestClient(create_app(idle)) as c:
        yield c


def _cadence(warnings: list[dict]) -> dict:
    (w,) = [w for w in warnings if w["signal"] == "cadence"]
    return w


def test_a_trial_faster_than_the_crank_rate_bound_is_accepted_with_a_warning(
    idle_app, coach, fast_sprint
):
    trial, t_true, omega = fast_sprint
    body = {
        "kind": "ergometer-tracking",
        "settings": {"trial": trial, "hip_reference": "vertical", "duration": 5.0},
    }
    r = idle_app.post("/api/jobs", json=body, headers=coach.headers)
    assert r.status_code == 202, r.text
    job = r.json()
    w = _cadence(job["warnings"])
    assert (w["side"], w["bound"], w["unit"], w["setting"]) == (
        "upper",
        20.0,
        "rad/s",
        "crank_rate_max",
    )
    window = t_true <= 5.0
    assert w["measured_peak"] == pytest.approx(omega[window].max(), rel=0.01)
    # first passed between the truth's first passes of 1 % below and 1 % above the bound
    assert _first_above(t_true, omega, 19.8) - 0.01 <= w["first_exceeded_s"]
    assert w["first_exceeded_s"] <= _first_above(t_true, omega, 20.2) + 0.01
    assert "191 rpm" in w["message"] and "settings.crank_rate_max" in w["message"]
    again = idle_app.get(f"/api/jobs/{job['id']}", headers=coach.headers).json()
    assert again["warnings"] == job["warnings"]

    r = idle_app.post("/login", data={"email": coach.email, "password": coach.password})
    assert r.status_code in (200, 303), r.text
    page = idle_app.get(f"/jobs/{job['id']}").text
    assert 'id="job-warnings"' in page and "Measured cadence reaches" in page
    idle_app.post(f"/api/jobs/{job['id']}/cancel", headers=coach.headers)


def test_the_warning_goes_with_the_setting_and_other_kinds_have_none(idle_app, coach, fast_sprint):
    trial, _, _ = fast_sprint
    body = {
        "kind": "ergometer-tracking",
        "settings": {"trial": trial, "hip_reference": "vertical", "crank_rate_max": 30.0},
    }
    r = idle_app.post("/api/jobs", json=body, headers=coach.headers)
    assert r.status_code == 202, r.text
    assert not [w for w in r.json()["warnings"] if w["signal"] == "cadence"]
    idle_app.post(f"/api/jobs/{r.json()['id']}/cancel", headers=coach.headers)
    r = idle_app.post("/api/jobs", json={"kind": "ergometer-predictive"}, headers=coach.headers)
    assert r.status_code == 202 and r.json()["warnings"] == []
    idle_app.post(f"/api/jobs/{r.json()['id']}/cancel", headers=coach.headers)


def test_a_measured_trial_beyond_the_bound_warns_at_submission(
    idle_app,
    coach,
    synthetic,  # noqa: F811
):
    """The trial's own synchronised signals (trial_id): its top cadence is 130 rpm, so a
    crank-rate bound of 10 rad/s (95 rpm) is passed."""
    folder, _ = synthetic
    trial_id, _ = upload_trial(idle_app, coach, folder)
    assert idle_app.post(f"/api/trials/{trial_id}/sync", headers=coach.headers).status_code == 200
    body = {
        "kind": "ergometer-tracking",
        "trial_id": trial_id,
        "settings": {"crank_rate_max": 10.0},
    }
    r = idle_app.post("/api/jobs", json=body, headers=coach.headers)
    assert r.status_code == 202, r.text
    w = _cadence(r.json()["warnings"])
    assert w["bound"] == 10.0 and w["setting"] == "crank_rate_max"
    true = pd.read_parquet(folder / "truth.parquet")
    t, omega = true["time_s"].to_numpy(), true["cadence_rad_s"].to_numpy()
    assert w["measured_peak"] == pytest.approx(omega.max(), rel=0.03)
    # on the fit's clock (the tracked window's): where the tracked crank angle is the one at
    # which the truth first passes 1 % below / above the bound
    data = r.json()["settings"]["trial"]
    theta = true["crank_angle_rad"].to_numpy()

    def fit_time(level: float) -> float:
        at = np.interp(_first_above(t, omega, level), t, theta)
        return float(np.interp(at, data["crank"], data["t"]))

    assert fit_time(9.8) - 0.01 <= w["first_exceeded_s"] <= fit_time(10.2) + 0.01
    idle_app.post(f"/api/jobs/{r.json()['id']}/cancel", headers=coach.headers)
