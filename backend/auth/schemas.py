"""Bodies of login, the current user, API tokens and the team's coaches."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from backend.db.models import Role
from backend.http.bodies import Body, RowOut


class LoginIn(BaseModel):
    email: str = Field(examples=["coach@demo.startlab"])
    password: str = Field(examples=["demo-password"])


class TokenOut(BaseModel):
    access_token: str
    token_type: str = "bearer"
    expires_at: datetime | None = None


class ApiTokenIn(BaseModel):
    name: str = Field(min_length=1, max_length=200, examples=["analysis notebook"])


class ApiTokenOut(RowOut):
    name: str
    created_at: datetime
    last_used_at: datetime | None
    revoked: bool


class ApiTokenCreated(ApiTokenOut):
    token: str = Field(description="shown once; store it now")


class UserOut(RowOut):
    email: str
    name: str
    role: Role
    team_id: int
    is_active: bool = True


class MemberIn(Body):
    """What a team admin may change of a member: the role, or access (inactive: no login,
    every token refused at once)."""

    role: Role | None = None
    is_active: bool | None = None


class TeamOut(RowOut):
    name: str
    members: list[UserOut] = []


class CoachIn(Body):
    email: str = Field(examples=["coach@team.org"])
    name: str = ""
    password: str = Field(min_length=12, description="at least 12 characters, not the email")
    role: Role = Role.coach
