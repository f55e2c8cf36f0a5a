"""Creating teams and users (CLI, demo seed, tests share this)."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from backend.auth.passwords import hash_password
from backend.db.models import Role, Team, User


def get_or_create_team(db: Session, name: str) -> Team:
    team = db.scalar(select(Team).where(Team.name == name))
    if team is None:
        team = Team(name=name)
        db.add(team)
        db.flush()
    return team


def create_user(
    db: Session, team: Team, email: str, password: str, name: str = "", role: Role = Role.coach
) -> User:
    email = email.strip().lower()
    if "@" not in email:
        raise ValueError(f"not an email address: {email!r}")
    if db.scalar(select(User).where(User.email == email)) is not None:
        raise ValueError(f"a user with email {email} already exists")
    user = User(
        team_id=team.id,
        email=email,
        name=name,
        role=role,
        password_hash=hash_password(password, email),
    )
    db.add(user)
    db.flush()
    return user
