"""Process boundaries the design relies on."""

from __future__ import annotations

import subprocess
import sys

from tests.conftest import REPO


def test_api_process_never_imports_casadi():
    code = (
        "import sys\n"
        "from backend.app import create_app\n"
        "from tests.conftest import make_settings\n"
        "import tempfile\n"
        "create_app(make_settings(DATA_DIR=tempfile.mkdtemp()))\n"
        "import backend.ingest.readers, backend.jobs.service, backend.compare.service\n"
        "heavy = ('casadi', 'worker.ocp', 'worker.sim.models', 'worker.problems.runner')\n"
        "bad = [m for m in heavy if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr


def test_worker_handlers_match_api_job_kinds():
    from worker.jobs.handlers import HANDLERS
    from worker.problems.contract import JOB_KINDS, SWEEP

    assert set(HANDLERS) == set(JOB_KINDS) - {SWEEP}  # a sweep runs as its points' jobs


def test_a_request_commits_before_its_response_is_sent(app, client, coach, deployment):
    """A client that acts on a response must see its writes: POST /sync then POST /jobs
    (tracking) got 409 "not synchronised" when the session committed after the response
    was sent (FastAPI's default scope of a dependency with yield)."""
    import json
    import threading

    import anyio
    from sqlalchemy import func, select

    from backend.db.engine import session_scope
    from backend.db.models import Athlete

    def athletes() -> int:
        with session_scope(deployment.effective_database_url) as db:
            return db.scalar(select(func.count()).select_from(Athlete))

    body = json.dumps({"name": "Rider", "sex": "female", "height_m": 1.7, "mass_kg": 64.0})
    scope = {
        "type": "http",
        "asgi": {"version": "3.0"},
        "http_version": "1.1",
        "method": "POST",
        "scheme": "http",
        "path": "/api/athletes",
        "raw_path": b"/api/athletes",
        "query_string": b"",
        "root_path": "",
        "headers": [
            (b"host", b"testserver"),
            (b"content-type", b"application/json"),
            (b"authorization", coach.headers["Authorization"].encode()),
        ],
        "client": ("127.0.0.1", 1),
        "server": ("testserver", 80),
        "state": {},
    }
    before = athletes()
    seen: dict[str, int] = {}

    async def receive() -> dict:
        return {"type": "http.request", "body": body.encode(), "more_body": False}

    async def send(message: dict) -> None:
        if message["type"] == "http.response.start":
            seen["status"] = message["status"]
            seen["athletes"] = await anyio.to_thread.run_sync(athletes)

    # in a thread of its own: the browser tests' Playwright keeps an event loop running in
    # this one for the whole session
    worker = threading.Thread(target=anyio.run, args=(app, scope, receive, send))
    worker.start()
    worker.join(timeout=60)
    assert seen["status"] == 201
    assert seen["athletes"] == before + 1  # visible to others when the client hears back
