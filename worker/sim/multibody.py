"""Planar multibody models in implicit (inverse-dynamics) DAE form, derived with CasADi.

Formulation (chosen for direct collocation; see also the model modules):

* Redundant *joint* coordinates q (crank angle, joint angles, frame pose) with the loop
  closures (feet pinned to pedals) kept as position constraints φ(q) = 0 and Lagrange
  multipliers λ as algebraic variables. No closed-form leg closure: that closure has a
  Jacobian ∝ sin(knee) and a prototype built on it "gained ~800 J" snapping through the
  straight knee (issue 3). With multipliers the equations stay regular; we still bound the
  knee at >= 0.25 rad (Table A.1 allows 0.05) because the closed chain itself changes
  mobility at full extension.
* Dynamics as an implicit residual, linear in (q̈, λ), with no matrix inversion:
      r(q, q̇, q̈, τ, λ, s, p) = M(q) q̈ + h(q, q̇) - Q(q, q̇, τ, s, p) + Φ_q(q)^T λ = 0
  M = Σ_b m_b J_b^T J_b + I_b J_θb^T J_θb (body COM and orientation Jacobians),
  h = (∂(M q̇)/∂q) q̇ - ∂T/∂q + ∂V/∂q (Lagrange's equations). Q collects the joint torques
  (active τ plus passive, each applied as (∂θ_joint/∂q)^T τ) and external forces
  ((∂r/∂q)^T F for a force F at point r(q)). In collocation the OCP uses q̈ and λ as
  algebraic variables z, so every constraint is a small, sparse SX expression, Newton sees a
  residual that is polynomial-ish in z, and the mass matrix is never inverted.
  Semi-explicit DAE for worker/ocp:  x = [q, q̇, τ, s], u = τ̇, z = [q̈, λ],
      ẋ = [q̇, q̈, u, extra_ode(q, q̇, s, p)],   0 = residual(...),   0 = φ(q)
  (or its velocity/acceleration forms, all provided).
* Energy: E = T + V; by construction  dE/dt = P_joint + P_ext  whenever the residual and the
  velocity constraint Φ_q q̇ = 0 hold (constraint forces do no work). `energy_audit` returns
  the three terms so that every OCP result can be audited.

Every Function is built once per model from SX and accepts floats (DM) or symbols.
Standard argument names: q, qd, qdd, tau, lam, s (extra states, e.g. tyre slips; may be
empty), p (model parameter vector, layout in `p_names`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from worker.sim.active_torque import JointActuator

GRAVITY = 9.81  # m/s^2


@dataclass
class Body:
    name: str
    mass: float | ca.SX
    inertia: float | ca.SX  # about the COM, sagittal plane
    com: ca.SX  # (2,) world position of the COM
    angle: ca.SX  # absolute orientation (counter-clockwise, seen from the right side)


@dataclass
class Joint:
    name: str
    angle: ca.SX  # joint angle (Table 3.2 convention) as a function of q (and p)
    actuator: JointActuator
    passive: ca.SX | float = 0.0  # passive torque (function of q), added to τ
    bounds: tuple[float, float] = (-np.inf, np.inf)


@dataclass
class MultibodyModel:
    """Everything the OCP layer needs for one model (see module docstring)."""

    name: str
    q_names: list[str]
    tau_names: list[str]
    s_names: list[str]
    p_names: list[str]
    p_default: np.ndarray
    c_names: list[str]
    q_lower: np.ndarray
    q_upper: np.ndarray
    qd_lower: np.ndarray
    qd_upper: np.ndarray
    s_lower: np.ndarray
    s_upper: np.ndarray
    q_default: np.ndarray
    actuators: list[JointActuator]
    tau_rate_max: np.ndarray
    residual: ca.Function  # (q, qd, qdd, tau, lam, s, p) -> r (n_q)
    constraints: ca.Function  # (q, p) -> φ (n_c)
    constraint_jacobian: ca.Function  # (q, p) -> Φ_q (n_c x n_q)
    constraint_velocity: ca.Function  # (q, qd, p) -> Φ_q q̇
    constraint_acceleration: ca.Function  # (q, qd, qdd, p) -> Φ_q q̈ + Φ̇_q q̇
    mass_matrix: ca.Function  # (q, p) -> M
    bias: ca.Function  # (q, qd, tau, s, p) -> h - Q   (so M q̈ + bias + Φ_q^T λ = 0)
    extra_ode: ca.Function  # (q, qd, s, p) -> ṡ
    energy: ca.Function  # (q, qd, p) -> (T, V)
    power: ca.Function  # (q, qd, tau, s, p) -> (P_joint, P_ext)
    energy_audit: ca.Function  # (q, qd, qdd, tau, s, p) -> (dEdt, P_joint, P_ext)
    joint_angles: ca.Function  # (q, p) -> θ (n_tau), Table 3.2 convention
    joint_velocities: ca.Function  # (q, qd, p) -> θ̇ (n_tau)
    torque_capacity: ca.Function  # (q, qd, p) -> (cap_pos, cap_neg), both >= 0
    derived: ca.Function  # (q, qd, qdd, tau, lam, s, p) -> named outputs
    points: ca.Function  # (q, p) -> named 2-vectors of the stick figure (plotting)
    description: dict[str, str] = field(default_factory=dict)
    # Minimal-coordinate models (worker.sim.reduced): the constrained model they embed,
    # lift (m, ṁ, m̈, p) -> (q, q̇, q̈) of the parent, project = its left inverse, and the
    # parent's coordinate bounds as path limits (q, q̇, p) -> rows. None/empty otherwise.
    parent: MultibodyModel | None = None
    lift: ca.Function | None = None
    project: ca.Function | None = None
    limits: ca.Function | None = None
    limit_names: list[str] = field(default_factory=list)
    limit_lower: np.ndarray = field(default_factory=lambda: np.zeros(0))
    limit_upper: np.ndarray = field(default_factory=lambda: np.zeros(0))
    limit_scale: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def n_q(self) -> int:
        return len(self.q_names)

    @property
    def n_c(self) -> int:
        return len(self.c_names)

    @property
    def n_tau(self) -> int:
        return len(self.tau_names)

    @property
    def n_s(self) -> int:
        return len(self.s_names)

    @property
    def n_dof(self) -> int:
        return self.n_q - self.n_c

    def param(self, **values: float) -> np.ndarray:
        """Default parameter vector with some entries replaced by name."""
        p = self.p_default.copy()
        for k, v in values.items():
            p[self.p_names.index(k)] = v
        return p


class FunctionMaker:
    """ca.Function named `<tag>_<suffix>` on the model's symbols by input name."""

    def __init__(self, tag: str, symbols: dict[str, ca.SX]) -> None:
        self.tag, self.symbols = tag, symbols

    def __call__(self, suffix: str, inputs: str, **outputs: ca.SX) -> ca.Function:
        names = inputs.split()
        return ca.Function(
            f"{self.tag}_{suffix}",
            [self.symbols[n] for n in names],
            list(outputs.values()),
            names,
            list(outputs),
        )


