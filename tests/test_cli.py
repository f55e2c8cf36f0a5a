"""The `startlab` CLI against each backend, as an operator uses it."""

from __future__ import annotations

import subprocess
import sys
import uuid

from tests.conftest import REPO, run_cli, settings_env


def startlab(deployment, *args: str, **env: str) -> subprocess.CompletedProcess:  # noqa: ANN001
    return run_cli({**settings_env(deployment), **env}, *args)


def test_user_create_then_login_and_api_token(deployment, client):
    email = f"new-{uuid.uuid4().hex[:6]}@example.org"
    r = startlab(
        deployment,
        "user",
        "create",
        "--email",
        email,
        "--team",
        "Track Canada",
        "--role",
        "admin",
        STARTLAB_PASSWORD="a-long-password",
    )
    assert r.returncode == 0, r.stderr
    login = client.post("/api/auth/login", json={"email": email, "password": "a-long-password"})
    assert login.status_code == 200
    me = client.get("/api/me", headers={"Authorization": f"Bearer {login.json()['access_token']}"})
    assert me.json()["role"] == "admin"

    dup = startlab(
        deployment,
        "user",
        "create",
        "--email",
        email,
        "--team",
        "Track Canada",
        STARTLAB_PASSWORD="a-long-password",
    )
    assert dup.returncode == 2 and "already exists" in dup.stderr

    tok = startlab(deployment, "token", "create", "--email", email, "--name", "ci")
    assert tok.returncode == 0, tok.stderr
    token = tok.stdout.strip().splitlines()[-1]
    assert client.get("/api/me", headers={"Authorization": f"Bearer {token}"}).status_code == 200


def test_user_create_rejects_short_password_and_bad_role(deployment):
    r = startlab(
        deployment,
        "user",
        "create",
        "--email",
        "x@example.org",
        "--team",
        "T",
        STARTLAB_PASSWORD="short",
    )
    assert r.returncode == 2 and "at least 12" in r.stderr
    r = startlab(
        deployment,
        "user",
        "create",
        "--email",
        "x@example.org",
        "--team",
        "T",
        "--role",
        "boss",
        STARTLAB_PASSWORD="a-long-password",
    )
    assert r.returncode == 2 and "role" in r.stderr


def test_user_create_on_a_fresh_data_dir_creates_it(tmp_path):
    data_dir = tmp_path / "not-yet"
    env = {
        "PATH": "/usr/bin:/bin",
        "DATA_DIR": str(data_dir),
        "STARTLAB_PASSWORD": "fresh-data-dir-password",
    }
    r = run_cli(env, "user", "create", "--email", "coach@fresh.example", "--team", "New")
    assert r.returncode == 0, r.stderr
    assert (data_dir / "startlab.sqlite3").is_file()


def test_db_current_reports_head(deployment):
    from backend.db.migrate import head_revision

    r = startlab(deployment, "db", "current")
    assert r.returncode == 0 and r.stdout.count(head_revision()) == 2


def test_production_mode_refuses_dev_secret(tmp_path):
    env = {
        "PATH": "/usr/bin:/bin",
        "DATABASE_URL": f"sqlite:///{tmp_path}/x.db",
        "DATA_DIR": str(tmp_path),
    }
    r = run_cli(env, "db", "current")
    assert r.returncode == 2 and "SECRET_KEY" in r.stderr


def test_model_show_prints_parameters_and_writes_png(tmp_path):
    png = tmp_path / "track.png"
    r = subprocess.run(
        [sys.executable, "-m", "backend.cli", "model", "show", "track", "--png", str(png)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "crank" in r.stdout and "gear 50:14" in r.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bad = subprocess.run(
        [sys.executable, "-m", "backend.cli", "model", "show", "unicycle"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert bad.returncode == 2 and "ergometer" in bad.stderr


def test_synth_writes_a_trial_the_pipeline_reads(tmp_path):
    from backend.ingest import read_recording

    out = tmp_path / "trial"
    r = subprocess.run(
        [sys.executable, "-m", "backend.cli", "synth", str(out), "--seed", "3", "--duration", "6"],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert (out / "truth.json").is_file()
    device_files = [p for p in out.glob("*.csv")]
    assert len(device_files) >= 5
    for path in device_files:
        assert read_recording(path).n_samples > 0, path.name
