"""`startlab export` / `startlab import`: a team made through the API round-trips exactly into
a fresh deployment (either backend), and a bad or conflicting archive changes nothing."""

from __future__ import annotations

import hashlib
import io
import json
import re
import socket
import subprocess
import uuid
import zipfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from pathlib import Path

import pandas as pd
import pytest
from fastapi.testclient import TestClient
from sqlalchemy import func, select, text

from backend.auth.tokens import token_digest
from backend.auth.users import create_user, get_or_create_team
from backend.db.engine import get_engine, session_scope
from backend.db.migrate import head_revision, upgrade
from backend.db.models import (
    Athlete,
    Base,
    Job,
    JobEvent,
    JobStatus,
    Recording,
    Result,
    Role,
    Sex,
    Stream,
    Team,
    TrainingSession,
    Trial,
    TrialKind,
    User,
)
from backend.settings import Settings
from backend.transfer import RUNNING_ERROR, TransferError, import_team
from tests.conftest import (
    SHARED,
    _create_pg_database,
    _drop_pg_database,
    make_settings,
    run_cli,
    settings_env,
)
from tests.test_jobs import wait_terminal

REAL = SHARED / "data" / "real"
REAL_FIT = REAL / "goldencheetah" / "Garmin830_with_Stages.fit"
REAL_TRC = REAL / "wilkinson-sit-stand" / "subject01_standing_10_70.trc"
PASSWORD = "correct horse battery"
SMALL_SIM = {"duration": 0.6, "guess_final_angle": 3.0, "solver": {"mesh": 12, "max_meshes": 2}}
ATHLETE_A = {
    "name": "Sprinter A",
    "sex": "female",
    "height_m": 1.70,
    "mass_kg": 66.0,
    "segments": {"thigh": {"length": 0.42, "mass": 7.6}, "shank": {"length": 0.41}},
    "strength": {"left": {"knee": 0.9}, "right": {"hip": 1.05}, "c1": {"hip_ext": 320.0}},
    "notes": "DXA 2026-11-02",
}
ATHLETE_B = {"name": "Sprinter B", "sex": "male", "height_m": 1.83, "mass_kg": 92.0}

pytestmark = pytest.mark.skipif(not REAL.is_dir(), reason=f"shared data not found at {REAL}")


def cli(env: dict[str, str], *args: str) -> subprocess.CompletedProcess:
    return run_cli(env, *args, timeout=300)


def login(client: TestClient, email: str, password: str = PASSWORD) -> dict[str, str]:
    r = client.post("/api/auth/login", json={"email": email, "password": password})
    assert r.status_code == 200, r.text
    return {"Authorization": f"Bearer {r.json()['access_token']}"}


def ok(r, status: int = 200):  # noqa: ANN001, ANN201
    assert r.status_code == status, r.text
    return r.json()


@dataclass
class Source:
    settings: Settings
    team_id: int
    name: str
    admin: str  # emails
    coach: str
    former: str  # an inactive member
    api_token: str
    archive: Path
    export_stdout: str