@dataclass
class EnergyTerms:
    """Expressions of a model's energy, power, joint angles and torque capacities."""

    T: ca.SX
    V: ca.SX
    p_joint: ca.SX
    p_ext: ca.SX
    de_dt: ca.SX  # dE/dt
    theta: ca.SX
    theta_dot: ca.SX
    cap_pos: ca.SX
    cap_neg: ca.SX


def energy_functions(make: FunctionMaker, e: EnergyTerms) -> dict[str, ca.Function]:
    """The functions every formulation of a model has alike: energy, power, the work-energy
    audit's terms, joint angles and rates, torque capacities."""
    return {
        "energy": make("energy", "q qd p", T=e.T, V=e.V),
        "power": make("power", "q qd tau s p", P_joint=e.p_joint, P_ext=e.p_ext),
        "energy_audit": make(
            "energy_audit", "q qd qdd tau s p", dEdt=e.de_dt, P_joint=e.p_joint, P_ext=e.p_ext
        ),
        "joint_angles": make("theta", "q p", theta=e.theta),
        "joint_velocities": make("theta_dot", "q qd p", theta_dot=e.theta_dot),
        "torque_capacity": make("capacity", "q qd p", cap_pos=e.cap_pos, cap_neg=e.cap_neg),
    }


class ModelBuilder:
    """Collects bodies, joints, constraints and forces, then derives the equations."""

    def __init__(
        self,
        q_names: list[str],
        s_names: list[str],
        p_names: list[str],
        constants: dict[str, float] | None = None,
    ):
        """constants: athlete and bicycle numbers appended to p (worker.sim.constants), their
        values appended to the model's p_default by `build`."""
        self.constants = dict(constants or {})
        p_names = [*p_names, *self.constants]
        self.q = ca.SX.sym("q", len(q_names))
        self.qd = ca.SX.sym("qd", len(q_names))
        self.s = ca.SX.sym("s", len(s_names))
        self.p = ca.SX.sym("p", len(p_names))
        self.q_names, self.s_names, self.p_names = q_names, s_names, p_names
        self.bodies: list[Body] = []
        self.joints: list[Joint] = []
        self.phi: list[ca.SX] = []
        self.c_names: list[str] = []
        self.q_ext = ca.SX.zeros(len(q_names))  # external generalised forces
        self.v_extra: ca.SX = ca.SX(0)  # extra potential energy (tyre springs)
        self.s_dot: list[ca.SX] = []
        self.derived_exprs: dict[str, ca.SX] = {}
        self.points: dict[str, ca.SX] = {}

    # -- helpers for model code --------------------------------------------------------
    def qi(self, name: str) -> ca.SX:
        return self.q[self.q_names.index(name)]

    def pi(self, name: str) -> ca.SX:
        return self.p[self.p_names.index(name)]

    def si(self, name: str) -> ca.SX:
        return self.s[self.s_names.index(name)]

    def velocity(self, expr: ca.SX) -> ca.SX:
        """Time derivative of an expression of q."""
        return ca.jtimes(expr, self.q, self.qd)

    def add_body(self, body: Body) -> None:
        self.bodies.append(body)

    def add_joint(self, joint: Joint) -> None:
        self.joints.append(joint)

    def add_constraint(self, names: list[str], expr: ca.SX) -> None:
        self.c_names += names
        self.phi.append(expr)

    def add_point_force(self, point: ca.SX, force: ca.SX) -> None:
        self.q_ext += ca.mtimes(ca.jacobian(point, self.q).T, force)

    def add_torque(self, angle: ca.SX, torque: ca.SX) -> None:
        """Torque acting on the (absolute or relative) angle expression `angle`."""
        self.q_ext += ca.jacobian(angle, self.q).T * torque

    def add_generalized_force(self, qf: ca.SX) -> None:
        self.q_ext += qf

    # -- derivation ----------------------------------------------------------------------
    def build(self, name: str, **meta) -> MultibodyModel:
        q, qd, s, p = self.q, self.qd, self.s, self.p
        meta["p_default"] = np.concatenate(
            [np.asarray(meta["p_default"], float), list(self.constants.values())]
        )
        nq = q.numel()
        qdd = ca.SX.sym("qdd", nq)
        phi = ca.vertcat(*self.phi) if self.phi else ca.SX(0, 1)
        nc = phi.numel()
        lam = ca.SX.sym("lam", nc)
        tau = ca.SX.sym("tau", len(self.joints))

        M = ca.SX.zeros(nq, nq)
        V = self.v_extra
        for b in self.bodies:
            jc = ca.jacobian(b.com, q)
            ja = ca.jacobian(b.angle, q)
            M += b.mass * ca.mtimes(jc.T, jc) + b.inertia * ca.mtimes(ja.T, ja)
            V += b.mass * GRAVITY * b.com[1]
        T = 0.5 * ca.dot(qd, ca.mtimes(M, qd))
        # Inertial generalised forces in Kane's form, Σ_b m J_bᵀ a_b + I J_θbᵀ α_b with
        # a_b = J_b q̈ + J̇_b q̇: algebraically identical to M q̈ + (∂(M q̇)/∂q) q̇ - ∂T/∂q of
        # Lagrange's equations but ~5x fewer SX nodes (no derivative of the n x n matrix M).
        inertial = ca.SX.zeros(nq)
        for b in self.bodies:
            for pos_expr, coef in ((b.com, b.mass), (b.angle, b.inertia)):
                vel = ca.jtimes(pos_expr, q, qd)
                acc = ca.jtimes(vel, q, qd) + ca.jtimes(vel, qd, qdd)
                inertial += coef * ca.jtimes(pos_expr, q, acc, True)
        inertial_0 = ca.substitute(inertial, qdd, ca.SX.zeros(nq))
        h = inertial_0 + ca.gradient(V, q)  # h(q, q̇) = J̇-terms + ∂V/∂q

        theta = ca.vertcat(*[j.angle for j in self.joints])
        theta_dot = ca.jtimes(theta, q, qd)
        passive = ca.vertcat(*[ca.SX(j.passive) for j in self.joints])
        tau_total = tau + passive
        jt = ca.jacobian(theta, q)
        q_joint = ca.mtimes(jt.T, tau_total)
        Q = q_joint + self.q_ext
        phiq = ca.jacobian(phi, q)
        res = inertial + ca.gradient(V, q) - Q + ca.mtimes(phiq.T, lam)
        phi_v = ca.mtimes(phiq, qd)
        phi_a = ca.mtimes(phiq, qdd) + ca.mtimes(ca.jacobian(phi_v, q), qd)
        p_joint = ca.dot(theta_dot, tau_total)
        p_ext = ca.dot(qd, self.q_ext)
        E = T + V
        dEdt = ca.dot(ca.gradient(E, q), qd) + ca.dot(ca.gradient(E, qd), qdd)
        s_dot = ca.vertcat(*self.s_dot) if self.s_dot else ca.SX(0, 1)

        cap_pos = ca.vertcat(
            *[j.actuator.capacity_pos(theta[i], theta_dot[i]) for i, j in enumerate(self.joints)]
        )
        cap_neg = ca.vertcat(
            *[j.actuator.capacity_neg(theta[i], theta_dot[i]) for i, j in enumerate(self.joints)]
        )

        # common derived outputs, model-specific ones were added by the model code
        com_total = sum((b.mass * b.com for b in self.bodies), ca.SX.zeros(2)) / sum(
            b.mass for b in self.bodies
        )
        derived = {
            "active_torque": tau,
            "passive_torque": passive,
            "joint_angle": theta,
            "joint_velocity": theta_dot,
            "joint_power": theta_dot * tau_total,
            "system_com": com_total,
            "system_com_velocity": ca.jtimes(com_total, q, qd),
            "constraint_error": phi,
            "constraint_error_norm": ca.norm_2(phi) if nc else ca.SX(0),
            "kinetic_energy": T,
            "potential_energy": V,
        }
        derived.update(self.derived_exprs)
        # derived expressions may use qdd/lam/tau via placeholders registered by the model
        subs_from = [self._lam_ph, self._tau_ph] if hasattr(self, "_lam_ph") else []
        subs_to = [lam, tau] if subs_from else []
        dnames = list(derived)
        dexpr = [derived[k] for k in dnames]
        if subs_from:
            dexpr = ca.substitute(dexpr, subs_from, subs_to)
        fn = ca.Function
        name_id = name.replace("-", "_")
        args7 = [q, qd, qdd, tau, lam, s, p]
        names7 = ["q", "qd", "qdd", "tau", "lam", "s", "p"]
        m = MultibodyModel(
            name=name,
            q_names=list(self.q_names),
            tau_names=[j.name for j in self.joints],
            s_names=list(self.s_names),
            p_names=list(self.p_names),
            c_names=list(self.c_names),
            actuators=[j.actuator for j in self.joints],
            residual=fn(f"{name_id}_residual", args7, [res], names7, ["r"]),
            constraints=fn(f"{name_id}_constraints", [q, p], [phi], ["q", "p"], ["phi"]),
            constraint_jacobian=fn(f"{name_id}_phiq", [q, p], [phiq], ["q", "p"], ["phiq"]),
            constraint_velocity=fn(
                f"{name_id}_phiv", [q, qd, p], [phi_v], ["q", "qd", "p"], ["phi_v"]
            ),
            constraint_acceleration=fn(
                f"{name_id}_phia", [q, qd, qdd, p], [phi_a], ["q", "qd", "qdd", "p"], ["phi_a"]
            ),
            mass_matrix=fn(f"{name_id}_M", [q, p], [M], ["q", "p"], ["M"]),
            bias=fn(
                f"{name_id}_bias", [q, qd, tau, s, p], [h - Q], ["q", "qd", "tau", "s", "p"], ["b"]
            ),
            extra_ode=fn(
                f"{name_id}_sdot", [q, qd, s, p], [s_dot], ["q", "qd", "s", "p"], ["sdot"]
            ),
            **energy_functions(
                FunctionMaker(name_id, {"q": q, "qd": qd, "qdd": qdd, "tau": tau, "s": s, "p": p}),
                EnergyTerms(T, V, p_joint, p_ext, dEdt, theta, theta_dot, cap_pos, cap_neg),
            ),
            derived=fn(f"{name_id}_derived", args7, dexpr, names7, dnames),
            points=fn(
                f"{name_id}_points",
                [q, p],
                list(self.points.values()),
                ["q", "p"],
                list(self.points),
            ),
            tau_rate_max=np.array([j.actuator.rate_max for j in self.joints]),
            **meta,
        )
        return m

    def placeholders(self) -> tuple[ca.SX, ca.SX]:
        """Symbols standing for λ and τ inside model-specific derived outputs."""
        if not hasattr(self, "_lam_ph"):
            nc = sum(e.numel() for e in self.phi)
            self._lam_ph = ca.SX.sym("lam_ph", nc)
            self._tau_ph = ca.SX.sym("tau_ph", len(self.joints))
        return self._lam_ph, self._tau_ph
