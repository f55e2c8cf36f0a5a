"""The IPOPT options a job request may set (`solver.ipopt_extra`): an allow-list of numerical
options, each with IPOPT's own type and valid range.

Anything else is refused, in particular every option that names a file, a library or a
plug-in (output_file, option_file_name, linear_solver, hsllib, pardisolib, ...), prints
(print_level, print_*), or duplicates a typed solver setting (tol, constr_viol_tol,
max_iter, max_cpu_time). Ranges follow the IPOPT options reference
(https://coin-or.github.io/Ipopt/OPTIONS.html); where IPOPT allows any positive number, the
upper bound here is one no sensible solve needs, so absurd values are refused too. Combinations
IPOPT refuses (Invalid_Option, found by trying every option's range and random sets of
them) are refused here: mehrotra_algorithm is left out (it conflicts with mu_strategy,
adaptive_mu_globalization and accept_every_trial_step), mumps_pivtol may not exceed
mumps_pivtolmax.
"""

from __future__ import annotations

from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator

YesNo = Literal["yes", "no"]


def positive(hi: float) -> object:
    """A number in (0, hi]."""
    return Annotated[float, Field(gt=0, le=hi)]


def non_negative(hi: float) -> object:
    """A number in [0, hi]."""
    return Annotated[float, Field(ge=0, le=hi)]


Fraction = Annotated[float, Field(gt=0, lt=1)]
AboveOne = Annotated[float, Field(gt=1, le=1e6)]
Count = Annotated[int, Field(ge=0, le=10_000)]
Tolerance = positive(1e10)


