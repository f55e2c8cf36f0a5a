"""An installed StartLab carries everything it serves: the pages, the migrations."""

from __future__ import annotations

import shutil
import subprocess
import sys
import zipfile

import pytest

from tests.conftest import REPO


@pytest.mark.slow
def test_the_wheel_holds_the_pages_and_the_migrations(tmp_path):
    src = tmp_path / "src"  # a copy: building writes build/ and *.egg-info beside the sources
    listed = ["git", "ls-files", "-co", "--exclude-standard"]
    for name in subprocess.run(listed, cwd=REPO, capture_output=True, text=True).stdout.split():
        if (REPO / name).is_file():
            (src / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(REPO / name, src / name)
    wheel_cmd = [sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation"]
    r = subprocess.run([*wheel_cmd, "-w", tmp_path, src], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    (wheel,) = tmp_path.glob("startlab-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    expected = {
        "frontend/__init__.py",
        "frontend/templates/base.html",
        "frontend/templates/partials/sync_panel.html",
        "frontend/static/plots.js",
        "frontend/static/viewer_sync.js",
        "frontend/static/controls.js",
        "frontend/static/vendor/swagger-ui-5.36.0/swagger-ui-bundle.js",
        "frontend/static/vendor/htmx-2.0.11.min.js",
        "frontend/static/vendor/plotly-basic-3.7.0.min.js",
        "frontend/static/style.css",
        "migrations/env.py",
        "migrations/versions/0004_job_athlete_shape.py",
        "worker/problems/contract/problems.py",
    }
    assert expected <= names, expected - names
