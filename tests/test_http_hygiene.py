"""HTTP hygiene (issue 18): security headers on every response, API docs with local assets,
raw uploads never rendered, CSV exports safe to open in a spreadsheet."""

from __future__ import annotations

import re

import pandas as pd

from backend.http.downloads import neutralise_formulas, safe_filename
from tests.test_recordings_api import make_trial

HEADERS = ("content-security-policy", "x-content-type-options", "referrer-policy")


def test_every_kind_of_response_carries_the_security_headers(client, coach):
    for url, headers in [
        ("/api/health", {}),
        ("/api/athletes", coach.headers),
        ("/api/athletes/999999", coach.headers),  # an error answer too
        ("/login", {}),
        ("/static/style.css", {}),
        ("/docs", {}),
    ]:
        r = client.get(url, headers=headers)
        for h in HEADERS:
            assert h in r.headers, (url, h)
        assert r.headers["x-content-type-options"] == "nosniff"
        assert "frame-ancestors 'self'" in r.headers["content-security-policy"]
    page = client.get("/login").headers["content-security-policy"]
    assert "script-src 'self';" in page  # the dashboard runs only StartLab's script files
    assert "'unsafe-inline'" not in page.split("script-src")[1].split(";")[0]


def test_api_docs_load_their_assets_from_startlab(client):
    for url in ("/docs", "/redoc"):
        html = client.get(url).text
        assets = re.findall(r'(?:src|href)="([^"]+)"', html)
        assert assets and all(a.startswith("/") for a in assets), (url, assets)
        for a in assets:
            if not a.startswith("/openapi"):
                assert client.get(a).status_code == 200, a
        assert "fonts.googleapis" not in html and "cdn." not in html


def test_a_raw_upload_is_downloaded_as_bytes_not_rendered(client, coach):
    trial_id = make_trial(client, coach)
    csv = b"# startlab-schema: ergometer_torque/1\ntime_s,crank_torque_Nm\n0.0,1\n0.01,2\n0.02,3\n"
    r = client.post(
        f"/api/trials/{trial_id}/recordings",
        headers=coach.headers,
        files={"file": ('evil"<b>.csv', csv, "text/html")},
    )
    assert r.status_code == 201, r.text
    raw = client.get(f"/api/recordings/{r.json()['id']}/raw", headers=coach.headers)
    assert raw.content == csv
    assert raw.headers["content-type"] == "application/octet-stream"
    disposition = raw.headers["content-disposition"]
    assert disposition.startswith("attachment;") and '"<b>' not in disposition


def test_csv_cells_that_a_spreadsheet_would_run_are_neutralised():
    frame = pd.DataFrame(
        {
            "label": ['=HYPERLINK("x")', "+1", "@SUM(A1)", "-2+3", "plain"],
            "value": [-5.0, 1, 2, 3, 4],
        }
    )
    out = neutralise_formulas(frame)
    assert out["label"].tolist() == ['\'=HYPERLINK("x")', "'+1", "'@SUM(A1)", "'-2+3", "plain"]
    assert out["value"].tolist() == [-5.0, 1, 2, 3, 4]  # numbers stay numbers
    assert safe_filename('../../etc/pass"wd;.csv') == "pass_wd_.csv"
    assert safe_filename("C:\\Users\\x\\trial.csv") == "trial.csv"
    assert safe_filename("") == "file"


def _athletes(client, coach) -> int:  # noqa: ANN001
    return client.get("/api/athletes", headers=coach.headers).json()["total"]


def test_a_json_body_over_the_limit_is_refused_before_any_route_reads_it(client, coach, deployment):
    limit = deployment.body_max_bytes
    before = _athletes(client, coach)
    big = {"name": "x", "sex": "male", "height_m": 1.8, "mass_kg": 80, "notes": "a" * limit}
    r = client.post("/api/athletes", headers=coach.headers, json=big)
    assert r.status_code == 413
    assert r.headers["content-type"] == "application/problem+json"
    assert str(limit) in r.json()["detail"]
    assert r.headers["x-content-type-options"] == "nosniff"

    def chunks():  # no Content-Length: counted as it arrives
        yield b'{"name": "x", "notes": "'
        for _ in range(limit // 65536 + 2):
            yield b"a" * 65536
        yield b'"}'

    headers = {**coach.headers, "content-type": "application/json"}
    r = client.post("/api/athletes", headers=headers, content=chunks())
    assert r.status_code == 413
    assert _athletes(client, coach) == before
    ok = {"name": "Under the limit", "sex": "male", "height_m": 1.8, "mass_kg": 80}
    assert client.post("/api/athletes", headers=coach.headers, json=ok).status_code == 201
