"""The IPOPT options a job request may set (`solver.ipopt_extra`): an allow-list of numerical
options, each with IPOPT's own type and valid range.

Anything else is refused, in particular every option that names a file, a library or a
plug-in (output_file, option_file_name, linear_solver, hsllib, pardisolib, ...), prints
(print_level, print_*), or duplicates a typed solver setting (tol, constr_viol_tol,
max_iter, max_cpu_time). Ranges follow the IPOPT options reference
(https://coin-or.github.io/Ipopt/OPTIONS.html); where IPOPT allows any positive number, the
upper bound here is one no sensible solve needs, so absurd values are refused too.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

YesNo = Literal["yes", "no"]
Positive = Annotated[float, Field(gt=0, le=1e20)]
NonNegative = Annotated[float, Field(ge=0, le=1e20)]
Fraction = Annotated[float, Field(gt=0, lt=1)]
AboveOne = Annotated[float, Field(gt=1, le=1e6)]
Count = Annotated[int, Field(ge=0, le=10_000)]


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
    mu_init: Positive | None = None
    mu_max: Positive | None = None
    mu_max_fact: Positive | None = None
    mu_min: Positive | None = None
    mu_target: NonNegative | None = None
    mu_linear_decrease_factor: Fraction | None = None
    mu_superlinear_decrease_power: Annotated[float, Field(gt=1, lt=2)] | None = None
    barrier_tol_factor: Positive | None = None
    mehrotra_algorithm: YesNo | None = None
    # termination (tol, constr_viol_tol, max_iter, max_cpu_time are typed solver settings)
    dual_inf_tol: Positive | None = None
    compl_inf_tol: Positive | None = None
    acceptable_tol: Positive | None = None
    acceptable_iter: Count | None = None
    acceptable_constr_viol_tol: Positive | None = None
    acceptable_dual_inf_tol: Positive | None = None
    acceptable_compl_inf_tol: Positive | None = None
    acceptable_obj_change_tol: NonNegative | None = None
    # initialisation and warm start
    bound_push: Positive | None = None
    bound_frac: Annotated[float, Field(gt=0, le=0.5)] | None = None
    slack_bound_push: Positive | None = None
    slack_bound_frac: Annotated[float, Field(gt=0, le=0.5)] | None = None
    bound_relax_factor: NonNegative | None = None
    bound_mult_init_val: Positive | None = None
    bound_mult_init_method: Literal["constant", "mu-based"] | None = None
    constr_mult_init_max: NonNegative | None = None
    least_square_init_primal: YesNo | None = None
    least_square_init_duals: YesNo | None = None
    warm_start_init_point: YesNo | None = None
    warm_start_bound_push: Positive | None = None
    warm_start_bound_frac: Annotated[float, Field(gt=0, le=0.5)] | None = None
    warm_start_slack_bound_push: Positive | None = None
    warm_start_slack_bound_frac: Annotated[float, Field(gt=0, le=0.5)] | None = None
    warm_start_mult_bound_push: Positive | None = None
    warm_start_mult_init_max: Positive | None = None
    # scaling (obj_scaling_factor may be negative: IPOPT then maximises)
    obj_scaling_factor: Annotated[float, Field(ge=-1e8, le=1e8)] | None = None
    nlp_scaling_method: Literal["none", "gradient-based"] | None = None
    nlp_scaling_max_gradient: Positive | None = None
    nlp_scaling_min_value: NonNegative | None = None
    # Hessian perturbation (inertia correction)
    neg_curv_test_tol: NonNegative | None = None
    neg_curv_test_reg: YesNo | None = None
    first_hessian_perturbation: Positive | None = None
    min_hessian_perturbation: NonNegative | None = None
    max_hessian_perturbation: Positive | None = None
    perturb_inc_fact_first: AboveOne | None = None
    perturb_inc_fact: AboveOne | None = None
    perturb_dec_fact: Fraction | None = None
    jacobian_regularization_value: NonNegative | None = None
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
    recalc_y_feas_tol: Positive | None = None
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
    mumps_pivtolmax: Annotated[float, Field(ge=0, le=1)] | None = None
    mumps_permuting_scaling: Annotated[int, Field(ge=0, le=7)] | None = None
    mumps_pivot_order: Annotated[int, Field(ge=0, le=7)] | None = None
    mumps_scaling: Annotated[int, Field(ge=-2, le=77)] | None = None
    # Hessian: exact (default) or L-BFGS with a bounded history
    hessian_approximation: Literal["exact", "limited-memory"] | None = None
    limited_memory_max_history: Annotated[int, Field(ge=0, le=100)] | None = None


def ipopt_options(raw: dict[str, Any] | IpoptNumericOptions | None) -> dict[str, Any]:
    """The set options of `raw` as a plain dict; ValueError naming the refused option."""
    if isinstance(raw, IpoptNumericOptions):
        model = raw
    else:
        try:
            model = IpoptNumericOptions.model_validate(dict(raw or {}))
        except ValidationError as e:
            problems = "; ".join(
                f"ipopt_extra.{'.'.join(str(p) for p in err['loc'])}: "
                + (
                    "not an allowed IPOPT option (numerical options only, see "
                    "worker/problems/contract/ipopt.py)"
                    if err["type"] == "extra_forbidden"
                    else err["msg"]
                )
                for err in e.errors()
            )
            raise ValueError(problems) from None
    return model.model_dump(exclude_none=True)
