"""Alembic: upgrade/downgrade on both backends, models == migrations, outdated-schema guard."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import sqlalchemy as sa
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext

from backend.db.engine import get_engine
from backend.db.migrate import (
    SchemaOutdated,
    current_revision,
    downgrade,
    ensure_schema,
    head_revision,
    upgrade,
)
from backend.db.models import Base
from tests.conftest import REPO, _create_pg_database, _drop_pg_database, make_settings


@pytest.fixture
def empty_db(tmp_path, deployment):  # noqa: ANN001, ANN201
    """An empty database of the deployment's kind (SQLite or PostgreSQL)."""
    if deployment.database_url is None:
        yield f"sqlite:///{tmp_path}/m.sqlite3"
        return
    url = _create_pg_database()
    try:
        yield url
    finally:
        _drop_pg_database(url)


def test_upgrade_head_then_downgrade_base(empty_db):
    upgrade(empty_db)
    assert current_revision(empty_db) == head_revision()
    tables = set(sa.inspect(get_engine(empty_db)).get_table_names())
    assert set(Base.metadata.tables) <= tables
    downgrade(empty_db, "base")
    assert current_revision(empty_db) is None
    left = set(sa.inspect(get_engine(empty_db)).get_table_names()) - {"alembic_version"}
    assert left == set()


def test_migrations_match_the_models(empty_db):
    upgrade(empty_db)
    with get_engine(empty_db).connect() as conn:
        ctx = MigrationContext.configure(conn, opts={"compare_type": True})
        diff = compare_metadata(ctx, Base.metadata)
    assert diff == [], f"models and migrations differ; add a migration: {diff}"


def test_alembic_command_line_uses_the_settings_database(empty_db):
    env = {"DATABASE_URL": empty_db, "STARTLAB_ENV": "dev", "PATH": "/usr/bin:/bin"}
    for args in (["upgrade", "head"], ["downgrade", "base"]):
        r = subprocess.run(
            [sys.executable, "-m", "alembic", "-c", "alembic.ini", *args],
            cwd=REPO,
            env=env,
            capture_output=True,
            text=True,
        )
        assert r.returncode == 0, r.stderr
    assert current_revision(empty_db) is None


def test_outdated_schema_refused_outside_embedded_and_upgraded_in_embedded(tmp_path):
    url = f"sqlite:///{tmp_path}/old.sqlite3"
    get_engine(url).connect().close()  # exists, but empty: revision None
    with pytest.raises(SchemaOutdated, match="startlab db upgrade"):
        ensure_schema(url, auto_upgrade=False)
    ensure_schema(url, auto_upgrade=True)
    assert current_revision(url) == head_revision()


def test_server_refuses_to_start_on_outdated_schema(tmp_path):
    from fastapi.testclient import TestClient

    from backend.app import create_app

    url = f"sqlite:///{tmp_path}/old.sqlite3"
    s = make_settings(DATA_DIR=str(tmp_path), DATABASE_URL=url, STARTLAB_ENV="dev")
    with pytest.raises(SchemaOutdated), TestClient(create_app(s)):
        pass


def test_a_database_with_data_upgrades_without_loss(empty_db):
    """Jobs stored before the settings contract carried the simulation's athlete as
    {overrides, strength_left, strength_right, c1_overrides}; the upgrade rewrites them into
    the record's shape, loses nothing, and the downgrade gives them back."""
    from backend.db.engine import session_scope
    from backend.db.models import Job, JobStatus, Team
    from worker.problems.contract import ErgometerPredictiveSettings

    old = {
        "sex": "female",
        "height_m": 1.7,
        "mass_kg": 64.0,
        "overrides": {"thigh": {"length": 0.42}},
        "strength_left": {"knee": 0.9},
        "strength_right": {},
        "c1_overrides": {"hip_ext": 300.0},
    }
    upgrade(empty_db, "0003")
    with session_scope(empty_db) as db:
        team = Team(name="T")
        db.add(team)
        db.flush()
        for settings in (
            {"duration": 2.0, "athlete": old},
            {"kind": "x", "base": {"athlete": old}},
        ):
            db.add(Job(team_id=team.id, kind="k", status=JobStatus.queued, settings=settings))
    upgrade(empty_db)
    with session_scope(empty_db) as db:
        single, sweep = (j.settings for j in db.query(Job).order_by(Job.id))
    new = {
        "sex": "female",
        "height_m": 1.7,
        "mass_kg": 64.0,
        "segments": {"thigh": {"length": 0.42}},
        "strength": {"left": {"knee": 0.9}, "right": {}, "c1": {"hip_ext": 300.0}},
    }
    assert single == {"duration": 2.0, "athlete": new} and sweep["base"]["athlete"] == new
    ErgometerPredictiveSettings.model_validate(single)  # the worker runs it
    downgrade(empty_db, "0003")
    with session_scope(empty_db) as db:
        single, sweep = (j.settings for j in db.query(Job).order_by(Job.id))
    assert single["athlete"] == old and sweep["base"]["athlete"] == old


