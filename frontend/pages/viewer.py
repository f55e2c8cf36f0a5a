"""The 3D viewer: viser's prebuilt client under /viewer/, a result's recording (team-scoped by
the dashboard's session cookie: 401 without one, 404 for another team's result) and its
standalone HTML export. The result page embeds the client in a same-origin iframe."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, Depends, HTTPException, Query, Request
from fastapi.responses import FileResponse, HTMLResponse, Response

from backend.db.models import Job, JobStatus, User
from backend.http.deps import DB, AppSettings, scoped
from backend.results.service import result_folder
from backend.viewer.service import (
    Align,
    NoPoints,
    View,
    has_ghost,
    points_of,
    recording_file,
    standalone_html,
    viewer_src,
)
from frontend.session import LoginRequired, page_user

router = APIRouter(include_in_schema=False)


@lru_cache(maxsize=1)
def client_html() -> str:
    """viser's built client (one self-contained file in the pinned wheel). Its notice that
    WebGL renders in software (a laptop without GPU acceleration) would cover the small
    embedded scene, so it is hidden; nothing else of the client changes."""
    import viser

    html = (Path(viser.__file__).parent / "client" / "build" / "index.html").read_text()
    style = "<style>#webgl-software-rendering{display:none!important}</style>"
    return html.replace("</head>", style + "</head>", 1)


@router.get("/viewer/")
def viewer_client() -> HTMLResponse:
    return HTMLResponse(client_html(), headers={"Cache-Control": "public, max-age=86400"})


async def recording_user(request: Request, db: DB, settings: AppSettings) -> User:
    """The coach of a recording request: fetched by the player, so no login redirect."""
    try:
        return await page_user(request, db, settings)
    except LoginRequired:
        raise HTTPException(401, "log in to StartLab to see this recording") from None


RecordingUser = Annotated[User, Depends(recording_user)]


def _name(job: Job) -> str:
    return f"#{job.id} {job.kind}"


def _answer(build, *args):  # noqa: ANN001, ANN002, ANN202
    try:
        return build(*args)
    except NoPoints as e:
        raise HTTPException(404, str(e)) from None


Others = Annotated[list[int], Query(alias="with")]


def requested_view(
    job_id: int,
    user: RecordingUser,
    db: DB,
    settings: AppSettings,
    ghost: bool = True,
    align: Align = "time",
    others: Others = [],  # noqa: B006 - FastAPI reads the default, never mutates it
) -> View:
    """The view a recording request asks for: the result, up to two others, the ghost."""
    _, folder = result_folder(db, job_id, user, settings)
    extra = []
    for other in others[:2]:
        _, f = result_folder(db, other, user, settings)
        extra.append((f, _name(db.get(Job, other))))
    return View(folder, _name(db.get(Job, job_id)), tuple(extra), ghost, align)


RequestedView = Annotated[View, Depends(requested_view)]


@router.get("/results/{job_id}/recording.viser")
def recording(job_id: int, view: RequestedView) -> FileResponse:
    path = _answer(recording_file, view)
    return FileResponse(path, media_type="application/octet-stream")


@router.get("/results/{job_id}/viewer.html")
def standalone(job_id: int, view: RequestedView) -> Response:
    html = _answer(standalone_html, view)
    name = f"startlab-result-{job_id}.html"
    return Response(
        html,
        media_type="text/html",
        headers={"Content-Disposition": f'attachment; filename="{name}"'},
    )


def viewer_context(db: DB, user: User, settings, job: Job, query: dict) -> dict:  # noqa: ANN001
    """What the result page's viewer panel needs (None when the result has no points)."""
    _, folder = result_folder(db, job.id, user, settings)
    try:
        frame = points_of(folder)
    except NoPoints as e:
        return {"missing": str(e)}
    ghost = query.get("ghost", "1") != "0" and has_ghost(folder)
    align = "crank" if query.get("align") == "crank" else "time"
    other = query.get("with")
    params = f"ghost={int(ghost)}&align={align}" + (f"&with={int(other)}" if other else "")
    choices = db.scalars(
        scoped(Job, user)
        .where(Job.kind == job.kind, Job.status == JobStatus.succeeded, Job.id != job.id)
        .order_by(Job.id.desc())
        .limit(20)
    )
    return {
        "src": viewer_src(f"/results/{job.id}/recording.viser?{params}", frame),
        "html": f"/results/{job.id}/viewer.html?{params}",
        "ghost_available": has_ghost(folder),
        "ghost": ghost,
        "align": align,
        "other": int(other) if other else None,
        "choices": list(choices),
    }


__all__ = ["router", "viewer_context"]
