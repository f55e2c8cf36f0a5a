"""`model show`: parameter table and a stick figure of a model in its default pose.

AthleteBody file (JSON, or YAML if the name ends in .yaml/.yml), all fields optional:

    {
      "sex": "male",                 # "male" | "female" (de Leva table)
      "height_m": 1.83,
      "mass_kg": 92.0,
      "segments": {                   # measured segment values (SI), any subset per segment
        "thigh": {"length": 0.45, "mass": 11.2, "com": 0.19, "inertia": 0.21}
      },
      "strength": {
        "left":  {"knee": 0.92},      # per-joint multipliers (hip, knee, ankle,
        "right": {"knee": 1.00},      #  shoulder, elbow, wrist); default 1
        "c1": {"hip_ext": 400.0}      # max isometric torque per group (N m), Table 3.3
      }
    }

The same shape as the API's athlete record (worker.sim.anthropometry.AthleteBody).

Segment names: head, upper_trunk, mid_trunk, lower_trunk, upper_arm, forearm, hand, thigh,
shank, foot (bilateral ones are per side). Upper-limb C1 values are for the lumped arm pair.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from worker.sim.anthropometry import BILATERAL, AthleteBody
from worker.sim.bicycle import Bicycle
from worker.sim.models import MODEL_NAMES, build_model
from worker.sim.multibody import MultibodyModel


def load_athlete(path: Path | None) -> AthleteBody:
    if path is None:
        return AthleteBody()
    text = Path(path).read_text()
    if str(path).lower().endswith((".yaml", ".yml")):
        import yaml

        data = yaml.safe_load(text) or {}
    else:
        data = json.loads(text)
    if not isinstance(data, dict):
        raise ValueError(f"{path}: expected a mapping of athlete fields")
    return AthleteBody.model_validate(data)


def parameter_table(model: MultibodyModel, athlete: AthleteBody, bike: Bicycle) -> str:
    lines = [
        f"model {model.name}: {model.n_q} coordinates, {model.n_c} constraints, "
        f"{model.n_dof} DOF ({model.description.get('section', '')})",
        f"athlete: {athlete.sex}, {athlete.height_m:.3f} m, {athlete.mass_kg:.1f} kg "
        f"(segments sum to {athlete.total_segment_mass():.2f} kg)",
        "",
        f"{'segment':<18}{'length m':>10}{'mass kg':>10}{'COM m':>9}{'I kg m2':>10}",
    ]
    for n, s in athlete.segment_parameters().items():
        side = " (each)" if n in BILATERAL else ""
        lines.append(
            f"{n + side:<18}{s.length:>10.4f}{s.mass:>10.3f}{s.com:>9.4f}{s.inertia:>10.4f}"
        )
    lines += ["", f"{'coordinate':<13}{'default':>9}{'lower':>9}{'upper':>9}  (rad, m)"]
    for i, n in enumerate(model.q_names):
        lines.append(
            f"{n:<13}{model.q_default[i]:>9.3f}{model.q_lower[i]:>9.3f}{model.q_upper[i]:>9.3f}"
        )
    lines += ["", f"{'joint':<11}{'C1 + N m':>10}{'C1 - N m':>10}{'rate N m/s':>12}"]
    for a, name in zip(model.actuators, model.tau_names, strict=True):
        lines.append(f"{name:<11}{a.c1_pos:>10.1f}{a.c1_neg:>10.1f}{a.rate_max:>12.0f}")
    lines += ["", "parameter vector p:"]
    for n, v in zip(model.p_names, model.p_default, strict=True):
        lines.append(f"  {n:<14}{v:>12.5g}")
    if model.s_names:
        lines.append(f"extra states s: {', '.join(model.s_names)}")
    lines += [
        "",
        f"bicycle: gear {bike.chainring_teeth}:{bike.sprocket_teeth}, crank "
        f"{bike.crank_length} m, wheel R {bike.wheel_radius} m, mass {bike.total_mass:.2f} kg, "
        f"saddle {bike.saddle}, bars {bike.handlebar} m vs BB",
    ]
    return "\n".join(lines)


_LINES = [
    ("hip_r", "knee_r", "ankle_r", "heel_r", "toe_r", "ankle_r"),
    ("hip_l", "knee_l", "ankle_l", "heel_l", "toe_l", "ankle_l"),
    ("pedal_r", "bb", "pedal_l"),
    ("grip", "wrist", "elbow", "shoulder", "xyph", "hip_r"),
]


def draw(model: MultibodyModel, out_png: Path, bike: Bicycle) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = {
        k: np.array(v).ravel()
        for k, v in model.points(q=model.q_default, p=model.p_default).items()
    }
    if (model.parent or model).name == "ergometer":  # HAT fixed: show it leaning 45°
        hip = pts["hip_r"]
        pts["shoulder"] = hip + 0.55 * np.array([np.sin(np.pi / 4), np.cos(np.pi / 4)])
    fig, ax = plt.subplots(figsize=(6, 6))
    for chain in _LINES:
        xy = [pts[c] for c in chain if c in pts]
        if len(xy) >= 2:
            xy = np.array(xy)
            ax.plot(xy[:, 0], xy[:, 1], "-o", lw=2, ms=3)
    if "shoulder" in pts and "xyph" not in pts:
        xy = np.array([pts["hip_r"], pts["shoulder"]])
        ax.plot(xy[:, 0], xy[:, 1], "-", lw=4, color="grey")
    for tag in ("rear", "front"):
        if f"hub_{tag}" in pts:
            c = pts[f"hub_{tag}"]
            ax.add_patch(plt.Circle(c, bike.wheel_radius, fill=False, lw=1.5))
    if model.name.startswith("track"):
        ax.axhline(0.0, color="k", lw=0.8)  # track surface
        if "hub_rear" not in pts:  # gate: frame fixed, wheels at their nominal hubs
            for hub in (bike.rear_hub, bike.front_hub):
                c = (hub[0], bike.bb_height + hub[1])
                ax.add_patch(plt.Circle(c, bike.wheel_radius, fill=False, lw=1.5, ls="--"))
    ax.set_aspect("equal")
    ax.set_title(f"{model.name}: default pose ({model.n_dof} DOF)")
    ax.set_xlabel("x forward (m)")
    ax.set_ylabel("z up (m)")
    fig.tight_layout()
    fig.savefig(out_png, dpi=120)
    plt.close(fig)


def show_model(name: str, athlete_file: Path | None, out_png: Path) -> str:
    """Print (and return) the parameter table of model `name` and write its stick figure.

    name: one of "ergometer", "ergometer-free", "track" (also "track-gate")."""
    if name not in MODEL_NAMES:
        raise ValueError(f"unknown model {name!r}; choose from {', '.join(MODEL_NAMES)}")
    athlete = load_athlete(athlete_file)
    bike = Bicycle()
    model = build_model(name, athlete, bike)
    text = parameter_table(model, athlete, bike)
    draw(model, Path(out_png), bike)
    print(text)
    return text
