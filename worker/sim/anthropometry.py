"""Segment parameters of the athlete: de Leva (1996) tables scaled to height and mass.

Source: P. de Leva, "Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters",
J Biomech 29(9):1223-1230, 1996, Table 4 (joint-centre-based endpoints: SJC, EJC, WJC,
HJC, KJC; trunk split at XYPH/OMPH; head VERT-CERV; foot HEEL-TTIP). Reference subjects:
male stature 1741 mm / 73.0 kg, female 1735 mm / 61.9 kg. Values below were entered from
that table (mass in % body mass, CM in % of segment length from the proximal/first endpoint,
sagittal radius of gyration in % of segment length). The mass fractions sum to 100 % per
sex, which the tests check.

Verification (each number below was compared with public reproductions of Table 4):
  * BMClab/BMC, data/BSP_ZdeLeva.txt (both sexes; also BSPmale_ZdeLeva.txt and
    BSPfemale_ZdeLeva.txt): mass, CM and the three radii of gyration for every endpoint
    definition of Table 4, including the alternative VERT-CERV head and CERV-XYPH upper trunk;
  * deleva.m by Reed Gurchiek (2018), a public MATLAB lookup of Table 4 (segment lengths,
    masses, CMs, radii, both sexes, all endpoint definitions; the code index did not name its
    repository), cross-checked for the male CERV-XYPH upper trunk and six male lengths
    (upper/mid/lower trunk, upper arm, forearm, thigh) by a public Lua "HeiMan" model file
    (repository not named by the index either), and for the limb and VERT-CERV head rows
    by pyomeca/biorbd examples/python3/de_leva/__init__.py.
  Female segment lengths and the male head, hand, shank and foot lengths were found in
  deleva.m only (one source).
  Corrected on verification: head and upper trunk had the CM and radius of the *other*
  Table 4 definition (VERT-MIDG head, SUPR-XYPH upper trunk) combined with the VERT-CERV /
  CERV-XYPH lengths. All other values matched.

Radius-of-gyration column: this module uses de Leva's "sagittal" column (unchanged; whether
the thesis means the same column was not checked).
Which anatomical axis that column refers to is ambiguous (Gurchiek's deleva.m and a public
"pyomech" module read it as the antero-posterior axis, i.e. rotation in the frontal plane;
the "transverse" column would then be the medio-lateral axis of a sagittal-plane model).
The two columns differ little for the limbs (e.g. thigh 32.9 vs 32.9 %, shank 25.5 vs 24.9 %)
but much for the trunk (upper trunk CERV-XYPH 50.5 vs 32.0 %). Not changed here; flagged.

Scaling (thesis Sec. 3.3, "scaled to match one of the subjects"): lengths ∝ height,
masses ∝ body mass, inertia = m (r_sag L)^2. Measured values (e.g. DXA, Sec. 6.2) override
any segment; when a mass is overridden, the non-overridden segments are rescaled so that
all segment masses still sum to the body mass.

Per-side strength scale factors (Sec. 5.1.2: the measured athlete was asymmetric) and
per-group maximum-torque (C1) overrides also live on :class:`AthleteBody`, the one shape of
an athlete's body for the API's athlete record, job settings and the models.

Bounds (refused with a message naming the field, at the API and here alike): stature and
mass within the range the de Leva proportions are used for here, a body-mass index of an
adult, measured segment values within a factor of the scaled table values (a value outside
is almost surely a unit or typing error), strength multipliers and C1 torques of a human.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_serializer, model_validator

from worker.sim.names import BILATERAL_SEGMENTS, C1_GROUPS, JOINTS, SEGMENTS

# name: (length_mm, mass_pct, com_pct_from_proximal, r_sagittal_pct)  -- de Leva Table 4.
# Checked against BMClab/BMC data/BSP_ZdeLeva.txt (mass, CM, r_sag) and Gurchiek's deleva.m
# (lengths and all other columns); see the module docstring.
_DE_LEVA_MALE: dict[str, tuple[float, float, float, float]] = {
    "head": (242.9, 6.94, 50.02, 30.3),  # VERT-CERV, CM from vertex (was 59.76 / 36.2: MIDG row)
    "upper_trunk": (242.1, 15.96, 50.66, 50.5),  # CERV-XYPH (was 29.99 / 71.6: SUPR-XYPH row)
    "mid_trunk": (215.5, 16.33, 45.02, 48.2),  # XYPH-OMPH
    "lower_trunk": (145.7, 11.17, 61.15, 61.5),  # OMPH-MIDH
    "upper_arm": (281.7, 2.71, 57.72, 28.5),  # SJC-EJC
    "forearm": (268.9, 1.62, 45.74, 27.6),  # EJC-WJC
    "hand": (86.2, 0.61, 79.00, 62.8),  # WJC-MET3
    "thigh": (422.2, 14.16, 40.95, 32.9),  # HJC-KJC
    "shank": (434.0, 4.33, 44.59, 25.5),  # KJC-LMAL
    "foot": (258.1, 1.37, 44.15, 25.7),  # HEEL-TTIP
}
# same endpoints and sources as the male table
_DE_LEVA_FEMALE: dict[str, tuple[float, float, float, float]] = {
    "head": (243.7, 6.68, 48.41, 27.1),  # was 58.94 / 33.0 (VERT-MIDG row)
    "upper_trunk": (228.0, 15.45, 50.50, 46.6),  # was 20.77 / 74.6 (SUPR-XYPH row)
    "mid_trunk": (205.3, 14.65, 45.12, 43.3),
    "lower_trunk": (181.5, 12.47, 49.20, 43.3),
    "upper_arm": (275.1, 2.55, 57.54, 27.8),
    "forearm": (264.3, 1.38, 45.59, 26.1),
    "hand": (78.0, 0.56, 74.74, 53.1),
    "thigh": (368.5, 14.78, 36.12, 36.9),
    "shank": (432.3, 4.81, 44.16, 27.1),
    "foot": (228.3, 1.29, 40.14, 29.9),
}
_STATURE_MM = {"male": 1741.0, "female": 1735.0}
BILATERAL = BILATERAL_SEGMENTS
assert tuple(_DE_LEVA_MALE) == tuple(_DE_LEVA_FEMALE) == SEGMENTS


HEIGHT_M = (1.2, 2.3)  # m, open interval: the stature range scaled from the reference subjects
MASS_KG = (30.0, 200.0)  # kg, open interval
BMI = (14.0, 45.0)  # kg/m², an adult's body-mass index
# measured / scaled table value: outside these factors a value is a unit or typing error
LENGTH_FACTOR = (0.6, 1.5)
MASS_FACTOR = (0.33, 3.0)
INERTIA_FACTOR = (0.2, 5.0)
FREE_MASS_FACTOR = (0.5, 1.5)  # rescaling of the segments not measured (see segments)
STRENGTH_SCALE = (0.25, 2.5)  # multiplier of a joint's maximum torques, per side
C1_NM = (10.0, 1500.0)  # N m, maximum isometric torque of one actuator group (Table 3.3)

Sex = Literal["male", "female"]
SegmentName = Literal[SEGMENTS]  # type: ignore[valid-type]
JointName = Literal[JOINTS]  # type: ignore[valid-type]
C1Group = Literal[C1_GROUPS]  # type: ignore[valid-type]
StrengthScale = Annotated[float, Field(ge=STRENGTH_SCALE[0], le=STRENGTH_SCALE[1])]
C1Torque = Annotated[float, Field(ge=C1_NM[0], le=C1_NM[1])]


@dataclass(frozen=True)
class Segment:
    """One rigid segment. com: distance from the proximal endpoint along the segment (m);
    inertia: sagittal-plane moment of inertia about the COM (kg m^2)."""

    length: float
    mass: float
    com: float
    inertia: float


class SegmentOverride(BaseModel):
    """Measured values that replace the scaled de Leva ones (SI: m, kg, m from the proximal
    joint, kg·m² about the COM); any subset. Checked against the scaled table values of the
    athlete (factors LENGTH_FACTOR, MASS_FACTOR, INERTIA_FACTOR; COM inside the segment)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    length: float | None = Field(None, gt=0, lt=1.5, description="m")
    mass: float | None = Field(None, gt=0, lt=60, description="kg")
    com: float | None = Field(None, gt=0, lt=1.5, description="m from the proximal joint")
    inertia: float | None = Field(None, gt=0, lt=5, description="kg·m² about the COM")


