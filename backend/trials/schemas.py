"""Bodies of the training-session and trial routes."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, ConfigDict, Field

from backend.db.models import TrialKind


class SessionIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    athlete_id: int
    date: datetime | None = Field(None, description="defaults to now (UTC)")
    location: str = Field("", max_length=200, examples=["Mattamy National Cycling Centre"])
    notes: str = ""


class SessionPatch(BaseModel):
    model_config = ConfigDict(extra="forbid")
    date: datetime | None = None
    location: str | None = Field(None, max_length=200)
    notes: str | None = None


class SessionOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    athlete_id: int
    date: datetime
    location: str
    notes: str


class TrialIn(BaseModel):
    model_config = ConfigDict(extra="forbid")
    session_id: int
    kind: TrialKind
    label: str = Field("", max_length=200, examples=["standing start 3"])
    notes: str = ""


class TrialPatch(BaseModel):
    model_config = ConfigDict(extra="forbid")
    kind: TrialKind | None = None
    label: str | None = Field(None, max_length=200)
    notes: str | None = None


class TrialOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    session_id: int
    athlete_id: int
    kind: TrialKind
    label: str
    notes: str
    created_at: datetime
