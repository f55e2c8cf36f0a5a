"""Table 3.2 sign conventions and the Fig. 3.3 neutral pose, one test per joint."""

import casadi as ca
import numpy as np
import pytest

from worker.sim.anthropometry import AthleteBody
from worker.sim.bicycle import Bicycle
from worker.sim.cyclist import arm_chain_from_grip, leg_chain, rot

SEGS = AthleteBody().segment_parameters()
HIP = ca.DM([0.0, 1.0])


def v(x):
    return np.array(ca.DM(x)).ravel()


def in_frame(vec, phi):
    """Vector expressed in a segment frame of absolute angle phi (x forward, z up)."""
    return v(ca.mtimes(rot(-phi), vec))


def leg(hip=0.0, knee=0.0, ankle=0.0, trunk=0.0):
    return leg_chain(HIP, trunk + hip, knee, ankle, SEGS)


def arm(wrist=0.0, elbow=0.0, shoulder=0.0, hand=0.0):
    return arm_chain_from_grip(ca.DM([0.3, 0.8]), hand, wrist, elbow, shoulder, SEGS)


def test_neutral_pose_fig_3_3():
    lg = leg()
    hip, knee, ankle, toe, heel = (v(x) for x in (lg.hip, lg.knee, lg.ankle, lg.toe, lg.heel))
    assert knee[0] == pytest.approx(hip[0]) and ankle[0] == pytest.approx(hip[0])  # straight leg
    assert hip[1] > knee[1] > ankle[1]
    assert toe[1] == pytest.approx(heel[1]) and toe[0] > heel[0]  # sole ⟂ shank, toes forward
    a = arm()
    s, e, w, g = (v(x) for x in (a.shoulder, a.elbow, a.wrist, a.grip))
    assert s[0] == pytest.approx(e[0]) == pytest.approx(w[0]) == pytest.approx(g[0])  # hanging
    assert s[1] > e[1] > w[1] > g[1]


@pytest.mark.parametrize("trunk", [0.0, -0.8])
def test_hip_flexion_positive_thigh_forward(trunk):
    lg = leg(hip=0.4, trunk=trunk)
    assert in_frame(lg.knee - lg.hip, trunk)[0] > 0


def test_knee_flexion_positive_heel_back():
    lg = leg(hip=0.3, knee=0.5)
    assert in_frame(lg.ankle - lg.knee, lg.phi_thigh)[0] < 0


def test_ankle_dorsiflexion_positive_toes_up():
    up, mid, down = leg(ankle=0.3), leg(), leg(ankle=-0.3)
    z = [in_frame(x.toe - x.ankle, x.phi_shank)[1] for x in (up, mid, down)]
    assert z[0] > z[1] > z[2]


def test_shoulder_flexion_positive_arm_forward():
    a = arm(shoulder=0.5)
    assert in_frame(a.elbow - a.shoulder, a.phi_thorax)[0] > 0


def test_elbow_flexion_positive_forearm_forward():
    a = arm(elbow=0.5)
    assert in_frame(a.wrist - a.elbow, a.phi_upperarm)[0] > 0


def test_wrist_radial_deviation_positive_hand_towards_thumb():
    # arms hanging with the thumb forward (sagittal wrist motion = radial/ulnar deviation)
    a = arm(wrist=0.3)
    assert in_frame(a.grip - a.wrist, a.phi_forearm)[0] > 0
    b = arm(wrist=-0.3)
    assert in_frame(b.grip - b.wrist, b.phi_forearm)[0] < 0


def test_ergometer_hip_measured_from_vertical_with_45_deg_passive_offset():
    from worker.sim.ergometer import build_ergometer_fixed_hip
    from worker.sim.passive_torque import passive_hip

    m = build_ergometer_fixed_hip(AthleteBody(), Bicycle())
    q = m.q_default.copy()
    q[m.q_names.index("hip_r")] = 0.0
    pts = m.points(q=q, p=m.p_default)
    hip, knee = v(pts["hip_r"]), v(pts["knee_r"])
    assert knee[0] == pytest.approx(hip[0]) and knee[1] < hip[1]  # thigh vertical at 0
    q[m.q_names.index("hip_r")] = 0.5
    assert v(m.points(q=q, p=m.p_default)["knee_r"])[0] > hip[0]  # + = thigh forward
    d = m.derived(
        q=q, qd=np.zeros(7), qdd=np.zeros(7), tau=np.zeros(6), lam=np.zeros(4), s=[], p=m.p_default
    )
    knee_angle = q[m.q_names.index("knee_r")]
    expected = passive_hip(0.5 + np.pi / 4, knee_angle)  # Sec. 4.3.1: +45° for passive
    assert float(np.array(d["passive_torque"])[0, 0]) == pytest.approx(float(expected))
