"""A job's event log as server-sent events: replayed after Last-Event-ID, then followed until
the terminal status event (the event is committed with the status, so it is always sent)."""

from __future__ import annotations

import asyncio
import json
import time
from collections.abc import AsyncIterator

from fastapi import Request
from fastapi.concurrency import run_in_threadpool
from sqlalchemy import select

from backend.db.engine import session_scope
from backend.db.models import Job, JobEvent
from backend.jobs.schemas import JobEventOut

SSE_POLL_S = 0.25
SSE_KEEPALIVE_S = 15.0


async def job_event_stream(
    url: str, team_id: int, job_id: int, after: int, request: Request
) -> AsyncIterator[str]:
    last_sent = time.monotonic()
    while True:
        events, done = await run_in_threadpool(_events_after, url, team_id, job_id, after)
        for ev in events:
            after = ev["id"]
            yield f"id: {ev['id']}\nevent: {ev['kind']}\ndata: {json.dumps(ev)}\n\n"
            last_sent = time.monotonic()
        if done:
            return
        if await request.is_disconnected():
            return
        if time.monotonic() - last_sent > SSE_KEEPALIVE_S:
            yield ": keep-alive\n\n"
            last_sent = time.monotonic()
        await asyncio.sleep(SSE_POLL_S)


def _events_after(url: str, team_id: int, job_id: int, after: int) -> tuple[list[dict], bool]:
    """New events, and whether the job had finished *before* they were read (the terminal
    status event is committed with the status, so it is then among them)."""
    with session_scope(url) as s:
        job = s.get(Job, job_id)
        terminal = job is None or job.status.terminal
        rows = s.scalars(
            select(JobEvent)
            .where(JobEvent.team_id == team_id, JobEvent.job_id == job_id, JobEvent.id > after)
            .order_by(JobEvent.id)
        )
        events = [JobEventOut.model_validate(r).model_dump(mode="json") for r in rows]
    return events, terminal
