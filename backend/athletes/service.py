"""An athlete row as the simulation's athlete, the checks of the settings contract, and
segment lengths measured from a marker recording."""

from __future__ import annotations

import math
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pandas as pd
from pydantic import ValidationError
from sqlalchemy.orm import Session

from backend.athletes import markers
from backend.athletes.schemas import (
    AthleteIn,
    AthleteOut,
    AthletePatch,
    SegmentsFromMarkersIn,
    SegmentsFromMarkersOut,
)
from backend.db.models import Athlete, Recording, Sex, Stream, Trial, User
from backend.http.deps import get_owned, scoped
from backend.http.errors import ApiProblem, invalid_request
from backend.ingest.parsed import TIME
from worker.sim.anthropometry import AthleteBody

BODY_FIELDS = tuple(AthleteBody.model_fields)


def row_fields(athlete: Athlete) -> dict[str, Any]:
    return {
        "name": athlete.name,
        "sex": Sex(athlete.sex).value,
        "height_m": athlete.height_m,
        "mass_kg": athlete.mass_kg,
        "segments": dict(athlete.segments or {}),
        "strength": dict(athlete.strength or {}),
        "notes": athlete.notes,
    }


def athlete_settings(athlete: Athlete) -> dict[str, Any]:
    """The row's body as job settings (`settings.athlete`); ValueError naming the field the
    contract refuses (a record stored before its bound existed)."""
    data = {k: v for k, v in row_fields(athlete).items() if k in BODY_FIELDS}
    return AthleteBody.model_validate(data).model_dump(mode="json")


def problems(athlete: Athlete) -> list[str]:
    try:
        AthleteIn.model_validate(row_fields(athlete))
    except ValidationError as exc:
        return [
            ".".join(str(p) for p in e["loc"]) + (": " if e["loc"] else "") + e["msg"]
            for e in exc.errors()
        ]
    return []


def merged(athlete: Athlete, patch: AthletePatch) -> AthleteIn:
    """The row with the patch applied, validated as a whole (ValidationError)."""
    return AthleteIn.model_validate({**row_fields(athlete), **patch.model_dump(exclude_unset=True)})


def create(db: Session, user: User, record: AthleteIn) -> Athlete:
    athlete = Athlete(team_id=user.team_id, **record.body())
    db.add(athlete)
    db.flush()
    return athlete


def update(athlete: Athlete, record: AthleteIn) -> None:
    for key, value in record.body().items():
        setattr(athlete, key, value)
    athlete.segment_sources = current_sources(athlete)


def current_sources(athlete: Athlete) -> dict[str, Any]:
    """The segment sources whose recorded length is still the segment's override: a length
    typed in (or removed) since is no longer what the source measured."""
    segments = athlete.segments or {}
    return {
        name: src
        for name, src in (athlete.segment_sources or {}).items()
        if math.isclose(
            (segments.get(name) or {}).get("length", math.nan), src.get("length_m", math.nan)
        )
    }


def out(athlete: Athlete) -> AthleteOut:
    o = AthleteOut.model_validate(athlete)
    o.problems = problems(athlete)
    return o


def _problem(rec: Recording, detail: str, **extra: Any) -> ApiProblem:
    return ApiProblem(
        422,
        "Markers not usable",
        f"recording {rec.id} ({rec.original_filename}): {detail}",
        **extra,
    )


def marker_frame(
    db: Session, user: User, athlete: Athlete, rec: Recording, files_dir: Path
) -> pd.DataFrame:
    """The marker table of `rec`, a recording of one of `athlete`'s trials (422 otherwise)."""
    trial = db.get(Trial, rec.trial_id)
    if trial is None or trial.athlete_id != athlete.id:
        raise _problem(rec, f"is a recording of another athlete's trial, not athlete {athlete.id}")
    streams = list(db.scalars(scoped(Stream, user).where(Stream.recording_id == rec.id)))
    stream = next((s for s in streams if s.name == "markers"), None)
    if stream is None:
        kinds = ", ".join(s.name for s in streams) or "none"
        raise _problem(
            rec, f"has no marker stream (its streams: {kinds}); upload the trial's TRC or C3D"
        )
    return pd.read_parquet(files_dir / stream.storage_path)


