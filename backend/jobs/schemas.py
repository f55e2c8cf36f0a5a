"""Bodies of the job routes: a job is one of the contract's kinds with its settings model, so
/docs lists every field a scientist may set, with its unit, default and bounds."""

from __future__ import annotations

from datetime import datetime
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, Field, TypeAdapter, create_model

from backend.db.models import JobStatus
from backend.http.bodies import Body, RowOut
from worker.problems.contract import JOB_KINDS


class JobCommon(Body):
    athlete_id: int | None = Field(
        None, description="fills settings.athlete of a simulation from the athlete record"
    )
    trial_id: int | None = Field(
        None, description="the trial a tracking job fits (its synchronised signals)"
    )
    idempotency_key: str | None = Field(
        None, max_length=200, description="resubmitting the same key returns the same job"
    )


def _job_model(kind: str, settings: type[BaseModel]) -> type[JobCommon]:
    name = "".join(p.capitalize() for p in kind.split("-")) + "Job"
    model = create_model(
        name,
        __base__=JobCommon,
        kind=(Literal[kind], Field(description="the job kind")),
        settings=(settings, Field(default_factory=settings)),
    )
    model.__doc__ = f"A {kind} job: {(settings.__doc__ or '').strip().splitlines()[0]}"
    return model


JOB_MODELS = {kind: _job_model(kind, model) for kind, model in JOB_KINDS.items()}
JobIn = Annotated[Union[tuple(JOB_MODELS.values())], Field(discriminator="kind")]  # noqa: UP007
JOB_IN = TypeAdapter(JobIn)
EXAMPLES = [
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


class JobOut(RowOut):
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
    # what the submission check found, e.g. a tracked trial beyond a model bound: signal,
    # label, side, measured_peak, bound, unit (SI), first_exceeded_s, time_beyond_s,
    # setting (the field that moves the bound, or null), message
    warnings: list[dict[str, Any]] = Field(default_factory=list)


class JobEventOut(RowOut):
    at: datetime
    kind: str
    data: dict[str, Any]
