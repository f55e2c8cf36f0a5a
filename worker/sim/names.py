"""Names shared by the models, the athlete record, the measured signals and the pages,
defined once (thesis Table 3.2 joints, de Leva Table 4 segments, Table 3.3 actuator groups)."""

from __future__ import annotations

SIDES = ("left", "right")
LEG_JOINTS = ("hip", "knee", "ankle")
# The model lumps both arms into one chain (Sec. 3.3): arm joints have no side.
ARM_JOINTS = ("shoulder", "elbow", "wrist")
JOINTS = LEG_JOINTS + ARM_JOINTS

# de Leva (1996) Table 4 rows used by the models; the bilateral ones are per side.
SEGMENTS = (
    "head",
    "upper_trunk",
    "mid_trunk",
    "lower_trunk",
    "upper_arm",
    "forearm",
    "hand",
    "thigh",
    "shank",
    "foot",
)
BILATERAL_SEGMENTS = ("upper_arm", "forearm", "hand", "thigh", "shank", "foot")

# Table 3.3 actuator groups per joint: (group of positive torque, group of negative torque)
# in Table 3.2 signs (positive = flexion / dorsiflexion / radial deviation).
JOINT_GROUPS: dict[str, tuple[str, str]] = {
    "hip": ("hip_flex", "hip_ext"),
    "knee": ("knee_flex", "knee_ext"),
    "ankle": ("ankle_dorsi", "ankle_plantar"),
    "shoulder": ("shoulder_flex", "shoulder_ext"),
    "elbow": ("elbow_flex", "elbow_ext"),
    "wrist": ("wrist_radial", "wrist_ulnar"),
}
C1_GROUPS = tuple(g for pair in JOINT_GROUPS.values() for g in pair)


def measured_joint(side: str, joint: str) -> str:
    """Name of a measured joint-angle signal of a trial, e.g. "right_knee"."""
    return f"{side}_{joint}"


# every joint angle a trial can measure (goniometer joint maps, measured signals)
MEASURED_JOINTS = tuple(measured_joint(side, j) for j in JOINTS for side in ("right", "left"))
