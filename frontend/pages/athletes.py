"""Athletes: the list, a new athlete, an athlete's record (its body fields are the settings
contract's AthleteBody: the contract's refusals appear next to the field) and sessions."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request
from fastapi.responses import RedirectResponse, Response
from pydantic import ValidationError

from backend.athletes import service
from backend.athletes.schemas import AthleteIn
from backend.db.models import Athlete, TrainingSession
from backend.http.deps import DB, get_owned, scoped
from backend.trials.service import create_session
from frontend.session import PageUser
from frontend.web import render
from worker.sim.names import C1_GROUPS, JOINTS, SEGMENTS

router = APIRouter(include_in_schema=False)
SEGMENT_FIELDS = ("length", "mass", "com", "inertia")
SEGMENT_UNITS = {"length": "m", "mass": "kg", "com": "m", "inertia": "kg·m²"}
TEXT_FIELDS = ("name", "sex", "notes")


def record_from_form(form: dict[str, str]) -> dict[str, Any]:
    """The athlete record a form describes (empty inputs left out)."""
    data: dict[str, Any] = {k: form.get(k, "") for k in TEXT_FIELDS}
    for k in ("height_m", "mass_kg"):
        if form.get(k, "").strip():
            data[k] = _num(form[k])
    segments: dict[str, dict[str, float]] = {}
    for seg in SEGMENTS:
        for f in SEGMENT_FIELDS:
            text = form.get(f"segments.{seg}.{f}", "").strip()
            if text:
                segments.setdefault(seg, {})[f] = _num(text)
    strength: dict[str, dict[str, float]] = {"left": {}, "right": {}, "c1": {}}
    for side in ("left", "right"):
        for j in JOINTS:
            text = form.get(f"strength.{side}.{j}", "").strip()
            if text:
                strength[side][j] = _num(text)
    for g in C1_GROUPS:
        text = form.get(f"strength.c1.{g}", "").strip()
        if text:
            strength["c1"][g] = _num(text)
    data.update(segments=segments, strength=strength)
    return data


def _num(text: str) -> float | str:
    try:
        return float(text.replace(",", "."))
    except ValueError:
        return text  # the contract names it: "Input should be a valid number"


def errors_of(exc: ValidationError) -> tuple[dict[str, str], list[str]]:
    """(field path -> message, messages no single field owns)."""
    fields, loose = {}, []
    for e in exc.errors():
        path = ".".join(str(p) for p in e["loc"])
        msg = e["msg"].removeprefix("Value error, ")
        if path:
            fields[path] = msg
        else:
            loose.append(msg)
    return fields, loose


def _form_page(request: Request, values: dict, errors: dict, loose: list, **ctx: Any) -> Response:
    return render(
        request,
        "athlete_form.html",
        v=values,
        errors=errors,
        loose=loose,
        open_segments=any(k.startswith("segments") for k in errors),
        open_strength=any(k.startswith("strength") for k in errors),
        segments=SEGMENTS,
        segment_fields=SEGMENT_FIELDS,
        segment_units=SEGMENT_UNITS,
        joints=JOINTS,
        c1_groups=C1_GROUPS,
        **ctx,
    )


@router.get("/athletes")
def athletes(request: Request, user: PageUser, db: DB) -> Response:
    rows = list(db.scalars(scoped(Athlete, user).order_by(Athlete.name)))
    return render(request, "athletes.html", athletes=[service.out(a) for a in rows])


@router.get("/athletes/new")
def new_athlete(request: Request, user: PageUser) -> Response:
    blank = {"sex": "male", "segments": {}, "strength": {}}
    return _form_page(request, blank, {}, [], title="New athlete", action="/athletes")


@router.post("/athletes")
async def create_athlete(request: Request, user: PageUser, db: DB) -> Response:
    data = record_from_form(dict(await request.form()))
    try:
        record = AthleteIn.model_validate(data)
    except ValidationError as exc:
        errors, loose = errors_of(exc)
        return _form_page(request, data, errors, loose, title="New athlete", action="/athletes")
    athlete = service.create(db, user, record)
    return RedirectResponse(f"/athletes/{athlete.id}", status_code=303)


@router.get("/athletes/{athlete_id}")
def athlete_page(request: Request, athlete_id: int, user: PageUser, db: DB) -> Response:
    athlete = get_owned(db, Athlete, athlete_id, user)
    sessions = list(
        db.scalars(
            scoped(TrainingSession, user)
            .where(TrainingSession.athlete_id == athlete_id)
            .order_by(TrainingSession.date.desc())
        )
    )
    return render(request, "athlete.html", athlete=service.out(athlete), sessions=sessions)


@router.get("/athletes/{athlete_id}/edit")
def edit_athlete(request: Request, athlete_id: int, user: PageUser, db: DB) -> Response:
    athlete = get_owned(db, Athlete, athlete_id, user)
    values = service.row_fields(athlete)
    return _form_page(
        request, values, {}, [], title=f"Edit {athlete.name}", action=f"/athletes/{athlete_id}"
    )


@router.post("/athletes/{athlete_id}")
async def update_athlete(request: Request, athlete_id: int, user: PageUser, db: DB) -> Response:
    athlete = get_owned(db, Athlete, athlete_id, user)
    data = record_from_form(dict(await request.form()))
    try:
        record = AthleteIn.model_validate(data)
    except ValidationError as exc:
        errors, loose = errors_of(exc)
        return _form_page(
            request,
            data,
            errors,
            loose,
            title=f"Edit {athlete.name}",
            action=f"/athletes/{athlete_id}",
        )
    service.update(athlete, record)
    return RedirectResponse(f"/athletes/{athlete_id}", status_code=303)


@router.post("/athletes/{athlete_id}/sessions")
async def add_session(request: Request, athlete_id: int, user: PageUser, db: DB) -> Response:
    get_owned(db, Athlete, athlete_id, user)
    form = await request.form()
    session = create_session(
        db, user, athlete_id, location=str(form.get("location", ""))[:200], notes=""
    )
    return RedirectResponse(f"/sessions/{session.id}", status_code=303)
