"""Settings of the three thesis simulations: each holds the athlete, the bicycle, the solver
settings and the problem's own options, with units and bounds. SI units and radians."""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import Field, model_validator

from worker.sim.anthropometry import AthleteBody
from worker.sim.bicycle import Bicycle

from .base import Contract
from .bounds import CRANK_RATE_MAX, JOINT_RATE_MAX, JointRateLimits
from .solver import LOOP_TOL, MAX_INTERVALS, SolverSettings

BAUMGARTE_ALPHA = 50.0  # 1/s, constraint stabilisation (critically damped, ~0.02 s)

TorqueModel = Literal["capacity", "prescaled"]
Angle = Annotated[float, Field(ge=0.0, le=2 * math.pi)]
HipShift = Annotated[float, Field(ge=-0.3, le=0.3)]  # m
Inertia = Annotated[float, Field(ge=1.0, le=200.0)]  # kg·m²
ANGLE_RANGE = "rad, within [0, 2π] (0 = right crank up)"
CAPACITY_EPS = Field(
    0.5,
    ge=0.01,
    le=5.0,
    description="rad/s, width of the concentric/eccentric blend of the torque capacity in the "
    "OCP; None = the model's own (0.02 rad/s, which made IPOPT crawl)",
)
TORQUE_MODEL = Field(
    "capacity",
    description="'capacity': the torque state is the applied torque, within the eq. 3.8/3.9 "
    "capacity; 'prescaled': the thesis's T_pre (Figs. 4.5, 4.12)",
)
CONTINUATION_LOOP_TOL = Field(
    1e-3,
    ge=1e-5,
    le=0.1,
    description="m, looser loop band of the first mesh (joint-coordinate models only); None: "
    "the tight band throughout",
)
PASSIVE_SCALE = Field(1.0, ge=0.0, le=3.0, description="factor on the passive joint torques")


def _ordered(name: str, pair: tuple[float, float]) -> None:
    if pair[0] > pair[1]:
        raise ValueError(f"{name}: lower bound {pair[0]:g} above upper bound {pair[1]:g}")


class _Simulation(Contract):
    athlete: AthleteBody = Field(default_factory=AthleteBody)
    bicycle: Bicycle = Field(default_factory=Bicycle)
    # model bounds a result may ride (summary.bounds_active), Table A.1 by default
    crank_rate_max: float = CRANK_RATE_MAX
    joint_rate_max: JointRateLimits = JOINT_RATE_MAX

    @model_validator(mode="before")
    @classmethod
    def _solver_over_problem_defaults(cls, data: Any) -> Any:
        """A partial `solver` is read over this problem's own solver defaults (its first mesh,
        meshes, refinement), not over SolverSettings' generic ones: {"solver": {"tol": 1e-5}}
        must not turn the standing start's 200 + 2 meshes into 100 + 3."""
        if isinstance(data, dict) and isinstance(data.get("solver"), dict):
            own = cls.model_fields["solver"].default_factory().model_dump(exclude_unset=True)
            data = {**data, "solver": {**own, **data["solver"]}}
        return data

    def make_athlete(self) -> AthleteBody:
        return self.athlete

    def make_bicycle(self) -> Bicycle:
        return self.bicycle


