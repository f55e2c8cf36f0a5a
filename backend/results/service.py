"""Where a job's result lives and how its trajectories are read (Parquet, SI units)."""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd
from fastapi import HTTPException
from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.db.models import Job, Result, User
from backend.http.deps import get_owned
from backend.settings import Settings
from backend.storage import result_dir
from worker.problems.contract import PRELIMINARY_DIR

PHASE_FILE = re.compile(r"^trajectory_(?P<phase>[A-Za-z0-9_-]+)\.parquet$")


def preliminary_folder(settings: Settings, job: Job) -> Path | None:
    """A running simulation's first-mesh answer (worker/problems/entry.py), if it exists."""
    folder = result_dir(settings.files_dir, job.team_id, job.id) / PRELIMINARY_DIR
    return folder if (folder / "problem.json").is_file() else None


def result_folder(
    db: Session, job_id: int, user: User, settings: Settings
) -> tuple[Result | None, Path]:
    """The result row and folder of a job; (None, folder) for a running job's preliminary
    answer."""
    job = get_owned(db, Job, job_id, user)
    result = db.scalar(select(Result).where(Result.job_id == job.id))
    if result is None:
        if (folder := preliminary_folder(settings, job)) is not None:
            return None, folder
        raise HTTPException(404, f"job {job_id} has no result (status {job.status.value})")
    if not result.storage_path:
        raise HTTPException(404, f"job {job_id}'s result has no stored trajectories")
    return result, settings.files_dir / result.storage_path


def trajectory_frame(folder: Path, phase: str | None) -> pd.DataFrame:
    """States, controls and derived outputs of one phase, or of all phases in time order."""
    phases = sorted(m["phase"] for p in folder.iterdir() if (m := PHASE_FILE.match(p.name)))
    if phase is not None and phase not in phases:
        raise HTTPException(404, f"the result has no phase {phase!r}; phases: {phases}")
    frames = []
    for name in [phase] if phase else phases:
        traj = pd.read_parquet(folder / f"trajectory_{name}.parquet")
        derived_path = folder / f"derived_{name}.parquet"
        if derived_path.is_file():
            derived = pd.read_parquet(derived_path)
            if len(derived) == len(traj):
                extra = [c for c in derived.columns if c not in traj.columns]
                traj = pd.concat([traj, derived[extra]], axis=1)
        traj.insert(0, "phase", name)
        frames.append(traj)
    return pd.concat(frames, ignore_index=True).sort_values("t", kind="stable")
