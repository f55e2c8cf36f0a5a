"""`startlab up` as a newcomer runs it: healthy, a first page, clean Ctrl-C, clean restart."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx
import psutil
import pytest

from tests.conftest import REPO

URL_LINE = re.compile(r"StartLab is up: (http://\S+)")
CRED_LINE = re.compile(r"demo coach login: (\S+) / (\S+)")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env(data_dir: Path) -> dict[str, str]:
    env = {
        k: v
        for k, v in os.environ.items()
        if k not in {"DATABASE_URL", "REDIS_URL", "STARTLAB_ENV", "SECRET_KEY"}
    }
    env.update(DATA_DIR=str(data_dir), PYTHONUNBUFFERED="1")
    return env


def _ignore_sigint() -> None:  # as for a job started with `&` in a non-interactive shell
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class Up:
    def __init__(self, data_dir: Path, sigint_ignored: bool = False) -> None:
        self.port = _free_port()
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "backend.cli", "up", "--port", str(self.port)],
            cwd=REPO,
            env=_env(data_dir),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            preexec_fn=_ignore_sigint if sigint_ignored else None,
        )
        self.lines: list[str] = []

    def wait_for(self, pattern: re.Pattern, timeout: float = 120) -> re.Match:
        deadline = time.monotonic() + timeout
        assert self.proc.stdout is not None
        while time.monotonic() < deadline:
            line = self.proc.stdout.readline()
            if not line:
                if self.proc.poll() is not None:
                    break
                continue
            self.lines.append(line)
            if m := pattern.search(line):
                return m
        raise AssertionError("no match; output was:\n" + "".join(self.lines))

    def ctrl_c(self, timeout: float = 60) -> int:
        self.proc.send_signal(signal.SIGINT)
        out, _ = self.proc.communicate(timeout=timeout)
        self.lines.append(out)
        return self.proc.returncode


@pytest.mark.timeout(300)
def _cmdline(p: psutil.Process) -> list[str]:
    """A process's command line; [] for one that has just ended and is not reaped yet (a
    solve's second-start child between its exit and its parent's wait)."""
    try:
        return p.cmdline()
    except (psutil.ZombieProcess, psutil.NoSuchProcess):
        return []


def test_up_serves_health_page_and_stops_cleanly_then_restarts(tmp_path):
    data = tmp_path / "data"
    up = Up(data)
    url = up.wait_for(URL_LINE).group(1)
    email, password = up.wait_for(CRED_LINE).groups()
    children = psutil.Process(up.proc.pid).children(recursive=True)
    names = " ".join(" ".join(_cmdline(c)) for c in children)
    assert "redis-server" in names and "celery" in names and "uvicorn" in names

    health = httpx.get(url + "api/health", timeout=10).json()
    assert health["status"] == "ok", health
    assert health["database"]["ok"] and health["broker"]["ok"] and health["worker"]["ok"]
    assert health["mode"] == "embedded" and health["broker"]["embedded"]
    page = httpx.get(url, timeout=10, follow_redirects=True)  # the login page
    assert (
        page.status_code == 200
        and "Coach login" in page.text
        and "text/html" in page.headers["content-type"]
    )
    token = httpx.post(
        url + "api/auth/login", json={"email": email, "password": password}, timeout=10
    ).json()["access_token"]
    athletes = httpx.get(
        url + "api/athletes", headers={"Authorization": f"Bearer {token}"}, timeout=10
    ).json()
    assert athletes["total"] == 1  # the demo athlete
    auth = {"Authorization": f"Bearer {token}"}
    trials = httpx.get(url + "api/trials", headers=auth, timeout=10).json()["items"]
    assert {t["kind"] for t in trials} == {"track_standing_start", "ergometer_seated"}
    for trial in trials:  # the synthetic device files, synchronised
        recs = httpx.get(url + f"api/trials/{trial['id']}/recordings", headers=auth, timeout=10)
        assert len(recs.json()) >= 5 and all(r["streams"] for r in recs.json())
        streams = httpx.get(url + f"api/trials/{trial['id']}/sync", headers=auth, timeout=10)
        assert sum(s["clock_offset_s"] is not None for s in streams.json()) >= 4

    # A second `up` on the same data directory refuses instead of corrupting the first.
    second = subprocess.run(
        [sys.executable, "-m", "backend.cli", "up", "--port", str(_free_port())],
        cwd=REPO,
        env=_env(data),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert second.returncode != 0 and "already running" in second.stdout

    assert up.ctrl_c() == 0
    gone, alive = psutil.wait_procs(children, timeout=10)
    assert alive == [], f"orphans left behind: {alive}"
    assert not (data / "run" / "redis.sock").exists()
    assert not (data / "run" / "startlab.pid").exists()

    # Restart on the same data: no stale files block it, the demo is not re-created.
    again = Up(data)
    url2 = again.wait_for(URL_LINE).group(1)
    assert httpx.get(url2 + "api/health", timeout=10).json()["status"] == "ok"
    r = httpx.post(url2 + "api/auth/login", json={"email": email, "password": password}, timeout=10)
    assert r.status_code == 200
    assert again.ctrl_c() == 0


@pytest.mark.timeout(300)
def test_up_recovers_from_a_crashed_previous_run(tmp_path):
    data = tmp_path / "data"
    run = data / "run"
    run.mkdir(parents=True)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (run / "startlab.pid").write_text(str(dead.pid))  # a pid that no longer exists
    (run / "redis.sock").write_text("")  # a stale socket file
    up = Up(data, sigint_ignored=True)
    up.wait_for(URL_LINE)
    assert up.ctrl_c() == 0
    assert any("stale lock" in line for line in up.lines)


def test_up_reports_a_busy_port(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = subprocess.run(
            [sys.executable, "-m", "backend.cli", "up", "--port", str(port)],
            cwd=REPO,
            env=_env(tmp_path),
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert r.returncode == 1 and f"port {port}" in r.stdout