class IpoptNumericOptions(BaseModel):
    """Numerical IPOPT options a job may set; unset ones keep IPOPT's (or StartLab's) default."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)

    # barrier parameter
    mu_strategy: Literal["monotone", "adaptive"] | None = None
    mu_oracle: Literal["probing", "loqo", "quality-function"] | None = None
    fixed_mu_oracle: Literal["probing", "loqo", "quality-function", "average_compl"] | None = None
    adaptive_mu_globalization: (
        Literal["kkt-error", "obj-constr-filter", "never-monotone-mode"] | None
    ) = None
    mu_init: positive(1e3) | None = None  # type: ignore[valid-type]
    mu_max: positive(1e8) | None = None  # type: ignore[valid-type]
    mu_max_fact: positive(1e6) | None = None  # type: ignore[valid-type]
    mu_min: positive(1.0) | None = None  # type: ignore[valid-type]
    mu_target: non_negative(1.0) | None = None  # type: ignore[valid-type]
    mu_linear_decrease_factor: Fraction | None = None
    mu_superlinear_decrease_power: Annotated[float, Field(gt=1, lt=2)] | None = None
    barrier_tol_factor: positive(1e3) | None = None  # type: ignore[valid-type]
    # termination (tol, constr_viol_tol, max_iter, max_cpu_time are typed solver settings)
    dual_inf_tol: Tolerance | None = None  # type: ignore[valid-type]
    compl_inf_tol: Tolerance | None = None  # type: ignore[valid-type]
    acceptable_tol: Tolerance | None = None  # type: ignore[valid-type]
    acceptable_iter: Count | None = None
    acceptable_constr_viol_tol: Tolerance | None = None  # type: ignore[valid-type]
    acceptable_dual_inf_tol: Tolerance | None = None  # type: ignore[valid-type]
    acceptable_compl_inf_tol: Tolerance | None = None  # type: ignore[valid-type]
    acceptable_obj_change_tol: non_negative(1e10) | None = None  # type: ignore[valid-type]
    # initialisation and warm start
    bound_push: positive(1.0) | None = None  # type: ignore[valid-type]
    bound_frac: Annotated[float, Field(gt=0, le=0.5)] | None = None
    slack_bound_push: positive(1.0) | None = None  # type: ignore[valid-type]
    slack_bound_frac: Annotated[float, Field(gt=0, le=0.5)] | None = None
    bound_relax_factor: non_negative(1.0) | None = None  # type: ignore[valid-type]
    bound_mult_init_val: positive(1e3) | None = None  # type: ignore[valid-type]
    bound_mult_init_method: Literal["constant", "mu-based"] | None = None
    constr_mult_init_max: non_negative(1e6) | None = None  # type: ignore[valid-type]
    least_square_init_primal: YesNo | None = None
    least_square_init_duals: YesNo | None = None
    warm_start_init_point: YesNo | None = None
    warm_start_bound_push: positive(1.0) | None = None  # type: ignore[valid-type]
    warm_start_bound_frac: Annotated[float, Field(gt=0, le=0.5)] | None = None
    warm_start_slack_bound_push: positive(1.0) | None = None  # type: ignore[valid-type]
    warm_start_slack_bound_frac: Annotated[float, Field(gt=0, le=0.5)] | None = None
    warm_start_mult_bound_push: positive(1.0) | None = None  # type: ignore[valid-type]
    warm_start_mult_init_max: positive(1e10) | None = None  # type: ignore[valid-type]
    # scaling (obj_scaling_factor may be negative: IPOPT then maximises)
    obj_scaling_factor: Annotated[float, Field(ge=-1e8, le=1e8)] | None = None
    nlp_scaling_method: Literal["none", "gradient-based"] | None = None
    nlp_scaling_max_gradient: positive(1e6) | None = None  # type: ignore[valid-type]
    nlp_scaling_min_value: non_negative(1.0) | None = None  # type: ignore[valid-type]
    # Hessian perturbation (inertia correction)
    neg_curv_test_tol: non_negative(1.0) | None = None  # type: ignore[valid-type]
    neg_curv_test_reg: YesNo | None = None
    first_hessian_perturbation: positive(1e6) | None = None  # type: ignore[valid-type]
    min_hessian_perturbation: non_negative(1.0) | None = None  # type: ignore[valid-type]
    max_hessian_perturbation: positive(1e20) | None = None  # type: ignore[valid-type]
    perturb_inc_fact_first: AboveOne | None = None
    perturb_inc_fact: AboveOne | None = None
    perturb_dec_fact: Fraction | None = None
    jacobian_regularization_value: non_negative(1.0) | None = None  # type: ignore[valid-type]
    perturb_always_cd: YesNo | None = None
    # line search
    line_search_method: Literal["filter", "cg-penalty", "penalty"] | None = None
    alpha_for_y: (
        Literal[
            "primal", "bound-mult", "min", "max", "full", "min-dual-infeas", "safer-min-dual-infeas"
        ]
        | None
    ) = None
    recalc_y: YesNo | None = None
    recalc_y_feas_tol: positive(1.0) | None = None  # type: ignore[valid-type]
    max_soc: Annotated[int, Field(ge=0, le=100)] | None = None
    watchdog_shortened_iter_trigger: Count | None = None
    watchdog_trial_iter_max: Annotated[int, Field(ge=1, le=1000)] | None = None
    accept_every_trial_step: YesNo | None = None
    tau_min: Fraction | None = None
    alpha_red_factor: Fraction | None = None
    # restoration phase
    expect_infeasible_problem: YesNo | None = None
    start_with_resto: YesNo | None = None
    required_infeasibility_reduction: Annotated[float, Field(ge=0, lt=1)] | None = None
    # MUMPS (the linear solver itself is fixed: mumps)
    mumps_pivtol: Annotated[float, Field(ge=0, le=1)] | None = None
    mumps_pivtolmax: Annotated[float, Field(gt=0, le=1)] | None = None
    mumps_permuting_scaling: Annotated[int, Field(ge=0, le=7)] | None = None
    mumps_pivot_order: Annotated[int, Field(ge=0, le=7)] | None = None
    mumps_scaling: Annotated[int, Field(ge=-2, le=77)] | None = None
    # Hessian: exact (default) or L-BFGS with a bounded history
    hessian_approximation: Literal["exact", "limited-memory"] | None = None
    limited_memory_max_history: Annotated[int, Field(ge=0, le=100)] | None = None

    @model_validator(mode="after")
    def _consistent(self) -> IpoptNumericOptions:
        # IPOPT refuses a pivot tolerance above its maximum (Invalid_Option)
        pivtol = self.mumps_pivtol if self.mumps_pivtol is not None else 1e-6
        pivtolmax = self.mumps_pivtolmax if self.mumps_pivtolmax is not None else 0.1
        if pivtol > pivtolmax:
            raise ValueError(
                "mumps_pivtol must not exceed mumps_pivtolmax (IPOPT defaults 1e-6 and 0.1)"
            )
        if self.obj_scaling_factor is not None and abs(self.obj_scaling_factor) < 1e-8:
            raise ValueError("obj_scaling_factor: at least 1e-8 in magnitude")
        return self