@pytest.fixture(scope="module")
def source(deployment, client, worker, tmp_path_factory) -> Source:  # noqa: ANN001
    """A team with members, athletes, a synchronised multi-device trial, a real FIT file in
    two trials, a real TRC file an athlete's segment lengths were measured on, a simulation,
    a sweep, a failed, a queued and a running job; exported with `startlab export`."""
    from backend.ingest.synth import write_synthetic_trial
    from backend.jobs import lifecycle

    tag = uuid.uuid4().hex[:6]
    name, admin = f"Track Team {tag}", f"head-{tag}@example.org"
    with session_scope(deployment.effective_database_url) as db:
        team = get_or_create_team(db, name)
        team_id = team.id
        admin_id = create_user(db, team, admin, PASSWORD, "Head Coach", Role.admin).id
    h = login(client, admin)
    coach, former = f"coach-{tag}@example.org", f"former-{tag}@example.org"
    ok(client.post("/api/team/users", json=_member(coach, "Second Coach"), headers=h), 201)
    gone = ok(client.post("/api/team/users", json=_member(former, "Left"), headers=h), 201)
    ok(client.patch(f"/api/team/users/{gone['id']}", json={"is_active": False}, headers=h))
    token = ok(client.post("/api/tokens", json={"name": "notebook"}, headers=h), 201)["token"]

    a = ok(client.post("/api/athletes", json=ATHLETE_A, headers=h), 201)["id"]
    b = ok(client.post("/api/athletes", json=ATHLETE_B, headers=h), 201)["id"]
    day = {"athlete_id": a, "location": "Milton", "notes": "windy", "date": "2026-11-02T09:30:00Z"}
    s1 = ok(client.post("/api/sessions", json=day, headers=h), 201)["id"]
    trial = {"session_id": s1, "kind": "track_standing_start", "label": "start 3", "notes": "50:14"}
    t1 = ok(client.post("/api/trials", json=trial, headers=h), 201)["id"]
    folder = tmp_path_factory.mktemp("synth")
    write_synthetic_trial(folder, seed=5, scenario="track", duration_s=6.0)
    for path in sorted(folder.glob("*.csv")):
        _upload(client, h, t1, path.name, path.read_bytes())
    ok(client.post(f"/api/trials/{t1}/sync", headers=h))
    first = ok(client.get(f"/api/trials/{t1}/streams", headers=h))[0]["id"]
    by_hand = {"offset_s": 0.25, "drift": 1e-5, "note": "by hand"}
    ok(client.put(f"/api/streams/{first}/sync", json=by_hand, headers=h))
    assert client.get(f"/api/trials/{t1}/signals", headers=h).status_code == 200  # a cache
    s2 = ok(client.post("/api/sessions", json={"athlete_id": b, "location": "Lab"}, headers=h), 201)
    for label in ("seated 1", "seated 2"):  # the same bytes in two trials: one raw file
        t = {"session_id": s2["id"], "kind": "ergometer_seated", "label": label}
        tid = ok(client.post("/api/trials", json=t, headers=h), 201)["id"]
        _upload(client, h, tid, REAL_FIT.name, REAL_FIT.read_bytes())
    # athlete B's segment lengths measured on a motion-capture file (the athlete row then
    # names that recording)
    static = {"session_id": s2["id"], "kind": "ergometer_seated", "label": "static"}
    tid = ok(client.post("/api/trials", json=static, headers=h), 201)["id"]
    trc = _upload(client, h, tid, REAL_TRC.name, REAL_TRC.read_bytes())
    url = f"/api/athletes/{b}/segments/from-markers"
    ok(client.post(url, json={"recording_id": trc}, headers=h))

    sim = {"kind": "ergometer-predictive", "athlete_id": a, "settings": SMALL_SIM}
    sweep = {"kind": "sweep", "settings": {"kind": "nlp-demo", "grid": {"size": [2, 3]}}}
    bad = {"kind": "nlp-demo", "settings": {"max_iter": 2}, "idempotency_key": "bad-1"}
    for body, status in ((sim, "succeeded"), (sweep, "succeeded"), (bad, "failed")):
        jid = ok(client.post("/api/jobs", json=body, headers=h), 202)["id"]
        assert wait_terminal(client, h, jid, timeout=300)["status"] == status
    with session_scope(deployment.effective_database_url) as db:
        # at export: one job queued (never sent, as if waiting behind others) and one
        # running (under a live lease)
        common = {"team_id": team_id, "created_by": admin_id, "kind": "nlp-demo"}
        waiting = lifecycle.create(db, settings={"size": 4}, athlete_id=b, **common)
        # created "ahead", so the session's worker never takes it for a job whose message
        # the broker lost (worker.jobs.runner.resend_lost_messages, after QUEUED_GRACE_S)
        # and runs it while a later test compares the source with its import
        waiting.created_at = _soon()
        running = lifecycle.create(db, settings={"size": 5}, **common)
        # a heartbeat ahead keeps the lease alive: the session's worker leaves the job be
        lease = {"worker": f"{socket.gethostname()}:1", "heartbeat_at": _soon(), "attempts": 1}
        lifecycle.transition(db, running, JobStatus.running, values=lease)
        running_id = running.id
    ok(client.post(f"/api/jobs/{running_id}/cancel", headers=h))  # its "cancel" event

    archive = tmp_path_factory.mktemp("archive") / "team.zip"
    r = cli(settings_env(deployment), "export", "--team", name, str(archive))
    assert r.returncode == 0, r.stderr
    return Source(deployment, team_id, name, admin, coach, former, token, archive, r.stdout)


