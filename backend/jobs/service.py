"""Submitting jobs, one step at a time: settings checked against the contract, the athlete and
trial filled in, the rows written (a sweep: parent + one child per grid point), committed once
per idempotency key, then handed to the broker by task name (rows failed with the reason if
the broker refuses them). Status changes go through `backend.jobs.lifecycle`."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

from celery import Celery
from pydantic import ValidationError
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend.athletes.service import athlete_settings
from backend.db.engine import session_scope
from backend.db.models import Athlete, Job, JobStatus, Trial, User
from backend.http.deps import get_owned
from backend.http.errors import ApiProblem
from backend.jobs import lifecycle
from backend.jobs.kinds import JOB_KINDS, SIMULATION_KINDS, clean_settings
from backend.jobs.schemas import JobIn
from backend.jobs.sweep import SWEEP, SweepSettings, expand, start_sweep
from backend.settings import Settings
from backend.taskqueue import send_group, send_job

log = logging.getLogger(__name__)


@dataclass
class Prepared:
    """A validated submission: the job's settings, and for a sweep each grid point's."""

    body: JobIn
    settings: dict[str, Any]
    children: list[dict[str, Any]] = field(default_factory=list)


def find_by_idempotency_key(db: Session, team_id: int, key: str) -> Job | None:
    return db.scalar(select(Job).where(Job.team_id == team_id, Job.idempotency_key == key))


def invalid(exc: ValidationError, prefix: list) -> ApiProblem:
    """A 422 naming the first offending field by its path in the request."""
    errs = [{"loc": [*prefix, *e["loc"]], "msg": e["msg"]} for e in exc.errors()]
    where = ".".join(str(p) for p in errs[0]["loc"])
    return ApiProblem(422, "Invalid job settings", f"{where}: {errs[0]['msg']}", errors=errs)


def prepare(db: Session, user: User, body: JobIn, settings: Settings) -> Prepared:
    """Validate the settings of `body` and fill in what its athlete and trial supply."""
    if body.kind == SWEEP:
        return _prepare_sweep(db, user, body)
    if body.kind not in JOB_KINDS:
        raise ApiProblem(
            422,
            "Unknown job kind",
            f"kind {body.kind!r} is not one of {sorted([*JOB_KINDS, SWEEP])}",
        )
    try:
        job_settings = clean_settings(body.kind, body.settings)
    except ValidationError as exc:
        raise invalid(exc, ["settings"]) from exc
    athlete = _athlete(db, user, body)
    if athlete is not None and body.kind in SIMULATION_KINDS:
        if "athlete" in job_settings:
            raise ApiProblem(
                422, "Invalid job settings", "give athlete_id or settings.athlete, not both"
            )
        job_settings["athlete"] = athlete
    if body.trial_id is not None:
        trial = get_owned(db, Trial, body.trial_id, user)
        if body.kind == "ergometer-tracking" and "trial" not in job_settings:
            _add_tracking_trial(db, trial, settings, job_settings)
    return Prepared(body, job_settings)


def _athlete(db: Session, user: User, body: JobIn) -> dict[str, Any] | None:
    if body.athlete_id is None:
        return None
    return athlete_settings(get_owned(db, Athlete, body.athlete_id, user))


def _prepare_sweep(db: Session, user: User, body: JobIn) -> Prepared:
    try:
        sweep = SweepSettings.model_validate(body.settings)
    except ValidationError as exc:
        raise invalid(exc, ["settings"]) from exc
    try:
        children = [child for _point, child in expand(sweep)]
    except ValidationError as exc:
        raise invalid(exc, ["settings", "base"]) from exc
    except ValueError as exc:
        raise ApiProblem(422, "Invalid job settings", f"settings.grid: {exc}") from exc
    athlete = _athlete(db, user, body)
    if athlete is not None and sweep.kind in SIMULATION_KINDS:
        for child in children:
            child["athlete"] = athlete
    if body.trial_id is not None:
        get_owned(db, Trial, body.trial_id, user)
    return Prepared(body, sweep.model_dump(mode="json"), children)


def _add_tracking_trial(db: Session, trial: Trial, settings: Settings, job_settings: dict) -> None:
    """The measured trial a tracking job fits, from the trial's synchronised streams, and
    the convention of its hip angle (unless the submitter chose one)."""
    from backend.compare.service import TRACKING_HIP_REFERENCE, measured_signals, tracking_data
    from backend.sync.service import SyncError

    try:
        measured = measured_signals(db, trial, settings.files_dir)
        job_settings["trial"] = tracking_data(measured, job_settings.get("duration"))
    except SyncError as exc:
        raise ApiProblem(409, "Trial not ready for tracking", str(exc)) from None
    job_settings.setdefault("hip_reference", TRACKING_HIP_REFERENCE)


def create_rows(db: Session, user: User, p: Prepared) -> tuple[Job, list[Job]]:
    """The job row (a sweep: the parent, running, and one queued child per grid point)."""
    common = {
        "team_id": user.team_id,
        "user_id": user.id,
        "athlete_id": p.body.athlete_id,
        "trial_id": p.body.trial_id,
    }
    job = lifecycle.create(
        db,
        kind=p.body.kind,
        settings=p.settings,
        idempotency_key=p.body.idempotency_key,
        **common,
    )
    if p.body.kind != SWEEP:
        return job, [job]
    start_sweep(db, job, len(p.children))
    kind = p.settings["kind"]
    children = [
        lifecycle.create(db, kind=kind, settings=s, parent_id=job.id, **common) for s in p.children
    ]
    return job, children


def commit_once(db: Session, team_id: int, key: str | None) -> Job | None:
    """Commit the new rows (they exist before any worker can see a message). None, or the job
    of a concurrent submission with the same idempotency key that won the race."""
    try:
        db.commit()
    except IntegrityError:
        db.rollback()
        winner = find_by_idempotency_key(db, team_id, key or "")
        if winner is None:
            raise
        return winner
    return None


def dispatch(celery: Celery, settings: Settings, job: Job, runnable: list[Job]) -> None:
    """Send the runnable jobs by task name; if the broker refuses them, they (and a sweep's
    parent) end `failed` with the reason instead of sitting `queued` forever."""
    ids = [j.id for j in runnable]
    try:
        if runnable == [job]:
            send_job(celery, job.id, settings.queue)
        else:
            send_group(celery, ids, settings.queue)
    except Exception as exc:
        log.exception("could not send job %s to the broker", job.id)
        with session_scope(settings.effective_database_url) as s:
            for row in s.scalars(select(Job).where(Job.id.in_({job.id, *ids}))):
                if not row.status.terminal:
                    lifecycle.transition(
                        s, row, JobStatus.failed, error=f"broker unavailable: {exc}"
                    )
        raise ApiProblem(
            503, "Job queue unavailable", f"the broker did not accept job {job.id}"
        ) from exc


def cancel(db: Session, job: Job, user: User) -> None:
    """Queued: cancelled at once. Running: flagged; the worker stops at its next progress
    report or heartbeat. A sweep cancels every grid point still to finish."""
    from backend.jobs.sweep import complete_sweep_if_done

    if job.status.terminal:
        raise ApiProblem(409, "Job already finished", f"job {job.id} is {job.status.value}")
    targets = [job]
    if job.kind == SWEEP:
        targets += [
            c
            for c in db.scalars(select(Job).where(Job.parent_id == job.id))
            if not c.status.terminal
        ]
    for row in targets:
        row.cancel_requested = True
        if row.kind == SWEEP:
            continue
        stopped = row.status is JobStatus.queued and lifecycle.transition(
            db, row, JobStatus.cancelled, error="cancelled by request"
        )
        if not stopped:  # running (or claimed since we read it): the worker stops it
            lifecycle.add_event(db, row, "cancel", {"requested_by": user.id})
    db.flush()
    parent_id = job.id if job.kind == SWEEP else job.parent_id
    if parent_id is not None:
        complete_sweep_if_done(db, parent_id)
    db.flush()
