"""A team's rows as JSON and back, with every primary and foreign key remapped.

The tables and their references are read from the models' metadata rather than listed by
hand, so a column or a team-owned table added later travels in the archive without a change
here: the tables are every table with a `team_id` (in foreign-key order) except
`EXCLUDED`. What cannot be read from the metadata is here by name: which stored paths hold
ids (`relocate`) and which JSON documents quote ids (`remap_json`, and `late_json` for ids
of a table inserted after the row's own).
"""

from __future__ import annotations

import enum
from collections.abc import Iterable
from datetime import datetime
from typing import Any

from sqlalchemy import Column, DateTime, Enum, Table

from backend.db.models import Base

EXCLUDED = {
    # Tokens are secrets tied to the deployment's SECRET_KEY (only an HMAC under it is
    # stored): in another deployment they would not verify, and an archive is no place
    # for credentials. Users log in with their passwords (the hashes travel) and issue new
    # tokens.
    "api_token": "API and session tokens are secrets tied to SECRET_KEY",
}
TEAM = "team"

Row = dict[str, Any]
IdMaps = dict[str, dict[int, int]]  # table -> {id in the archive: id in this database}


class ArchiveInconsistent(ValueError):
    """The archive's rows do not hang together (a reference to a row it does not hold)."""


def team_tables() -> list[Table]:
    """The tables a team's archive holds, parents before children."""
    return [
        t
        for t in Base.metadata.sorted_tables
        if "team_id" in t.c and t.name not in EXCLUDED and t.name != TEAM
    ]


def references(table: Table) -> dict[str, str]:
    """Column -> referenced table, for the foreign keys other than the team's."""
    return {
        c.name: next(iter(c.foreign_keys)).column.table.name
        for c in table.c
        if c.foreign_keys and c.name != "team_id"
    }


def to_json(table: Table, row: Any) -> Row:
    """A database row as JSON values: datetimes in ISO 8601, enums by their stored value."""
    return {c.name: _dump(c, row._mapping[c.name]) for c in table.c}


def _dump(column: Column, value: Any) -> Any:
    if isinstance(value, datetime):
        return value.isoformat()
    if isinstance(value, enum.Enum):
        return value.value
    return value


def from_json(table: Table, row: Row) -> Row:
    """The inverse of `to_json` for the columns the row has (missing ones take the column's
    default when inserted: an archive written before a column existed)."""
    unknown = sorted(set(row) - set(table.c.keys()))
    if unknown:
        raise ArchiveInconsistent(
            f"table {table.name} in the archive has columns this version of StartLab does not "
            f"know: {', '.join(unknown)}"
        )
    return {name: _load(table.c[name], value) for name, value in row.items()}


def _load(column: Column, value: Any) -> Any:
    if value is None:
        return None
    if isinstance(column.type, DateTime) or isinstance(
        getattr(column.type, "impl", None), DateTime
    ):
        return datetime.fromisoformat(value)
    if isinstance(column.type, Enum) and column.type.enum_class is not None:
        return column.type.enum_class(value)
    return value


def remap(table: Table, row: Row, maps: IdMaps, team_id: int, skip: Iterable[str] = ()) -> Row:
    """The row for this database: no id (a new one is given), the new team, and every
    reference through the id map of the table it points at (`skip`: set later)."""
    out = {k: v for k, v in row.items() if k != "id"}
    out["team_id"] = team_id
    for column, target in references(table).items():
        old = row.get(column)
        if column in skip or old is None:
            out[column] = None
            continue
        try:
            out[column] = maps[target][old]
        except KeyError:
            raise ArchiveInconsistent(
                f"{table.name} {row.get('id')} refers to {target} {old}, which the archive "
                "does not hold"
            ) from None
    return out


# top folder under DATA_DIR/files -> the table whose id names its sub-folder (None: none does)
OWNER = {
    "raw": None,  # raw/<team>/<sha256>: content-addressed
    "solutions": None,  # solutions/<team>/<signature>/<entry>
    "streams": "recording",  # streams/<team>/<recording>/<name>.parquet
    "results": "job",  # results/<team>/<job>/...
}


def relocate(path: str, maps: IdMaps, old_team: int, team_id: int) -> str:
    """A path relative to DATA_DIR/files as written by the exporting database, for the
    importing one (the team's, a recording's and a job's ids are part of the layout of
    backend.storage). ValueError for a path outside that layout."""
    parts = path.split("/")
    if any(p in ("", ".", "..") or "\\" in p for p in parts) or len(parts) < 3:
        raise ValueError(f"not a stored file's path: {path!r}")
    top, team, rest = parts[0], parts[1], parts[2:]
    if team != str(old_team):
        raise ValueError(f"{path!r} is not under team {old_team}'s folders")
    if top not in OWNER:
        raise ValueError(f"{path!r} is not in a folder an archive holds")
    if (owner := OWNER[top]) is not None:
        try:
            rest = [str(maps[owner][int(rest[0])]), *rest[1:]]
        except (KeyError, ValueError):
            raise ValueError(f"{path!r} belongs to no {owner} of the archive") from None
    return "/".join([top, str(team_id), *rest])


def remap_json(table: str, row: Row, maps: IdMaps) -> Row:
    """Ids quoted inside JSON documents: a sweep's table names its grid points' jobs, a
    cancel event the user who asked."""
    if table == "result" and row.get("kind") == "sweep" and isinstance(row.get("summary"), dict):
        summary = dict(row["summary"])
        summary["rows"] = [
            {**r, "job_id": maps["job"].get(r.get("job_id"))} if isinstance(r, dict) else r
            for r in summary.get("rows", [])
        ]
        return {**row, "summary": summary}
    data = row.get("data")
    cancel = table == "job_event" and row.get("kind") == "cancel"
    if cancel and isinstance(data, dict) and "requested_by" in data:
        user = maps["user_account"].get(data.get("requested_by"))
        return {**row, "data": {**data, "requested_by": user}}
    return row


def late_json(table: str, row: Row, maps: IdMaps) -> Row:
    """The JSON columns of an inserted row that quote ids of tables inserted after it (an
    athlete's segment sources name the marker recording they were measured on); {} when
    none changes. A recording deleted since is named by its sha256 and file name only."""
    sources = row.get("segment_sources") if table == "athlete" else None
    if not isinstance(sources, dict):
        return {}
    new = {
        name: {**src, "recording_id": maps["recording"].get(src["recording_id"])}
        if isinstance(src, dict) and src.get("recording_id") is not None
        else src
        for name, src in sources.items()
    }
    return {"segment_sources": new} if new != sources else {}
