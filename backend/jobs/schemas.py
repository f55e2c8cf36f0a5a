"""Bodies of the job routes."""

from __future__ import annotations

from datetime import datetime
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from backend.db.models import JobStatus


class JobIn(BaseModel):
    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "kind": "ergometer-predictive",
                    "athlete_id": 1,
                    "settings": {"duration": 5.5, "solver": {"mesh": 100, "max_meshes": 3}},
                },
                {
                    "kind": "ergometer-tracking",
                    "athlete_id": 1,
                    "trial_id": 2,
                    "settings": {"duration": 2.0, "solver": {"mesh": 40}},
                    "idempotency_key": "trial-2-fit-1",
                },
                {
                    "kind": "sweep",
                    "athlete_id": 1,
                    "settings": {
                        "kind": "standing-start",
                        "base": {"solver": {"mesh": 100}},
                        "grid": {"bicycle.crank_length": [0.165, 0.17, 0.175]},
                    },
                },
            ]
        },
    )
    kind: str = Field(
        description="ergometer-predictive | ergometer-tracking | standing-start | sweep | nlp-demo",
        examples=["ergometer-predictive"],
    )
    settings: dict[str, Any] = Field(
        default_factory=dict,
        description="any field of the kind's settings object (unknown names: 422)",
        examples=[{"duration": 5.5, "solver": {"mesh": 100}}],
    )
    athlete_id: int | None = None
    trial_id: int | None = None
    idempotency_key: str | None = Field(
        None, max_length=200, description="resubmitting the same key returns the same job"
    )


class JobOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    kind: str
    status: JobStatus
    settings: dict[str, Any]
    athlete_id: int | None
    trial_id: int | None
    progress: dict[str, Any]
    error: str | None
    attempts: int
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    result: dict[str, Any] | None = None


class JobEventOut(BaseModel):
    model_config = ConfigDict(from_attributes=True)
    id: int
    at: datetime
    kind: str
    data: dict[str, Any]