class ErgometerPredictiveSettings(_Simulation):
    """Sec. 4.3.2: maximise the final crank angle in `duration` from rest, fixed-hip model.
    The hip joint centre is free within ± hip_box of the model's default hip position (the
    thesis gives no numbers); the initial crank angle is free within `initial_crank` (by the
    symmetry of the legs [0, π] covers every start)."""

    model: Literal["ergometer-minimal", "ergometer", "ergometer-free-minimal", "ergometer-free"] = (
        Field(
            "ergometer-minimal",
            description="ergometer-minimal: the fixed-hip model in its 3 independent coordinates; "
            "ergometer: the same in joint coordinates + pedal-pin constraints; "
            "ergometer-free(-minimal): free hip (self-consistent synthetic tracking data)",
        )
    )
    duration: float = Field(5.5, ge=0.5, le=10.0, description="s")
    crank_inertia: float = Field(
        33.5, ge=1.0, le=200.0, description="kg·m², effective flywheel inertia (Sec. 4.2.3)"
    )
    crank_load: float = Field(0.0, ge=0.0, le=200.0, description="N·m, resistive crank torque")
    passive_scale: float = PASSIVE_SCALE
    hip_box: float = Field(0.10, ge=0.0, le=0.3, description="m, free hip range about its default")
    initial_torque_max: float = Field(
        20.0, ge=0.0, le=500.0, description="N·m, joint torques at the start (from rest)"
    )
    initial_crank: tuple[Angle, Angle] = Field((0.0, math.pi), description=ANGLE_RANGE)
    crank_upper: float = Field(
        150.0, ge=5.0, le=500.0, description="rad, bound of the total crank angle"
    )
    guess_crank0: Angle = Field(math.radians(75.0), description="rad, initial guess (Sec. 4.3.2)")
    guess_final_angle: float | None = Field(
        None, gt=0.0, le=500.0, description="rad; None: from guess_final_cadence"
    )
    guess_final_cadence: float = Field(
        19.0, gt=0.0, le=30.0, description="rad/s the guess's cadence rises towards"
    )
    guess_hip_offset: tuple[HipShift, HipShift] | None = Field(
        None,
        description="m, (x, z) of the guess's hip from the model's default hip, within "
        "± hip_box; None: the default",
    )
    capacity_eps: float | None = CAPACITY_EPS
    torque_model: TorqueModel = TORQUE_MODEL
    loop_tol: float = Field(LOOP_TOL, ge=1e-6, le=1e-2, description="m, pedal-pin loop band")
    continuation_loop_tol: float | None = CONTINUATION_LOOP_TOL
    baumgarte: float = Field(
        BAUMGARTE_ALPHA,
        ge=0.0,
        le=500.0,
        description="1/s, Baumgarte stabilisation of the loop constraints",
    )
    solver: SolverSettings = Field(default_factory=lambda: SolverSettings(mesh=50))

    @model_validator(mode="after")
    def _consistent(self) -> ErgometerPredictiveSettings:
        _ordered("initial_crank", self.initial_crank)
        if self.crank_upper <= self.initial_crank[1]:
            raise ValueError("crank_upper must lie above the initial crank angle range")
        if self.guess_final_angle is not None and self.guess_final_angle > self.crank_upper:
            raise ValueError("guess_final_angle lies above crank_upper")
        if (
            self.guess_hip_offset is not None
            and max(map(abs, self.guess_hip_offset)) > self.hip_box
        ):
            raise ValueError("guess_hip_offset lies outside the hip box (hip_box)")
        return self


Signal = Literal["crank", "crank_torque", "hip", "knee", "ankle"]
SIGNALS: tuple[str, ...] = ("crank", "crank_torque", "hip", "knee", "ankle")
MAX_TRIAL_SAMPLES = 100_000
TorqueSource = Literal["both pedals", "right pedal, equal legs"]


class TrialData(Contract):
    """A measured trial for tracking: equal-length series on one clock (s, rad, N·m, rad;
    joint angles of the right leg in Table 3.2 convention, the hip per `hip_reference`)."""

    t: list[float] = Field(min_length=10, max_length=MAX_TRIAL_SAMPLES, description="s")
    crank: list[float] = Field(min_length=10, max_length=MAX_TRIAL_SAMPLES, description="rad")
    crank_torque: list[float] = Field(max_length=MAX_TRIAL_SAMPLES, description="N·m")
    hip: list[float] = Field(max_length=MAX_TRIAL_SAMPLES, description="rad")
    knee: list[float] = Field(max_length=MAX_TRIAL_SAMPLES, description="rad")
    ankle: list[float] = Field(max_length=MAX_TRIAL_SAMPLES, description="rad")
    torque_source: TorqueSource = Field(
        "both pedals",
        description="where crank_torque comes from: 'both pedals' measured, or 'right pedal, "
        "equal legs' (the left pedal's torque not measured: taken as the right's half a "
        "revolution later, as a one-sided power meter does)",
    )

    @model_validator(mode="after")
    def _series(self) -> TrialData:
        n = len(self.t)
        for name in SIGNALS:
            values = getattr(self, name)
            if len(values) != n:
                raise ValueError(f"trial.{name}: {len(values)} samples, trial.t has {n}")
        if any(b <= a for a, b in zip(self.t, self.t[1:], strict=False)):
            raise ValueError("trial.t must increase strictly")
        if self.t[-1] - self.t[0] < 0.2:
            raise ValueError("trial: at least 0.2 s of data")
        return self

    def series(self) -> dict[str, list[float]]:
        """The series by name (t first)."""
        return self.model_dump(include={"t", *SIGNALS})


