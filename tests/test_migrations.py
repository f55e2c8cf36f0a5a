"""Alembic: upgrade/downgrade on both backends, models == migrations, outdated-schema guard."""

from __future__ import annotations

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
