"""Password login and sessions, shared by the REST API and the browser login."""

from __future__ import annotations

from datetime import timedelta

from sqlalchemy import select, update
from sqlalchemy.orm import Session

from backend.auth.passwords import verify_password
from backend.auth.tokens import issue_token, token_digest
from backend.db.models import ApiToken, TokenKind, User
from backend.settings import Settings


def authenticate(db: Session, email: str, password: str) -> User | None:
    """The active user with this email and password, else None."""
    user = db.scalar(select(User).where(User.email == email.strip().lower()))
    if user is None or not user.is_active or not verify_password(user.password_hash, password):
        return None
    return user


def start_session(db: Session, user: User, settings: Settings) -> tuple[str, ApiToken]:
    """A session token (expires after SESSION_TOKEN_HOURS): the plain value (once) and its row."""
    lifetime = timedelta(hours=settings.session_token_hours)
    return issue_token(db, user, TokenKind.session, settings.secret_key, lifetime=lifetime)


def end_session(db: Session, token: str, settings: Settings) -> None:
    """Revoke a session token at once (logout)."""
    if token:
        db.execute(
            update(ApiToken)
            .where(ApiToken.token_hash == token_digest(settings.secret_key, token))
            .values(revoked=True)
        )