class ErgometerTrackingSettings(_Simulation):
    """Sec. 4.2.2, eq. 4.2: track crank angle, crank torque and the right hip/knee/ankle
    angles of a trial (free-hip model), minimising joint torques; crank inertia free.
    weights: W of eq. 4.2; torque_weight: W_M (per N·m²); sigma: standard deviations that
    replace the measured signals' own in eq. 4.2; joint bounds = measured range ±
    joint_margin (Sec. 4.2.2: 0.25 rad)."""

    trial: TrialData | None = Field(
        None, description="the measured series; a job with trial_id: the trial's own"
    )
    duration: float | None = Field(
        None, ge=0.2, le=10.0, description="s of the trial to fit; None: all of it"
    )
    revolutions: int | None = Field(
        None,
        ge=1,
        le=20,
        description="fit this many whole crank revolutions from the trial's start (steady "
        "pedalling); None: the duration, or all of the trial",
    )
    fit_load: bool = Field(
        False,
        description="fit a resistive crank load T = crank_load + crank_viscous·ω besides the "
        "inertia (a lab ergometer's brake); False: the flywheel alone (Sec. 4.2.1)",
    )
    load_constant_bounds: tuple[float, float] = Field(
        (0.0, 300.0), description="N·m, bounds of the fitted constant load (fit_load)"
    )
    load_viscous_bounds: tuple[float, float] = Field(
        (-20.0, 20.0),
        description="N·m·s/rad, bounds of the fitted viscous load (fit_load); negative allows "
        "a constant-power brake (T = P/ω falls with the cadence)",
    )
    weights: dict[Signal, Annotated[float, Field(ge=0.0, le=1e3)]] = Field(
        default_factory=lambda: dict.fromkeys(SIGNALS, 1.0)
    )
    sigma: dict[Signal, Annotated[float, Field(gt=0.0, le=1e3)]] = Field(
        default_factory=lambda: {"crank": 0.1}, description="rad, N·m"
    )
    torque_weight: float = Field(1e-7, ge=0.0, le=1e-3, description="W_M, per N·m²")
    inertia_bounds: tuple[Inertia, Inertia] = Field(
        (5.0, 80.0), description="kg·m², bounds of the fitted crank inertia"
    )
    inertia_guess: Inertia = Field(25.0, description="kg·m²")
    fit_grip: bool = Field(
        False,
        description="fit the hand grip point (the bars, bicycle.handlebar, within its range) "
        "with the rider: where the lab's bars are is not known to StartLab, and with the "
        "hands on them it sets where the model's hip can be",
    )
    inertia_from: Literal["momentum", "fit"] = Field(
        "momentum",
        description="'momentum': the crank inertia from the crank's momentum balance of the "
        "measured torque and crank angle when the trial determines it (within "
        "inertia_bounds), then held in the fit; otherwise, and with 'fit', a free parameter "
        "of the fit (Sec. 4.2.1), which trades it against the rider model's torque",
    )
    joint_margin: float = Field(0.25, ge=0.0, le=1.0, description="rad")
    hip_reference: Literal["trunk", "vertical"] = Field(
        "trunk",
        description="what the trial's hip angle is measured from: 'trunk' (Table 3.2 hip "
        "flexion) or 'vertical' (the thigh from the downward vertical, Sec. 4.1). A job with "
        "trial_id tracks StartLab's measured hip angle, which is from the vertical: "
        "'vertical' (an explicit 'trunk' is refused)",
    )
    model: Literal["ergometer-free-minimal", "ergometer-free"] = Field(
        "ergometer-free-minimal",
        description="the free-hip model in its 6 independent coordinates, or in joint "
        "coordinates + pedal-pin constraints",
    )
    crank_upper: float = Field(150.0, ge=5.0, le=500.0, description="rad")
    capacity_eps: float | None = CAPACITY_EPS
    torque_model: TorqueModel = TORQUE_MODEL
    continuation_loop_tol: float | None = CONTINUATION_LOOP_TOL
    # error refinement: a tracking fit's misfit is near zero, so the doubling rule's 0.1 %
    # objective change was never met (100 -> 200 -> 400, not converged); the local error
    # accepts the refined mesh on its own (README, "Answers in seconds": measured). Two
    # threads: a fit has no second start, so the second core evaluates half the intervals;
    # synthetic 5.5 s fit (2026-12-25): 258 -> 204 s, first answer 107 -> 76 s, the same
    # iterations and objective to the last digit
    solver: SolverSettings = Field(
        default_factory=lambda: SolverSettings(mesh=100, refinement="error", threads=2)
    )

    @model_validator(mode="after")
    def _consistent(self) -> ErgometerTrackingSettings:
        _ordered("inertia_bounds", self.inertia_bounds)
        _ordered("load_constant_bounds", self.load_constant_bounds)
        _ordered("load_viscous_bounds", self.load_viscous_bounds)
        if self.duration is not None and self.revolutions is not None:
            raise ValueError("give duration or revolutions, not both")
        lo, hi = self.inertia_bounds
        if not lo <= self.inertia_guess <= hi:
            raise ValueError("inertia_guess must lie within inertia_bounds")
        if self.trial is not None:
            t = self.trial.t
            length, dt = t[-1] - t[0], (t[-1] - t[0]) / (len(t) - 1)
            if self.duration is not None and self.duration > length + dt + 1e-9:
                raise ValueError(
                    f"duration {self.duration:g} s is longer than the trial ({length:.3f} s)"
                )
            turns = (max(self.trial.crank) - self.trial.crank[0]) / (2 * math.pi)
            if self.revolutions is not None and turns < self.revolutions:
                raise ValueError(
                    f"revolutions {self.revolutions}: the trial holds {turns:.2f} revolutions"
                )
            if max(abs(v) for v in self.trial.crank) > self.crank_upper:
                raise ValueError("the trial's crank angle exceeds crank_upper")
        return self