# Rows of every table as revision 0001 stored them (plain SQL: the models of today do not
# describe that schema). Datetimes are written as each backend's DateTime(timezone) column
# keeps them; JSON as text.
AT = "2026-03-04 05:06:07.123456"
SEGMENTS = {"thigh": {"length": 0.44, "mass": 9.1}}
STRENGTH = {"left": {"knee": 0.93}, "right": {}, "c1": {"hip_ext": 310.0}}
JOB_SETTINGS = {"duration": 5.5, "solver": {"mesh": 100}}
COLUMNS = {"channels": ["torque_Nm"], "nominal_rate_hz": 200.0, "sync": {"method": "reference"}}
ROWS_0001: dict[str, list[dict]] = {
    "team": [{"id": 7, "name": "Track Team", "created_at": AT}],
    "user_account": [
        {
            "id": 11,
            "email": "coach@team.org",
            "name": "Coach",
            "role": "admin",
            "password_hash": "$argon2id$v=19$m=65536,t=3,p=4$c2FsdA$aGFzaA",
            "is_active": False,
            "created_at": AT,
            "team_id": 7,
        }
    ],
    "api_token": [
        {
            "id": 3,
            "user_id": 11,
            "kind": "api",
            "name": "notebook",
            "token_hash": "ab" * 32,
            "created_at": AT,
            "expires_at": None,
            "last_used_at": AT,
            "revoked": True,
            "team_id": 7,
        }
    ],
    "athlete": [
        {
            "id": 5,
            "name": "Sprinter",
            "sex": "female",
            "height_m": 1.71,
            "mass_kg": 66.5,
            "segments": SEGMENTS,
            "strength": STRENGTH,
            "notes": "DXA",
            "created_at": AT,
            "team_id": 7,
        }
    ],
    "training_session": [
        {"id": 9, "athlete_id": 5, "date": AT, "location": "Milton", "notes": "", "team_id": 7}
    ],
    "trial": [
        {
            "id": 13,
            "session_id": 9,
            "athlete_id": 5,
            "kind": "track_standing_start",
            "label": "start 3",
            "notes": "wet",
            "created_at": AT,
            "team_id": 7,
        }
    ],
    "job": [
        {
            "id": 21,
            "kind": "ergometer-predictive",
            "status": "running",
            "settings": JOB_SETTINGS,
            "athlete_id": 5,
            "trial_id": 13,
            "created_by": 11,
            "idempotency_key": "key-1",
            "progress": {"iteration": 12, "percent": 40.0},
            "error": None,
            "attempts": 2,
            "cancel_requested": True,
            "created_at": AT,
            "started_at": AT,
            "finished_at": None,
            "team_id": 7,
        }
    ],
    "recording": [
        {
            "id": 17,
            "trial_id": 13,
            "device_kind": "crank_pm",
            "original_filename": "torque.csv",
            "sha256": "cd" * 32,
            "size_bytes": 5_000_000_000,  # past 32 bits: BigInteger
            "storage_path": f"raw/7/{'cd' * 32}",
            "content_type": "text/csv",
            "validation": {"format": "startlab_csv", "warnings": ["w"]},
            "uploaded_by": 11,
            "uploaded_at": AT,
            "team_id": 7,
        }
    ],
    "job_event": [
        {
            "id": 31,
            "job_id": 21,
            "at": AT,
            "kind": "status",
            "data": {"status": "queued"},
            "team_id": 7,
        }
    ],
    "result": [
        {
            "id": 41,
            "job_id": 21,
            "kind": "ergometer-predictive",
            "summary": {"objective": -79.42, "converged": True},
            "storage_path": "results/7/21",
            "created_at": AT,
            "team_id": 7,
        }
    ],
    "stream": [
        {
            "id": 19,
            "recording_id": 17,
            "trial_id": 13,
            "name": "torque",
            "kind": "crank_torque",
            "rate_hz": 200.0,
            "n_samples": 3_000_000_000,
            "columns": COLUMNS,
            "storage_path": "streams/7/17/torque.parquet",
            "clock_offset_s": -0.125,
            "clock_drift": 2e-6,
            "sync_quality": 0.97,
            "sync_override": True,
            "team_id": 7,
        }
    ],
}
# columns added after 0001 and the value an existing row gets: a new column needs its entry
NEW_COLUMN_DEFAULTS = {
    ("job", "worker"): None,
    ("job", "heartbeat_at"): None,
    ("job", "parent_id"): None,
    ("athlete", "segment_sources"): {},
}


