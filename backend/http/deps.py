"""Request dependencies: settings, database session, the authenticated user and team scope."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Annotated, TypeVar

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer
from sqlalchemy import Select, select
from sqlalchemy.orm import Session

from backend.auth.tokens import resolve_token
from backend.db.engine import get_sessionmaker
from backend.db.models import TeamOwned, User
from backend.settings import Settings

_bearer = HTTPBearer(auto_error=False)
T = TypeVar("T", bound=TeamOwned)


def get_app_settings(request: Request) -> Settings:
    return request.app.state.settings


def get_db(request: Request) -> Iterator[Session]:
    settings: Settings = request.app.state.settings
    db = get_sessionmaker(settings.effective_database_url)()
    try:
        yield db
        db.commit()
    except BaseException:
        db.rollback()
        raise
    finally:
        db.close()


# scope="function": commit when the endpoint returns, before the response is sent (the
# default, "request", commits after it: a client acting on the response raced the commit).
DB = Annotated[Session, Depends(get_db, scope="function")]
AppSettings = Annotated[Settings, Depends(get_app_settings)]


def current_user(
    db: DB,
    settings: AppSettings,
    creds: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> User:
    if creds is None or creds.scheme.lower() != "bearer":
        raise HTTPException(
            401,
            "Log in (POST /api/auth/login) and send 'Authorization: Bearer <token>'.",
            headers={"WWW-Authenticate": "Bearer"},
        )
    user = resolve_token(db, creds.credentials, settings.secret_key)
    if user is None:
        raise HTTPException(
            401,
            "The token is invalid, expired or revoked.",
            headers={"WWW-Authenticate": 'Bearer error="invalid_token"'},
        )
    return user


CurrentUser = Annotated[User, Depends(current_user)]


def scoped(model: type[T], user: User) -> Select[tuple[T]]:
    """SELECT of `model` restricted to the caller's team: the only way routes query data."""
    return select(model).where(model.team_id == user.team_id)


def get_owned(db: Session, model: type[T], obj_id: int, user: User) -> T:
    """One row of the caller's team, else 404 (another team's rows are indistinguishable
    from missing ones, so ids leak nothing)."""
    # an id the id columns cannot hold (PostgreSQL INTEGER: 32-bit) names no row
    fits = -(2**31) <= obj_id < 2**31
    row = db.scalar(scoped(model, user).where(model.id == obj_id)) if fits else None
    if row is None:
        raise HTTPException(404, f"{model.__name__.lower()} {obj_id} not found")
    return row
