"""GET /api/health: database, broker and worker status (public, no auth)."""

from __future__ import annotations

from typing import Any

import redis
from fastapi import APIRouter, Request, Response
from sqlalchemy import text

from backend.db.engine import get_engine
from backend.db.migrate import current_revision, head_revision
from backend.settings import Settings, redis_client_url

router = APIRouter(prefix="/api", tags=["health"])


def worker_name_prefix(settings: Settings) -> str:
    """Workers are named after their queue so health counts only this deployment's."""
    return f"startlab-{settings.queue}@"


def check_database(settings: Settings) -> dict[str, Any]:
    url = settings.effective_database_url
    try:
        with get_engine(url).connect() as conn:
            conn.execute(text("SELECT 1"))
        current, head = current_revision(url), head_revision()
    except Exception as exc:
        return {"ok": False, "detail": f"{type(exc).__name__}: {exc}"}
    ok = current == head
    return {
        "ok": ok,
        "backend": url.split(":", 1)[0],
        "revision": current,
        "head": head,
        "detail": "" if ok else "schema outdated: run `startlab db upgrade`",
    }


def check_broker(settings: Settings) -> dict[str, Any]:
    try:
        client = redis.Redis.from_url(
            redis_client_url(settings.effective_redis_url), socket_timeout=2
        )
        client.ping()
        client.close()
    except Exception as exc:
        return {"ok": False, "detail": f"{type(exc).__name__}: {exc}"}
    return {"ok": True, "embedded": settings.uses_embedded_redis}


def check_workers(request: Request, settings: Settings) -> dict[str, Any]:
    try:
        replies = request.app.state.celery.control.ping(timeout=1.0) or []
    except Exception as exc:
        return {"ok": False, "workers": [], "detail": f"{type(exc).__name__}: {exc}"}
    prefix = worker_name_prefix(settings)
    names = sorted(name for reply in replies for name in reply if name.startswith(prefix))
    return {"ok": bool(names), "workers": names, "detail": "" if names else "no worker answered"}


@router.get("/health")
def health(request: Request, response: Response) -> dict[str, Any]:
    settings: Settings = request.app.state.settings
    database = check_database(settings)
    broker = check_broker(settings)
    worker = (
        check_workers(request, settings)
        if broker["ok"]
        else {"ok": False, "workers": [], "detail": "broker unreachable"}
    )
    ok = database["ok"] and broker["ok"] and worker["ok"]
    if not ok:
        response.status_code = 503
    return {
        "status": "ok" if ok else "degraded",
        "mode": settings.mode,
        "database": database,
        "broker": broker,
        "worker": worker,
    }
