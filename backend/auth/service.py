"""Password login and sessions, shared by the REST API and the browser login."""

from __future__ import annotations

import hashlib
import logging
from datetime import timedelta

import redis
from sqlalchemy import select, update
from sqlalchemy.orm import Session

from backend.auth.passwords import verify_password
from backend.auth.tokens import issue_token, token_digest
from backend.db.models import ApiToken, TokenKind, User
from backend.settings import Settings, redis_client_url

log = logging.getLogger(__name__)


def authenticate(db: Session, email: str, password: str) -> User | None:
    """The active user with this email and password, else None. An unknown email costs a
    password verification too (verify_password's dummy hash): no enumeration by timing."""
    user = db.scalar(select(User).where(User.email == email.strip().lower()))
    ok = verify_password(user.password_hash if user is not None else None, password)
    if user is None or not user.is_active or not ok:
        return None
    return user


class TooManyAttempts(Exception):
    """Login refused for a while after repeated failures (answer 429 with Retry-After)."""

    def __init__(self, retry_after_s: int) -> None:
        super().__init__(f"too many failed logins; try again in {retry_after_s // 60 + 1} min")
        self.retry_after_s = retry_after_s


LOGIN_FAILURES = 10  # per account and per address, within LOGIN_WINDOW_S
LOGIN_WINDOW_S = 15 * 60


def _counters(settings: Settings, email: str, address: str) -> list[str]:
    digest = hashlib.sha256(email.strip().lower().encode()).hexdigest()[:32]
    base = f"startlab:{settings.queue}:login"
    return [f"{base}:account:{digest}", f"{base}:address:{address}"]


def _redis(settings: Settings):  # noqa: ANN202
    return redis.Redis.from_url(redis_client_url(settings.effective_redis_url), socket_timeout=2)


def log_in(db: Session, settings: Settings, email: str, password: str, address: str) -> User | None:
    """authenticate() behind a failure counter per account and per client address (Redis,
    shared by every API process): after LOGIN_FAILURES failures within LOGIN_WINDOW_S either
    is refused until the window passes, the right password included. Redis unreachable:
    logins still work (logged), as the rest of the API does without the broker."""
    keys = _counters(settings, email, address)
    try:
        client = _redis(settings)
        counts = client.mget(keys)
        if any(int(c or 0) >= LOGIN_FAILURES for c in counts):
            wait = max(int(client.ttl(k)) for k, c in zip(keys, counts, strict=True) if c)
            raise TooManyAttempts(max(wait, 1))
    except redis.RedisError as exc:
        log.warning("login rate limit unavailable (%s); login allowed", exc)
        client = None
    user = authenticate(db, email, password)
    if user is None and client is not None:
        try:
            with client.pipeline() as pipe:
                for k in keys:  # the window starts at the first failure (Redis >= 2.6)
                    pipe.set(k, 0, ex=LOGIN_WINDOW_S, nx=True)
                    pipe.incr(k)
                pipe.execute()
        except redis.RedisError as exc:
            log.warning("login failure not counted (%s)", exc)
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
