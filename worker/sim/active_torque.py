"""Active joint-torque capacity: Anderson et al. (lower limb) and van Soest (upper limb).

Lower limb, thesis eq. 3.8 with Table 3.3 (Anderson, Madigan & Nussbaum 2007, J Biomech
40:3105-3113; C1 row from Kordi et al. as in the thesis):

    T = C1 cos(C2 (θ - C3)) f(ω),
    f(ω) = g(ω)                 ω >= 0 (concentric)
    f(ω) = g(-ω) (1 - C6 ω)      ω < 0  (eccentric),
    g(u) = (2C4C5 + u(C5-3C4)) / (2C4C5 + u(2C5-4C4))

θ is the joint angle in the Table 3.2 convention (flexion / dorsiflexion positive; C3 values
of Table 3.3 are in that convention) and ω is the velocity in the direction of the
actuator group: ω = θ̇ for flexors/dorsiflexors, ω = -θ̇ for extensors/plantarflexors, so
ω > 0 is concentric (torque and velocity of the same sign, Sec. 3.4.1).

Upper limb, eq. 3.9 (S = 2, Tr = 1.5, Γ = 3, ω_max = 10 rad/s):
    f(ω) = (ω_max - ω) / (ω_max + Γ ω)                                        ω >= 0
    f(ω) = ((1-Tr) ω_max + S ω Tr (Γ+1)) / ((1-Tr) ω_max + S ω (Γ+1))          ω < 0

Smoothing (needed for Newton/IPOPT; a hard switch did not converge, issue 3):
  *concentric/eccentric*: both branches are written as functions of a non-negative argument
  and combined as f = f_con(ω⁺) · f_ecc(ω⁻) with the smooth positive parts
  ω⁺ = (ω + sqrt(ω² + δ²))/2, ω⁻ = (-ω + sqrt(ω² + δ²))/2 (δ = OMEGA_EPS). Far from 0 one
  factor is ≈ 1, the other is the exact branch; no branch is ever evaluated outside its own
  domain (the eccentric formula of eq. 3.8 evaluated at ω > 0 has a pole, e.g. 6.5 rad/s for
  knee extension, which a tanh blend of the two formulas would hit). C-infinity.
  Maximum deviation from the piecewise form, relative to C1 cos(·), on |ω| <= 20 rad/s,
  measured with a 20001-point grid (tests/sim/test_active_torque.py checks these bounds):
  lower limb 0.43 % (ankle plantarflexion, the worst group; knee extension 0.31 %, others
  < 0.1 %), upper limb 0.39 %, all at ω = 0; documented bound VELOCITY_BLEND_MAX_ERROR.
  *flexor vs extensor by torque sign* (:func:`capacity_by_sign`):
  T_cap = s T_flex + (1 - s) T_ext with s = (1 + tanh(τ / TAU_WIDTH)) / 2. For |τ| >= 3
  TAU_WIDTH the weight error is < 0.25 % of |T_flex - T_ext|. The OCP may instead use the two
  smooth one-sided constraints  -T_ext(θ, θ̇) <= τ <= T_flex(θ, θ̇)  (no sign blend needed).

Outside a group's angle range (|C2 (θ - C3)| > π/2, e.g. hip flexors beyond ~115° of hip
flexion) or beyond the velocity where the concentric factor crosses zero, eqs. 3.8/3.9 turn
negative; a negative *capacity* would make the OCP infeasible rather than "no torque", so
the capacities are floored smoothly at 0: cap = (T + sqrt(T² + CAPACITY_FLOOR²))/2, which
deviates from T by at most CAPACITY_FLOOR/2 = 0.5 N m (at T = 0) and by < 0.01 N m once
T > 5 N m.

Activation dynamics (Sec. 3.4.1): bounded torque rate |τ̇| <= C1 / ACTIVATION_TIME; the
thesis gives no number, ACTIVATION_TIME = 0.1 s is our assumption (activation time constants
of ~0.02-0.05 s and deactivation 2-3x that, Sec. 3.4.1 [62]; a linear rise to full torque
in 0.1 s is a conservative envelope).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from worker.sim.anthropometry import AthleteBody
from worker.sim.names import ARM_JOINTS, C1_GROUPS, JOINT_GROUPS, LEG_JOINTS
from worker.sim.smoothing import neg, pos, step

OMEGA_EPS = 0.02  # rad/s, width of the concentric/eccentric blend
TAU_WIDTH = 2.0  # N m, width of the flexor/extensor blend by torque sign
VELOCITY_BLEND_MAX_ERROR = 0.005  # max |f_smooth - f_piecewise| (fraction of isometric)
CAPACITY_FLOOR = 1.0  # N m, width of the smooth max(T, 0) applied to the capacities
ACTIVATION_TIME = 0.1  # s, time to ramp from 0 to C1 (assumption, see docstring)


@dataclass(frozen=True)
class AndersonParams:
    """Table 3.3 parameters of one actuator group (one side)."""

    c1: float
    c2: float
    c3: float
    c4: float
    c5: float
    c6: float


# Table 3.3 (C1 from Kordi et al. [59] as chosen by the thesis; C2-C6 Anderson et al. [58])
ANDERSON: dict[str, AndersonParams] = {
    "hip_ext": AndersonParams(380.0, 0.958, 0.932, 1.578, 3.190, 0.242),
    "hip_flex": AndersonParams(320.0, 0.738, -0.214, 2.095, 4.267, 0.218),
    "knee_ext": AndersonParams(330.0, 1.258, 1.133, 1.517, 3.952, 0.095),
    "knee_flex": AndersonParams(225.0, 0.869, 0.522, 2.008, 5.233, 0.304),
    "ankle_plantar": AndersonParams(210.0, 1.391, 0.408, 0.987, 3.558, 0.295),
    "ankle_dorsi": AndersonParams(90.0, 1.510, -0.187, 0.699, 1.940, 0.828),
}
# joint -> (group for positive torque, group for negative torque), Table 3.2 signs
LOWER_GROUPS = {j: JOINT_GROUPS[j] for j in LEG_JOINTS}

# eq. 3.9 constants (van Soest et al. [60]: S, Tr; Alexander [29]: Γ; thesis: ω_max)
UPPER_S = 2.0
UPPER_TR = 1.5
UPPER_GAMMA = 3.0
UPPER_OMEGA_MAX = 10.0

# Maximum isometric torques of ONE arm (N m). The thesis cites Garner & Pandy ([61]: either
# "Musculoskeletal model of the upper limb based on the Visible Human Male dataset", Comput
# Methods Biomech Biomed Eng 4:93-126, 2001, or "Estimation of musculotendon properties in
# the human upper limb", Ann Biomed Eng 31:207-220, 2003, whose model was fitted to measured
# strength profiles). Neither paper's torque values could be read in the public material
# searched for this check (only the 2003 abstract), so:
#
# * wrist_radial / wrist_ulnar: REPLACED with the means of Delp, Grierson & Buchanan (1996),
#   "Maximum isometric moments generated by the wrist muscles in flexion-extension and
#   radial-ulnar deviation", J Biomech 29(10):1371-1375 -- 10 healthy adult males, shoulder
#   abducted 90 deg, elbow flexed 90 deg: peak radial deviation 11.0 +/- 2.0 N m (range
#   7.9-15.3), ulnar deviation 9.5 +/- 2.2 N m (5.9-11.9). Numbers taken from the abstract
#   (as reproduced on discovery.researcher.life, topic "radial-ulnar deviation"; the paper is
#   listed with the OpenSim Upper Extremity Model publications on simtk-confluence). They are
#   peak values over the deviation range, not values at a given angle, and they are NOT the
#   Garner & Pandy values the thesis used. (Old placeholders were 20 / 25 N m, i.e. about
#   twice as large and with ulnar > radial, the opposite of the measured order.)
# * shoulder_flex / shoulder_ext / elbow_flex / elbow_ext: STILL UNVERIFIED PLACEHOLDERS
#   (typed from memory as "approximate peaks of the Garner & Pandy strength curves"). No
#   citable number for these four was found. For scale only: Holzbaur et al. (2007, J
#   Biomech 40:2442-2449, abstract) report the shoulder adductors as the strongest group,
#   67.9 +/- 28.4 N m, in 10 young adults of both sexes; the 75 / 90 N m shoulder values below
#   exceed that mixed-sex mean and may be high for anyone but a strong male. Check them
#   against the thesis's source before quantitative use.
#
# The model lumps both arms into one chain (Sec. 3.3), so UPPER_T_ISO_PAIR doubles every
# single-arm value (this assumes both arms reach their maxima simultaneously).
UPPER_T_ISO_ONE_ARM = {
    "shoulder_flex": 75.0,  # unverified placeholder
    "shoulder_ext": 90.0,  # unverified placeholder
    "elbow_flex": 70.0,  # unverified placeholder
    "elbow_ext": 55.0,  # unverified placeholder
    "wrist_radial": 11.0,  # Delp et al. 1996, mean peak, males
    "wrist_ulnar": 9.5,  # Delp et al. 1996, mean peak, males
}
UPPER_T_ISO_PAIR = {k: 2.0 * v for k, v in UPPER_T_ISO_ONE_ARM.items()}
UPPER_GROUPS = {j: JOINT_GROUPS[j] for j in ARM_JOINTS}
assert set(ANDERSON) | set(UPPER_T_ISO_ONE_ARM) == set(C1_GROUPS)


def anderson_g(u, c4: float, c5: float):
    """Concentric velocity factor of eq. 3.8 at u >= 0."""
    return (2 * c4 * c5 + u * (c5 - 3 * c4)) / (2 * c4 * c5 + u * (2 * c5 - 4 * c4))


def anderson_velocity_factor(omega, prm: AndersonParams, eps: float = OMEGA_EPS):
    """Smooth f(ω) of eq. 3.8 (see module docstring); ω > 0 concentric."""
    wp, wn = pos(omega, eps), neg(omega, eps)
    return anderson_g(wp, prm.c4, prm.c5) * anderson_g(wn, prm.c4, prm.c5) * (1 + prm.c6 * wn)


def anderson_torque(theta, omega, prm: AndersonParams, eps: float = OMEGA_EPS):
    """Eq. 3.8 capacity of one group (>= 0 in its range), ω in the group's direction."""
    return prm.c1 * np.cos(prm.c2 * (theta - prm.c3)) * anderson_velocity_factor(omega, prm, eps)


