"""Importing one upload: parse → validate → store raw + Parquet streams → rows, atomically.

Either everything (raw file, every stream file, the rows) is stored or nothing is: any
failure removes what was written and the transaction rolls back.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from fastapi import UploadFile
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend.db.models import Recording, Stream, Trial, User
from backend.http.errors import ApiProblem
from backend.ingest import IngestError, ParsedRecording, read_recording
from backend.ingest.parsed import TIME
from backend.settings import Settings
from backend.storage import (
    Spooled,
    TooLarge,
    raw_path,
    remove_all,
    safe_name,
    spool_upload,
    stream_dir,
)


@dataclass
class Duplicate(Exception):
    existing: Recording


def _merge_warnings(rec: ParsedRecording) -> list[str]:
    """What a reader merged (parsed.merge_duplicate_times), in words for the upload's row."""
    out = []
    for s in rec.streams.values():
        n = int(s.metadata.get("merged_duplicate_times") or 0)
        if n:
            records, were = ("records", "were") if n > 1 else ("record", "was")
            out.append(
                f"{s.name}: {n} {records} repeated an earlier timestamp and {were} merged into "
                "it (later non-missing values kept; head units re-write a record at a lap or "
                "a resume)"
            )
    return out


def validation_report(rec: ParsedRecording) -> dict[str, Any]:
    return {
        "format": rec.format,
        "device_kind": rec.device_kind,
        "n_samples": rec.n_samples,
        "streams": [
            {
                "name": s.name,
                "kind": s.kind,
                "n_samples": len(s.data),
                "channels": s.channels,
                "nominal_rate_hz": s.nominal_rate_hz,
                "measured_rate_hz": s.measured_rate_hz,
                # Tables such as a goniometer calibration have no time axis.
                "duration_s": s.duration_s if TIME in s.data else None,
            }
            for s in rec.streams.values()
        ],
        "warnings": [*rec.metadata.get("warnings", []), *_merge_warnings(rec)],
        # Header facts later steps need (reed angle, goniometer joint map, device ids ...).
        "metadata": json_safe(rec.metadata),
    }


def json_safe(meta: dict[str, Any]) -> dict[str, Any]:
    """JSON-ready copy of device metadata: scalars and scalar lists kept, nested dicts
    recursed, anything else as its string."""
    out: dict[str, Any] = {}
    for key, value in (meta or {}).items():
        if isinstance(value, str | int | float | bool) or value is None:
            out[key] = value
        elif isinstance(value, dict):
            out[key] = json_safe(value)
        elif isinstance(value, list | tuple) and all(
            isinstance(v, str | int | float | bool) for v in value
        ):
            out[key] = list(value)
        else:
            out[key] = str(value)
    return out


def import_recording(
    db: Session,
    *,
    user: User,
    trial: Trial,
    upload: Spooled,
    device_kind: str | None,
    files_dir: Path,
    max_bytes: int,
) -> Recording:
    """Parse and store `upload` (consumed: moved or deleted). Raises IngestError/Duplicate."""
    spooled, sha256 = upload.path, upload.sha256
    written: list[Path] = []
    try:
        existing = db.scalar(
            select(Recording).where(Recording.trial_id == trial.id, Recording.sha256 == sha256)
        )
        if existing is not None:
            raise Duplicate(existing)
        parsed = read_recording(spooled, upload.filename, device_kind, max_bytes=max_bytes)
        # raw files are stored once per content: a calibration file shared by the trials of a
        # session is one file referenced by each trial's recording
        raw = raw_path(files_dir, user.team_id, sha256)
        if raw.exists():
            spooled.unlink(missing_ok=True)
        else:
            raw.parent.mkdir(parents=True, exist_ok=True)
            shutil.move(spooled, raw)
            written.append(raw)
        rec = Recording(
            team_id=user.team_id,
            trial_id=trial.id,
            device_kind=parsed.device_kind,
            original_filename=upload.filename,
            sha256=sha256,
            size_bytes=upload.size,
            storage_path=str(raw.relative_to(files_dir)),
            content_type=upload.content_type,
            validation=validation_report(parsed),
            uploaded_by=user.id,
        )
        db.add(rec)
        db.flush()
        out_dir = stream_dir(files_dir, user.team_id, rec.id)
        out_dir.mkdir(parents=True, exist_ok=True)
        written.append(out_dir)
        used: set[str] = set()
        for s in parsed.streams.values():
            stem = safe_name(s.name)
            while stem in used:
                stem += "_"
            used.add(stem)
            path = out_dir / f"{stem}.parquet"
            s.data.to_parquet(path, index=False)
            db.add(
                Stream(
                    team_id=user.team_id,
                    recording_id=rec.id,
                    trial_id=trial.id,
                    name=s.name,
                    kind=s.kind,
                    rate_hz=s.measured_rate_hz or s.nominal_rate_hz,
                    n_samples=len(s.data),
                    columns={
                        "channels": s.channels,
                        "nominal_rate_hz": s.nominal_rate_hz,
                        "metadata": json_safe(s.metadata),
                    },
                    storage_path=str(path.relative_to(files_dir)),
                )
            )
        db.flush()
        return rec
    except BaseException:
        spooled.unlink(missing_ok=True)
        remove_all(reversed(written))
        raise


