"""Job kinds the API accepts, each with the pydantic schema of its settings.

The worker holds the matching handlers (worker/jobs/handlers.py). The optimal-control kinds'
settings are dataclasses in worker/problems/settings.py, which the API must not import
(CasADi): here their top-level field names are listed, so typos are refused at submission,
and a test keeps the lists equal to the worker's dataclasses. The worker validates values.
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, create_model

from worker.problems.contract.ipopt import IpoptNumericOptions


class NlpDemoSettings(BaseModel):
    """The chained Rosenbrock NLP solved by IPOPT: an end-to-end check of the job pipeline.

    size 2 is Rosenbrock's banana (optimum at all ones, ~20 iterations); larger sizes give
    long solves (size 1000: ~1500 iterations, a few seconds) with iteration progress.
    """

    model_config = ConfigDict(extra="forbid")
    x0: float = Field(-1.2, description="initial guess of the odd coordinates")
    y0: float = Field(1.0, description="initial guess of the even coordinates")
    size: int = Field(2, ge=2, le=5000, description="number of variables (chained Rosenbrock)")
    max_iter: int = Field(3000, ge=1, le=100_000, description="IPOPT iteration limit")


class SolverSettingsIn(BaseModel):
    """Transcription/IPOPT/mesh-refinement settings (worker.problems.settings.SolverSettings)."""

    model_config = ConfigDict(extra="forbid")
    scheme: str | None = Field(None, pattern="^(hermite-simpson|trapezoidal)$")
    mesh: int | None = Field(None, ge=4, le=4000)
    refine: bool | None = None
    max_meshes: int | None = Field(None, ge=1, le=8)
    objective_rtol: float | None = Field(None, gt=0)
    path_tol: float | None = Field(None, gt=0)
    tol: float | None = Field(None, gt=0)
    constr_viol_tol: float | None = Field(None, gt=0)
    max_iter: int | None = Field(None, ge=1, le=100_000)
    max_cpu_time: float | None = Field(None, gt=0)
    jit: bool | None = None
    warm_mu_init: float | None = Field(None, gt=0)
    audit_rtol: float | None = Field(None, gt=0)
    n_audit: int | None = Field(None, ge=2, le=100)
    ipopt_extra: IpoptNumericOptions | None = Field(
        None, description="numerical IPOPT options (an allow-list with IPOPT's ranges)"
    )
    threads: int | None = Field(None, ge=1, le=16, description="function-evaluation threads")
    guard_inf_du: float | None = Field(
        None, gt=0, description="dual infeasibility that, sustained, triggers the mu_max retry"
    )
    guard_iterations: int | None = Field(None, ge=1, le=10_000)
    guard_mu_max: float | None = Field(None, gt=0)


# Top-level fields of the worker's settings dataclasses (besides `solver`), by kind.
PROBLEM_FIELDS: dict[str, tuple[str, ...]] = {
    "ergometer-predictive": (
        "athlete",
        "bicycle",
        "model",
        "duration",
        "crank_inertia",
        "crank_load",
        "passive_scale",
        "hip_box",
        "initial_torque_max",
        "initial_crank",
        "crank_upper",
        "guess_crank0",
        "guess_final_angle",
        "guess_final_cadence",
        "guess_hip",
        "capacity_eps",
        "torque_model",
        "loop_tol",
        "continuation_loop_tol",
        "baumgarte",
    ),
    "ergometer-tracking": (
        "athlete",
        "bicycle",
        "trial",
        "duration",
        "weights",
        "sigma",
        "torque_weight",
        "inertia_bounds",
        "inertia_guess",
        "joint_margin",
        "hip_reference",
        "model",
        "crank_upper",
        "capacity_eps",
        "torque_model",
        "continuation_loop_tol",
    ),
    "standing-start": (
        "athlete",
        "bicycle",
        "prelaunch",
        "launch",
        "initial_crank",
        "guess_crank0",
        "guess_distance",
        "seat_clearance",
        "mesh_gate",
        "model",
        "passive_scale",
        "cda",
        "capacity_eps",
        "torque_model",
        "continuation_loop_tol",
    ),
}


# Fields whose value set is closed are typed here, so a bad value is a 422 at submission
# instead of a failed job (the worker's own check stays the authority).
TYPED_FIELDS: dict[str, Any] = {"torque_model": Literal["capacity", "prescaled"] | None}
# ... and per kind (mirrors the worker's MODELS tuples; tests/test_job_kinds.py checks them)
KIND_TYPED_FIELDS: dict[str, dict[str, Any]] = {
    "ergometer-predictive": {
        "model": Literal[
            "ergometer-minimal", "ergometer", "ergometer-free-minimal", "ergometer-free"
        ]
        | None
    },
    "ergometer-tracking": {"model": Literal["ergometer-free-minimal", "ergometer-free"] | None},
    "standing-start": {"model": Literal["track-minimal", "track"] | None},
}


def _problem_schema(kind: str) -> type[BaseModel]:
    fields: dict[str, Any] = {
        name: (KIND_TYPED_FIELDS[kind].get(name, TYPED_FIELDS.get(name, Any)), None)
        for name in PROBLEM_FIELDS[kind]
    }
    fields["solver"] = (SolverSettingsIn | None, None)
    name = "".join(p.capitalize() for p in kind.split("-")) + "Settings"
    model = create_model(name, __config__=ConfigDict(extra="forbid"), **fields)
    model.__doc__ = f"Settings of the {kind} optimal-control problem (see README)."
    return model


JOB_KINDS: dict[str, type[BaseModel]] = {
    "nlp-demo": NlpDemoSettings,
    **{kind: _problem_schema(kind) for kind in PROBLEM_FIELDS},
}

# Kinds that solve a cyclist model: the job's athlete (if any) is put into their settings.
SIMULATION_KINDS = frozenset(PROBLEM_FIELDS)


def clean_settings(kind: str, raw: dict[str, Any]) -> dict[str, Any]:
    """Validate and normalise submitted settings (drop unset optional values)."""
    model = JOB_KINDS[kind].model_validate(raw)
    return model.model_dump(mode="json", exclude_none=kind in SIMULATION_KINDS)
