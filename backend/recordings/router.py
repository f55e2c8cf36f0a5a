"""Recording uploads (kept verbatim, parsed into streams) and stream downloads."""

from __future__ import annotations

from typing import Annotated, Literal

import pandas as pd
from fastapi import APIRouter, File, Form, HTTPException, Query, Request, UploadFile, status
from fastapi.responses import FileResponse, Response
from sqlalchemy import select

from backend.db.models import Recording, Stream, Trial
from backend.http.deps import DB, AppSettings, CurrentUser, get_owned, scoped
from backend.http.downloads import attachment, safe_filename, table_response
from backend.recordings import service
from backend.recordings.schemas import RecordingOut, StreamOut

router = APIRouter(prefix="/api", tags=["recordings and streams"])
MULTIPART_OVERHEAD = 64 * 1024


def _out(db: DB, rec: Recording) -> RecordingOut:
    out = RecordingOut.model_validate(rec)
    streams = db.scalars(select(Stream).where(Stream.recording_id == rec.id).order_by(Stream.id))
    out.streams = [StreamOut.model_validate(s) for s in streams]
    return out


@router.post(
    "/trials/{trial_id}/recordings",
    response_model=RecordingOut,
    status_code=status.HTTP_201_CREATED,
    responses={
        409: {"description": "the same file (sha256) was already uploaded"},
        413: {
            "description": "file larger than UPLOAD_MAX_BYTES, or its parse needs more "
            "memory than UPLOAD_PARSE_MEMORY_MB"
        },
        422: {"description": "file not readable: names file, column/row, expectation"},
        503: {"description": "every parse slot (UPLOAD_PARSE_CONCURRENCY) stayed busy"},
    },
)
def upload_recording(
    trial_id: int,
    request: Request,
    user: CurrentUser,
    db: DB,
    settings: AppSettings,
    file: Annotated[UploadFile, File(description="the device's file, as recorded")],
    device_kind: Annotated[
        str | None, Form(description="restrict parsing to one device kind, e.g. goniometer")
    ] = None,
) -> RecordingOut:
    trial = get_owned(db, Trial, trial_id, user)
    declared = int(request.headers.get("content-length") or 0)
    rec = service.upload(db, user, trial, file, declared, device_kind or None, settings)
    out = _out(db, rec)
    db.commit()
    return out


@router.get("/trials/{trial_id}/recordings", response_model=list[RecordingOut])
def list_recordings(trial_id: int, user: CurrentUser, db: DB) -> list[RecordingOut]:
    get_owned(db, Trial, trial_id, user)
    q = scoped(Recording, user).where(Recording.trial_id == trial_id).order_by(Recording.id)
    return [_out(db, r) for r in db.scalars(q)]


@router.get("/recordings/{recording_id}", response_model=RecordingOut)
def get_recording(recording_id: int, user: CurrentUser, db: DB) -> RecordingOut:
    return _out(db, get_owned(db, Recording, recording_id, user))


@router.get("/recordings/{recording_id}/raw", response_class=FileResponse)
def download_raw(
    recording_id: int, user: CurrentUser, db: DB, settings: AppSettings
) -> FileResponse:
    rec = get_owned(db, Recording, recording_id, user)
    # the bytes as uploaded, never rendered: not the type the uploader claimed (text/html,
    # image/svg+xml would run in StartLab's origin), an attachment with a plain name
    return FileResponse(
        settings.files_dir / rec.storage_path,
        filename=safe_filename(rec.original_filename),
        media_type="application/octet-stream",
        content_disposition_type="attachment",
    )


@router.delete("/recordings/{recording_id}", status_code=status.HTTP_204_NO_CONTENT)
def delete_recording(recording_id: int, user: CurrentUser, db: DB, settings: AppSettings) -> None:
    service.delete_recording(db, get_owned(db, Recording, recording_id, user), settings.files_dir)


@router.get("/trials/{trial_id}/streams", response_model=list[StreamOut])
def list_streams(trial_id: int, user: CurrentUser, db: DB) -> list[Stream]:
    get_owned(db, Trial, trial_id, user)
    return list(
        db.scalars(scoped(Stream, user).where(Stream.trial_id == trial_id).order_by(Stream.id))
    )


@router.get("/streams/{stream_id}", response_model=StreamOut)
def get_stream(stream_id: int, user: CurrentUser, db: DB) -> Stream:
    return get_owned(db, Stream, stream_id, user)


@router.get("/streams/{stream_id}/data")
def stream_data(
    stream_id: int,
    user: CurrentUser,
    db: DB,
    settings: AppSettings,
    format: Annotated[
        Literal["csv", "parquet", "mot", "trc"],
        Query(
            description="csv | parquet (all columns) | mot (OpenSim, angle columns in degrees) | "
            "trc (markers in mm)"
        ),
    ] = "csv",
    clock: Annotated[
        Literal["device", "trial"],
        Query(
            description="device: as recorded; trial: after sync, t = (1 + drift)·t_device + offset"
        ),
    ] = "device",
) -> Response:
    s = get_owned(db, Stream, stream_id, user)
    frame = pd.read_parquet(settings.files_dir / s.storage_path)
    if clock == "trial":
        if "time_s" not in frame:
            raise HTTPException(409, f"stream {s.id} ({s.name}) is a table without a time axis")
        if s.clock_offset_s is None:
            raise HTTPException(409, f"stream {s.id} is not synchronised yet; run sync first")
        frame["time_s"] = (1.0 + (s.clock_drift or 0.0)) * frame["time_s"] + s.clock_offset_s
    stem = f"stream-{s.id}-{s.name}"
    if format in ("mot", "trc"):
        return _opensim_export(frame, s, stem, format)
    return table_response(frame, stem, format)


def _opensim_export(frame: pd.DataFrame, s: Stream, stem: str, fmt: str) -> Response:
    import tempfile
    from pathlib import Path

    from backend.ingest.export import markers_from_stream, write_mot, write_trc
    from backend.ingest.parsed import ParsedStream

    if "time_s" not in frame:
        raise HTTPException(422, f"stream {s.id} ({s.name}) has no time axis to export")
    t = frame["time_s"].to_numpy()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / f"{stem}.{fmt}"
        if fmt == "mot":
            angles = {
                c.removesuffix("_rad"): frame[c].to_numpy()
                for c in frame.columns
                if c.endswith("_rad") and not c.endswith("_s_rad")
            }
            if not angles:
                raise HTTPException(422, f"stream {s.id} ({s.name}) has no angle columns (*_rad)")
            write_mot(path, t, angles, name=s.name)
        else:
            markers = markers_from_stream(ParsedStream(s.name, frame, None, None))
            if not markers:
                raise HTTPException(422, f"stream {s.id} ({s.name}) has no marker columns")
            write_trc(path, t, markers)
        body = path.read_bytes()
    return attachment(body, f"{stem}.{fmt}", "text/plain")
