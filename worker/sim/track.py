"""Track model: cyclist + bicycle (thesis Ch. 3, App. A.1), and its gate-clamped variant.

Track, 10 DOF = 14 coordinates - 4 constraints (feet pinned to the pedals):
  q = [x, z, pitch, front_wheel, crank, wrist, elbow, shoulder,
       hip_r, knee_r, ankle_r, hip_l, knee_l, ankle_l]
  x: horizontal BB position (m); z: BB height minus its nominal height bike.bb_height (m,
  Table A.1 "frame z"); pitch: frame pitch, nose up + (rad); front_wheel: front wheel
  rotation relative to the fork, forward rolling + (rad); crank: relative to the frame,
  0 = right crank up, forward pedalling +. The rear wheel turns gear_ratio (50/14) times the
  crank (ideal gear, Sec. 3.1), so it has no coordinate. Hands rigidly on the bars at 45°
  (Sec. 3.3); lumped arm chain -> trunk (25° spine) -> hips -> legs -> pedals.
  s = [slip_rear, slip_front]: longitudinal slips with relaxation (eq. 3.5).
  p = [k_z, c_z, c_rr, tyre_mu, cda, passive_scale]
    k_z, c_z: tyre vertical stiffness/damping (eq. 3.3); c_rr (eq. 3.7); tyre_mu: Pacejka D
    (Table 3.1, 1.642; 0 turns the longitudinal force off); cda: drag area (eq. 3.1; 0 = off,
    the thesis default); passive_scale: 1 = Riener-Edrich passive torques, 0 = off.
Tyres (per wheel): deflection ρ = smooth max(0, R0 - hub height) (flat track at z = 0), the
  spring's energy ½ k_z ρ² is part of V (so it is exactly conservative), damping -c_z ρ̇ and
  Pacejka Fx(ε, Fz) with Fz = k_z ρ + c_z ρ̇ act at the contact point; Fx does work on the
  contact point's material velocity ẋ_hub - Ω R0 (slip power, <= 0 in steady slip); rolling
  resistance is a moment R0 Fz c_rr opposing the wheel spin Ω (eq. 3.7); drag acts at the BB.

Gate-clamped (pre-launch, Sec. 5.2.1: "the bicycle is treated as being completely fixed"),
5 DOF = 9 coordinates - 4 constraints: the frame, wheels and crank are fixed (the rear wheel
rests on the track and the gear is fixed, so the crank cannot turn either):
  q = [wrist, elbow, shoulder, hip_r, knee_r, ankle_r, hip_l, knee_l, ankle_l]
  p = [crank_angle, passive_scale]; the frame sits at x = z = pitch = 0.
  To continue into the launch phase, copy these coordinates and set x, z, pitch,
  front_wheel, crank (and their rates) to the gate values (`gate_to_track_state`).
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from worker.sim import cyclist as cy
from worker.sim.anthropometry import AthleteBody
from worker.sim.bicycle import Bicycle
from worker.sim.constants import Getter, picker, rider_constants, segments, track_constants, trunk
from worker.sim.ergometer import (
    ARM_Q,
    DEFAULT_CRANK_ANGLE,
    FOOT_BOUNDS,
    FOOT_RATE_BOUNDS,
    LEG_Q,
    build_stateless,
    default_hip_position,
)
from worker.sim.limits import CRANK_BOUNDS, CRANK_RATE_BOUNDS, JOINT_BOUNDS, JOINT_RATE_BOUNDS
from worker.sim.multibody import Body, ModelBuilder, MultibodyModel
from worker.sim.pose import solve_pose
from worker.sim.reduced import reduce_model
from worker.sim.smoothing import pos
from worker.sim.tyre import (
    CDA_DEFAULT,
    deflection,
    drag_force,
    pacejka_fx,
    rolling_moment,
    slip_rate,
    vertical_force,
)

# Table A.1 (frame z bounds widened below to -0.02 so the static tyre deflection of a heavy
# rider fits; the thesis's -0.005 is for its 7 kg bike + Cyclist X)
FRAME_BOUNDS = {
    "x": ((0.0, 60.0), (0.0, 25.0)),
    "z": ((-0.02, 0.001), (-0.1, 0.1)),
    "pitch": ((-0.03, 0.03), (-0.7, 0.7)),
    "front_wheel": ((0.0, 190.0), (0.0, 75.0)),
    "crank": (CRANK_BOUNDS, CRANK_RATE_BOUNDS),
}
SLIP_BOUNDS = (-1.0, 1.0)  # assumption: |ε| <= 1 is far past the force peak (B = 7.3)
TRACK_P = ["k_z", "c_z", "c_rr", "tyre_mu", "cda", "passive_scale"]
assert CDA_DEFAULT > 0  # available for the option; default parameter value below is 0


def _rider(b: ModelBuilder, athlete: AthleteBody, bike: Bicycle, origin, pitch, crank, passive):
    """Crank, arm pair, trunk and legs on a frame at `origin` (BB) with `pitch`."""
    r = cy.rot(pitch)
    pr, pl = cy.crank_pedals(origin, pitch, crank, b.pi("crank_length"))
    b.add_body(Body("crank", 0.0, bike.crank_inertia, origin, pitch - crank))
    grip = origin + ca.mtimes(r, ca.DM(bike.handlebar))
    arm = cy.add_arms(b, athlete, grip, pitch + bike.hand_angle)
    tg = trunk(b.pi)
    hip, trunk_com, xyph = cy.trunk_from_shoulder(arm.shoulder, arm.phi_trunk, tg)
    b.add_body(Body("trunk", tg.mass, tg.inertia, trunk_com, arm.phi_trunk))
    legs = cy.add_legs(b, athlete, hip, arm.phi_trunk, 0.0, passive)
    cy.add_pedal_constraints(b, legs, origin, pr, pl)
    b.placeholders()
    b.derived_exprs.update(cy.pedal_outputs(b, origin, pr, pl, crank, b.pi("crank_length")))
    hip_rel = ca.mtimes(r.T, hip - origin)  # in frame coordinates (Fig. 5.17)
    b.derived_exprs["hip_rel_bb"] = hip_rel
    b.derived_exprs["hip_rel_bb_velocity"] = b.velocity(hip_rel)
    pts = {"bb": origin, "pedal_r": pr, "pedal_l": pl, "grip": grip, "wrist": arm.wrist}
    pts.update(elbow=arm.elbow, shoulder=arm.shoulder, xyph=xyph)
    for tag, leg in legs.items():
        for k in ("hip", "knee", "ankle", "heel", "toe"):
            pts[f"{k}_{tag}"] = getattr(leg, k)
    return pts


def _bounds(names):
    lo, hi, vlo, vhi = [], [], [], []
    for n in names:
        if n in FRAME_BOUNDS:
            (a, c), (va, vc) = FRAME_BOUNDS[n]
        else:
            j = n.split("_")[0]
            (a, c), vc = JOINT_BOUNDS[j], JOINT_RATE_BOUNDS[j]
            va = -vc
        lo.append(a)
        hi.append(c)
        vlo.append(va)
        vhi.append(vc)
    return (np.array(v, dtype=float) for v in (lo, hi, vlo, vhi))


def build_track(athlete: AthleteBody, bike: Bicycle) -> MultibodyModel:
    tp = bike.tyre
    q_names = ["x", "z", "pitch", "front_wheel", "crank", *ARM_Q, *LEG_Q]
    b = ModelBuilder(q_names, ["slip_rear", "slip_front"], TRACK_P, track_constants(athlete, bike))
    x, z, pitch = b.qi("x"), b.qi("z"), b.qi("pitch")
    crank, fw = b.qi("crank"), b.qi("front_wheel")
    origin = ca.vertcat(x, bike.bb_height + z)
    r = cy.rot(pitch)
    frame_com = origin + ca.mtimes(r, ca.DM(bike.frame_com))
    b.add_body(Body("frame", bike.frame_mass, bike.frame_inertia, frame_com, pitch))
    pts = _rider(b, athlete, bike, origin, pitch, crank, b.pi("passive_scale"))

    k_z, c_z, c_rr, mu = b.pi("k_z"), b.pi("c_z"), b.pi("c_rr"), b.pi("tyre_mu")
    r0 = bike.wheel_radius
    wheel_out = {}
    for tag, hub_local, spin_rel in (
        ("rear", bike.rear_hub, b.pi("gear_ratio") * crank),
        ("front", bike.front_hub, fw),
    ):
        hub = origin + ca.mtimes(r, ca.DM(hub_local))
        angle = pitch - spin_rel  # absolute wheel angle (CCW)
        b.add_body(Body(f"wheel_{tag}", bike.wheel_mass, bike.wheel_inertia, hub, angle))
        rho = deflection(r0, hub[1], tp)
        rho_dot = b.velocity(rho)
        b.v_extra += 0.5 * k_z * rho**2  # eq. 3.3 spring, as potential energy
        b.add_generalized_force(-c_z * rho_dot * ca.jacobian(rho, b.q).T)  # eq. 3.3 damper
        gap = r0 - hub[1]
        sigma = 0.5 * (1 + gap / ca.sqrt(gap**2 + tp.deflection_eps**2))  # dρ/d(gap)
        fz = vertical_force(rho, rho_dot, k_z, c_z) * sigma  # eq. 3.3, on the hub
        spin = -b.velocity(angle)  # Ω, forward rolling +
        vx = b.velocity(hub[0])
        slip = b.si(f"slip_{tag}")
        fz_c = pos(fz, 1.0)  # contact force for friction: a tyre cannot pull (1 N width)
        fx = pacejka_fx(slip, fz_c, tp) * (mu / tp.D)  # eq. 3.2 with D -> tyre_mu
        contact_material_x = hub[0] + r0 * angle  # d/dt = ẋ_hub - Ω R0
        b.add_point_force(contact_material_x, fx)
        b.add_torque(angle, rolling_moment(r0, fz_c, c_rr, spin, tp))  # eq. 3.7, opposes Ω
        b.s_dot.append(slip_rate(slip, spin * r0, vx, tp))  # eq. 3.5
        wheel_out.update(
            {
                f"normal_force_{tag}": fz,
                f"longitudinal_force_{tag}": fx,
                f"slip_{tag}": slip,
                f"wheel_speed_{tag}": spin,
                f"tyre_deflection_{tag}": rho,
                f"slip_velocity_{tag}": vx - spin * r0,
            }
        )
        pts[f"hub_{tag}"] = hub
    b.add_point_force(x, -drag_force(b.velocity(x), b.pi("cda")))  # eq. 3.1
    b.derived_exprs.update(wheel_out)
    b.derived_exprs["frame_velocity"] = b.velocity(x)
    b.derived_exprs["distance"] = x
    b.points = {k: ca.SX(v) for k, v in pts.items()}
    p_default = np.array([tp.k_z, tp.c_z, tp.c_rr, tp.D, 0.0, 1.0])
    lo, hi, vlo, vhi = _bounds(q_names)
    model = b.build(
        "track",
        p_default=p_default,
        q_lower=lo,
        q_upper=hi,
        qd_lower=vlo,
        qd_upper=vhi,
        s_lower=np.full(2, SLIP_BOUNDS[0]),
        s_upper=np.full(2, SLIP_BOUNDS[1]),
        q_default=np.zeros(len(q_names)),
        description={"dof": "10", "section": "thesis Ch. 3, App. A"},
    )
    model.q_default = _default_pose(model, athlete, bike, model.p_default, frame=True)
    return model


def build_track_gate(athlete: AthleteBody, bike: Bicycle) -> MultibodyModel:
    q_names = [*ARM_Q, *LEG_Q]
    b = ModelBuilder(q_names, [], ["crank_angle", "passive_scale"], rider_constants(athlete, bike))
    origin = ca.DM([0.0, bike.bb_height])
    pts = _rider(b, athlete, bike, origin, 0.0, b.pi("crank_angle"), b.pi("passive_scale"))
    b.points = {k: ca.SX(v) for k, v in pts.items()}
    p_default = np.array([DEFAULT_CRANK_ANGLE, 1.0])
    model = build_stateless(
        b, "track-gate", q_names, p_default, {"dof": "5", "section": "thesis 5.2.1 (pre-launch)"}
    )
    model.q_default = _default_pose(model, athlete, bike, model.p_default, frame=False)
    return model


def _default_pose(model, athlete, bike, p, frame: bool) -> np.ndarray:
    hx, hz = default_hip_position(athlete, bike)
    arms_legs = [1.2, 0.6, 1.4, 2.0, 1.6, 0.3, 1.7, 1.6, -0.1]
    if frame:
        guess = np.array([0.0, 0.0, 0.0, 0.0, DEFAULT_CRANK_ANGLE, *arms_legs])
        fixed = ["x", "z", "pitch", "front_wheel", "crank"]
    else:
        guess = np.array(arms_legs)
        fixed = []
    if frame:  # static tyre deflection estimate: total weight shared by two springs
        total = athlete.mass_kg + bike.total_mass
        guess[1] = -total * 9.81 / (2 * bike.tyre.k_z) - bike.tyre.deflection_eps / 2
    target = {"hip_r": (hx, bike.bb_height + guess[1] * frame + hz)}
    return solve_pose(model, p, guess, fixed=fixed, point_targets=target)


def gate_to_track_state(gate_q: np.ndarray, crank_angle: float) -> np.ndarray:
    """Track coordinates from gate coordinates (frame at x = z = pitch = 0)."""
    return np.concatenate([[0.0, 0.0, 0.0, 0.0, crank_angle], np.asarray(gate_q, dtype=float)])


FRAME_Q = ["x", "z", "pitch", "front_wheel", "crank"]
FEET = ["foot_r", "foot_l"]


def _rider_q(get: Getter, bike: Bicycle, origin, pitch, crank, arm_m, feet_m):
    """Joint coordinates of `_rider`'s arms and legs from the arm joints and the absolute foot
    angles (legs by two-link inverse kinematics, cyclist.leg_ik); `get`: the model
    parameters by name (the athlete's numbers, worker.sim.constants)."""
    segs = segments(get)
    pr, pl = cy.crank_pedals(origin, pitch, crank, get("crank_length"))
    grip = origin + ca.mtimes(cy.rot(pitch), ca.DM(bike.handlebar))
    arm = cy.arm_chain_from_grip(grip, pitch + bike.hand_angle, *arm_m, segs)
    hip, _, _ = cy.trunk_from_shoulder(arm.shoulder, arm.phi_trunk, trunk(get))
    right = cy.leg_ik(hip, arm.phi_trunk, pr, feet_m[0], segs)
    left = cy.leg_ik(hip, arm.phi_trunk, pl, feet_m[1], segs)
    return [*arm_m, *right, *left]


def _feet_of_q(bike: Bicycle, pitch, arm_legs):
    """Absolute foot angles from [wrist, elbow, shoulder, hip_r, ..., ankle_l] (inverse of
    `_rider_q`'s inputs; cy.arm_chain_from_grip's trunk angle)."""
    w, e, sh = arm_legs[0], arm_legs[1], arm_legs[2]
    phi_trunk = pitch + bike.hand_angle - w - e - sh + cy.SPINE_ANGLE
    return [cy.foot_angle(phi_trunk, *ca.vertsplit(arm_legs[i : i + 3])) for i in (3, 6)]


def _minimal_bounds(names):
    lo, hi, vlo, vhi = _bounds([n for n in names if n not in FEET])
    nf = len(FEET)
    return (
        np.r_[lo, [FOOT_BOUNDS[0]] * nf],
        np.r_[hi, [FOOT_BOUNDS[1]] * nf],
        np.r_[vlo, [FOOT_RATE_BOUNDS[0]] * nf],
        np.r_[vhi, [FOOT_RATE_BOUNDS[1]] * nf],
    )


def build_track_minimal(athlete: AthleteBody, bike: Bicycle) -> MultibodyModel:
    """The track model in its 10 independent coordinates [x, z, pitch, front_wheel, crank,
    wrist, elbow, shoulder, foot_r, foot_l] (worker.sim.reduced)."""
    parent = build_track(athlete, bike)
    m_names = [*FRAME_Q, *ARM_Q, *FEET]

    def q_of_m(m, p):
        origin = ca.vertcat(m[0], bike.bb_height + m[1])
        get = picker(parent.p_names, p)
        rider = _rider_q(get, bike, origin, m[2], m[4], ca.vertsplit(m[5:8]), [m[8], m[9]])
        return ca.vertcat(m[0], m[1], m[2], m[3], m[4], *rider)

    def m_of_q(q, p):
        return ca.vertcat(q[0:8], *_feet_of_q(bike, q[2], q[5:14]))

    return reduce_model(
        parent,
        "track-minimal",
        m_names,
        q_of_m,
        m_of_q,
        *_minimal_bounds(m_names),
        {"coordinates": "minimal: frame, crank, arm joints, foot angles (worker.sim.reduced)"},
    )


def build_track_gate_minimal(athlete: AthleteBody, bike: Bicycle) -> MultibodyModel:
    """The gate-clamped model in its 5 independent coordinates [wrist, elbow, shoulder,
    foot_r, foot_l] (worker.sim.reduced)."""
    parent = build_track_gate(athlete, bike)
    m_names = [*ARM_Q, *FEET]
    origin = ca.DM([0.0, bike.bb_height])

    def q_of_m(m, p):
        get = picker(parent.p_names, p)
        rider = _rider_q(get, bike, origin, 0.0, p[0], ca.vertsplit(m[0:3]), [m[3], m[4]])
        return ca.vertcat(*rider)

    def m_of_q(q, p):
        return ca.vertcat(q[0:3], *_feet_of_q(bike, 0.0, q))

    return reduce_model(
        parent,
        "track-gate-minimal",
        m_names,
        q_of_m,
        m_of_q,
        *_minimal_bounds(m_names),
        {"coordinates": "minimal: arm joints, foot angles (worker.sim.reduced)"},
    )