def _member(email: str, name: str) -> dict:
    return {"email": email, "name": name, "password": PASSWORD, "role": "coach"}


def _upload(client: TestClient, h: dict, trial_id: int, name: str, data: bytes) -> int:
    files = {"file": (name, data, "application/octet-stream")}
    return ok(client.post(f"/api/trials/{trial_id}/recordings", headers=h, files=files), 201)["id"]


def _soon() -> datetime:
    return datetime.now(UTC) + timedelta(days=1)


@dataclass
class Target:
    """A fresh deployment: `env` for its CLI, `settings` for its API (the same database
    and DATA_DIR, with the test session's Redis)."""

    settings: Settings
    env: dict[str, str]

    @property
    def url(self) -> str:
        return self.settings.effective_database_url


@contextmanager
def make_target(kind: str, deployment: Settings, root: Path) -> Iterator[Target]:
    """A migrated deployment holding another team at high ids (`seed_decoy`): kind "sqlite"
    (an embedded DATA_DIR, as its CLI sees it) or "postgres" (a new database)."""
    redis = {"REDIS_URL": deployment.effective_redis_url, "STARTLAB_ENV": "dev"}
    if kind == "sqlite":
        settings = make_settings(DATA_DIR=str(root), **redis)
        upgrade(settings.effective_database_url)
        seed_decoy(settings.effective_database_url)
        yield Target(settings, settings_env(make_settings(DATA_DIR=str(root))))
        return
    try:
        url = _create_pg_database()
    except Exception as exc:  # the postgres deployment's own fixture says why
        pytest.skip(f"PostgreSQL not reachable: {exc}")
    try:
        settings = make_settings(DATABASE_URL=url, DATA_DIR=str(root), **redis)
        upgrade(url)
        seed_decoy(url)
        yield Target(settings, settings_env(settings))
    finally:
        _drop_pg_database(url)


DECOY = 100_000


def seed_decoy(url: str) -> None:
    """Another team's rows at id 100000 in every table, and the next ids above them: the
    import's ids then all differ from the archive's, so a reference, a stored path or an id
    quoted in a document left unmapped cannot pass by luck."""
    d, raw = DECOY, "0" * 64
    one = {"id": d, "team_id": d}
    rows = [
        Team(id=d, name="Decoy team"),
        User(**one, email="decoy@example.org", password_hash=None),
        Athlete(**one, name="Decoy", sex=Sex.male, height_m=1.8, mass_kg=80.0),
        TrainingSession(**one, athlete_id=d),
        Trial(**one, session_id=d, athlete_id=d, kind=TrialKind.ergometer_seated),
        Recording(
            **one,
            trial_id=d,
            device_kind="x",
            original_filename="x",
            sha256=raw,
            size_bytes=0,
            storage_path=f"raw/{d}/{raw}",
        ),
        Stream(
            **one, recording_id=d, trial_id=d, name="s", kind="k", storage_path=f"streams/{d}/s"
        ),
        Job(**one, kind="nlp-demo", status=JobStatus.succeeded),
        JobEvent(**one, job_id=d, kind="status", data={"status": "queued"}),
        Result(**one, job_id=d, kind="nlp-demo"),
    ]
    with session_scope(url) as db:
        for row in rows:
            db.add(row)
            db.flush()
        if not url.startswith("sqlite"):  # SQLite goes on from the largest id by itself
            for t in Base.metadata.sorted_tables:
                db.execute(text(f"SELECT setval(pg_get_serial_sequence('{t.name}', 'id'), {d})"))


