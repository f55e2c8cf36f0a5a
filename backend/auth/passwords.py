"""Password hashing with argon2id (argon2-cffi's recommended parameters) and the policy a new
password must meet."""

from __future__ import annotations

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

_hasher = PasswordHasher()
MIN_PASSWORD_LENGTH = 12  # NIST SP 800-63B allows 8; a shared lab machine warrants more
MIN_DISTINCT_CHARACTERS = 5
# verified against when the email is unknown, so that a wrong email costs what a wrong
# password costs (no enumeration by timing)
_DUMMY_HASH = _hasher.hash("startlab-no-such-user")


def password_problem(password: str, email: str = "") -> str | None:
    """Why a new password is refused, in words, or None when it is acceptable."""
    if len(password) < MIN_PASSWORD_LENGTH:
        return f"password must be at least {MIN_PASSWORD_LENGTH} characters"
    if len(set(password.strip())) < MIN_DISTINCT_CHARACTERS:
        return f"password needs at least {MIN_DISTINCT_CHARACTERS} different characters"
    local = email.strip().lower().split("@")[0]
    if local and (local in password.lower() or password.lower() in email.strip().lower()):
        return "password must not contain the email address"
    return None


def hash_password(password: str, email: str = "") -> str:
    problem = password_problem(password, email)
    if problem:
        raise ValueError(problem)
    return _hasher.hash(password)


def verify_password(password_hash: str | None, password: str) -> bool:
    try:
        return _hasher.verify(password_hash or _DUMMY_HASH, password) and bool(password_hash)
    except (VerificationError, InvalidHashError):
        return False
