"""Password login, the current user, API tokens for scripts, and the caller's team and its
coaches (admins add coaches; nobody sees another team)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException, Request, status
from sqlalchemy import select

from backend.auth.schemas import (
    ApiTokenCreated,
    ApiTokenIn,
    ApiTokenOut,
    CoachIn,
    LoginIn,
    MemberIn,
    TeamOut,
    TokenOut,
    UserOut,
)
from backend.auth.service import TooManyAttempts, end_session, log_in, start_session
from backend.auth.tokens import issue_token
from backend.auth.users import create_user
from backend.db.models import ApiToken, Role, Team, TokenKind, User
from backend.http.deps import DB, AppSettings, CurrentUser, get_owned, scoped
from backend.http.errors import ApiProblem

router = APIRouter(prefix="/api", tags=["auth"])
team_router = APIRouter(prefix="/api/team", tags=["teams and coaches"])


def client_address(request: Request) -> str:
    return request.client.host if request.client else "unknown"


@router.post(
    "/auth/login",
    response_model=TokenOut,
    responses={
        401: {"description": "wrong email or password"},
        429: {"description": "too many failed logins"},
    },
)
def login(body: LoginIn, request: Request, db: DB, settings: AppSettings) -> TokenOut:
    try:
        user = log_in(db, settings, body.email, body.password, client_address(request))
    except TooManyAttempts as exc:
        raise HTTPException(
            429, str(exc), headers={"Retry-After": str(exc.retry_after_s)}
        ) from None
    if user is None:
        raise HTTPException(401, "Wrong email or password.", headers={"WWW-Authenticate": "Bearer"})
    token, row = start_session(db, user, settings)
    return TokenOut(access_token=token, expires_at=row.expires_at)


@router.post("/auth/logout", status_code=status.HTTP_204_NO_CONTENT)
def logout(request: Request, user: CurrentUser, db: DB, settings: AppSettings) -> None:
    """Revoke the token this request carries, at once (a login token or an API token)."""
    token = request.headers.get("authorization", "").removeprefix("Bearer ").strip()
    end_session(db, token, settings)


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
        # the same answer whichever team holds the address: no account lookup across teams
        raise ApiProblem(409, "Email not available", "this email cannot be used for a new coach")
    try:
        return create_user(
            db, db.get(Team, user.team_id), body.email, body.password, body.name, body.role
        )
    except ValueError as exc:
        raise ApiProblem(422, "Invalid user", str(exc)) from None


@team_router.patch("/users/{user_id}", response_model=UserOut)
def change_member(user_id: int, body: MemberIn, user: CurrentUser, db: DB) -> User:
    """A team admin changes a member's role or access; nobody changes their own (so a team
    always keeps the admin who does it)."""
    if user.role is not Role.admin:
        raise HTTPException(403, "only a team admin can change members")
    member = get_owned(db, User, user_id, user)
    if member.id == user.id:
        raise ApiProblem(409, "Own account", "ask another admin to change your own role or access")
    if body.role is not None:
        member.role = body.role
    if body.is_active is not None:
        member.is_active = body.is_active
    return member
