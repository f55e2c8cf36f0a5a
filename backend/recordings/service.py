"""Importing one upload: parse → validate → store raw + Parquet streams → rows, atomically.

The parse runs where the caller's Parser says: for an HTTP upload in a child process
(backend/recordings/child.py), which writes the streams' Parquet files into a staging
folder beside the spooled file; here they are moved under the recording's id. Either
everything (raw file, every stream file, the rows) is stored or nothing is: any failure
removes what was written and the transaction rolls back.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from pathlib import Path

from fastapi import UploadFile
from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend.db.models import Recording, Stream, Trial, User
from backend.http.errors import ApiProblem
from backend.ingest import IngestError
from backend.recordings.child import ChildParser, ParseLimits, ParseOverMemory, ParserBusy
from backend.recordings.parse import ParsedUpload, Parser, json_safe, validation_report
from backend.settings import Settings
from backend.storage import (
    Spooled,
    TooLarge,
    raw_path,
    remove_all,
    spool_upload,
    stream_dir,
)

BUSY_RETRY_AFTER_S = 30


@dataclass
class Duplicate(Exception):
    existing: Recording


def import_recording(
    db: Session,
    *,
    user: User,
    trial: Trial,
    upload: Spooled,
    device_kind: str | None,
    files_dir: Path,
    max_bytes: int,
    parse: Parser,
) -> Recording:
    """Parse (with `parse`) and store `upload` (consumed: moved or deleted). Raises
    IngestError, Duplicate, or what `parse` raises (ParseOverMemory, ParserBusy)."""
    spooled, sha256 = upload.path, upload.sha256
    staging = spooled.with_name(spooled.name + ".streams")
    written: list[Path] = []
    try:
        existing = db.scalar(
            select(Recording).where(Recording.trial_id == trial.id, Recording.sha256 == sha256)
        )
        if existing is not None:
            raise Duplicate(existing)
        staging.mkdir()
        parsed = parse(spooled, upload.filename, device_kind, max_bytes, staging)
        rec = _store_raw(db, user, trial, upload, parsed, files_dir, written)
        out_dir = stream_dir(files_dir, user.team_id, rec.id)
        out_dir.mkdir(parents=True, exist_ok=True)
        written.append(out_dir)
        for s in parsed.streams:
            path = out_dir / s.file
            (staging / s.file).replace(path)  # same file system (files/): a rename
            db.add(
                Stream(
                    team_id=user.team_id,
                    recording_id=rec.id,
                    trial_id=trial.id,
                    name=s.name,
                    kind=s.kind,
                    rate_hz=s.rate_hz,
                    n_samples=s.n_samples,
                    columns=s.columns,
                    storage_path=str(path.relative_to(files_dir)),
                )
            )
        db.flush()
        return rec
    except BaseException:
        spooled.unlink(missing_ok=True)
        remove_all(reversed(written))
        raise
    finally:
        if staging.exists():  # emptied by the moves above, or what a failed parse left
            remove_all([staging])


def _store_raw(
    db: Session,
    user: User,
    trial: Trial,
    upload: Spooled,
    parsed: ParsedUpload,
    files_dir: Path,
    written: list[Path],
) -> Recording:
    """The raw file under its content hash and the recording's row (flushed: it has an id).
    A raw file is stored once per content: a calibration file shared by the trials of a
    session is one file referenced by each trial's recording."""
    raw = raw_path(files_dir, user.team_id, upload.sha256)
    if raw.exists():
        upload.path.unlink(missing_ok=True)
    else:
        raw.parent.mkdir(parents=True, exist_ok=True)
        shutil.move(upload.path, raw)
        written.append(raw)
    rec = Recording(
        team_id=user.team_id,
        trial_id=trial.id,
        device_kind=parsed.device_kind,
        original_filename=upload.filename,
        sha256=upload.sha256,
        size_bytes=upload.size,
        storage_path=str(raw.relative_to(files_dir)),
        content_type=upload.content_type,
        validation=parsed.validation,
        uploaded_by=user.id,
    )
    db.add(rec)
    db.flush()
    return rec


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
    caller commits), its parse in a child process under UPLOAD_PARSE_* limits. A
    problem+json error names the file and what to fix: 413 too large (to store, or to parse
    within the memory limit), 409 the same bytes already uploaded, 422 not readable (file,
    column, row, expected; also a parse past the time limit), 503 every parse slot busy."""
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
            parse=ChildParser(ParseLimits.from_settings(settings)),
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
    except ParseOverMemory as exc:
        raise ApiProblem(413, "Upload too large to parse", str(exc), file=filename) from None
    except ParserBusy as exc:
        busy = ApiProblem(503, "Parser busy", str(exc), file=filename)
        busy.headers = {"Retry-After": str(BUSY_RETRY_AFTER_S)}
        raise busy from None
    except IntegrityError:  # a concurrent upload of the same bytes won the race
        db.rollback()
        if not raw_in_use(db, user.team_id, spooled.sha256):
            remove_all([raw_path(settings.files_dir, user.team_id, spooled.sha256)])
        raise ApiProblem(409, "Duplicate upload", f"{filename} was uploaded concurrently") from None


__all__ = [
    "Duplicate",
    "IngestError",
    "import_recording",
    "json_safe",
    "upload",
    "validation_report",
]
