"""Job leases: exactly one live worker runs a job; an orphaned job is taken over.

A worker *claims* a job with a compare-and-swap UPDATE (the `attempts` counter is the row
version), so two deliveries of one message can never both run it. The holder refreshes
`heartbeat_at`; a lease is dead when the heartbeat is older than JOB_STALE_AFTER_S, or at
once when the holder was a process on this host that no longer exists (a killed pool
process). The reaper re-sends orphaned running jobs so a killed worker loses nothing.
"""

from __future__ import annotations

import os
import socket
from dataclasses import dataclass
from datetime import UTC, datetime, timedelta
from enum import Enum

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from backend.db.models import Job, JobStatus
from backend.jobs import lifecycle
from backend.jobs.lifecycle import add_event

REQUEUED = "requeued"  # lease holder written by the reaper: claimable by anyone


def identity() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _local_holder_dead(holder: str | None) -> bool:
    host, _, pid = (holder or "").rpartition(":")
    if host != socket.gethostname() or not pid.isdigit():
        return False
    try:
        os.kill(int(pid), 0)
    except ProcessLookupError:
        return True
    except PermissionError:
        return False
    return False


def lease_alive(job: Job, stale_after_s: float, now: datetime | None = None) -> bool:
    if job.status is not JobStatus.running or job.worker in (None, REQUEUED):
        return False
    if _local_holder_dead(job.worker):
        return False
    now = now or datetime.now(UTC)
    beat = job.heartbeat_at or job.started_at
    return beat is not None and now - beat < timedelta(seconds=stale_after_s)


class Claim(Enum):
    claimed = "claimed"
    busy = "busy"  # a live worker holds the lease: try again later
    done = "done"  # terminal, cancelled, or gone: drop the message


@dataclass
class ClaimResult:
    outcome: Claim
    kind: str = ""
    settings: dict | None = None
    team_id: int = 0
    attempt: int = 0


def claim(db: Session, job_id: int, me: str, stale_after_s: float) -> ClaimResult:
    job = db.get(Job, job_id)
    if job is None or job.status.terminal:
        return ClaimResult(Claim.done)
    if job.cancel_requested:
        lifecycle.transition(db, job, JobStatus.cancelled)
        return ClaimResult(Claim.done)
    if lease_alive(job, stale_after_s):
        return ClaimResult(Claim.busy)
    now = datetime.now(UTC)
    seen_attempts, seen_status = job.attempts, job.status
    attempt = seen_attempts + 1
    won = lifecycle.transition(
        db,
        job,
        JobStatus.running,
        where=(Job.attempts == seen_attempts, Job.status == seen_status),
        values={"worker": me, "heartbeat_at": now, "started_at": now, "attempts": attempt},
        event={"attempt": attempt, "worker": me},
    )
    if not won:  # someone else claimed it between our read and write
        return ClaimResult(Claim.busy)
    return ClaimResult(Claim.claimed, job.kind, dict(job.settings), job.team_id, attempt)


def heartbeat(db: Session, job_id: int, me: str) -> tuple[bool, bool]:
    """Refresh the lease; returns (still_held, cancel_requested)."""
    res = db.execute(
        update(Job)
        .where(Job.id == job_id, Job.worker == me, Job.status == JobStatus.running)
        .values(heartbeat_at=datetime.now(UTC))
        .execution_options(synchronize_session=False)
    )
    cancel = db.scalar(select(Job.cancel_requested).where(Job.id == job_id))
    return res.rowcount == 1, bool(cancel)


def holds(db: Session, job_id: int, me: str) -> Job | None:
    job = db.get(Job, job_id)
    if job is None or job.status is not JobStatus.running or job.worker != me:
        return None
    return job


def orphaned_jobs(db: Session, stale_after_s: float) -> list[Job]:
    running = db.scalars(select(Job).where(Job.status == JobStatus.running))
    return [j for j in running if not lease_alive(j, stale_after_s)]


def mark_requeued(db: Session, job: Job) -> bool:
    """Hand an orphaned job back to the queue (CAS on its lease); True if this call did it."""
    res = db.execute(
        update(Job)
        .where(Job.id == job.id, Job.attempts == job.attempts, Job.worker == job.worker)
        .values(worker=REQUEUED, heartbeat_at=datetime.now(UTC))
        .execution_options(synchronize_session=False)
    )
    if res.rowcount == 1:
        add_event(db, job, "lease", {"requeued": True, "previous_worker": job.worker})
        return True
    return False