def same_kind(deployment: Settings) -> str:
    return "sqlite" if deployment.database_url is None else "postgres"


@pytest.fixture
def target(deployment, tmp_path) -> Iterator[Target]:  # noqa: ANN001
    """A fresh, migrated deployment of the source's kind."""
    with make_target(same_kind(deployment), deployment, tmp_path / "target") as t:
        yield t


def row_counts(url: str) -> dict[str, int]:
    with get_engine(url).connect() as conn:
        return {
            t.name: conn.scalar(select(func.count()).select_from(t))
            for t in Base.metadata.sorted_tables
        }


def tree(root: Path) -> set[str]:
    return {str(p.relative_to(root)) for p in root.rglob("*")} if root.exists() else set()


def rewritten(archive: Path, out: Path, change: Callable[[str, bytes], bytes]) -> Path:
    """A copy of the archive with each member's bytes passed through `change` (valid zip
    CRCs: only StartLab's own checks can find the damage)."""
    with zipfile.ZipFile(archive) as src, zipfile.ZipFile(out, "w") as dst:
        for info in src.infolist():
            dst.writestr(info, change(info.filename, src.read(info.filename)))
    return out


def manifest_of(archive: Path) -> dict:
    with zipfile.ZipFile(archive) as zf:
        return json.loads(zf.read("manifest.json"))


# ------------------------------------------------------------------- the view of a team
# Everything the API shows of a team, with each id replaced by its row's rank in its table:
# the import keeps the order of rows, so equal views mean equal rows and equal references.

ID_TABLE = {
    "athlete_id": "athlete",
    "session_id": "session",
    "trial_id": "trial",
    "recording_id": "recording",
    "reference_recording_id": "recording",
    "job_id": "job",
    "parent_id": "job",
    "created_by": "user",
    "uploaded_by": "user",
    "requested_by": "user",
    "team_id": "team",
}


def canon(obj, ranks: dict[str, dict[int, int]], table: str | None = None):  # noqa: ANN001, ANN201
    if isinstance(obj, list):
        return [canon(v, ranks, table) for v in obj]
    if not isinstance(obj, dict):
        return obj
    out = {}
    for key, value in obj.items():
        kind = table if key == "id" else ID_TABLE.get(key)
        if kind is not None and isinstance(value, int):
            out[key] = (kind, ranks[kind].get(value, f"unknown {value}"))
        else:
            out[key] = canon(value, ranks)
    return out


