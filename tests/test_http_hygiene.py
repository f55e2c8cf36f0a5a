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
