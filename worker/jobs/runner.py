"""Run one job: claim its lease, run the handler with progress + heartbeat, write once.

The job row is the truth. A result is written at most once per job id (unique constraint,
and only by the lease holder). Cancel requests are noticed at the next progress report or
heartbeat, whichever comes first.
"""

from __future__ import annotations

import base64
import json
import logging
import os
import signal
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime, timedelta
from functools import partial
from typing import Any, TypeVar

from sqlalchemy import select
from sqlalchemy.exc import OperationalError

from backend.db.engine import session_scope
from backend.db.models import Job, JobStatus, Result
from backend.jobs import lifecycle
from backend.jobs.lifecycle import add_event
from backend.settings import Settings
from backend.storage import result_dir, solution_store_dir
from worker.jobs.handlers import HANDLERS, Cancelled
from worker.jobs.isolate import SolveFailed, WorkerStopping, run_isolated
from worker.jobs.lease import Claim, ClaimResult, claim, heartbeat, holds, identity
from worker.problems.contract import SIMULATIONS, SWEEP

log = logging.getLogger(__name__)
T = TypeVar("T")
PROGRESS_MIN_INTERVAL_S = 0.5  # IPOPT reports every iteration; the database needs far fewer
KEPT_STAGES = ("building", "preliminary", "done")  # progress events never thinned out
# How long a finished solve waits for an unreachable database (a PostgreSQL restart or
# failover) before giving its outcome up; its message is then retried (worker/celery_app.py).
DB_OUTAGE_S = 120.0
# Set when this process is told to stop (SIGTERM/SIGINT). `startlab up` stops the worker's
# whole process group, so a solve's gcc dies with it and the solve fails: that failure is
# the shutdown's, not the job's. The job is left running; its lease goes stale and the next
# worker's reaper sends it again (as after a crash).
STOPPING = threading.Event()


def watch_stop_signals() -> None:
    """Note SIGTERM/SIGINT in STOPPING, then do what the process did with them before."""
    for signum in (signal.SIGTERM, signal.SIGINT):
        previous = signal.getsignal(signum)

        def on_signal(num, frame, previous=previous) -> None:  # noqa: ANN001
            STOPPING.set()
            if callable(previous):
                previous(num, frame)
            elif previous == signal.SIG_DFL:
                signal.signal(num, signal.SIG_DFL)
                os.kill(os.getpid(), num)

        signal.signal(signum, on_signal)


class LeaseLost(RuntimeError):
    """Another worker took this job over (our heartbeat went stale): stop, write nothing."""


class Busy(RuntimeError):
    """A live worker holds the job's lease; the message should be retried later."""


class _Lease:
    """Heartbeat thread + flags the progress callback turns into exceptions."""

    def __init__(self, url: str, job_id: int, me: str, every_s: float) -> None:
        self.url, self.job_id, self.me, self.every_s = url, job_id, me, every_s
        self.cancel = threading.Event()
        self.lost = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name=f"job-{job_id}-lease", daemon=True)

    def __enter__(self) -> _Lease:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(timeout=5)

    def beat(self) -> None:
        with session_scope(self.url) as db:
            held, cancel = heartbeat(db, self.job_id, self.me)
        if not held:
            self.lost.set()
        if cancel:
            self.cancel.set()

    def _run(self) -> None:
        while not self._stop.wait(self.every_s):
            try:
                self.beat()
            except Exception:  # a database hiccup must not kill the solve
                log.exception("heartbeat of job %s failed", self.job_id)

    def check(self) -> None:
        if self.lost.is_set():
            raise LeaseLost(f"job {self.job_id} was taken over by another worker")
        if self.cancel.is_set():
            raise Cancelled("cancelled by request")


def until_written(write: Callable[[], T], what: str, patience_s: float = DB_OUTAGE_S) -> T:
    """`write()` again while the database is unreachable (OperationalError), at most
    `patience_s`: a database restart must not turn a finished solve into a lost one."""
    deadline, pause = time.monotonic() + patience_s, 0.2
    while True:
        try:
            return write()
        except OperationalError as exc:
            if time.monotonic() > deadline:
                raise
            log.warning("%s: database unreachable (%s); trying again", what, exc.orig or exc)
            time.sleep(pause)
            pause = min(2.0, pause * 2)