def team_view(client: TestClient, h: dict[str, str], files_dir: Path) -> dict:
    def get(url: str):  # noqa: ANN202
        return ok(client.get(url, headers=h))

    def items(url: str) -> list[dict]:
        return sorted(get(f"{url}?limit=200")["items"], key=lambda r: r["id"])

    team = get("/api/team")
    members = sorted(team["members"], key=lambda m: m["id"])
    athletes, sessions = items("/api/athletes"), items("/api/sessions")
    trials, jobs = items("/api/trials"), items("/api/jobs")
    recordings = [r for t in trials for r in get(f"/api/trials/{t['id']}/recordings")]
    streams = [s for t in trials for s in get(f"/api/trials/{t['id']}/streams")]
    children = [
        c for j in jobs if j["kind"] == "sweep" for c in get(f"/api/jobs/{j['id']}/children")
    ]
    jobs = sorted({j["id"]: j for j in [*jobs, *children]}.values(), key=lambda j: j["id"])
    ranks = {
        "team": {team["id"]: 0},
        "user": _ranks(members),
        "athlete": _ranks(athletes),
        "session": _ranks(sessions),
        "trial": _ranks(trials),
        "recording": _ranks(sorted(recordings, key=lambda r: r["id"])),
        "stream": _ranks(sorted(streams, key=lambda s: s["id"])),
        "job": _ranks(jobs),
    }
    view = {
        "team": {"name": team["name"], "members": canon(members, ranks, "user")},
        "athletes": canon(athletes, ranks, "athlete"),
        "sessions": canon(sessions, ranks, "session"),
        "trials": canon(trials, ranks, "trial"),
        "recordings": [_recording(client, h, r, ranks) for r in recordings],
        "streams": [_stream(client, h, s, ranks) for s in streams],
        "jobs": [_job(client, h, j, ranks) for j in jobs],
    }
    store = files_dir / "solutions" / str(team["id"])
    view["solution_store"] = {
        str(p.relative_to(store)): _sha(p.read_bytes()) for p in store.rglob("*") if p.is_file()
    }
    return view


def _ranks(rows: list[dict]) -> dict[int, int]:
    return {r["id"]: i for i, r in enumerate(rows)}


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _recording(client: TestClient, h: dict, rec: dict, ranks: dict) -> dict:
    raw = client.get(f"/api/recordings/{rec['id']}/raw", headers=h)
    assert raw.status_code == 200 and _sha(raw.content) == rec["sha256"]
    out = canon({k: v for k, v in rec.items() if k != "streams"}, ranks, "recording")
    return {**out, "raw_sha256": _sha(raw.content), "raw_size": len(raw.content)}


def _stream(client: TestClient, h: dict, s: dict, ranks: dict) -> dict:
    data = client.get(f"/api/streams/{s['id']}/data?format=parquet", headers=h)
    assert data.status_code == 200, data.text
    out = {**canon(s, ranks, "stream"), "data": pd.read_parquet(io.BytesIO(data.content))}
    if s["clock_offset_s"] is not None:
        trial = client.get(f"/api/streams/{s['id']}/data?clock=trial", headers=h)
        out["trial_clock_csv"] = trial.text
    return out


def _job(client: TestClient, h: dict, job: dict, ranks: dict) -> dict:
    out = canon(job, ranks, "job")
    events = ok(client.get(f"/api/jobs/{job['id']}/events", headers=h))
    out["events"] = [canon({k: v for k, v in e.items() if k != "id"}, ranks) for e in events]
    r = client.get(f"/api/jobs/{job['id']}/result", headers=h)
    out["result"] = canon(r.json(), ranks) if r.status_code == 200 else r.status_code
    if r.status_code == 200:
        out["files"] = {
            name: _sha(client.get(f"/api/jobs/{job['id']}/result/files/{name}", headers=h).content)
            for name in r.json()["files"]
        }
    return out


def assert_same_view(source: dict, target: dict) -> None:
    """Equal but for what an import changes on purpose: a job queued or running at export is
    failed with a status event saying so."""
    assert target.keys() == source.keys()
    for key in source:
        if key in ("streams", "jobs"):
            continue
        assert target[key] == source[key], key
    assert len(target["streams"]) == len(source["streams"])
    for s, t in zip(source["streams"], target["streams"], strict=True):
        pd.testing.assert_frame_equal(t.pop("data"), s.pop("data"))
        assert t == s
    assert len(target["jobs"]) == len(source["jobs"])
    for s, t in zip(source["jobs"], target["jobs"], strict=True):
        if s["status"] in ("queued", "running"):
            assert t["status"] == "failed" and t["error"] == RUNNING_ERROR and t["finished_at"]
            assert t["events"][-1]["kind"] == "status"
            assert t["events"][-1]["data"] == {"status": "failed", "error": RUNNING_ERROR}
            s = {**s, "status": "failed", "error": RUNNING_ERROR, "finished_at": t["finished_at"]}
            s["events"] = [*s["events"], t["events"][-1]]
        assert t == s, s["kind"]


