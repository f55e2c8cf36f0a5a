"""SQLAlchemy 2 models. Every entity but `Team` carries `team_id`: all queries are team-scoped.

Time series never live in rows: a `Recording` points at the verbatim upload on disk (sha256),
a `Stream` at a columnar Parquet file derived from it, a `Result` at its Parquet + JSON.
"""

from __future__ import annotations

import enum
from datetime import UTC, datetime
from typing import Any

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    DateTime,
    Enum,
    Float,
    ForeignKey,
    Integer,
    MetaData,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column, relationship
from sqlalchemy.types import TypeDecorator

# Deterministic constraint names so Alembic migrations are identical on SQLite and PostgreSQL.
NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


def utcnow() -> datetime:
    return datetime.now(UTC)


class UTCDateTime(TypeDecorator[datetime]):
    """Timezone-aware UTC datetimes on every backend (SQLite returns naive values)."""

    impl = DateTime(timezone=True)
    cache_ok = True

    def process_bind_param(self, value: datetime | None, dialect: object) -> datetime | None:
        if value is not None and value.tzinfo is None:
            raise ValueError("naive datetime; use datetime.now(UTC)")
        return value.astimezone(UTC) if value is not None else None

    def process_result_value(self, value: datetime | None, dialect: object) -> datetime | None:
        if value is None:
            return None
        return value.replace(tzinfo=UTC) if value.tzinfo is None else value.astimezone(UTC)


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)
    type_annotation_map = {dict[str, Any]: JSON, datetime: UTCDateTime()}


def _enum(cls: type[enum.Enum], name: str) -> Enum:
    # Store the value strings; native_enum=False keeps SQLite and PostgreSQL schemas alike.
    return Enum(
        cls,
        name=name,
        native_enum=False,
        length=32,
        values_callable=lambda e: [m.value for m in e],
        validate_strings=True,
    )


class Role(enum.StrEnum):
    coach = "coach"
    admin = "admin"


class Sex(enum.StrEnum):
    male = "male"
    female = "female"


class TrialKind(enum.StrEnum):
    ergometer_seated = "ergometer_seated"
    ergometer_standing = "ergometer_standing"
    track_standing_start = "track_standing_start"


class JobStatus(enum.StrEnum):
    queued = "queued"
    running = "running"
    succeeded = "succeeded"
    failed = "failed"
    cancelled = "cancelled"

    @property
    def terminal(self) -> bool:
        return self in (JobStatus.succeeded, JobStatus.failed, JobStatus.cancelled)


class TokenKind(enum.StrEnum):
    session = "session"  # issued by password login, expires
    api = "api"  # for scripts, named, revocable


class Team(Base):
    __tablename__ = "team"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class TeamOwned:
    """Mixin: the owning team. Every scoped query filters on it."""

    team_id: Mapped[int] = mapped_column(ForeignKey("team.id", ondelete="CASCADE"), index=True)


