"""Jobs: submit (row first, then the Celery message by task name), list, get, events."""

from __future__ import annotations

import asyncio
import json
import logging
import time
from collections.abc import AsyncIterator
from typing import Annotated

from fastapi import APIRouter, Header, Query, Request, Response, status
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import StreamingResponse
from pydantic import ValidationError
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError

from backend.api.deps import DB, AppSettings, CurrentUser, get_owned, paginate, scoped
from backend.api.problems import ApiProblem
from backend.api.schemas import JobEventOut, JobIn, JobOut, Page
from backend.db.engine import session_scope
from backend.db.models import Athlete, Job, JobEvent, JobStatus, Result, Trial
from backend.jobs.athlete import athlete_settings
from backend.jobs.kinds import JOB_KINDS, SIMULATION_KINDS, clean_settings
from backend.jobs.service import add_event, create_job, find_by_idempotency_key, set_status
from backend.jobs.sweep import SWEEP, SweepSettings, complete_sweep_if_done, create_sweep, expand
from backend.taskqueue import send_group, send_job

log = logging.getLogger(__name__)
router = APIRouter(prefix="/api/jobs", tags=["jobs"])


def _out(db: DB, job: Job) -> JobOut:
    out = JobOut.model_validate(job)
    result = db.scalar(select(Result).where(Result.job_id == job.id))
    if result is not None:
        out.result = result.summary
    return out


@router.post("", response_model=JobOut, status_code=status.HTTP_202_ACCEPTED)
def submit_job(
    body: JobIn,
    request: Request,
    response: Response,
    user: CurrentUser,
    db: DB,
    settings: AppSettings,
) -> JobOut:
    if body.kind == SWEEP:
        return _submit_sweep(body, request, response, user, db, settings)
    schema = JOB_KINDS.get(body.kind)
    if schema is None:
        raise ApiProblem(
            422,
            "Unknown job kind",
            f"kind {body.kind!r} is not one of {sorted([*JOB_KINDS, SWEEP])}",
        )
    try:
        job_settings = clean_settings(body.kind, body.settings)
    except ValidationError as exc:
        errs = [{"loc": ["settings", *e["loc"]], "msg": e["msg"]} for e in exc.errors()]
        first = errs[0]
        where = ".".join(str(p) for p in first["loc"])
        raise ApiProblem(
            422, "Invalid job settings", f"{where}: {first['msg']}", errors=errs
        ) from exc
    if body.athlete_id is not None:
        athlete = get_owned(db, Athlete, body.athlete_id, user)
        if body.kind in SIMULATION_KINDS:
            if "athlete" in job_settings:
                raise ApiProblem(
                    422, "Invalid job settings", "give athlete_id or settings.athlete, not both"
                )
            job_settings["athlete"] = athlete_settings(athlete)
    if body.trial_id is not None:
        trial = get_owned(db, Trial, body.trial_id, user)
        if body.kind == "ergometer-tracking" and "trial" not in job_settings:
            _add_tracking_trial(db, trial, settings, job_settings)
    if body.idempotency_key:
        existing = find_by_idempotency_key(db, user.team_id, body.idempotency_key)
        if existing is not None:
            response.status_code = status.HTTP_200_OK
            return _out(db, existing)
    job = create_job(
        db,
        team_id=user.team_id,
        user_id=user.id,
        kind=body.kind,
        settings=job_settings,
        athlete_id=body.athlete_id,
        trial_id=body.trial_id,
        idempotency_key=body.idempotency_key,
    )
    try:
        db.commit()  # the row exists before any worker can see the message
    except IntegrityError:  # a concurrent submit with the same idempotency key won
        db.rollback()
        existing = find_by_idempotency_key(db, user.team_id, body.idempotency_key or "")
        if existing is None:
            raise
        response.status_code = status.HTTP_200_OK
        return _out(db, existing)
    try:
        send_job(request.app.state.celery, job.id, settings.queue)
    except Exception as exc:  # broker down: the job must not sit 'queued' forever
        log.exception("could not send job %s to the broker", job.id)
        with session_scope(settings.effective_database_url) as s:
            row = s.get(Job, job.id)
            if row is not None:
                set_status(s, row, JobStatus.failed, f"broker unavailable: {exc}")
        raise ApiProblem(
            503, "Job queue unavailable", f"the broker did not accept job {job.id}"
        ) from exc
    return _out(db, job)


def _add_tracking_trial(db: DB, trial: Trial, settings: AppSettings, job_settings: dict) -> None:
    """The measured trial a tracking job fits, from the trial's synchronised streams, and
    the convention of its hip angle (unless the submitter chose one)."""
    from backend.trial_signals import TRACKING_HIP_REFERENCE, measured_signals, tracking_data
    from backend.trial_sync import SyncError

    try:
        measured = measured_signals(db, trial, settings.files_dir)
        job_settings["trial"] = tracking_data(measured, job_settings.get("duration"))
    except SyncError as exc:
        raise ApiProblem(409, "Trial not ready for tracking", str(exc)) from None
    job_settings.setdefault("hip_reference", TRACKING_HIP_REFERENCE)


def _invalid(exc: ValidationError, prefix: list) -> ApiProblem:
    errs = [{"loc": [*prefix, *e["loc"]], "msg": e["msg"]} for e in exc.errors()]
    where = ".".join(str(p) for p in errs[0]["loc"])
    return ApiProblem(422, "Invalid job settings", f"{where}: {errs[0]['msg']}", errors=errs)