# ------------------------------------------------------------------------------ the tests


def test_the_archive_holds_the_team_and_no_secrets(source):
    manifest = manifest_of(source.archive)
    assert manifest["format_version"] == 1 and manifest["alembic_revision"] == head_revision()
    assert manifest["team"]["name"] == source.name
    assert "api_token" not in manifest["tables"]
    text = json.dumps(manifest)
    digest = token_digest(source.settings.secret_key, source.api_token)
    assert source.api_token not in text and digest not in text
    users = {u["email"]: u for u in manifest["tables"]["user_account"]}
    assert set(users) == {source.admin, source.coach, source.former}
    assert users[source.admin]["password_hash"].startswith("$argon2id$")
    files = {e["path"]: e for e in manifest["files"]}
    team = source.team_id
    raws = {p for p in files if p.startswith(f"raw/{team}/")}
    recordings = manifest["tables"]["recording"]
    assert raws == {r["storage_path"] for r in recordings}
    assert len(raws) == len(recordings) - 1  # the FIT file of two trials is stored once
    fit = hashlib.sha256(REAL_FIT.read_bytes()).hexdigest()
    assert files[f"raw/{team}/{fit}"]["size"] == REAL_FIT.stat().st_size
    assert {s["storage_path"] for s in manifest["tables"]["stream"]} <= set(files)
    assert any(p.startswith(f"results/{team}/") and p.endswith("metadata.json") for p in files)
    assert any(p.startswith(f"solutions/{team}/") for p in files)
    assert (source.settings.files_dir / "derived" / str(team)).is_dir()  # the cache exists
    assert not any(p.startswith("derived/") for p in files)  # and stays out
    with zipfile.ZipFile(source.archive) as zf:
        assert set(zf.namelist()) == {"manifest.json", *(f"files/{p}" for p in files)}
    printed = dict(re.findall(r"^  (\w+) +(\d+)", source.export_stdout, re.MULTILINE))
    counts = {t: str(len(rows)) for t, rows in manifest["tables"].items()}
    assert printed == {"team": "1", **counts, "files": str(len(files))}
    assert f"({sum(e['size'] for e in files.values()):,} bytes)" in source.export_stdout


@pytest.mark.parametrize("where", ["same backend", "other backend"])
def test_round_trip_into_a_fresh_deployment(source, deployment, client, tmp_path, where):
    kind = same_kind(deployment)
    if where == "other backend":
        kind = "postgres" if kind == "sqlite" else "sqlite"
    src = team_view(client, login(client, source.admin), source.settings.files_dir)
    with make_target(kind, deployment, tmp_path / "target") as target:
        r = cli(target.env, "import", str(source.archive))
        assert r.returncode == 0, r.stderr
        assert f"imported team {source.name!r}" in r.stdout and "jobs " in r.stdout
        assert not (target.settings.files_dir / "derived").exists()
        with TestClient(_app(target.settings)) as tc:
            h = login(tc, source.admin)  # the password hashes travelled
            assert_same_view(src, team_view(tc, h, target.settings.files_dir))
            login(tc, source.coach)
            assert tc.post(
                "/api/auth/login", json={"email": source.former, "password": PASSWORD}
            ).status_code in (401, 429)
            # tokens stayed behind: the source's does not work, none is listed
            bearer = {"Authorization": f"Bearer {source.api_token}"}
            assert tc.get("/api/me", headers=bearer).status_code == 401
            assert ok(tc.get("/api/tokens", headers=h)) == []
            # what was derived from the data is made again and comes out the same
            assert ok(tc.get("/api/trials?limit=1", headers=h))["items"][0]["label"] == "start 3"
            signals = tc.get(f"/api/trials/{_first_trial(tc, h)}/signals", headers=h)
            src_h = login(client, source.admin)
            again = client.get(f"/api/trials/{_first_trial(client, src_h)}/signals", headers=src_h)
            assert signals.status_code == 200 and signals.text == again.text