class Strength(BaseModel):
    """Per-side multipliers of the maximum joint torques (the measured athlete was
    asymmetric, thesis Sec. 5.1.2; missing = 1) and per-group maximum isometric torques C1
    (N·m, Table 3.3; upper-limb values are for the lumped pair of arms)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    left: dict[JointName, StrengthScale] = Field(default_factory=dict, examples=[{"knee": 0.92}])
    right: dict[JointName, StrengthScale] = Field(default_factory=dict)
    c1: dict[C1Group, C1Torque] = Field(
        default_factory=dict, description="N·m", examples=[{"hip_ext": 400.0}]
    )


class AthleteBody(BaseModel):
    """The athlete as the models see them: sex, stature, mass, measured segments, strength.
    Bilateral segments are per side (one leg)."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False, frozen=True)
    sex: Sex = "male"
    height_m: float = Field(1.80, gt=HEIGHT_M[0], lt=HEIGHT_M[1], description="m")
    mass_kg: float = Field(90.0, gt=MASS_KG[0], lt=MASS_KG[1], description="kg")
    segments: dict[SegmentName, SegmentOverride] = Field(
        default_factory=dict,
        description="measured overrides of de Leva segment values (e.g. from DXA), per segment",
        examples=[{"thigh": {"length": 0.46, "mass": 11.2}}],
    )
    strength: Strength = Field(default_factory=Strength)

    @field_serializer("segments")
    def _segments_set_fields(self, v: dict[str, SegmentOverride]) -> dict[str, dict]:
        return {k: o.model_dump(exclude_none=True) for k, o in v.items()}

    @model_validator(mode="after")
    def _plausible(self) -> AthleteBody:
        bmi = self.mass_kg / self.height_m**2
        if not BMI[0] <= bmi <= BMI[1]:
            raise ValueError(
                f"mass_kg {self.mass_kg:g} at height_m {self.height_m:g} is a body-mass index "
                f"of {bmi:.1f} kg/m²; expected {BMI[0]:g}-{BMI[1]:g}"
            )
        table = self.scaled_table()
        for name, ov in self.segments.items():
            ref = table[name]
            _within(f"segments.{name}.length", ov.length, ref.length, LENGTH_FACTOR, "m")
            _within(f"segments.{name}.mass", ov.mass, ref.mass, MASS_FACTOR, "kg")
            _within(f"segments.{name}.inertia", ov.inertia, ref.inertia, INERTIA_FACTOR, "kg·m²")
            length = ov.length if ov.length is not None else ref.length
            if ov.com is not None and not 0.05 * length < ov.com < 0.95 * length:
                raise ValueError(
                    f"segments.{name}.com: {ov.com:g} m is not inside the segment "
                    f"(length {length:.3f} m)"
                )
        k = self._free_mass_factor(table)
        if not FREE_MASS_FACTOR[0] <= k <= FREE_MASS_FACTOR[1]:
            raise ValueError(
                f"segments: the measured masses leave the other segments {k:.2f} times their "
                f"table mass (body mass {self.mass_kg:g} kg); expected "
                f"{FREE_MASS_FACTOR[0]:g}-{FREE_MASS_FACTOR[1]:g}: check the masses and units"
            )
        return self

    def strength_scale(self, side: Literal["left", "right", "both"], joint: str) -> float:
        """Multiplier of `joint`'s maximum torques; "both" (the lumped arm pair): the mean."""
        if side == "both":
            return 0.5 * (self.strength_scale("left", joint) + self.strength_scale("right", joint))
        table = self.strength.left if side == "left" else self.strength.right
        return table.get(joint, 1.0)

    def c1_torque(self, group: str, default: float) -> float:
        """C1 of an actuator group (N m): measured if given, else the table's `default`."""
        return self.strength.c1.get(group, default)

    def scaled_table(self) -> dict[str, Segment]:
        """de Leva Table 4 scaled to this stature and mass, before any measured override."""
        table = _DE_LEVA_MALE if self.sex == "male" else _DE_LEVA_FEMALE
        k_len = self.height_m / (_STATURE_MM[self.sex] / 1000.0)
        out = {}
        for n, (len_mm, mass_pct, com_pct, rg_pct) in table.items():
            length = len_mm / 1000.0 * k_len
            mass = mass_pct / 100.0 * self.mass_kg
            out[n] = Segment(
                length, mass, com_pct / 100.0 * length, mass * (rg_pct / 100.0 * length) ** 2
            )
        return out

    def _free_mass_factor(self, table: dict[str, Segment]) -> float:
        """Factor on the table mass of the segments whose mass is not measured, so that all
        segment masses still sum to the body mass."""
        mult = {n: 2.0 if n in BILATERAL else 1.0 for n in table}
        fixed = {n: o.mass for n, o in self.segments.items() if o.mass is not None}
        fixed_total = sum(mult[n] * m for n, m in fixed.items())
        free_total = sum(mult[n] * table[n].mass for n in table if n not in fixed)
        return (self.mass_kg - fixed_total) / free_total if free_total > 0 else math.nan

    def segment_parameters(self) -> dict[str, Segment]:
        """Scaled (and overridden) segment parameters for one side / the unilateral ones."""
        table = _DE_LEVA_MALE if self.sex == "male" else _DE_LEVA_FEMALE
        k_len = self.height_m / (_STATURE_MM[self.sex] / 1000.0)
        raw_mass = {n: v[1] / 100.0 * self.mass_kg for n, v in table.items()}
        fixed = {n: o.mass for n, o in self.segments.items() if o.mass is not None}
        scale_free = self._free_mass_factor(self.scaled_table())
        out: dict[str, Segment] = {}
        for n, (len_mm, _, com_pct, rg_pct) in table.items():
            ov = self.segments.get(n, SegmentOverride())
            length = ov.length if ov.length is not None else len_mm / 1000.0 * k_len
            mass = fixed[n] if n in fixed else raw_mass[n] * scale_free
            com = ov.com if ov.com is not None else com_pct / 100.0 * length
            inertia = (
                ov.inertia if ov.inertia is not None else mass * (rg_pct / 100.0 * length) ** 2
            )
            out[n] = Segment(length=length, mass=mass, com=com, inertia=inertia)
        return out

    def total_segment_mass(self) -> float:
        segs = self.segment_parameters()
        return sum((2.0 if n in BILATERAL else 1.0) * s.mass for n, s in segs.items())


def _within(name: str, value: float | None, ref: float, factor: tuple[float, float], unit: str):
    if value is not None and not factor[0] * ref <= value <= factor[1] * ref:
        raise ValueError(
            f"{name}: {value:g} {unit} is outside {factor[0]:g}-{factor[1]:g} times the "
            f"scaled table value {ref:.3g} {unit}"
        )
