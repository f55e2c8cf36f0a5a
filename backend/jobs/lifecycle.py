"""The one place a job's status changes: a small state machine used by the API, sweeps and
the worker alike.

    queued ──claim──▶ running ──finish──▶ succeeded | failed | cancelled
       │                 ▲  │
       └──cancel/fail──▶ cancelled | failed      running ──claim (takeover)──▶ running

Every change is a compare-and-swap UPDATE on the row (WHERE status IN the allowed sources,
plus the caller's own conditions such as the lease holder), so two processes can never both
make one transition, and each change writes its `status` event. A transition the table does
not allow raises `IllegalTransition`: a bug, never a race.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import ColumnElement, update
from sqlalchemy.orm import Session
from sqlalchemy.orm.attributes import set_committed_value

from backend.db.models import Job, JobEvent, JobStatus

Q, R = JobStatus.queued, JobStatus.running
S, F, C = JobStatus.succeeded, JobStatus.failed, JobStatus.cancelled

# target -> the statuses it may be reached from
SOURCES: dict[JobStatus, frozenset[JobStatus]] = {
    R: frozenset({Q, R}),  # a claim; running -> running is the takeover of an orphaned job
    S: frozenset({R}),
    F: frozenset({Q, R}),  # queued -> failed: the broker refused the message
    C: frozenset({Q, R}),
}


class IllegalTransition(RuntimeError):
    """A status change the state machine does not allow."""


def allowed(source: JobStatus, target: JobStatus) -> bool:
    return source in SOURCES.get(target, frozenset())


def add_event(db: Session, job: Job, kind: str, data: dict[str, Any]) -> None:
    db.add(JobEvent(team_id=job.team_id, job_id=job.id, kind=kind, data=data))


def create(db: Session, **columns: Any) -> Job:
    """A new job row (columns of `Job`: team_id, kind, settings, created_by, athlete_id, ...),
    queued, with its first status event; flushed, so it has an id."""
    job = Job(**columns, status=Q)
    db.add(job)
    db.flush()
    add_event(db, job, "status", {"status": Q.value})
    return job


def transition(
    db: Session,
    job: Job,
    target: JobStatus,
    *,
    error: str | None = None,
    where: tuple[ColumnElement[bool], ...] = (),
    values: dict[str, Any] | None = None,
    event: dict[str, Any] | None = None,
) -> bool:
    """Move `job` to `target` if its row still is in an allowed source status and matches
    `where`; True if this call made the change. `values` are further columns to set (the
    lease); terminal targets set finished_at and error. The in-memory `job` follows."""
    if not allowed(job.status, target):
        raise IllegalTransition(f"job {job.id}: {job.status.value} -> {target.value}")
    now = datetime.now(UTC)
    cols: dict[str, Any] = {"status": target, **(values or {})}
    if target.terminal:
        cols.update(finished_at=now, error=error)
    won = (
        db.execute(
            update(Job)
            .where(Job.id == job.id, Job.status.in_(SOURCES[target]), *where)
            .values(**cols)
            .execution_options(synchronize_session=False)
        ).rowcount
        == 1
    )
    if won:
        for name, value in cols.items():  # the object shows what the UPDATE wrote, with
            set_committed_value(job, name, value)  # no pending change to flush over others
        data: dict[str, Any] = {"status": target.value, **(event or {})}
        if error:
            data["error"] = error
        add_event(db, job, "status", data)
    return won