def _first_trial(client: TestClient, h: dict[str, str]) -> int:
    return ok(client.get("/api/trials?limit=1", headers=h))["items"][0]["id"]


def _app(settings: Settings):  # noqa: ANN202
    from backend.app import create_app

    return create_app(settings)


def test_importing_twice_is_refused_and_a_new_name_is_not_enough(source, target):
    assert cli(target.env, "import", str(source.archive)).returncode == 0
    before = row_counts(target.url)
    again = cli(target.env, "import", str(source.archive))
    assert again.returncode == 2
    assert f"a team named {source.name!r} already exists" in again.stderr
    assert source.admin in again.stderr and source.coach in again.stderr
    renamed = cli(target.env, "import", str(source.archive), "--team-name", "Another")
    assert renamed.returncode == 2 and "a team named" not in renamed.stderr
    assert all(e in renamed.stderr for e in (source.admin, source.coach, source.former))
    assert row_counts(target.url) == before


def test_team_name_imports_beside_a_team_of_the_same_name(source, target, client):
    with session_scope(target.url) as db:  # the target already has a team of that name
        create_user(db, get_or_create_team(db, source.name), "local@example.org", PASSWORD)
    refused = cli(target.env, "import", str(source.archive))
    assert refused.returncode == 2 and "--team-name" in refused.stderr
    r = cli(target.env, "import", str(source.archive), "--team-name", "Track Team (2025)")
    assert r.returncode == 0, r.stderr
    assert "imported team 'Track Team (2025)'" in r.stdout
    with TestClient(_app(target.settings)) as tc:
        team = ok(tc.get("/api/team", headers=login(tc, source.admin)))
        assert team["name"] == "Track Team (2025)" and len(team["members"]) == 3
        local = ok(tc.get("/api/team", headers=login(tc, "local@example.org")))
        assert local["name"] == source.name and len(local["members"]) == 1


def test_a_corrupted_raw_file_is_refused_and_nothing_is_left(source, target, tmp_path):
    fit = hashlib.sha256(REAL_FIT.read_bytes()).hexdigest()
    member = f"files/raw/{source.team_id}/{fit}"

    def flip(name: str, data: bytes) -> bytes:
        return data[:100] + bytes([data[100] ^ 0xFF]) + data[101:] if name == member else data

    bad = rewritten(source.archive, tmp_path / "bad.zip", flip)
    before, files = row_counts(target.url), tree(target.settings.files_dir)
    r = cli(target.env, "import", str(bad))
    assert r.returncode == 2 and f"raw/{source.team_id}/{fit}" in r.stderr
    assert "corrupted" in r.stderr
    assert row_counts(target.url) == before
    assert tree(target.settings.files_dir) == files


def test_a_failure_midway_rolls_back_rows_and_removes_files(source, target, monkeypatch):
    """The rows are inserted and some files moved into place when the disk fills up."""
    from backend.transfer import archive

    place, calls = archive._Files.place, []

    def full_disk(self, entry, target_rel):  # noqa: ANN001, ANN202
        calls.append(target_rel)
        if len(calls) == 3:
            assert (target.settings.files_dir / calls[0]).is_file()  # placed, for now
            raise OSError(28, "No space left on device")
        place(self, entry, target_rel)

    monkeypatch.setattr(archive._Files, "place", full_disk)
    before, files = row_counts(target.url), tree(target.settings.files_dir)
    with pytest.raises(OSError, match="No space left"):
        import_team(target.settings, source.archive)
    assert len(calls) == 3
    assert row_counts(target.url) == before
    assert tree(target.settings.files_dir) == files
    monkeypatch.undo()
    report = import_team(target.settings, source.archive)  # nothing stands in the way after
    assert row_counts(target.url)["stream"] == before["stream"] + report.rows["stream"]