class StandingStartSettings(_Simulation):
    """Sec. 5.2.1: pre-launch (bicycle clamped, `prelaunch` s) + launch (`launch` s), maximise
    the distance at the end (eq. 5.1), all states continuous at release. The hip joint centre
    must stay above the line through the saddle top parallel to the frame minus
    seat_clearance wherever it is behind the seat post."""

    prelaunch: float = Field(1.0, ge=0.2, le=3.0, description="s, bicycle held in the gate")
    launch: float = Field(4.0, ge=0.2, le=8.0, description="s after the release")
    initial_crank: tuple[Angle, Angle] = Field(
        (math.radians(30.0), math.radians(150.0)), description=ANGLE_RANGE
    )
    guess_crank0: Angle = Field(math.radians(75.0), description="rad")
    guess_distance: float = Field(25.0, ge=0.1, le=100.0, description="m covered in the guess")
    seat_clearance: float = Field(0.05, ge=0.0, le=0.2, description="m")
    mesh_gate: int = Field(20, ge=2, le=MAX_INTERVALS, description="pre-launch intervals")
    model: Literal["track-minimal", "track"] = "track-minimal"
    passive_scale: float = PASSIVE_SCALE
    cda: float = Field(0.0, ge=0.0, le=1.0, description="m², drag area (0: no air drag)")
    capacity_eps: float | None = CAPACITY_EPS
    torque_model: TorqueModel = TORQUE_MODEL
    continuation_loop_tol: float | None = CONTINUATION_LOOP_TOL
    solver: SolverSettings = Field(
        default_factory=lambda: SolverSettings(mesh=200, max_meshes=2, max_iter=1000)
    )

    @model_validator(mode="after")
    def _consistent(self) -> StandingStartSettings:
        _ordered("initial_crank", self.initial_crank)
        finest = self.solver.finest_mesh(self.mesh_gate)
        if finest > MAX_INTERVALS:
            raise ValueError(
                f"mesh_gate {self.mesh_gate} reaches {finest} intervals; at most {MAX_INTERVALS}"
            )
        return self
