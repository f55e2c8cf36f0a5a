"""Simulation results: summary (objective, solver stats, convergence, work-energy audit),
trajectories with derived outputs, and the stored files (Parquet + JSON)."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Annotated, Any, Literal

import pandas as pd
from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import FileResponse, Response
from sqlalchemy import select

from backend.db.models import Job, Result
from backend.http.deps import DB, AppSettings, CurrentUser, get_owned
from backend.http.downloads import attachment, table_response
from backend.results.service import (
    PHASE_FILE,
    preliminary_folder,
    result_folder,
    trajectory_frame,
)

router = APIRouter(prefix="/api/jobs", tags=["results"])


@router.get("/{job_id}/result")
def get_result(job_id: int, user: CurrentUser, db: DB, settings: AppSettings) -> dict[str, Any]:
    """Summary, metadata (settings, code version, convergence report) and available phases.
    While a simulation refines its mesh, its first mesh's answer: `preliminary` true (the
    files and trajectory routes serve it too); the final answer replaces it."""
    job = get_owned(db, Job, job_id, user)
    result = db.scalar(select(Result).where(Result.job_id == job.id))
    folder = None
    if result is not None:
        out: dict[str, Any] = {
            "job_id": job.id,
            "kind": result.kind,
            "preliminary": False,
            "summary": result.summary,
            "created_at": result.created_at.isoformat(),
        }
        folder = settings.files_dir / result.storage_path if result.storage_path else None
    elif (folder := preliminary_folder(settings, job)) is not None:
        meta = json.loads((folder / "problem.json").read_text())
        out = {
            "job_id": job.id,
            "kind": job.kind,
            "preliminary": True,
            "summary": meta["summary"],
            "created_at": None,
        }
    else:
        raise HTTPException(404, f"job {job_id} has no result (status {job.status.value})")
    out.update(files=[], phases=[])
    if folder is not None:
        out["files"] = sorted(p.name for p in folder.iterdir() if p.is_file())
        out["phases"] = [m["phase"] for n in out["files"] if (m := PHASE_FILE.match(n))]
        meta = folder / "metadata.json"
        if meta.is_file():
            out["metadata"] = json.loads(meta.read_text())
    return out


@router.get("/{job_id}/result/files/{name}", response_class=FileResponse)
def result_file(
    job_id: int, name: str, user: CurrentUser, db: DB, settings: AppSettings
) -> FileResponse:
    _, folder = result_folder(db, job_id, user, settings)
    path = folder / name
    if "/" in name or name.startswith(".") or not path.is_file():
        raise HTTPException(404, f"job {job_id}'s result has no file {name!r}")
    return FileResponse(path, filename=f"job-{job_id}-{name}")


@router.get("/{job_id}/result/trajectory")
def resulttrajectory_frame(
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
    _, folder = result_folder(db, job_id, user, settings)
    frame = trajectory_frame(folder, phase)
    stem = f"job-{job_id}-trajectory"
    if format == "mot":
        return _mot(frame, stem)
    return table_response(frame, stem, format)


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
