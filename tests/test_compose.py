"""docker-compose.yml and the Dockerfile stay consistent with the settings and the CLI.

No Docker engine runs here, so this checks the file's structure, not a live deployment.
"""

from __future__ import annotations

import re
from urllib.parse import urlparse

import pytest
import yaml
from typer.main import get_command

from backend.cli import app as cli_app
from backend.settings import Settings
from tests.conftest import REPO

COMPOSE = yaml.safe_load((REPO / "docker-compose.yml").read_text())
SERVICES = COMPOSE["services"]
SETTINGS_VARS = {f.alias for f in Settings.model_fields.values() if f.alias}


def _env(service: str) -> dict[str, str]:
    return {k: str(v) for k, v in (SERVICES[service].get("environment") or {}).items()}


def test_services_and_volumes():
    assert {"api", "worker", "redis", "postgres", "migrate"} <= set(SERVICES)
    for name in ("api", "worker", "redis", "postgres"):
        assert "healthcheck" in SERVICES[name], f"{name} has no healthcheck"
    assert {"pgdata", "redisdata", "files"} <= set(COMPOSE["volumes"])
    assert any(v.startswith("pgdata:") for v in SERVICES["postgres"]["volumes"])
    # API and workers share the upload/result files.
    assert any(v.startswith("files:/data") for v in SERVICES["api"]["volumes"])
    assert any(v.startswith("files:/data") for v in SERVICES["worker"]["volumes"])


@pytest.mark.parametrize("service", ["api", "worker", "migrate"])
def test_app_env_vars_are_settings_startlab_reads(service):
    env = _env(service)
    assert set(env) <= SETTINGS_VARS, f"unknown variables {set(env) - SETTINGS_VARS}"
    assert {"DATABASE_URL", "REDIS_URL", "DATA_DIR", "SECRET_KEY"} <= set(env)
    db = urlparse(env["DATABASE_URL"])
    assert db.scheme == "postgresql+psycopg" and db.hostname == "postgres"
    assert db.path.lstrip("/") == _env("postgres")["POSTGRES_DB"]
    assert db.username == _env("postgres")["POSTGRES_USER"]
    assert urlparse(env["REDIS_URL"]).hostname == "redis"
    # Compose must refuse to start without a real secret (production mode refuses the dev key).
    assert env["SECRET_KEY"].startswith("${SECRET_KEY:?")


def test_service_commands_exist_in_the_cli():
    cli = get_command(cli_app)
    for service in ("api", "worker", "migrate"):
        argv = SERVICES[service]["command"]
        assert argv[0] == "startlab"
        group, rest = cli, argv[1:]
        while rest and hasattr(group, "commands") and rest[0] in group.commands:
            group, rest = group.commands[rest[0]], rest[1:]
        assert group is not cli and not hasattr(group, "commands"), f"{argv} is not a command"


def test_dockerfile_installs_the_package_and_ships_what_the_code_loads():
    text = (REPO / "Dockerfile").read_text()
    assert re.search(r"^FROM python:3\.11", text, re.M)
    for path in ("backend", "worker", "migrations", "frontend", "alembic.ini", "pyproject.toml"):
        assert re.search(rf"^COPY .*\b{re.escape(path)}\b", text, re.M), path
    assert "pip install" in text
    # the solver's compiled interval functions need a C compiler in the worker image
    assert re.search(r"apt-get install [^\n]*\bgcc\b[^\n]*\blibc6-dev\b", text)
    assert 'CMD ["startlab", "serve"' in text