def _window(rec: Recording, frame: pd.DataFrame, body: SegmentsFromMarkersIn) -> pd.DataFrame:
    t = frame[TIME]
    keep = pd.Series(True, index=frame.index)
    if body.start_s is not None:
        keep &= t >= body.start_s
    if body.end_s is not None:
        keep &= t <= body.end_s
    if not keep.any():
        raise _problem(
            rec,
            f"no frame between start_s {body.start_s} and end_s {body.end_s} (the recording "
            f"runs {t.min():g}-{t.max():g} s)",
        )
    return frame[keep].reset_index(drop=True)


def _sources(
    rec: Recording, m: markers.Measurement, stored: dict[str, float], window: tuple[float, float]
) -> dict[str, dict[str, Any]]:
    """Per model segment written: what measured it (kept on the athlete)."""
    at = datetime.now(UTC).isoformat()
    out = {}
    for row, length in stored.items():
        segment = "trunk" if row in markers.TRUNK_ROWS else row
        seg = m.segments[segment]
        out[row] = {
            "method": "markers",
            "recording_id": rec.id,
            "recording_sha256": rec.sha256,
            "filename": rec.original_filename,
            "marker_set": m.marker_set,
            "segment": segment,
            "side": seg.side,
            "markers": list(seg.markers),
            "length_m": length,
            "measured_length_m": seg.length_m,
            "spread_m": seg.spread_m,
            "spread": markers.SPREAD,
            "n_frames": seg.n_frames,
            "window_s": list(window),
            "measured_at": at,
        }
    return out


def segments_from_markers(
    db: Session, user: User, athlete: Athlete, body: SegmentsFromMarkersIn, files_dir: Path
) -> SegmentsFromMarkersOut:
    """Measure the segment lengths on the recording's markers and store them as the athlete's
    length overrides (other override fields kept), checked by the settings contract."""
    rec = get_owned(db, Recording, body.recording_id, user)
    frame = _window(rec, marker_frame(db, user, athlete, rec, files_dir), body)
    try:
        m = markers.measure(frame, body.side)
    except markers.MarkersUnmapped as exc:
        raise _problem(rec, str(exc), missing=exc.missing) from None
    scaled = AthleteBody.model_construct(
        sex=Sex(athlete.sex).value, height_m=athlete.height_m, mass_kg=athlete.mass_kg
    ).scaled_table()
    stored = markers.model_lengths(
        {k: v.length_m for k, v in m.segments.items()}, {k: v.length for k, v in scaled.items()}
    )
    segments = {k: dict(v) for k, v in (athlete.segments or {}).items()}
    for row, length in stored.items():
        segments[row] = {**segments.get(row, {}), "length": length}
    try:
        record = AthleteIn.model_validate({**row_fields(athlete), "segments": segments})
    except ValidationError as exc:
        raise invalid_request(exc, [], "Measured segments refused") from None
    update(athlete, record)
    window = (float(frame[TIME].iloc[0]), float(frame[TIME].iloc[-1]))
    athlete.segment_sources = {**athlete.segment_sources, **_sources(rec, m, stored, window)}
    db.flush()
    return SegmentsFromMarkersOut(
        recording_id=rec.id,
        filename=rec.original_filename,
        marker_set=m.marker_set,
        n_frames=m.n_frames,
        window_s=window,
        segments={k: _segment_out(v) for k, v in m.segments.items()},
        not_measured={
            k: {"reason": v.reason, "missing": {s: list(n) for s, n in v.missing.items()}}
            for k, v in m.not_measured.items()
        },
        stored=stored,
        athlete=out(athlete),
    )


def _segment_out(s: markers.SegmentLength) -> dict[str, Any]:
    def side(v: markers.SideLength) -> dict[str, Any]:
        return {
            "length_m": v.length_m,
            "spread_m": v.spread_m,
            "n_frames": v.n_frames,
            "markers": list(v.markers),
        }

    return {
        **side(s),
        "side": s.side,
        "ends": list(s.ends),
        "by_side": {k: side(v) for k, v in s.by_side.items()},
    }
