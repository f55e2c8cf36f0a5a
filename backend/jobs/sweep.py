"""Sweeps: one job fanned out over a grid of settings (initial crank angle, gear ratio, crank
length, strength scale, ...) as child jobs sent together as a Celery group; the last child
to finish writes the sweep's summary table (one row per grid point).

Completion is decided from the job rows, not a Celery chord: no result backend is needed,
and a redelivered or killed child cannot lose or double the summary (compare-and-swap on
the parent's status; the result is unique per job).
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.db.models import Job, JobStatus, Result
from backend.jobs import lifecycle
from worker.problems.contract import SWEEP, SweepSettings

# Summary fields copied from each child's result into the sweep table (when present).
SUMMARY_FIELDS = (
    "objective",
    "final_crank_angle",
    "initial_crank_angle_deg",
    "distance",
    "peak_crank_torque",
    "iterations_total",
    "t_total",
    "converged",
    "audit_flagged",
    "iterations",
    "max_abs_error",
)


def start_sweep(db: Session, parent: Job, n_points: int) -> None:
    """A sweep runs from its submission: its children are the work."""
    progress = {"stage": "running", "done": 0, "total": n_points, "percent": 0.0}
    values = {"started_at": datetime.now(UTC), "progress": progress}
    lifecycle.transition(db, parent, JobStatus.running, values=values, event={"children": n_points})


def complete_sweep_if_done(db: Session, parent_id: int) -> bool:
    """Write the sweep's table once every child is finished; True if this call did it."""
    children = list(db.scalars(select(Job).where(Job.parent_id == parent_id).order_by(Job.id)))
    done = [c for c in children if c.status.terminal]
    parent = db.get(Job, parent_id)
    if parent is None or parent.status.terminal:
        return False
    total = len(children)
    if len(done) < total:
        parent.progress = {
            "stage": "running",
            "done": len(done),
            "total": total,
            "percent": 100.0 * len(done) / max(total, 1),
        }
        return False
    ok = sum(c.status is JobStatus.succeeded for c in children)
    status = JobStatus.succeeded if ok else JobStatus.failed
    if parent.cancel_requested:
        status = JobStatus.cancelled
    error = {
        JobStatus.succeeded: None,
        JobStatus.cancelled: "cancelled by request",
        JobStatus.failed: "every grid point failed",
    }[status]
    done_progress = {"stage": "done", "done": total, "total": total, "percent": 100.0}
    won = lifecycle.transition(
        db,
        parent,
        status,
        error=error,
        values={"progress": done_progress},
        event={"succeeded": ok, "total": total},
    )
    if not won:
        return False
    results = {
        r.job_id: r
        for r in db.scalars(select(Result).where(Result.job_id.in_([c.id for c in children])))
    }
    # Children were created in expand() order, so ids line up with the grid points.
    points = SweepSettings.model_validate(parent.settings).points()
    rows = []
    for c, point in zip(children, points, strict=False):
        row: dict[str, Any] = {
            "job_id": c.id,
            **point,
            "status": c.status.value,
            "error": c.error,
        }
        summary = results[c.id].summary if c.id in results else {}
        row.update({k: summary[k] for k in SUMMARY_FIELDS if k in summary})
        rows.append(row)
    db.add(
        Result(
            team_id=parent.team_id,
            job_id=parent_id,
            kind=SWEEP,
            summary={
                "rows": rows,
                "succeeded": ok,
                "total": total,
                "grid": parent.settings.get("grid", {}),
            },
        )
    )
    return True
