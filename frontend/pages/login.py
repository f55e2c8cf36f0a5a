"""Login, logout and the start page."""

from __future__ import annotations

from datetime import timedelta
from typing import Annotated

from fastapi import APIRouter, Form, Request
from fastapi.responses import RedirectResponse, Response

from backend.auth.router import client_address
from backend.auth.service import TooManyAttempts, end_session, log_in, start_session
from backend.http.deps import DB, AppSettings
from frontend.session import PageUser, session_token, set_session_cookie
from frontend.web import render

router = APIRouter(include_in_schema=False)


def _safe_next(url: str) -> str:
    # only a path of this site: never an absolute URL (an open redirect)
    return url if url.startswith("/") and not url.startswith("//") else "/"


@router.get("/login")
def login_page(request: Request, next: str = "/") -> Response:  # noqa: A002
    return render(request, "login.html", next=_safe_next(next), user=None)


@router.post("/login")
def login(
    request: Request,
    db: DB,
    settings: AppSettings,
    email: Annotated[str, Form()],
    password: Annotated[str, Form()],
    next: Annotated[str, Form()] = "/",  # noqa: A002
) -> Response:
    try:
        user = log_in(db, settings, email, password, client_address(request))
        status, message, headers = 401, "Wrong email or password.", {}
    except TooManyAttempts as exc:
        user, message = None, f"Too many failed logins: {exc}."
        status, headers = 429, {"Retry-After": str(exc.retry_after_s)}
    if user is None:
        page = render(
            request,
            "login.html",
            status_code=status,
            next=_safe_next(next),
            email=email,
            message=message,
            user=None,
        )
        page.headers.update(headers)
        return page
    token, _ = start_session(db, user, settings)
    response = RedirectResponse(_safe_next(next), status_code=303)
    hours = timedelta(hours=settings.session_token_hours)
    set_session_cookie(response, request, token, int(hours.total_seconds()))
    return response


@router.post("/logout")
def logout(request: Request, user: PageUser, db: DB, settings: AppSettings) -> Response:
    end_session(db, session_token(request), settings)
    response = RedirectResponse("/login", status_code=303)
    response.delete_cookie("startlab_session", path="/")
    return response


@router.get("/")
def home(user: PageUser) -> Response:
    return RedirectResponse("/athletes", status_code=303)
