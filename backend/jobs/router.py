"""Jobs: submit (row first, then the Celery message by task name), list, get, events."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Body, Header, Query, Request, Response, status
from fastapi.responses import StreamingResponse
from sqlalchemy import select

from backend.db.models import Job, JobEvent, JobStatus, Result
from backend.http.deps import DB, AppSettings, CurrentUser, get_owned, scoped
from backend.http.pagination import Page, PageParams, paginate
from backend.jobs import service
from backend.jobs.events import job_event_stream
from backend.jobs.schemas import EXAMPLES, JobEventOut, JobIn, JobOut

router = APIRouter(prefix="/api/jobs", tags=["jobs"])


def _out(db: DB, job: Job) -> JobOut:
    out = JobOut.model_validate(job)
    out.warnings = service.job_warnings(db, job)
    result = db.scalar(select(Result).where(Result.job_id == job.id))
    if result is not None:
        out.result = result.summary
    return out


@router.post("", response_model=JobOut, status_code=status.HTTP_202_ACCEPTED)
def submit_job(
    body: Annotated[JobIn, Body(openapi_examples={e["kind"]: {"value": e} for e in EXAMPLES})],
    request: Request,
    response: Response,
    user: CurrentUser,
    db: DB,
    settings: AppSettings,
) -> JobOut:
    prepared = service.prepare(db, user, body, settings)
    if body.idempotency_key:
        existing = service.find_by_idempotency_key(db, user.team_id, body.idempotency_key)
        if existing is not None:
            response.status_code = status.HTTP_200_OK
            return _out(db, existing)
    service.check_quota(db, user, settings)
    job, runnable = service.create_rows(db, user, prepared)
    winner = service.commit_once(db, user.team_id, body.idempotency_key)
    if winner is not None:
        response.status_code = status.HTTP_200_OK
        return _out(db, winner)
    service.dispatch(request.app.state.celery, settings, job, runnable)
    return _out(db, job)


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
    page: PageParams,
    status_: Annotated[JobStatus | None, Query(alias="status")] = None,
    kind: str | None = None,
) -> dict:
    q = scoped(Job, user)
    if status_ is not None:
        q = q.where(Job.status == status_)
    if kind:
        q = q.where(Job.kind == kind)
    found = paginate(db, q, Job.id.desc(), page)
    found["items"] = [_out(db, j) for j in found["items"]]
    return found


@router.get("/{job_id}", response_model=JobOut)
def get_job(job_id: int, user: CurrentUser, db: DB) -> JobOut:
    return _out(db, get_owned(db, Job, job_id, user))


@router.post("/{job_id}/cancel", response_model=JobOut)
def cancel_job(job_id: int, user: CurrentUser, db: DB) -> JobOut:
    """Queued: cancelled at once. Running: the worker stops the solve at its next progress
    report (IPOPT iteration) or heartbeat and marks the job `cancelled`."""
    job = get_owned(db, Job, job_id, user)
    service.cancel(db, job, user)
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


@router.get("/{job_id}/events", response_model=list[JobEventOut])
def job_events(
    job_id: int, user: CurrentUser, db: DB, after: Annotated[int, Query(ge=0)] = 0
) -> list[JobEvent]:
    get_owned(db, Job, job_id, user)
    q = scoped(JobEvent, user).where(JobEvent.job_id == job_id, JobEvent.id > after)
    return list(db.scalars(q.order_by(JobEvent.id)))
