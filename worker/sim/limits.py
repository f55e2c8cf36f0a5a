"""State bounds of the cyclist models (thesis Table A.1, "Bounds used in GPOPS-II"), defined
once and CasADi-free: the models build their bounds from them and the settings contract
takes its defaults from them (settings.crank_rate_max, settings.joint_rate_max), so the API
can compare a measured trial with them without loading the models.

The thesis says these bounds were partly chosen to speed up its solver, not as physiology
(App. A.2): a result that rides one says so (worker/problems/bounds.py).
"""

from __future__ import annotations

CRANK_BOUNDS = (0.0, 55.0)  # rad, Table A.1 crank angle
CRANK_RATE_BOUNDS = (0.0, 20.0)  # rad/s, Table A.1 crank angular velocity (191 rpm)
# Table A.1 joint angles (rad); knee lower bound raised from 0.05 to 0.25 rad, away from the
# inverse kinematics' branch point at a straight knee (worker/sim/reduced.py)
JOINT_BOUNDS = {
    "wrist": (0.45, 1.75),
    "elbow": (0.0, 1.45),
    "shoulder": (0.1, 2.0),
    "hip": (0.5, 2.7),
    "knee": (0.25, 2.7),
    "ankle": (-0.8, 0.65),
}
# Table A.1 joint angular velocities: |rate| <= value (rad/s)
JOINT_RATE_BOUNDS = {
    "wrist": 6.0,
    "elbow": 8.0,
    "shoulder": 9.0,
    "hip": 9.0,
    "knee": 10.0,
    "ankle": 9.0,
}