def _progress_writer(url: str, job_id: int, lease: _Lease) -> Callable[[dict[str, Any]], None]:
    last = [0.0]
    pending: list[dict[str, Any]] = []  # kept-stage events the database did not take yet

    def write(events: list[dict[str, Any]]) -> None:
        with session_scope(url) as db:
            row = holds(db, job_id, lease.me)
            if row is None:
                lease.lost.set()
                return
            row.progress = events[-1]
            for data in events:
                add_event(db, row, "progress", data)

    def progress(data: dict[str, Any]) -> None:
        lease.check()
        now = time.monotonic()
        # a stage change is never thinned out (the preliminary answer's event above all)
        keep = data.get("percent") == 100 or data.get("stage") in KEPT_STAGES
        if now - last[0] < PROGRESS_MIN_INTERVAL_S and not keep and last[0] > 0:
            return
        last[0] = now
        try:
            write([*pending, data])
            lease.beat()
        except OperationalError:
            # progress is news, not state: the solve goes on while the database restarts;
            # a kept stage's event is written with the next report that gets through
            log.warning("job %s: progress not recorded, the database is unreachable", job_id)
            if keep:
                pending.append(data)
            return
        pending.clear()
        lease.check()

    return progress


def run_job(job_id: int, settings: Settings) -> None:
    """Raises Busy when another live worker holds the job (the task retries later)."""
    url = settings.effective_database_url
    me = identity()
    with session_scope(url) as db:
        c = claim(db, job_id, me, settings.job_stale_after_s)
    if c.outcome is Claim.done:
        log.info("job %s needs no run (finished, cancelled or deleted)", job_id)
        _complete_parent(url, job_id)
        return
    if c.outcome is Claim.busy:
        raise Busy(f"job {job_id} is held by a live worker")

    handler = HANDLERS.get(c.kind)
    if handler is not None and c.kind in SIMULATIONS:
        handler = partial(handler, store_dir=solution_store_dir(settings.files_dir, c.team_id))
    out_dir = result_dir(settings.files_dir, c.team_id, job_id)
    with _Lease(url, job_id, me, settings.job_heartbeat_s) as lease:
        progress = _progress_writer(url, job_id, lease)

        def should_stop() -> BaseException | None:
            if STOPPING.is_set():
                return WorkerStopping("the worker is stopping")
            try:
                lease.check()
            except (Cancelled, LeaseLost) as exc:
                return exc
            return None

        try:
            if handler is None:
                raise RuntimeError(f"this worker has no handler for job kind {c.kind!r}")
            summary = run_isolated(
                handler,
                c.settings or {},
                out_dir,
                progress,
                should_stop,
                settings.job_memory_limit_bytes,
            )
        except WorkerStopping:
            log.warning("job %s interrupted by the worker's shutdown: left for the next", job_id)
            return
        except LeaseLost:
            log.warning("job %s: lease lost to another worker; discarding this run", job_id)
            return
        except Cancelled as exc:
            _finish(url, job_id, me, JobStatus.cancelled, str(exc) or "cancelled")
            _complete_parent(url, job_id)
            return
        except Exception as exc:
            if STOPPING.is_set():
                log.warning(
                    "job %s interrupted by the worker's shutdown (%s): left for the next worker",
                    job_id,
                    type(exc).__name__,
                )
                return
            log.info("job %s failed: %s", job_id, exc, exc_info=log.isEnabledFor(10))
            error = str(exc) if isinstance(exc, SolveFailed) else f"{type(exc).__name__}: {exc}"
            _finish(url, job_id, me, JobStatus.failed, error)
            _complete_parent(url, job_id)
            return
    until_written(lambda: _store_result(settings, c, job_id, me, summary), f"job {job_id}")
    _complete_parent(url, job_id)


def _store_result(settings: Settings, c: ClaimResult, job_id: int, me: str, summary: dict) -> None:
    out_dir = result_dir(settings.files_dir, c.team_id, job_id)
    with session_scope(settings.effective_database_url) as db:
        row = holds(db, job_id, me)
        if row is None:
            log.warning("job %s finished but its lease was lost; result discarded", job_id)
            return
        if db.scalar(select(Result.id).where(Result.job_id == job_id)) is None:
            stored = str(out_dir.relative_to(settings.files_dir)) if out_dir.is_dir() else None
            db.add(
                Result(
                    team_id=c.team_id,
                    job_id=job_id,
                    kind=c.kind,
                    summary=summary,
                    storage_path=stored,
                )
            )
        lifecycle.transition(db, row, JobStatus.succeeded, where=(Job.worker == me,))