class User(TeamOwned, Base):
    __tablename__ = "user_account"
    id: Mapped[int] = mapped_column(primary_key=True)
    email: Mapped[str] = mapped_column(String(320), unique=True)
    name: Mapped[str] = mapped_column(String(200), default="")
    role: Mapped[Role] = mapped_column(_enum(Role, "role"), default=Role.coach)
    password_hash: Mapped[str | None] = mapped_column(String(200))
    is_active: Mapped[bool] = mapped_column(Boolean, default=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    team: Mapped[Team] = relationship()


class ApiToken(TeamOwned, Base):
    __tablename__ = "api_token"
    id: Mapped[int] = mapped_column(primary_key=True)
    user_id: Mapped[int] = mapped_column(ForeignKey("user_account.id", ondelete="CASCADE"))
    kind: Mapped[TokenKind] = mapped_column(_enum(TokenKind, "token_kind"))
    name: Mapped[str] = mapped_column(String(200), default="")
    # HMAC-SHA256(SECRET_KEY, token): a stolen database does not yield usable tokens.
    token_hash: Mapped[str] = mapped_column(String(64), unique=True)
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    expires_at: Mapped[datetime | None] = mapped_column()
    last_used_at: Mapped[datetime | None] = mapped_column()
    revoked: Mapped[bool] = mapped_column(Boolean, default=False)
    user: Mapped[User] = relationship()


class Athlete(TeamOwned, Base):
    __tablename__ = "athlete"
    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200))
    sex: Mapped[Sex] = mapped_column(_enum(Sex, "sex"))
    height_m: Mapped[float] = mapped_column(Float)
    mass_kg: Mapped[float] = mapped_column(Float)
    # Measured overrides of de Leva segment values, e.g. {"thigh": {"length": 0.45}} (DXA).
    segments: Mapped[dict[str, Any]] = mapped_column(default=dict)
    # Where measured segment values came from, per segment (POST /api/athletes/{id}/segments/
    # from-markers: method, recording, markers, length, spread); a source is dropped when its
    # segment's length is changed otherwise (athletes.service.update).
    segment_sources: Mapped[dict[str, Any]] = mapped_column(default=dict)
    # Joint-strength overrides and per-side scale factors, e.g. {"scale": {"left": 0.93}}.
    strength: Mapped[dict[str, Any]] = mapped_column(default=dict)
    notes: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class TrainingSession(TeamOwned, Base):
    """A testing session (a day at the velodrome or the lab) holding several trials."""

    __tablename__ = "training_session"
    id: Mapped[int] = mapped_column(primary_key=True)
    athlete_id: Mapped[int] = mapped_column(ForeignKey("athlete.id", ondelete="CASCADE"))
    date: Mapped[datetime] = mapped_column(default=utcnow)
    location: Mapped[str] = mapped_column(String(200), default="")
    notes: Mapped[str] = mapped_column(Text, default="")


class Trial(TeamOwned, Base):
    __tablename__ = "trial"
    id: Mapped[int] = mapped_column(primary_key=True)
    session_id: Mapped[int] = mapped_column(ForeignKey("training_session.id", ondelete="CASCADE"))
    athlete_id: Mapped[int] = mapped_column(ForeignKey("athlete.id", ondelete="CASCADE"))
    kind: Mapped[TrialKind] = mapped_column(_enum(TrialKind, "trial_kind"))
    label: Mapped[str] = mapped_column(String(200), default="")
    notes: Mapped[str] = mapped_column(Text, default="")
    created_at: Mapped[datetime] = mapped_column(default=utcnow)


class Recording(TeamOwned, Base):
    """One uploaded file, kept verbatim on disk; derived streams can always be rebuilt."""

    __tablename__ = "recording"
    # the same bytes twice in one trial is a duplicate; a file shared by trials is not
    __table_args__ = (UniqueConstraint("trial_id", "sha256", name="uq_recording_trial_sha256"),)
    id: Mapped[int] = mapped_column(primary_key=True)
    trial_id: Mapped[int] = mapped_column(ForeignKey("trial.id", ondelete="CASCADE"), index=True)
    device_kind: Mapped[str] = mapped_column(String(64))
    original_filename: Mapped[str] = mapped_column(String(500))
    sha256: Mapped[str] = mapped_column(String(64))
    size_bytes: Mapped[int] = mapped_column(BigInteger)
    storage_path: Mapped[str] = mapped_column(String(1000))
    content_type: Mapped[str] = mapped_column(String(200), default="application/octet-stream")
    validation: Mapped[dict[str, Any]] = mapped_column(default=dict)
    uploaded_by: Mapped[int | None] = mapped_column(
        ForeignKey("user_account.id", ondelete="SET NULL")
    )
    uploaded_at: Mapped[datetime] = mapped_column(default=utcnow)


