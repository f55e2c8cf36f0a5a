"""Simulation results: summary (objective, solver stats, convergence, work-energy audit),
trajectories with derived outputs, and the stored files (Parquet + JSON)."""

from __future__ import annotations

import json
import re
import tempfile
from pathlib import Path
from typing import Annotated, Any, Literal

import pandas as pd
from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import FileResponse, Response
from sqlalchemy import select

from backend.api.deps import DB, AppSettings, CurrentUser, get_owned
from backend.api.downloads import attachment, table_response
from backend.db.models import Job, Result, Trial

router = APIRouter(prefix="/api/jobs", tags=["results"])
PHASE_FILE = re.compile(r"^trajectory_(?P<phase>[A-Za-z0-9_-]+)\.parquet$")


def _result_dir(
    db: DB, job_id: int, user: CurrentUser, settings: AppSettings
) -> tuple[Result, Path]:
    job = get_owned(db, Job, job_id, user)
    result = db.scalar(select(Result).where(Result.job_id == job.id))
    if result is None:
        raise HTTPException(404, f"job {job_id} has no result (status {job.status.value})")
    if not result.storage_path:
        raise HTTPException(404, f"job {job_id}'s result has no stored trajectories")
    return result, settings.files_dir / result.storage_path


@router.get("/{job_id}/result")
def get_result(job_id: int, user: CurrentUser, db: DB, settings: AppSettings) -> dict[str, Any]:
    """Summary, metadata (settings, code version, convergence report) and available phases."""
    job = get_owned(db, Job, job_id, user)
    result = db.scalar(select(Result).where(Result.job_id == job.id))
    if result is None:
        raise HTTPException(404, f"job {job_id} has no result (status {job.status.value})")
    out: dict[str, Any] = {
        "job_id": job.id,
        "kind": result.kind,
        "summary": result.summary,
        "created_at": result.created_at.isoformat(),
        "files": [],
        "phases": [],
    }
    if result.storage_path:
        folder = settings.files_dir / result.storage_path
        out["files"] = sorted(p.name for p in folder.iterdir() if p.is_file())
        out["phases"] = [m["phase"] for n in out["files"] if (m := PHASE_FILE.match(n))]
        meta = folder / "metadata.json"
        if meta.is_file():
            out["metadata"] = json.loads(meta.read_text())
    return out


@router.get("/{job_id}/comparison")
def comparison(
    job_id: int, trial_id: int, user: CurrentUser, db: DB, settings: AppSettings
) -> dict[str, Any]:
    """Simulation vs a synchronised trial on total crank angle: R per signal (eq. 4.1) in the
    layout of thesis Tables 4.1/4.2/5.1, 5-degree bin means (Fig. 4.11), L/R asymmetry."""
    from backend.trial_signals import compare, measured_signals
    from backend.trial_sync import SyncError

    trial = get_owned(db, Trial, trial_id, user)
    result, folder = _result_dir(db, job_id, user, settings)
    simulated = _trajectory(folder, None)
    try:
        measured = measured_signals(db, trial, settings.files_dir)
    except SyncError as exc:
        raise HTTPException(409, str(exc)) from None
    # A tracking fit of this very trial follows its measured crank angle from wherever the
    # fitted window starts: compare at equal angle, not from both first angles.
    job = get_owned(db, Job, job_id, user)
    fit_of_trial = result.kind == "ergometer-tracking" and job.trial_id == trial_id
    out = compare(measured, simulated, same_crank_angle=fit_of_trial)
    return {"job_id": job_id, "trial_id": trial_id, "same_crank_angle": fit_of_trial, **out}


@router.get("/{job_id}/result/files/{name}", response_class=FileResponse)
def result_file(
    job_id: int, name: str, user: CurrentUser, db: DB, settings: AppSettings
) -> FileResponse:
    _, folder = _result_dir(db, job_id, user, settings)
    path = folder / name
    if "/" in name or name.startswith(".") or not path.is_file():
        raise HTTPException(404, f"job {job_id}'s result has no file {name!r}")
    return FileResponse(path, filename=f"job-{job_id}-{name}")


@router.get("/{job_id}/result/trajectory")
def result_trajectory(
    job_id: int,
    user: CurrentUser,
    db: DB,
    settings: AppSettings,
    phase: Annotated[str | None, Query(description="default: all phases, in time order")] = None,
    format: Annotated[
        Literal["csv", "parquet", "mot"],
        Query(
            description="csv/parquet: states, controls and derived outputs (SI); mot: joint and "
            "crank angles for OpenSim (degrees)"
        ),
    ] = "csv",
) -> Response:
    _, folder = _result_dir(db, job_id, user, settings)
    frame = _trajectory(folder, phase)
    stem = f"job-{job_id}-trajectory"
    if format == "mot":
        return _mot(frame, stem)
    return table_response(frame, stem, format)


def _trajectory(folder: Path, phase: str | None) -> pd.DataFrame:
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


def _mot(frame: pd.DataFrame, stem: str) -> Response:
    from backend.ingest.export import write_mot

    angles = {
        c.removeprefix("joint_angle_"): frame[c].to_numpy()
        for c in frame.columns
        if c.startswith("joint_angle_")
    }
    if "crank" in frame:
        angles = {"crank": frame["crank"].to_numpy(), **angles}
    if not angles:
        raise HTTPException(422, "this result has no joint-angle outputs to export")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{stem}.mot"
        write_mot(path, frame["t"].to_numpy(), angles, name=stem)
        body = path.read_bytes()
    return attachment(body, f"{stem}.mot", "text/plain")