def _complete_parent(url: str, job_id: int) -> None:
    """The last grid point of a sweep to finish writes the sweep's table."""
    from backend.jobs.sweep import complete_sweep_if_done

    def complete() -> None:
        with session_scope(url) as db:
            parent_id = db.scalar(select(Job.parent_id).where(Job.id == job_id))
            if parent_id is not None:
                complete_sweep_if_done(db, parent_id)

    until_written(complete, f"sweep of job {job_id}")


def _finish(url: str, job_id: int, me: str, status: JobStatus, error: str) -> None:
    def finish() -> None:
        with session_scope(url) as db:
            row = holds(db, job_id, me)
            if row is not None:
                lifecycle.transition(db, row, status, error=error, where=(Job.worker == me,))

    until_written(finish, f"job {job_id}")


def reap_orphans(settings: Settings, send: Callable[[int], object]) -> list[int]:
    """Re-send running jobs whose worker is gone; returns their ids."""
    from worker.jobs.lease import mark_requeued, orphaned_jobs

    requeued = []
    with session_scope(settings.effective_database_url) as db:
        for job in orphaned_jobs(db, settings.job_stale_after_s):
            if mark_requeued(db, job):
                requeued.append(job.id)
    for job_id in requeued:  # after commit: the lease change is visible to the claimer
        log.warning("job %s was orphaned by a dead worker; re-sending it", job_id)
        send(job_id)
    return requeued


# kombu's Redis transport: a queue is a list (one more per message priority, named
# queue + PRIORITY_SEP + n); a message delivered to a worker and not yet acknowledged waits in
# the UNACKED hash as [payload, exchange, routing key] (acks_late: until the task ends).
PRIORITY_SEP = "\x06\x16"
UNACKED = "unacked"
QUEUED_GRACE_S = 10.0  # a job this new may be between its commit and its send (the API's)


def _job_id(payload: bytes | str) -> int | None:
    """The job id a run_job message carries (its first argument), or None for another."""
    try:
        message = json.loads(payload)
        args = json.loads(base64.b64decode(message["body"]))[0]
        return int(args[0])
    except (ValueError, KeyError, IndexError, TypeError):
        return None


def jobs_in_broker(broker, queue: str) -> set[int]:  # noqa: ANN001 - a redis client
    """Ids of the jobs whose message the broker holds for `queue`: waiting, or delivered and
    not acknowledged. The lists are read before the hash: a message moving from one to the
    other meanwhile is seen in the second."""
    keys = [queue, *broker.scan_iter(match=f"{queue}{PRIORITY_SEP}*")]
    waiting = [m for key in keys for m in broker.lrange(key, 0, -1)]
    ids = {_job_id(m) for m in waiting}
    for entry in broker.hvals(UNACKED):
        try:
            payload, _exchange, routing_key = json.loads(entry)
        except (ValueError, TypeError):
            continue
        if routing_key == queue:
            ids.add(_job_id(json.dumps(payload)))
    ids.discard(None)
    return ids


def resend_lost_messages(settings: Settings, broker, send: Callable[[int], object]) -> list[int]:  # noqa: ANN001
    """Send again every queued job whose message the broker no longer holds (a Redis that
    restarted without its data, an API that died between commit and send); returns their ids.

    The database is read before the broker: a job that ends meanwhile looks queued and gets
    a message its claim turns into a no-op; so does a message sent twice in a race.
    """
    cutoff = datetime.now(UTC) - timedelta(seconds=QUEUED_GRACE_S)
    with session_scope(settings.effective_database_url) as db:
        queued = db.scalars(
            select(Job.id).where(
                Job.status == JobStatus.queued, Job.kind != SWEEP, Job.created_at < cutoff
            )
        ).all()
    if not queued:
        return []
    held = jobs_in_broker(broker, settings.queue)
    lost = [job_id for job_id in queued if job_id not in held]
    for job_id in lost:
        send(job_id)
    if lost:
        log.warning("the broker held no message for queued jobs %s; sent them again", lost)
    return lost


__all__ = ["Busy", "Cancelled", "Job", "LeaseLost", "reap_orphans", "run_job"]
