"""Password login, the current user, API tokens for scripts, and the caller's team and its
coaches (admins add coaches; nobody sees another team)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, status
from sqlalchemy import select

from backend.auth.schemas import (
    ApiTokenCreated,
    ApiTokenIn,
    ApiTokenOut,
    CoachIn,
    LoginIn,
    TeamOut,
    TokenOut,
    UserOut,
)
from backend.auth.service import authenticate, start_session
from backend.auth.tokens import issue_token
from backend.auth.users import create_user
from backend.db.models import ApiToken, Role, Team, TokenKind, User
from backend.http.deps import DB, AppSettings, CurrentUser, get_owned, scoped
from backend.http.errors import ApiProblem

router = APIRouter(prefix="/api", tags=["auth"])
team_router = APIRouter(prefix="/api/team", tags=["teams and coaches"])


@router.post("/auth/login", response_model=TokenOut)
def login(body: LoginIn, db: DB, settings: AppSettings) -> TokenOut:
    user = authenticate(db, body.email, body.password)
    if user is None:
        raise HTTPException(401, "Wrong email or password.", headers={"WWW-Authenticate": "Bearer"})
    token, row = start_session(db, user, settings)
    return TokenOut(access_token=token, expires_at=row.expires_at)


@router.get("/me", response_model=UserOut)
def me(user: CurrentUser) -> User:
    return user


@router.post("/tokens", response_model=ApiTokenCreated, status_code=status.HTTP_201_CREATED)
def create_api_token(
    body: ApiTokenIn, user: CurrentUser, db: DB, settings: AppSettings
) -> ApiTokenCreated:
    token, row = issue_token(db, user, TokenKind.api, settings.secret_key, name=body.name)
    return ApiTokenCreated(token=token, **ApiTokenOut.model_validate(row).model_dump())


@router.get("/tokens", response_model=list[ApiTokenOut])
def list_api_tokens(user: CurrentUser, db: DB) -> list[ApiToken]:
    q = scoped(ApiToken, user).where(ApiToken.user_id == user.id, ApiToken.kind == TokenKind.api)
    return list(db.scalars(q.order_by(ApiToken.id)))


@router.delete("/tokens/{token_id}", status_code=status.HTTP_204_NO_CONTENT)
def revoke_api_token(token_id: int, user: CurrentUser, db: DB) -> None:
    row = get_owned(db, ApiToken, token_id, user)
    if row.user_id != user.id:
        raise HTTPException(404, f"apitoken {token_id} not found")
    row.revoked = True


@team_router.get("", response_model=TeamOut)
def my_team(user: CurrentUser, db: DB) -> TeamOut:
    team = db.get(Team, user.team_id)
    members = db.scalars(scoped(User, user).order_by(User.id))
    return TeamOut(id=team.id, name=team.name, members=[UserOut.model_validate(m) for m in members])


@team_router.post("/users", response_model=UserOut, status_code=status.HTTP_201_CREATED)
def add_coach(body: CoachIn, user: CurrentUser, db: DB) -> User:
    if user.role is not Role.admin:
        raise HTTPException(403, "only a team admin can add coaches")
    if db.scalar(select(User).where(User.email == body.email.strip().lower())) is not None:
        raise ApiProblem(409, "User exists", f"a user with email {body.email} already exists")
    try:
        return create_user(
            db, db.get(Team, user.team_id), body.email, body.password, body.name, body.role
        )
    except ValueError as exc:
        raise ApiProblem(422, "Invalid user", str(exc)) from None