def _insert_0001_rows(url: str) -> None:
    sqlite = url.startswith("sqlite")
    with get_engine(url).begin() as conn:
        for table, rows in ROWS_0001.items():
            for row in rows:
                values = {
                    k: json.dumps(v)
                    if isinstance(v, dict)
                    else (v if sqlite or v != AT else f"{AT}+00:00")
                    for k, v in row.items()
                }
                cols = ", ".join(f'"{k}"' for k in values)
                marks = ", ".join(f":{k}" for k in values)
                conn.execute(sa.text(f'INSERT INTO "{table}" ({cols}) VALUES ({marks})'), values)


def _snapshot(url: str) -> dict[str, list[dict]]:
    """Every row of the tables of 0001 as the driver returns them."""
    with get_engine(url).connect() as conn:
        return {
            t: [dict(r._mapping) for r in conn.execute(sa.text(f'SELECT * FROM "{t}" ORDER BY id'))]
            for t in ROWS_0001
        }


def test_rows_of_every_table_survive_from_the_first_revision_to_head(empty_db):
    """A database of revision 0001 holding a row in every table (written with plain SQL at
    that schema) upgrades to head with every value as it was and the added columns at their
    defaults; the models of today read the rows back. (Rewritten job settings: the test
    above.)"""
    from datetime import UTC, datetime

    from backend.db.engine import session_scope
    from backend.db.models import (
        ApiToken,
        Athlete,
        Job,
        JobEvent,
        JobStatus,
        Recording,
        Result,
        Role,
        Stream,
        Team,
        TokenKind,
        TrainingSession,
        Trial,
        TrialKind,
        User,
    )

    upgrade(empty_db, "0001")
    _insert_0001_rows(empty_db)
    before = _snapshot(empty_db)
    upgrade(empty_db)
    assert current_revision(empty_db) == head_revision()
    after = _snapshot(empty_db)
    for table, rows in before.items():
        assert len(after[table]) == len(rows), table
        for old, new in zip(rows, after[table], strict=True):
            assert {k: new[k] for k in old} == old, table
            added = {(table, k): v for k, v in new.items() if k not in old}
            parsed = {k: json.loads(v) if isinstance(v, str) else v for k, v in added.items()}
            assert parsed == {k: NEW_COLUMN_DEFAULTS[k] for k in added}, table

    at = datetime(2026, 3, 4, 5, 6, 7, 123456, tzinfo=UTC)
    with session_scope(empty_db) as db:
        assert db.get(Team, 7).name == "Track Team" and db.get(Team, 7).created_at == at
        user = db.get(User, 11)
        assert (user.role, user.is_active, user.team_id) == (Role.admin, False, 7)
        token = db.get(ApiToken, 3)
        assert (token.kind, token.revoked, token.last_used_at) == (TokenKind.api, True, at)
        athlete = db.get(Athlete, 5)
        assert (athlete.segments, athlete.strength, athlete.mass_kg) == (SEGMENTS, STRENGTH, 66.5)
        assert db.get(TrainingSession, 9).date == at
        assert db.get(Trial, 13).kind is TrialKind.track_standing_start
        job = db.get(Job, 21)
        assert (job.status, job.settings, job.attempts) == (JobStatus.running, JOB_SETTINGS, 2)
        assert (job.worker, job.heartbeat_at, job.parent_id, job.started_at) == (
            None,
            None,
            None,
            at,
        )
        rec = db.get(Recording, 17)
        assert (rec.size_bytes, rec.validation["warnings"]) == (5_000_000_000, ["w"])
        stream = db.get(Stream, 19)
        assert (stream.columns, stream.n_samples, stream.sync_override) == (
            COLUMNS,
            3_000_000_000,
            True,
        )
        assert db.get(JobEvent, 31).data == {"status": "queued"}
        assert db.get(Result, 41).summary == {"objective": -79.42, "converged": True}