def _submit_sweep(body: JobIn, request: Request, response: Response, user, db, settings) -> JobOut:  # noqa: ANN001
    try:
        sweep = SweepSettings.model_validate(body.settings)
    except ValidationError as exc:
        raise _invalid(exc, ["settings"]) from exc
    try:
        children = expand(sweep)
    except ValidationError as exc:
        raise _invalid(exc, ["settings", "base"]) from exc
    except ValueError as exc:
        raise ApiProblem(422, "Invalid job settings", f"settings.grid: {exc}") from exc
    if body.athlete_id is not None:
        athlete = get_owned(db, Athlete, body.athlete_id, user)
        if sweep.kind in SIMULATION_KINDS:
            for _, child in children:
                child["athlete"] = athlete_settings(athlete)
    if body.trial_id is not None:
        get_owned(db, Trial, body.trial_id, user)
    if body.idempotency_key:
        existing = find_by_idempotency_key(db, user.team_id, body.idempotency_key)
        if existing is not None:
            response.status_code = status.HTTP_200_OK
            return _out(db, existing)
    parent, jobs = create_sweep(
        db,
        team_id=user.team_id,
        user_id=user.id,
        sweep=sweep,
        children=children,
        athlete_id=body.athlete_id,
        trial_id=body.trial_id,
        idempotency_key=body.idempotency_key,
    )
    db.commit()
    try:
        send_group(request.app.state.celery, [j.id for j in jobs], settings.queue)
    except Exception as exc:
        log.exception("could not send sweep %s to the broker", parent.id)
        with session_scope(settings.effective_database_url) as s:
            for row in s.scalars(
                select(Job).where((Job.id == parent.id) | (Job.parent_id == parent.id))
            ):
                set_status(s, row, JobStatus.failed, f"broker unavailable: {exc}")
        raise ApiProblem(
            503, "Job queue unavailable", f"the broker did not accept sweep {parent.id}"
        ) from exc
    return _out(db, parent)


@router.get("/{job_id}/children", response_model=list[JobOut])
def sweep_children(job_id: int, user: CurrentUser, db: DB) -> list[JobOut]:
    """The grid points of a sweep, one job each."""
    get_owned(db, Job, job_id, user)
    q = scoped(Job, user).where(Job.parent_id == job_id).order_by(Job.id)
    return [_out(db, j) for j in db.scalars(q)]


@router.get("", response_model=Page[JobOut])
def list_jobs(
    user: CurrentUser,
    db: DB,
    limit: Annotated[int, Query(ge=1, le=200)] = 50,
    offset: Annotated[int, Query(ge=0)] = 0,
    status_: Annotated[JobStatus | None, Query(alias="status")] = None,
    kind: str | None = None,
) -> dict:
    q = scoped(Job, user)
    if status_ is not None:
        q = q.where(Job.status == status_)
    if kind:
        q = q.where(Job.kind == kind)
    page = paginate(db, q, Job.id.desc(), limit, offset)
    page["items"] = [_out(db, j) for j in page["items"]]
    return page


@router.get("/{job_id}", response_model=JobOut)
def get_job(job_id: int, user: CurrentUser, db: DB) -> JobOut:
    return _out(db, get_owned(db, Job, job_id, user))


@router.post("/{job_id}/cancel", response_model=JobOut)
def cancel_job(job_id: int, user: CurrentUser, db: DB) -> JobOut:
    """Queued: cancelled at once. Running: the worker stops the solve at its next progress
    report (IPOPT iteration) or heartbeat and marks the job `cancelled`."""
    job = get_owned(db, Job, job_id, user)
    if job.status.terminal:
        raise ApiProblem(409, "Job already finished", f"job {job_id} is {job.status.value}")
    targets = [job]
    if job.kind == SWEEP:  # a sweep cancels every grid point still to finish
        targets += [
            c
            for c in db.scalars(select(Job).where(Job.parent_id == job.id))
            if not c.status.terminal
        ]
    for row in targets:
        row.cancel_requested = True
        if row.kind == SWEEP:
            continue
        if row.status is JobStatus.queued:
            set_status(db, row, JobStatus.cancelled, "cancelled by request")
        else:
            add_event(db, row, "cancel", {"requested_by": user.id})
    db.flush()
    parent_id = job.id if job.kind == SWEEP else job.parent_id
    if parent_id is not None:
        complete_sweep_if_done(db, parent_id)
    db.flush()
    return _out(db, job)


@router.get(
    "/{job_id}/stream",
    response_class=StreamingResponse,
    responses={
        200: {
            "content": {"text/event-stream": {}},
            "description": "server-sent events: status and progress of the job",
        }
    },
)
def stream_job(
    job_id: int,
    request: Request,
    user: CurrentUser,
    db: DB,
    settings: AppSettings,
    last_event_id: Annotated[int, Header(alias="Last-Event-ID", ge=0)] = 0,
) -> StreamingResponse:
    """Server-sent events (`status`, `progress`, …) from the job's log, replayed after
    `Last-Event-ID`; the stream ends after the terminal status event."""
    get_owned(db, Job, job_id, user)
    url, team_id = settings.effective_database_url, user.team_id
    db.commit()  # end this request's transaction now: the stream may stay open for hours
    return StreamingResponse(
        job_event_stream(url, team_id, job_id, last_event_id, request),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )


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


@router.get("/{job_id}/events", response_model=list[JobEventOut])
def job_events(
    job_id: int, user: CurrentUser, db: DB, after: Annotated[int, Query(ge=0)] = 0
) -> list[JobEvent]:
    get_owned(db, Job, job_id, user)
    q = scoped(JobEvent, user).where(JobEvent.job_id == job_id, JobEvent.id > after)
    return list(db.scalars(q.order_by(JobEvent.id)))
