"""Simulations: the submit forms (fields, defaults, units and bounds from the settings
contract; solver and bicycle folded under "advanced"), sweeps over one or two settings, the
job list, and a job's live progress from its event stream."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Header, Query, Request
from fastapi.responses import RedirectResponse, Response, StreamingResponse
from pydantic import ValidationError
from sqlalchemy import select

from backend.db.models import Athlete, Job, Result, Trial
from backend.http.deps import DB, AppSettings, get_owned, scoped
from backend.http.errors import ApiProblem
from backend.jobs import service
from backend.jobs.events import job_event_stream
from backend.jobs.schemas import JOB_IN
from backend.results.service import preliminary_folder
from frontend.forms import FormError, FormField, attach_errors, fill, form_fields, parse
from frontend.session import PageUser
from frontend.web import render
from worker.problems.contract import SIMULATIONS, SWEEP

router = APIRouter(include_in_schema=False)
KIND_TITLES = {
    "ergometer-predictive": "Ergometer sprint, predictive (Sec. 4.3)",
    "ergometer-tracking": "Ergometer sprint, tracking a trial (Sec. 4.2)",
    "standing-start": "Standing start on the track (Ch. 5)",
    SWEEP: "Sweep: one simulation over a grid of settings",
}
SWEEP_ROWS = 2
# a multi-start is a sweep over the initial guess: the same problem from several starts
MULTISTART = {"grid.0.path": "guess_crank0", "grid.0.values": "45, 60, 75, 90, 105"}


def error_in_words(error: str | None) -> str:
    """A job's failure as a coach reads it (without the exception's class name)."""
    if not error:
        return ""
    head, sep, rest = error.partition(": ")
    return rest if sep and head.isidentifier() else error


def _choices(db: DB, user: PageUser) -> dict[str, Any]:
    return {
        "athletes": list(db.scalars(scoped(Athlete, user).order_by(Athlete.name))),
        "trials": list(db.scalars(scoped(Trial, user).order_by(Trial.id.desc()))),
    }


def _sweep_paths(fields: list[FormField]) -> list[FormField]:
    return [f for f in fields if f.kind in ("number", "integer") and not f.pair]


def _page(
    request: Request, db: DB, user: PageUser, kind: str, of: str, fields, **ctx: Any
) -> Response:  # noqa: ANN001
    return render(
        request,
        "job_new.html",
        kind=kind,
        of=of,
        titles=KIND_TITLES,
        simulations=list(SIMULATIONS),
        main=[f for f in fields if not f.group],
        bicycle=[f for f in fields if f.group == "bicycle"],
        advanced=[f for f in fields if f.group in ("problem", "solver")],
        sweepable=_sweep_paths(fields) if kind == SWEEP else [],
        sweep_rows=range(SWEEP_ROWS),
        **_choices(db, user),
        **ctx,
    )


@router.get("/jobs/new")
def new_job(
    request: Request,
    user: PageUser,
    db: DB,
    kind: str = "ergometer-predictive",
    of: str = "standing-start",
    athlete_id: int | None = None,
    trial_id: int | None = None,
    preset: str = "",
) -> Response:
    if kind not in KIND_TITLES:
        kind = "ergometer-predictive"
    of = of if of in SIMULATIONS else "standing-start"
    fields = form_fields(SIMULATIONS[of if kind == SWEEP else kind])
    form = MULTISTART if kind == SWEEP and preset == "multistart" else {}
    return _page(
        request, db, user, kind, of, fields, athlete_id=athlete_id, trial_id=trial_id, form=form
    )


def _grid(form: dict[str, str], fields: list[FormField]) -> dict[str, list]:
    """The sweep's grid from its rows (a setting and its values, in the form's units)."""
    by_path = {f.path: f for f in fields}
    grid: dict[str, list] = {}
    for i in range(SWEEP_ROWS):
        path, text = form.get(f"grid.{i}.path", ""), form.get(f"grid.{i}.values", "").strip()
        if not path or not text:
            continue
        f = by_path.get(path)
        if f is None:
            raise FormError({f"grid.{i}.path": "not a setting of this simulation"})
        try:
            shown = [float(v) for v in text.replace(";", ",").split(",") if v.strip()]
        except ValueError:
            raise FormError({f"grid.{i}.values": "numbers separated by commas"}) from None
        grid[path] = [int(v) if f.kind == "integer" else f.unit.si_value(v) for v in shown]
    return grid


def _id(text: str) -> int | None:
    return int(text) if text.strip().isdigit() else None


@router.post("/jobs")
async def submit(request: Request, user: PageUser, db: DB, settings: AppSettings) -> Response:
    form = {k: str(v) for k, v in (await request.form()).items()}
    kind = form.get("kind", "")
    if kind not in KIND_TITLES:
        raise ApiProblem(422, "Unknown simulation", f"{kind!r} is not a simulation StartLab runs")
    of = form.get("of", "standing-start") if kind == SWEEP else kind
    if of not in SIMULATIONS:
        raise ApiProblem(422, "Unknown simulation", f"{of!r} is not a simulation StartLab runs")
    fields = form_fields(SIMULATIONS[of])
    athlete_id, trial_id = _id(form.get("athlete_id", "")), _id(form.get("trial_id", ""))
    ctx = {"athlete_id": athlete_id, "trial_id": trial_id, "form": form}
    try:
        job_settings = parse(fields, form)
        if kind == SWEEP:
            job_settings = {"kind": of, "base": job_settings, "grid": _grid(form, fields)}
    except FormError as exc:
        fill(fields, form)
        for f in fields:
            f.error = exc.errors.get(f.path, "")
        return _page(request, db, user, kind, of, fields, messages=list(exc.errors.values()), **ctx)
    body = {"kind": kind, "settings": job_settings, "athlete_id": athlete_id, "trial_id": trial_id}
    try:
        job_in = JOB_IN.validate_python(body)
    except ValidationError as exc:
        fill(fields, form)
        prefix = ("settings", "base") if kind == SWEEP else ("settings",)
        loose = attach_errors(fields, exc, (kind, *prefix))
        return _page(request, db, user, kind, of, fields, messages=loose, **ctx)
    try:
        prepared = service.prepare(db, user, job_in, settings)
        service.check_quota(db, user, settings)
    except ApiProblem as exc:
        fill(fields, form)
        return _page(request, db, user, kind, of, fields, messages=[str(exc.detail)], **ctx)
    job, runnable = service.create_rows(db, user, prepared)
    service.commit_once(db, user.team_id, None)
    service.dispatch(request.app.state.celery, settings, job, runnable)
    return RedirectResponse(f"/jobs/{job.id}", status_code=303)


@router.get("/jobs")
def jobs(
    request: Request, user: PageUser, db: DB, page: Annotated[int, Query(ge=0)] = 0
) -> Response:
    q = scoped(Job, user).where(Job.parent_id.is_(None)).order_by(Job.id.desc())
    rows = list(db.scalars(q.limit(50).offset(50 * page)))
    names = {a.id: a.name for a in db.scalars(scoped(Athlete, user))}
    return render(
        request, "jobs.html", jobs=rows, names=names, page=page, error_in_words=error_in_words
    )


@router.get("/jobs/{job_id}")
def job_page(
    request: Request, job_id: int, user: PageUser, db: DB, settings: AppSettings
) -> Response:
    job = get_owned(db, Job, job_id, user)
    has_result = db.scalar(select(Result.id).where(Result.job_id == job.id)) is not None
    has_preliminary = not has_result and preliminary_folder(settings, job) is not None
    children = list(db.scalars(scoped(Job, user).where(Job.parent_id == job.id).order_by(Job.id)))
    return render(
        request,
        "job.html",
        job=job,
        has_result=has_result,
        has_preliminary=has_preliminary,
        children=children,
        title=KIND_TITLES.get(job.kind, job.kind),
        error=error_in_words(job.error),
        warnings=service.job_warnings(db, job),
        crumbs=[("Simulations", "/jobs")],
    )


@router.post("/jobs/{job_id}/cancel")
def cancel(job_id: int, user: PageUser, db: DB) -> Response:
    job = get_owned(db, Job, job_id, user)
    if not job.status.terminal:
        service.cancel(db, job, user)
    return RedirectResponse(f"/jobs/{job_id}", status_code=303)


@router.get("/jobs/{job_id}/events")
def events(
    job_id: int,
    request: Request,
    user: PageUser,
    db: DB,
    settings: AppSettings,
    last_event_id: Annotated[int, Header(alias="Last-Event-ID", ge=0)] = 0,
) -> StreamingResponse:
    """The job's status and progress as server-sent events (the page's progress bar)."""
    get_owned(db, Job, job_id, user)
    url, team_id = settings.effective_database_url, user.team_id
    db.commit()  # the stream may stay open for hours: end this request's transaction
    return StreamingResponse(
        job_event_stream(url, team_id, job_id, last_event_id, request),
        media_type="text/event-stream",
        headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"},
    )