MULTIPART_OVERHEAD = 64 * 1024


def raw_in_use(db: Session, team_id: int, sha256: str) -> bool:
    """Whether a recording of the team still references the raw file of this content."""
    q = select(Recording.id).where(Recording.team_id == team_id, Recording.sha256 == sha256)
    return db.scalar(q.limit(1)) is not None


def delete_recording(db: Session, rec: Recording, files_dir: Path) -> None:
    """The recording, its streams and Parquet files, and its raw file if no other trial's
    recording shares it. Commits."""
    files = [stream_dir(files_dir, rec.team_id, rec.id)]
    team_id, sha256, raw = rec.team_id, rec.sha256, files_dir / rec.storage_path
    db.delete(rec)
    db.flush()
    if not raw_in_use(db, team_id, sha256):
        files.append(raw)
    db.commit()
    remove_all(p for p in files if p.exists())


def upload(
    db: Session,
    user: User,
    trial: Trial,
    file: UploadFile,
    declared_bytes: int,
    device_kind: str | None,
    settings: Settings,
) -> Recording:
    """One uploaded file of a request, spooled to disk in chunks, imported and flushed (the
    caller commits). A problem+json error names the file and what to fix: 413 too large,
    409 the same bytes already uploaded, 422 not readable (file, column, row, expected)."""
    filename = file.filename or "upload"
    limit = settings.upload_max_bytes
    if declared_bytes > limit + MULTIPART_OVERHEAD:
        raise ApiProblem(413, "Upload too large", f"{filename}: larger than {limit} bytes")
    content_type = file.content_type or "application/octet-stream"
    try:
        spooled = spool_upload(file.file, settings.files_dir, limit, filename, content_type)
    except TooLarge as exc:
        raise ApiProblem(413, "Upload too large", f"{filename}: {exc}") from exc
    try:
        rec = import_recording(
            db,
            user=user,
            trial=trial,
            upload=spooled,
            device_kind=device_kind,
            files_dir=settings.files_dir,
            max_bytes=limit,
        )
        db.flush()
        return rec
    except Duplicate as dup:
        raise ApiProblem(
            409,
            "Duplicate upload",
            f"{filename} is identical (sha256) to recording {dup.existing.id} "
            f"({dup.existing.original_filename}) already uploaded to this trial",
            existing_recording_id=dup.existing.id,
        ) from None
    except IngestError as exc:
        info = {k: v for k, v in exc.to_dict().items() if k != "detail"}
        raise ApiProblem(422, "File not readable", str(exc), **info) from None
    except IntegrityError:  # a concurrent upload of the same bytes won the race
        db.rollback()
        if not raw_in_use(db, user.team_id, spooled.sha256):
            remove_all([raw_path(settings.files_dir, user.team_id, spooled.sha256)])
        raise ApiProblem(409, "Duplicate upload", f"{filename} was uploaded concurrently") from None


__all__ = ["Duplicate", "IngestError", "import_recording", "upload", "validation_report"]