def upper_velocity_factor(omega, eps: float = OMEGA_EPS):
    """Smooth f(ω) of eq. 3.9; ω > 0 concentric."""
    wp, wn = pos(omega, eps), neg(omega, eps)
    wm, g, s, tr = UPPER_OMEGA_MAX, UPPER_GAMMA, UPPER_S, UPPER_TR
    con = (wm - wp) / (wm + g * wp)
    # eccentric branch of eq. 3.9 at ω = -wn (sign-flipped numerator and denominator)
    ecc = ((tr - 1) * wm + s * wn * tr * (g + 1)) / ((tr - 1) * wm + s * wn * (g + 1))
    return con * ecc


@dataclass(frozen=True)
class JointActuator:
    """Capacity of one joint for positive (flexion) and negative (extension) torque."""

    joint: str
    kind: str  # "lower" | "upper"
    pos_group: str
    neg_group: str
    pos_params: AndersonParams | float  # Anderson params or T_iso
    neg_params: AndersonParams | float

    @property
    def c1_pos(self) -> float:
        p = self.pos_params
        return p.c1 if isinstance(p, AndersonParams) else p

    @property
    def c1_neg(self) -> float:
        p = self.neg_params
        return p.c1 if isinstance(p, AndersonParams) else p

    def capacity_pos(self, theta, theta_dot, eps: float = OMEGA_EPS):
        """Maximum positive (flexion) torque >= 0 at (θ, θ̇) (floored, see CAPACITY_FLOOR)."""
        if isinstance(self.pos_params, AndersonParams):
            raw = anderson_torque(theta, theta_dot, self.pos_params, eps)
        else:
            raw = self.pos_params * upper_velocity_factor(theta_dot, eps)
        return pos(raw, CAPACITY_FLOOR)

    def capacity_neg(self, theta, theta_dot, eps: float = OMEGA_EPS):
        """Maximum magnitude of negative (extension) torque >= 0 at (θ, θ̇)."""
        if isinstance(self.neg_params, AndersonParams):
            raw = anderson_torque(theta, -theta_dot, self.neg_params, eps)
        else:
            raw = self.neg_params * upper_velocity_factor(-theta_dot, eps)
        return pos(raw, CAPACITY_FLOOR)

    def capacity_by_sign(self, theta, theta_dot, tau, width: float = TAU_WIDTH):
        """Capacity of the group selected by the sign of τ (smooth blend, docstring)."""
        s = step(tau, width)
        return s * self.capacity_pos(theta, theta_dot) + (1 - s) * self.capacity_neg(
            theta, theta_dot
        )

    @property
    def rate_max(self) -> float:
        """Bound on |dτ/dt| (activation dynamics, Sec. 3.4.1)."""
        return max(self.c1_pos, self.c1_neg) / ACTIVATION_TIME


def joint_actuator(athlete: AthleteBody, joint: str, side: str) -> JointActuator:
    """Actuator of `joint` ("hip", "knee", "ankle", "shoulder", "elbow", "wrist") for
    side "left"/"right" (legs) or "both" (the lumped arm pair)."""
    scale = athlete.strength_scale(side, joint)
    if joint in LOWER_GROUPS:
        gp, gn = LOWER_GROUPS[joint]

        def prm(g: str) -> AndersonParams:
            base = ANDERSON[g]
            c1 = athlete.c1_torque(g, base.c1) * scale
            return AndersonParams(c1, base.c2, base.c3, base.c4, base.c5, base.c6)

        return JointActuator(joint, "lower", gp, gn, prm(gp), prm(gn))
    if joint in UPPER_GROUPS:
        gp, gn = UPPER_GROUPS[joint]
        tp = athlete.c1_torque(gp, UPPER_T_ISO_PAIR[gp]) * scale
        tn = athlete.c1_torque(gn, UPPER_T_ISO_PAIR[gn]) * scale
        return JointActuator(joint, "upper", gp, gn, tp, tn)
    raise ValueError(f"unknown joint {joint!r}")
