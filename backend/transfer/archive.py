"""One team in one file: `export_team` writes it, `import_team` reads it into any StartLab
deployment (another DATA_DIR, the other database backend, the same one under a new name).

The archive is a zip file. A zip has a central directory: the import reads the manifest,
checks it (format, database revision, names and emails already taken, every listed file
present) before it extracts one byte, and reads each file on its own; each member carries a
CRC on top of the manifest's sha256. A tar would have to be read through to find the
manifest, and a compressed tar cannot be read by member. Parquet and NumPy files are stored
as they are (already compressed), everything else deflated.

    manifest.json
    files/<path under DATA_DIR/files, as the exporting deployment stored it>
        files/raw/<team>/<sha256>                       raw uploads, byte for byte
        files/streams/<team>/<recording>/<name>.parquet parsed streams
        files/results/<team>/<job>/...                  every job's result folder
        files/solutions/<team>/<signature>/<entry>      the team's solution store

manifest.json holds `format`, `format_version`, the Alembic revision the database was at
(`alembic_revision`), the StartLab version, the export time, the team's row, the rows of
every team-owned table by table name (JSON values; datetimes in ISO 8601) and the list of
files with their sha256 and size. Not in the archive: API and session tokens (secrets keyed
by the deployment's SECRET_KEY: only an HMAC is stored, which would not verify elsewhere;
users log in with their passwords, whose hashes travel, and issue new tokens), and
files/derived/ (a cache, made again on first use).

The import gives every row a new id and rewrites every reference and stored path to it, in
one database transaction: the files are extracted and checked first (the sha256 and size of
every file; a raw file's name is its sha256), then the rows are inserted, the files moved into
place and the transaction committed. Any failure rolls the rows back and removes every file
and folder it made. A job still queued or running at export is imported `failed` with the
error "imported while running" (its status event says so too): no worker of the importing
deployment was sent it, and its lease names a worker of the exporting one. An archive of a
newer format version or of a database revision this code does not know is refused; one of
an older revision is read with the columns it lacks at their defaults (a later migration
that rewrites stored values must convert older archives here as well).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import uuid
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from sqlalchemy import Connection, bindparam, insert, select, update
from sqlalchemy.exc import IntegrityError

from backend import __version__
from backend.db.engine import get_engine
from backend.db.migrate import alembic_config, current_revision, head_revision
from backend.db.models import Job, JobEvent, JobStatus, Team, User
from backend.settings import Settings
from backend.storage import CHUNK, result_dir, solution_store_dir
from backend.transfer.rows import (
    TEAM,
    ArchiveInconsistent,
    IdMaps,
    Row,
    from_json,
    late_json,
    references,
    relocate,
    remap,
    remap_json,
    team_tables,
    to_json,
)

FORMAT = "startlab-team-archive"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
FILES = "files/"
RUNNING_ERROR = "imported while running"
STORED_SUFFIXES = (".parquet", ".npz", ".gz", ".zip", ".png")  # already compressed


class TransferError(RuntimeError):
    """The export or import cannot be done; the message says why and what to do."""


@dataclass
class Report:
    """What an export wrote or an import read."""

    team: str
    team_id: int
    revision: str
    rows: dict[str, int]
    files: int
    bytes: int
    failed_jobs: list[int] = field(default_factory=list)  # import: queued/running at export


# ---------------------------------------------------------------------------------- export


def export_team(settings: Settings, team: str | int, path: Path) -> Report:
    """Write team `team` (its name, or its id) of the deployment to the archive `path`
    (replaced atomically: a failed export leaves no partial file)."""
    url = settings.effective_database_url
    revision = _require_head(url)
    with _snapshot(url) as conn:
        team_row = _find_team(conn, team)
        team_id = team_row["id"]
        tables = {
            t.name: [
                to_json(t, r)
                for r in conn.execute(select(t).where(t.c.team_id == team_id).order_by(t.c.id))
            ]
            for t in team_tables()
        }
    files = _team_files(settings.files_dir, team_id, tables)
    manifest = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "alembic_revision": revision,
        "startlab_version": __version__,
        "exported_at": datetime.now(UTC).isoformat(),
        "team": team_row,
        "tables": tables,
        "files": [],
    }
    size = _write_archive(path, settings.files_dir, files, manifest)
    rows = {TEAM: 1, **{name: len(r) for name, r in tables.items()}}
    return Report(team_row["name"], team_id, revision, rows, len(files), size)


def _require_head(url: str) -> str:
    current, head = current_revision(url), head_revision()
    if current != head:
        raise TransferError(
            f"the database is at revision {current or '(empty)'} but this version of StartLab "
            f"needs {head}: run `startlab db upgrade` first"
        )
    return head


@contextmanager
def _snapshot(url: str) -> Iterator[Connection]:
    """One consistent view of the team for the whole export: a worker may write job events
    meanwhile, and an event of a job the export did not see would not import."""
    with get_engine(url).connect() as conn:
        if conn.dialect.name == "postgresql":
            conn.execution_options(isolation_level="REPEATABLE READ")
        else:
            # pysqlite opens a transaction only before a write; open it now so that every
            # SELECT reads the same WAL snapshot
            conn.exec_driver_sql("BEGIN")
        try:
            yield conn
        finally:
            conn.rollback()


def _find_team(conn: Connection, team: str | int) -> Row:
    table = Team.__table__
    row = conn.execute(select(table).where(table.c.name == str(team))).first()
    if row is None and str(team).isdigit():
        row = conn.execute(select(table).where(table.c.id == int(team))).first()
    if row is None:
        raise TransferError(f"no team named {team!r} (nor with that id) in this database")
    return to_json(table, row)


def _team_files(files_dir: Path, team_id: int, tables: dict[str, list[Row]]) -> list[str]:
    """The team's stored files, relative to files_dir: what its recordings and streams point
    at, every job's result folder and the solution store. A missing recorded file fails the
    export (the archive would not be the team)."""
    named: set[str] = set()
    for table in ("recording", "stream"):
        for row in tables.get(table, []):
            if not (files_dir / row["storage_path"]).is_file():
                raise TransferError(
                    f"{table} {row['id']}'s file {row['storage_path']} is missing from "
                    f"{files_dir}; the team cannot be exported whole"
                )
            named.add(row["storage_path"])
    folders = [result_dir(files_dir, team_id, row["id"]) for row in tables.get("job", [])]
    folders.append(solution_store_dir(files_dir, team_id))
    for folder in folders:
        if folder.is_dir():
            named.update(
                p.relative_to(files_dir).as_posix() for p in folder.rglob("*") if p.is_file()
            )
    return sorted(named)


def _write_archive(path: Path, files_dir: Path, files: list[str], manifest: dict) -> int:
    """Write the files then the manifest (with the files' sha256, computed while copying);
    returns the bytes of file content written."""
    path.parent.mkdir(parents=True, exist_ok=True)
    part = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.part")
    total = 0
    try:
        with zipfile.ZipFile(part, "w", allowZip64=True, strict_timestamps=False) as zf:
            for rel in files:
                entry = _add_file(zf, files_dir / rel, FILES + rel)
                manifest["files"].append({"path": rel, **entry})
                total += entry["size"]
            zf.writestr(
                MANIFEST,
                json.dumps(manifest, indent=1, ensure_ascii=False),
                compress_type=zipfile.ZIP_DEFLATED,
            )
        part.replace(path)
    except BaseException:
        part.unlink(missing_ok=True)
        raise
    return total


def _add_file(zf: zipfile.ZipFile, src: Path, name: str) -> dict[str, Any]:
    info = zipfile.ZipInfo.from_file(src, name, strict_timestamps=False)
    stored = src.suffix.lower() in STORED_SUFFIXES
    info.compress_type = zipfile.ZIP_STORED if stored else zipfile.ZIP_DEFLATED
    digest, size = hashlib.sha256(), 0
    with src.open("rb") as fh, zf.open(info, "w", force_zip64=info.file_size > 2**31) as out:
        while chunk := fh.read(CHUNK):
            digest.update(chunk)
            size += len(chunk)
            out.write(chunk)
    return {"sha256": digest.hexdigest(), "size": size}


# ---------------------------------------------------------------------------------- import


def import_team(settings: Settings, path: Path, team_name: str | None = None) -> Report:
    """Read the archive `path` into the deployment as a new team (named `team_name`, or as
    it was). Refused, with nothing written, when the team's name or a user's email is taken,
    the archive is damaged, or it is newer than this code."""
    url = settings.effective_database_url
    _require_head(url)
    try:
        zf = zipfile.ZipFile(path)
    except (OSError, zipfile.BadZipFile) as exc:
        raise TransferError(f"{path} is not a readable archive: {exc}") from exc
    with zf:
        manifest = _read_manifest(zf, path)
        name = (team_name if team_name is not None else manifest["team"]["name"]).strip()
        if not name or len(name) > 200:
            raise TransferError("a team name has 1 to 200 characters")
        with get_engine(url).connect() as conn:
            _check_free(
                conn, name, [u["email"] for u in manifest["tables"].get("user_account", [])]
            )
        with _Files(settings.files_dir) as files:
            for entry in manifest["files"]:
                files.stage(zf, entry)
            team_id, failed = _insert_and_place(url, manifest, name, files)
    rows = {TEAM: 1, **{t: len(r) for t, r in manifest["tables"].items()}}
    size = sum(e["size"] for e in manifest["files"])
    revision = manifest["alembic_revision"]
    return Report(name, team_id, revision, rows, len(manifest["files"]), size, failed)


def _read_manifest(zf: zipfile.ZipFile, path: Path) -> dict[str, Any]:
    try:
        manifest = json.loads(zf.read(MANIFEST))
    except KeyError:
        raise TransferError(f"{path} is not a StartLab team archive (no {MANIFEST})") from None
    except (ValueError, zipfile.BadZipFile) as exc:
        raise TransferError(f"{path}: {MANIFEST} is damaged: {exc}") from exc
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise TransferError(f"{path} is not a StartLab team archive")
    version = manifest.get("format_version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise TransferError(
            f"{path} has archive format version {version}; this version of StartLab reads "
            f"up to {FORMAT_VERSION}: import it with a newer StartLab"
        )
    revision = manifest.get("alembic_revision")
    if revision not in _known_revisions():
        raise TransferError(
            f"{path} was written by a StartLab whose database is at revision {revision}, "
            f"which this version does not know (its newest is {head_revision()}): import it "
            "with a newer StartLab"
        )
    known = {t.name for t in team_tables()}
    unknown = sorted(set(manifest.get("tables", {})) - known)
    if unknown:
        raise TransferError(
            f"{path} holds tables this version of StartLab does not know: {unknown}"
        )
    _check_rows_have_files(manifest, path)
    names = set(zf.namelist())
    missing = [e["path"] for e in manifest.get("files", []) if FILES + e["path"] not in names]
    if missing:
        raise TransferError(f"{path} lacks files its manifest lists: {', '.join(missing[:5])}")
    return manifest


def _check_rows_have_files(manifest: dict[str, Any], path: Path) -> None:
    """Every recording's raw file and every stream's Parquet file is in the archive, and a
    raw file is the content its recordings name (their sha256)."""
    sha = {e["path"]: e["sha256"] for e in manifest.get("files", [])}
    for table in ("recording", "stream"):
        for row in manifest["tables"].get(table, []):
            stored = row.get("storage_path")
            if stored not in sha:
                raise TransferError(f"{path} lacks the file of {table} {row.get('id')}: {stored}")
            if table == "recording" and sha[stored] != row.get("sha256"):
                raise TransferError(
                    f"{path}: recording {row.get('id')} ({row.get('original_filename')}) has "
                    f"sha256 {row.get('sha256')} but its file {stored} is listed with another"
                )


def _known_revisions() -> set[str]:
    from alembic.script import ScriptDirectory

    script = ScriptDirectory.from_config(alembic_config("sqlite://"))
    return {s.revision for s in script.walk_revisions()}


def _check_free(conn: Connection, name: str, emails: list[str]) -> None:
    """The team's name and its users' emails must be free (emails are unique across
    every team); both problems are named at once."""
    problems = []
    if conn.scalar(select(Team.id).where(Team.name == name)) is not None:
        problems.append(
            f"a team named {name!r} already exists in this database: import the archive "
            "under another name (--team-name NEW)"
        )
    taken = sorted(conn.scalars(select(User.email).where(User.email.in_(emails)))) if emails else []
    if taken:
        problems.append(
            "users with these emails already exist in this database (an email is one account "
            f"across every team): {', '.join(taken)}"
        )
    if problems:
        raise TransferError("; ".join(problems) + "; nothing was imported")


def _insert_and_place(
    url: str, manifest: dict[str, Any], name: str, files: _Files
) -> tuple[int, list[int]]:
    """The rows in one transaction; the files moved into place before it commits (and
    removed again if anything fails)."""
    old_team = manifest["team"]["id"]
    try:
        with get_engine(url).begin() as conn:
            team_id = _insert_team(conn, manifest["team"], name)
            maps, failed = _insert_rows(conn, manifest["tables"], old_team, team_id)
            for entry in manifest["files"]:
                files.place(entry, relocate(entry["path"], maps, old_team, team_id))
    except IntegrityError as exc:
        files.undo()
        raise TransferError(
            f"the database refused the rows (a team or user created meanwhile?): {exc.orig}"
        ) from exc
    except (ArchiveInconsistent, ValueError) as exc:
        files.undo()
        raise TransferError(f"the archive is inconsistent: {exc}") from exc
    except BaseException:
        files.undo()
        raise
    return team_id, failed


def _insert_team(conn: Connection, team: Row, name: str) -> int:
    table = Team.__table__
    row = from_json(table, {k: v for k, v in team.items() if k != "id"})
    return conn.execute(
        insert(table).values(**{**row, "name": name}).returning(table.c.id)
    ).scalar_one()


def _insert_rows(
    conn: Connection, tables: dict[str, list[Row]], old_team: int, team_id: int
) -> tuple[IdMaps, list[int]]:
    maps: IdMaps = {}
    failed: list[int] = []
    for table in team_tables():
        rows = [from_json(table, r) for r in tables.get(table.name, [])]
        own = [c for c, target in references(table).items() if target == table.name]
        params = []
        for row in rows:
            new = remap_json(table.name, remap(table, row, maps, team_id, skip=own), maps)
            if "storage_path" in new and new["storage_path"] is not None:
                new["storage_path"] = relocate(new["storage_path"], maps, old_team, team_id)
            if table.name == Job.__tablename__ and not JobStatus(new["status"]).terminal:
                new.update(
                    status=JobStatus.failed, error=RUNNING_ERROR, finished_at=datetime.now(UTC)
                )
                failed.append(row["id"])
            params.append(new)
        maps[table.name] = _insert_many(conn, table, rows, params)
        for column in own:  # a sweep's children point at their parent, inserted with them
            _set_own_references(conn, table, column, rows, maps[table.name])
    _fix_late_references(conn, tables, maps)
    failed = [maps["job"][j] for j in failed]
    _note_failed(conn, failed, team_id)
    return maps, failed


def _fix_late_references(conn: Connection, tables: dict[str, list[Row]], maps: IdMaps) -> None:
    for table in team_tables():
        for row in tables.get(table.name, []):
            if changed := late_json(table.name, row, maps):
                new_id = maps[table.name][row["id"]]
                conn.execute(update(table).where(table.c.id == new_id).values(**changed))


def _insert_many(conn: Connection, table: Any, rows: list[Row], params: list[Row]) -> dict:
    if not params:
        return {}
    stmt = insert(table).returning(table.c.id, sort_by_parameter_order=True)
    new_ids = conn.execute(stmt, params).scalars().all()
    return dict(zip((r["id"] for r in rows), new_ids, strict=True))


def _set_own_references(
    conn: Connection, table: Any, column: str, rows: list[Row], ids: dict[int, int]
) -> None:
    pairs = []
    for row in rows:
        if row.get(column) is None:
            continue
        if row[column] not in ids:
            raise ArchiveInconsistent(
                f"{table.name} {row['id']} refers to {table.name} {row[column]}, which the "
                "archive does not hold"
            )
        pairs.append({"b_id": ids[row["id"]], "b_ref": ids[row[column]]})
    if pairs:
        stmt = update(table).where(table.c.id == bindparam("b_id"))
        conn.execute(stmt.values({column: bindparam("b_ref")}), pairs)


def _note_failed(conn: Connection, job_ids: list[int], team_id: int) -> None:
    if job_ids:
        data = {"status": JobStatus.failed.value, "error": RUNNING_ERROR}
        rows = [{"team_id": team_id, "job_id": j, "kind": "status", "data": data} for j in job_ids]
        conn.execute(insert(JobEvent.__table__), rows)


class _Files:
    """The import's files: extracted and checked into a staging folder under files/tmp,
    then moved into place; on failure (`undo`) every file and folder made is removed."""

    def __init__(self, files_dir: Path) -> None:
        self.files_dir = files_dir
        self.made: list[Path] = []  # files and folders created, in creation order
        self.staged: dict[str, Path] = {}
        self.staging = files_dir / "tmp" / f"import-{uuid.uuid4().hex[:12]}"

    def __enter__(self) -> _Files:
        self._mkdirs(self.staging)
        return self

    def __exit__(self, *exc: object) -> None:
        shutil.rmtree(self.staging, ignore_errors=True)
        tmp = self.staging.parent
        if tmp in self.made and not any(tmp.iterdir()):
            tmp.rmdir()

    def stage(self, zf: zipfile.ZipFile, entry: dict[str, Any]) -> None:
        """Extract one file, refusing it unless its size and sha256 are the manifest's (and,
        for a raw upload, the sha256 its name and its recordings give)."""
        rel = entry["path"]
        dest = self.staging / str(len(self.staged))
        digest, size = hashlib.sha256(), 0
        try:
            with zf.open(FILES + rel) as src, dest.open("wb") as out:
                while chunk := src.read(CHUNK):
                    size += len(chunk)
                    if size > entry["size"]:
                        break
                    digest.update(chunk)
                    out.write(chunk)
        except (zipfile.BadZipFile, OSError, EOFError) as exc:
            raise TransferError(
                f"the archive's file {rel} is damaged ({exc}); nothing was imported"
            ) from exc
        named = rel.rsplit("/", 1)[-1] if rel.startswith("raw/") else entry["sha256"]
        if (
            size != entry["size"]
            or digest.hexdigest() != entry["sha256"]
            or named != entry["sha256"]
        ):
            raise TransferError(
                f"the archive's file {rel} is corrupted (its sha256 or size is not the "
                "recorded one); nothing was imported"
            )
        self.staged[rel] = dest

    def place(self, entry: dict[str, Any], target_rel: str) -> None:
        target = self.files_dir / target_rel
        if target.exists():
            # raw files are stored once per content: the same bytes may be there already
            if _sha256(target) == entry["sha256"]:
                return
            raise TransferError(f"{target} exists already and holds other bytes; remove it first")
        self._mkdirs(target.parent)
        os.replace(self.staged[entry["path"]], target)
        self.made.append(target)

    def undo(self) -> None:
        """Remove the files placed and the folders made for them (the staging folder goes
        on exit); a folder something else wrote into meanwhile stays."""
        for p in reversed(self.made):
            if p in (self.staging, self.staging.parent):
                continue
            if p.is_dir():
                with suppress(OSError):
                    p.rmdir()
            else:
                p.unlink(missing_ok=True)

    def _mkdirs(self, folder: Path) -> None:
        missing = []
        while not folder.exists():
            missing.append(folder)
            folder = folder.parent
        for p in reversed(missing):
            p.mkdir()
            self.made.append(p)


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        while chunk := fh.read(CHUNK):
            digest.update(chunk)
    return digest.hexdigest()
