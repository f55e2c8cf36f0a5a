"""Settings objects of the three thesis problems (JSON round-trip: `to_json` / `from_json`).

Every problem takes one settings object holding the athlete (fields of `worker.sim.Athlete`),
the bicycle setup (fields of `worker.sim.Bicycle`, tyre as a nested dict), the duration, the
mesh/scheme/tolerances (`SolverSettings`) and problem options. Unknown keys are rejected so a
typo in a job request fails loudly instead of silently using a default.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field, fields
from typing import Any

from worker.sim import Athlete, Bicycle
from worker.sim.tyre import TyreParams

from .contract.ipopt import ipopt_options
from .phase import BAUMGARTE_ALPHA, LOOP_TOL


def _from_dict(cls, data: dict[str, Any]):
    known = {f.name: f for f in fields(cls)}
    unknown = set(data) - set(known)
    if unknown:
        raise ValueError(f"{cls.__name__}: unknown settings {sorted(unknown)}")
    kw = dict(data)
    if "solver" in kw and isinstance(kw["solver"], dict):
        kw["solver"] = SolverSettings.from_dict(kw["solver"])
    for k, v in list(kw.items()):
        if isinstance(v, list) and str(known[k].type).startswith("tuple"):
            kw[k] = tuple(v)
    return cls(**kw)


class _JsonMixin:
    def to_dict(self) -> dict[str, Any]:
        return asdict(self)  # type: ignore[call-overload]

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=2, sort_keys=True)

    @classmethod
    def from_dict(cls, data: dict[str, Any]):
        return _from_dict(cls, data)

    @classmethod
    def from_json(cls, text: str):
        return cls.from_dict(json.loads(text))

    def make_athlete(self) -> Athlete:
        return Athlete.from_dict(dict(self.athlete))  # type: ignore[attr-defined]

    def make_bicycle(self) -> Bicycle:
        data = dict(self.bicycle)  # type: ignore[attr-defined]
        if "tyre" in data:
            data["tyre"] = TyreParams(**data["tyre"])
        for k in ("rear_hub", "front_hub", "saddle", "handlebar", "frame_com"):
            if k in data:
                data[k] = tuple(data[k])
        return Bicycle(**data)


@dataclass
class SolverSettings(_JsonMixin):
    """Transcription and IPOPT settings, mesh refinement rule and audit threshold.

    mesh: intervals of the first mesh (per phase for the standing start: `mesh` is the
    launch phase, `mesh_gate` in the problem settings the pre-launch); refinement doubles the
    mesh, warm-started, until the objective changes < objective_rtol, the fine-sampled loop
    error is <= path_tol, IPOPT succeeded, or max_meshes is reached.
    audit_rtol: the work-energy audit flags a result when the energy created by the
    discretisation (sum of positive per-interval gaps) exceeds this fraction of the total
    absolute work done (see `worker.problems.audit`).
    """

    scheme: str = "hermite-simpson"
    mesh: int = 100
    refine: bool = True
    max_meshes: int = 3
    objective_rtol: float = 1e-3
    path_tol: float = LOOP_TOL
    tol: float = 1e-6
    constr_viol_tol: float = 1e-6
    max_iter: int = 1000
    max_cpu_time: float | None = None
    # compile the interval functions and their derivatives to C (gcc, cached on disk across
    # meshes and runs; worker/ocp/compiled.py). 5.5 s ergometer, 50 -> 100 -> 200 intervals:
    # VM 110 s -> 51 s (cached objects; 55 s with gcc). Off (or no C compiler, or
    # STARTLAB_JIT=0): CasADi's VM.
    jit: bool = True
    # IPOPT mu_init on warm-started meshes (None: default). IPOPT reads mu_init only with
    # mu_strategy "monotone" (ipopt_extra); with the default adaptive strategy it changes
    # nothing (measured: identical iterations). Measured on the 5.5 s ergometer, 100 -> 200
    # intervals: default 348 it, 79.43 rad; monotone mu 1e-4 + bound_push 1e-6 407 it, 79.33;
    # adaptive + bound_push 1e-6 259 it but 79.31 rad; monotone 1e-3 1057 it.
    warm_mu_init: float | None = None
    # numerical IPOPT options from the allow-list of contract/ipopt.py (nothing that names a
    # file, a library or a plug-in reaches IPOPT from a job)
    ipopt_extra: dict = field(default_factory=dict)
    # threads evaluating the per-interval functions (CasADi map "thread"); IPOPT/MUMPS stay
    # serial. Measured, 5.5 s ergometer, 50 intervals, idle 2-core VM: 1 thread 11.3 s,
    # 2 threads 8.8 s, same iterations. Default 1: job workers already run in parallel.
    threads: int = 1
    audit_rtol: float = 0.01
    n_audit: int = 10  # fine samples per interval for the audit
    # Guard against a cold-start pathology of IPOPT's adaptive barrier on these problems: the
    # multipliers blow up (dual infeasibility ~1e9, mu rising to ~3e3, Hessian regularisation
    # ~1e6, MUMPS reallocating, ~1.7 s per iteration). Measured: ergometer, 100 intervals from
    # the default guess, 951 s. When the dual infeasibility stays above guard_inf_du for
    # guard_iterations consecutive iterations, the mesh is re-solved from the same start with
    # ipopt mu_max = guard_mu_max (that case: 447 iterations, 34 s, 80.23 rad). Not applied
    # from the start: it changes the iteration path of healthy solves (the default ergometer
    # sequence then ended 0.13 % apart between 100 and 200 intervals, not converged).
    # Thresholds: healthy ergometer solves peaked at 2.6e7 (longest run above 1e6: 21 iterations),
    # the pathological one stayed above 1e8 from iteration 25 on. guard_inf_du None: no guard.
    guard_inf_du: float | None = 1e8
    guard_iterations: int = 20
    guard_mu_max: float = 1.0

    def __post_init__(self) -> None:
        self.ipopt_extra = ipopt_options(self.ipopt_extra)


@dataclass
class ErgometerPredictiveSettings(_JsonMixin):
    """Sec. 4.3.2: maximise the final crank angle in `duration` from rest, fixed-hip model.

    hip_box: the hip joint centre is free within ± hip_box (m) of the model's default hip
    position (the thesis gives no numbers: "within the given bounds"; assumption).
    initial_crank: bounds of the (free) initial crank angle, rad (0 = right crank up; by
    symmetry of the two legs [0, π] covers every start).
    crank_upper: total crank angle bound (Table A.1's 55 rad is for the 4 s track launch;
    the thesis ergometer reached 79.4 rad in 5.5 s).
    guess_crank0 / guess_final_angle: rising-cadence guess (Sec. 4.3.2: crank at 75°).
    guess_final_cadence: when guess_final_angle is None the guess's cadence rises towards
    this crank rate (rad/s). 19 rad/s (181 rpm) puts the 5.5 s guess at 78 rad, near the
    thesis's optimum (79.4 rad), and the 1 s guess at 6.4 rad (our 1 s optimum: 6.37 rad).
    Measured (HS 100 intervals, loose loop band, bench/bench_problems.py machine): 319 IPOPT
    iterations from this guess against 562 from a 50 rad guess, and a better optimum (79.7
    against 78.7 rad).
    capacity_eps: width (rad/s) of the concentric/eccentric blend of the torque capacity used
    in the OCP (the model's own 0.02 rad/s made IPOPT crawl: 150 iterations without progress
    on 60 intervals; 0.5 rad/s converged); None = the model's.
    model: "ergometer-minimal" (default: the thesis's fixed-hip predictive model in its 3
    independent coordinates, worker.sim.reduced: loops closed exactly at every point),
    "ergometer" (the same model in 7 joint coordinates + 4 pedal-pin constraints within
    ±loop_tol; measured on the full problem: 1024 s and not converged by the rule against
    ~1-2 min and converged, README benchmarks) or "ergometer-free" (free hip, all its
    parameters fixed; used to make self-consistent synthetic tracking data).
    solver: 50 -> 100 -> 200 Hermite-Simpson intervals (the minimal-coordinate problem's
    objective changed 0.06 % from 50 to 100 intervals, but the 100-interval audit is flagged).
    """

    athlete: dict = field(default_factory=dict)
    bicycle: dict = field(default_factory=dict)
    model: str = "ergometer-minimal"
    duration: float = 5.5
    crank_inertia: float = 33.5
    crank_load: float = 0.0
    passive_scale: float = 1.0
    hip_box: float = 0.10
    initial_torque_max: float = 20.0
    initial_crank: tuple[float, float] = (0.0, math.pi)
    crank_upper: float = 150.0
    guess_crank0: float = math.radians(75.0)
    guess_final_angle: float | None = None
    guess_final_cadence: float = 19.0
    guess_hip: tuple[float, float] | None = None
    capacity_eps: float | None = 0.5
    torque_model: str = "capacity"  # or "prescaled" (thesis T_pre, see phase.py)
    loop_tol: float = LOOP_TOL
    continuation_loop_tol: float | None = 1e-3
    baumgarte: float = BAUMGARTE_ALPHA
    solver: SolverSettings = field(default_factory=lambda: SolverSettings(mesh=50))


@dataclass
class ErgometerTrackingSettings(_JsonMixin):
    """Sec. 4.2.2, eq. 4.2: track crank angle, crank torque and the right hip/knee/ankle
    angles of a trial (free-hip model), minimising joint torques; crank inertia free.

    trial: a dict of equal-length lists {"t", "crank", "crank_torque", "hip", "knee",
    "ankle"} (s, rad, N m, rad; joint angles in Table 3.2 convention) or None to pass the
    data to the builder directly. weights: W of eq. 4.2; torque_weight: W_M (per N m²).
    inertia_bounds: bounds of the fitted effective crank inertia (kg m²).
    joint_margin: joint bounds = measured range ± joint_margin (Sec. 4.2.2: 0.25 rad).
    hip_reference: what the trial's hip angle is measured from: "trunk" (Table 3.2 hip
    flexion) or "vertical" (the thigh from the downward vertical, Sec. 4.1; what StartLab's
    measured trials give).
    model: "ergometer-free-minimal" (default: the free-hip model in its 6 independent
    coordinates, worker.sim.reduced) or "ergometer-free" (10 joint coordinates + 4
    pedal-pin constraints within ±0.05 mm).
    """

    athlete: dict = field(default_factory=dict)
    bicycle: dict = field(default_factory=dict)
    trial: dict | None = None
    duration: float | None = None  # default: the trial's length
    weights: dict = field(
        default_factory=lambda: {
            "crank": 1.0,
            "crank_torque": 1.0,
            "hip": 1.0,
            "knee": 1.0,
            "ankle": 1.0,
        }
    )
    sigma: dict = field(default_factory=lambda: {"crank": 0.1})
    torque_weight: float = 1e-7
    inertia_bounds: tuple[float, float] = (5.0, 80.0)
    inertia_guess: float = 25.0
    joint_margin: float = 0.25
    hip_reference: str = "trunk"
    model: str = "ergometer-free-minimal"
    crank_upper: float = 150.0
    capacity_eps: float | None = 0.5
    torque_model: str = "capacity"  # or "prescaled" (thesis T_pre, see phase.py)
    continuation_loop_tol: float | None = 1e-3
    solver: SolverSettings = field(default_factory=lambda: SolverSettings(mesh=100))


@dataclass
class StandingStartSettings(_JsonMixin):
    """Sec. 5.2.1: pre-launch (bicycle clamped, `prelaunch` s) + launch (`launch` s), maximise
    the distance at the end (eq. 5.1), all states continuous at release.

    initial_crank: bounds of the clamped crank angle (a static parameter), rad.
    seat_clearance: the hip joint centre must stay above the line through the saddle top
    parallel to the frame minus this clearance wherever it is behind the seat post (smooth
    form, see `standing_start.hip_seat_margin`), m.
    mesh_gate: pre-launch intervals of the first mesh (launch: solver.mesh).
    model: "track-minimal" (default: track and gate models in their independent coordinates,
    worker.sim.reduced) or "track" (joint coordinates + pedal-pin constraints).
    """

    athlete: dict = field(default_factory=dict)
    bicycle: dict = field(default_factory=dict)
    prelaunch: float = 1.0
    launch: float = 4.0
    initial_crank: tuple[float, float] = (math.radians(30.0), math.radians(150.0))
    guess_crank0: float = math.radians(75.0)
    guess_distance: float = 25.0
    seat_clearance: float = 0.05
    mesh_gate: int = 20
    model: str = "track-minimal"
    passive_scale: float = 1.0
    cda: float = 0.0
    capacity_eps: float | None = 0.5
    torque_model: str = "capacity"  # or "prescaled" (thesis T_pre, see phase.py)
    continuation_loop_tol: float | None = 1e-3
    solver: SolverSettings = field(
        default_factory=lambda: SolverSettings(mesh=200, max_meshes=2, max_iter=1000)
    )
