"""The athlete's and bicycle's numbers as model parameters, not as constants in the equations.

Why (issue 16): a model whose segment lengths, masses and inertias are numbers in its SX
graph generates different C code for every athlete, so every new athlete, crank length or
gear paid 10-60 s of gcc before IPOPT started. As entries of the model parameter vector p
(named "<segment>.<field>", "trunk.<field>", "crank_length", "gear_ratio") they are inputs
of the compiled interval functions, which then serve every athlete and bicycle of one model
structure (worker/ocp/compiled.py caches objects by their source). The problems fix them
(p bounds lb = ub) and the transcription passes fixed parameters as the NLP's parameter
vector, outside the derivatives (worker/ocp/transcription.py).

The numbers themselves are computed here, numerically, from the athlete (de Leva scaling and
measured overrides, anthropometry.py) and the trunk's rigid-body lumping
(cyclist.trunk_geometry); the model code reads them back as symbols through `segments` and
`trunk`. Still baked into the code: the actuators' maximum torques (Table 3.3, or a measured
strength profile), which also set the torque bounds and scales.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import fields

import casadi as ca

from worker.sim.anthropometry import SEGMENTS, AthleteBody, Segment
from worker.sim.bicycle import Bicycle
from worker.sim.cyclist import TrunkGeometry, trunk_geometry

Getter = Callable[[str], ca.SX]  # parameter name -> its symbol (ModelBuilder.pi, or `picker`)

SEGMENT_FIELDS = tuple(f.name for f in fields(Segment))
# TrunkGeometry fields; the two points as (forward, up) pairs
TRUNK_SCALARS = ("mass", "inertia", "l_abdomen", "l_thorax")
TRUNK_POINTS = ("com_local", "shoulder_local")


def rider_constants(athlete: AthleteBody, bike: Bicycle) -> dict[str, float]:
    """Every athlete and crank number the rider models use, by parameter name."""
    segs = athlete.segment_parameters()
    out = {f"{n}.{f}": float(getattr(s, f)) for n, s in segs.items() for f in SEGMENT_FIELDS}
    tg = trunk_geometry(segs)
    out.update({f"trunk.{f}": float(getattr(tg, f)) for f in TRUNK_SCALARS})
    for f in TRUNK_POINTS:
        fwd, up = getattr(tg, f)
        out[f"trunk.{f}.fwd"], out[f"trunk.{f}.up"] = float(fwd), float(up)
    out["crank_length"] = float(bike.crank_length)
    return out


def track_constants(athlete: AthleteBody, bike: Bicycle) -> dict[str, float]:
    """`rider_constants` and the drivetrain's gear ratio (rear wheel turns per crank turn)."""
    return {**rider_constants(athlete, bike), "gear_ratio": float(bike.gear_ratio)}


def picker(p_names: list[str], p: ca.SX) -> Getter:
    """Getter over a parameter vector `p` laid out as `p_names`."""
    return lambda name: p[p_names.index(name)]


def segments(get: Getter) -> dict[str, Segment]:
    """The segment table with symbolic fields (same names as AthleteBody.segment_parameters)."""
    return {n: Segment(*(get(f"{n}.{f}") for f in SEGMENT_FIELDS)) for n in SEGMENTS}


def trunk(get: Getter) -> TrunkGeometry:
    """The lumped trunk with symbolic mass, inertia, points and lengths."""
    pts = {f: (get(f"trunk.{f}.fwd"), get(f"trunk.{f}.up")) for f in TRUNK_POINTS}
    return TrunkGeometry(
        mass=get("trunk.mass"),
        inertia=get("trunk.inertia"),
        com_local=pts["com_local"],
        shoulder_local=pts["shoulder_local"],
        l_abdomen=get("trunk.l_abdomen"),
        l_thorax=get("trunk.l_thorax"),
    )