class Stream(TeamOwned, Base):
    """A parsed channel group on its own device clock; sync adds an offset, never rewrites."""

    __tablename__ = "stream"
    id: Mapped[int] = mapped_column(primary_key=True)
    recording_id: Mapped[int] = mapped_column(ForeignKey("recording.id", ondelete="CASCADE"))
    trial_id: Mapped[int] = mapped_column(ForeignKey("trial.id", ondelete="CASCADE"), index=True)
    name: Mapped[str] = mapped_column(String(200))
    kind: Mapped[str] = mapped_column(String(64))
    rate_hz: Mapped[float | None] = mapped_column(Float)
    n_samples: Mapped[int] = mapped_column(BigInteger, default=0)
    columns: Mapped[dict[str, Any]] = mapped_column(default=dict)
    storage_path: Mapped[str] = mapped_column(String(1000))
    clock_offset_s: Mapped[float | None] = mapped_column(Float)
    clock_drift: Mapped[float | None] = mapped_column(Float)  # s per s of device clock
    sync_quality: Mapped[float | None] = mapped_column(Float)  # correlation peak, 0..1
    sync_override: Mapped[bool] = mapped_column(Boolean, default=False)


class Job(TeamOwned, Base):
    """A job row is the source of truth for status; Celery only carries the job id."""

    __tablename__ = "job"
    __table_args__ = (
        UniqueConstraint("team_id", "idempotency_key", name="uq_job_team_idempotency_key"),
    )
    id: Mapped[int] = mapped_column(primary_key=True)
    kind: Mapped[str] = mapped_column(String(64))
    status: Mapped[JobStatus] = mapped_column(
        _enum(JobStatus, "job_status"), default=JobStatus.queued, index=True
    )
    settings: Mapped[dict[str, Any]] = mapped_column(default=dict)
    athlete_id: Mapped[int | None] = mapped_column(ForeignKey("athlete.id", ondelete="SET NULL"))
    trial_id: Mapped[int | None] = mapped_column(ForeignKey("trial.id", ondelete="SET NULL"))
    created_by: Mapped[int | None] = mapped_column(
        ForeignKey("user_account.id", ondelete="SET NULL")
    )
    idempotency_key: Mapped[str | None] = mapped_column(String(200))
    # A sweep's child jobs point at the sweep; the last child to finish completes it.
    parent_id: Mapped[int | None] = mapped_column(
        ForeignKey("job.id", ondelete="CASCADE"), index=True
    )
    progress: Mapped[dict[str, Any]] = mapped_column(default=dict)
    error: Mapped[str | None] = mapped_column(Text)
    attempts: Mapped[int] = mapped_column(Integer, default=0)
    cancel_requested: Mapped[bool] = mapped_column(Boolean, default=False)
    # Lease of the worker running the job ("host:pid") and its last sign of life: a job whose
    # heartbeat is stale is handed to another worker (see worker/jobs/lease.py).
    worker: Mapped[str | None] = mapped_column(String(200))
    heartbeat_at: Mapped[datetime | None] = mapped_column()
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
    started_at: Mapped[datetime | None] = mapped_column()
    finished_at: Mapped[datetime | None] = mapped_column()


class JobEvent(TeamOwned, Base):
    """Append-only status/progress log of a job (polling and SSE replay read it)."""

    __tablename__ = "job_event"
    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("job.id", ondelete="CASCADE"), index=True)
    at: Mapped[datetime] = mapped_column(default=utcnow)
    kind: Mapped[str] = mapped_column(String(32))  # "status" | "progress"
    data: Mapped[dict[str, Any]] = mapped_column(default=dict)


class Result(TeamOwned, Base):
    """Written once per job (unique job_id): a redelivered job cannot duplicate it."""

    __tablename__ = "result"
    id: Mapped[int] = mapped_column(primary_key=True)
    job_id: Mapped[int] = mapped_column(ForeignKey("job.id", ondelete="CASCADE"), unique=True)
    kind: Mapped[str] = mapped_column(String(64))
    summary: Mapped[dict[str, Any]] = mapped_column(default=dict)
    storage_path: Mapped[str | None] = mapped_column(String(1000))
    created_at: Mapped[datetime] = mapped_column(default=utcnow)
