"""Bodies of the training-session and trial routes."""

from __future__ import annotations

from datetime import datetime

from pydantic import BaseModel, Field

from backend.db.models import TrialKind
from backend.http.bodies import Body, RowOut, patch_of


class SessionFields(BaseModel):
    date: datetime | None = Field(None, description="defaults to now (UTC)")
    location: str = Field("", max_length=200, examples=["Mattamy National Cycling Centre"])
    notes: str = ""


class SessionIn(SessionFields, Body):
    athlete_id: int


class SessionOut(SessionFields, RowOut):
    athlete_id: int
    date: datetime


class TrialFields(BaseModel):
    kind: TrialKind
    label: str = Field("", max_length=200, examples=["standing start 3"])
    notes: str = ""


class TrialIn(TrialFields, Body):
    session_id: int


class TrialOut(TrialFields, RowOut):
    session_id: int
    athlete_id: int
    created_at: datetime


SessionPatch = patch_of(SessionFields)
TrialPatch = patch_of(TrialFields)
