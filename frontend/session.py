"""Browser login: a session cookie and a CSRF token on every unsafe request.

The cookie holds a session token of the REST API's own kind (issued by the same service,
revocable, HMAC-stored), HttpOnly and SameSite=Lax, Secure when the page is served over
https. The CSRF token is an HMAC of the session token: a form sends it as the `csrf` field,
htmx and the page modules as the `X-CSRF-Token` header. Logout revokes the token at once.
"""

from __future__ import annotations

import hashlib
import hmac
from dataclasses import dataclass
from typing import Annotated
from urllib.parse import quote

from fastapi import Depends, HTTPException, Request

from backend.auth.tokens import resolve_token
from backend.db.models import User
from backend.http.deps import DB, AppSettings
from backend.settings import Settings

COOKIE = "startlab_session"
CSRF_HEADER = "X-CSRF-Token"
SAFE_METHODS = {"GET", "HEAD", "OPTIONS"}


@dataclass(frozen=True)
class Identity:
    email: str
    name: str


class LoginRequired(Exception):
    """No valid session: the page answers with the login page (htmx: a redirect header)."""

    def __init__(self, next_url: str) -> None:
        self.next_url = next_url


def csrf_token(settings: Settings, session_token: str) -> str:
    return hmac.new(
        settings.secret_key.encode(), f"csrf:{session_token}".encode(), hashlib.sha256
    ).hexdigest()


def login_url(request: Request) -> str:
    target = request.url.path + (f"?{request.url.query}" if request.url.query else "")
    return f"/login?next={quote(target)}"


async def _sent_csrf(request: Request) -> str:
    if CSRF_HEADER in request.headers:
        return request.headers[CSRF_HEADER]
    content_type = request.headers.get("content-type", "")
    if content_type.startswith(("application/x-www-form-urlencoded", "multipart/form-data")):
        return str((await request.form()).get("csrf", ""))
    return ""


async def page_user(request: Request, db: DB, settings: AppSettings) -> User:
    """The logged-in coach of a page request; an unsafe request must carry the CSRF token."""
    token = request.cookies.get(COOKIE, "")
    user = resolve_token(db, token, settings.secret_key) if token else None
    if user is None:
        raise LoginRequired(login_url(request))
    request.state.csrf = csrf_token(settings, token)
    # what the templates show, read now: an error page is rendered after the database
    # session of the request has ended
    request.state.user = Identity(user.email, user.name)
    if request.method not in SAFE_METHODS:
        sent = await _sent_csrf(request)
        if not hmac.compare_digest(sent, request.state.csrf):
            raise HTTPException(403, "The form has expired or did not come from StartLab.")
    return user


PageUser = Annotated[User, Depends(page_user)]


def set_session_cookie(response, request: Request, token: str, max_age_s: int) -> None:  # noqa: ANN001
    response.set_cookie(
        COOKIE,
        token,
        max_age=max_age_s,
        httponly=True,
        samesite="lax",
        secure=request.url.scheme == "https",
        path="/",
    )


def session_token(request: Request) -> str:
    return request.cookies.get(COOKIE, "")


__all__ = [
    "COOKIE",
    "CSRF_HEADER",
    "LoginRequired",
    "PageUser",
    "csrf_token",
    "page_user",
    "session_token",
    "set_session_cookie",
]