def test_archives_of_a_newer_format_or_schema_are_refused(source, target, tmp_path):
    def newer(**changes: object) -> Callable[[str, bytes], bytes]:
        def change(name: str, data: bytes) -> bytes:
            if name != "manifest.json":
                return data
            return json.dumps({**json.loads(data), **changes}).encode()

        return change

    before = row_counts(target.url)
    version = rewritten(source.archive, tmp_path / "v2.zip", newer(format_version=2))
    r = cli(target.env, "import", str(version))
    assert r.returncode == 2 and "format version 2" in r.stderr
    schema = rewritten(source.archive, tmp_path / "rev.zip", newer(alembic_revision="0999"))
    r = cli(target.env, "import", str(schema))
    assert r.returncode == 2 and "revision 0999" in r.stderr and "newer StartLab" in r.stderr
    with pytest.raises(TransferError, match="not a StartLab team archive"):
        import_team(
            target.settings, rewritten(source.archive, tmp_path / "x.zip", newer(format="x"))
        )
    assert row_counts(target.url) == before


def test_import_into_an_empty_data_dir_creates_its_database(source, tmp_path):
    """An embedded deployment that never ran: the import migrates its new SQLite file."""
    env = settings_env(make_settings(DATA_DIR=str(tmp_path / "new")))
    r = cli(env, "import", str(source.archive), "--team-name", "Restored")
    assert r.returncode == 0, r.stderr
    url = make_settings(DATA_DIR=str(tmp_path / "new")).effective_database_url
    counts = row_counts(url)
    manifest = manifest_of(source.archive)
    assert {t: counts[t] for t in manifest["tables"]} == {
        t: len(rows) + (2 if t == "job_event" else 0)  # the failed jobs' status events
        for t, rows in manifest["tables"].items()
    }
    stored = tree(tmp_path / "new" / "files")
    assert sum(1 for p in stored if p.startswith("raw/")) == 1 + sum(
        1 for e in manifest["files"] if e["path"].startswith("raw/")
    )  # raw/<team>/ and its files


def test_cli_errors_exit_2(deployment, tmp_path):
    env = settings_env(deployment)
    r = cli(env, "export", "--team", f"no team {uuid.uuid4().hex[:6]}", str(tmp_path / "x.zip"))
    assert r.returncode == 2 and "no team named" in r.stderr
    assert not (tmp_path / "x.zip").exists()
    r = cli(env, "import", str(tmp_path / "missing.zip"))
    assert r.returncode == 2 and "not found" in r.stderr
    (tmp_path / "junk.zip").write_bytes(b"not a zip")
    r = cli(env, "import", str(tmp_path / "junk.zip"))
    assert r.returncode == 2 and "not a readable archive" in r.stderr


def test_ids_quoted_in_documents_follow_their_rows(source, target):
    """A sweep's table names its points' jobs, a cancel event its user, an athlete's segment
    source its marker recording: after the import they name the imported rows."""
    assert cli(target.env, "import", str(source.archive)).returncode == 0
    with session_scope(target.url) as db:
        sweep = db.scalar(select(Result).where(Result.kind == "sweep"))
        children = db.scalars(select(Job.id).where(Job.parent_id == sweep.job_id)).all()
        assert sorted(r["job_id"] for r in sweep.summary["rows"]) == sorted(children)
        assert len(children) == 2
        cancel = db.scalar(select(JobEvent).where(JobEvent.kind == "cancel"))
        assert db.get(User, cancel.data["requested_by"]).email == source.admin
        athlete = db.scalar(select(Athlete).where(Athlete.name == ATHLETE_B["name"]))
        src = athlete.segment_sources["thigh"]
        assert src["filename"] == REAL_TRC.name
        rec = db.get(Recording, src["recording_id"])
        assert rec is not None and rec.sha256 == src["recording_sha256"]
        assert rec.team_id == athlete.team_id
