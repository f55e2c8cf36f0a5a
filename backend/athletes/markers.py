"""Segment lengths of an athlete from the markers of a motion-capture trial (issue 17).

Pure NumPy/pandas: a marker table with ``<marker>_<x|y|z>_m`` columns (the streams of the
TRC and C3D readers) in, lengths out; no web or database imports.

What is measured
----------------
A segment's length is the distance between its two ends, the endpoints of de Leva (1996)
Table 4 that the model scales (worker/sim/anthropometry.py):

    thigh      hip joint centre -> knee joint centre                    HJC-KJC
    shank      knee joint centre -> lateral malleolus                   KJC-LMAL
    foot       heel -> toe tip                                          HEEL-TTIP
    upper_arm  shoulder joint centre -> elbow joint centre              SJC-EJC
    forearm    elbow joint centre -> wrist joint centre                 EJC-WJC
    hand       wrist joint centre -> head of the 3rd metacarpal         WJC-MET3
    trunk      mid-hip (mean of both hip centres) -> cervicale (C7)     MIDH-CERV

The trunk is de Leva's lower, middle and upper trunk end to end; it is stored split over
those three rows in the scaled table's proportions (`model_lengths`). A flexed spine
shortens MIDH-CERV: a static, upright trial measures it best.

Per frame the 3-D distance between the two ends is taken; a frame where any marker of the
segment is missing (NaN) is skipped. The length is the median over the frames used, the
spread their interquartile range (m), reported with the number of frames and the markers.

Joint centres from the standard markers (`MARKER_SETS`)
-------------------------------------------------------
Skin markers sit on bony landmarks. Where a set has one lateral marker at a joint it stands
for the joint centre, and the length is the marker-to-marker distance a ruler on the file
gives: the two ends of a limb segment are then both lateral, so the offset lies mostly across
the segment and changes its length little. Where a set has the medial and the lateral
marker, the joint centre is their midpoint (ISB, Wu et al. 2002, J Biomech 35:543). The
hip of a set without a trochanter marker is the Harrington et al. (2007) regression (below).
Known differences from de Leva's endpoints, reported here rather than corrected:

* the acromion (and Plug-in Gait's SHO) marker sits above the shoulder joint centre, so
  the upper arm reads longer than SJC-EJC;
* the greater-trochanter marker is lateral to the hip joint centre, about level with it;
* Plug-in Gait's TOE marker is on the 2nd metatarsal head and the medial-lateral set's
  FM/FL markers on the metatarsal heads: not the toe tip, so those sets do not measure the
  foot (a heel-to-metatarsal distance would shorten the model's foot);
* Plug-in Gait's FIN marker is on the 2nd metacarpal head (de Leva: the 3rd).

Hip joint centre: Harrington ME, Zavatsky AB, Lawson SEM, Yuan Z, Theologis TN (2007),
"Prediction of the hip joint centre in adults, children, and patients with cerebral palsy
based on magnetic resonance imaging", J Biomech 40(3):595-602, the regression on pelvic
width PW (ASIS to ASIS) and depth PD (mid-ASIS to mid-PSIS), in mm in the pelvis frame
(origin mid-ASIS; x anterior, y superior, z to the right ASIS):
x = -0.24 PD - 9.9, y = -0.30 PW - 10.9, z = +/-(0.33 PW + 7.3). Chosen over Bell et al.
(1990) and Davis et al. (1991) because it was fitted to MRI hip centres and later found
nearly as accurate as functional calibration in adults (Sangeux et al. 2011, 2014, Gait
Posture); this variant needs only the pelvis markers (the other needs leg length, which a
marker file does not hold).

Marker names are matched case-insensitively, and a C3D's subject prefix
("Subject:LASI" -> column "Subject_LASI") is ignored. Each limb segment is measured on both
sides where the markers exist; `measure` picks one side per segment (``auto``: the side with
more usable frames, a tie going to the right side, the side thesis Sec. 4.1 measures).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import pandas as pd

Side = Literal["left", "right"]
SIDES: tuple[Side, ...] = ("left", "right")
CENTRAL = "central"  # a point or segment without a side (C7, mid-hip, trunk)

# segment -> (proximal end, distal end): de Leva (1996) Table 4 endpoints, see the docstring
SEGMENT_ENDS: dict[str, tuple[str, str]] = {
    "thigh": ("hip", "knee"),
    "shank": ("knee", "ankle"),
    "foot": ("heel", "toe"),
    "upper_arm": ("shoulder", "elbow"),
    "forearm": ("elbow", "wrist"),
    "hand": ("wrist", "knuckle"),
    "trunk": ("mid_hip", "cervicale"),
}
CENTRAL_SEGMENTS = ("trunk",)
# a marker set that cannot give these (on either side) cannot make the leg of the model; the
# foot is not required: the standard C3D sets have no toe-tip marker (see the docstring)
REQUIRED = ("thigh", "shank")
# the model rows the measured trunk spans (MIDH -> OMPH -> XYPH -> CERV)
TRUNK_ROWS = ("lower_trunk", "mid_trunk", "upper_trunk")
SPREAD = "interquartile range of the per-frame distances (m)"


@dataclass(frozen=True)
class Point:
    """A joint centre or landmark: the mean of `markers` (one marker: that marker) or, for
    rule "harrington", the hip joint centre from LASI, RASI and LPSI, RPSI (or one sacral
    marker). In a name "{s}" is the side's letter in lower case (l, r), "{S}" in upper case
    (L, R); the matching ignores case, the letters keep the set's spelling in messages."""

    markers: tuple[str, ...]
    what: str
    rule: Literal["mean", "harrington"] = "mean"

    def names(self, side: str) -> tuple[str, ...]:
        letter = {"left": "l", "right": "r"}.get(side, "")
        return tuple(m.replace("{s}", letter).replace("{S}", letter.upper()) for m in self.markers)


def marker(name: str, what: str) -> Point:
    return Point((name,), what)


def midpoint(a: str, b: str, what: str) -> Point:
    return Point((a, b), what)


def harrington(*pelvis: str) -> Point:
    return Point(pelvis, "hip joint centre, Harrington et al. 2007", "harrington")


@dataclass(frozen=True)
class MarkerSet:
    """A named marker set: per joint centre or landmark its definitions, the first whose
    markers are all in the file being used; `lacks` says why a point is not defined."""

    name: str
    title: str
    points: dict[str, tuple[Point, ...]]
    lacks: dict[str, str] = field(default_factory=dict)


LATERAL = MarkerSet(
    "lateral",
    "lateral markers, lower-case names (the Qualisys set of Wilkinson et al. 2020, sit-stand)",
    {
        "hip": (marker("{s}gt", "greater trochanter"),),
        "knee": (marker("{s}lfc", "lateral femoral condyle"),),
        "ankle": (marker("{s}lmal", "lateral malleolus"),),
        "heel": (marker("{s}cal", "calcaneus"),),
        "toe": (marker("{s}toe", "toe"),),
        "shoulder": (marker("{s}acr", "acromion"),),
        "elbow": (marker("{s}lel", "lateral humeral epicondyle"),),
        "wrist": (marker("{s}dr", "distal radius"),),
        "cervicale": (marker("c7", "C7 spinous process"),),
    },
    {"knuckle": "the set has no hand marker (3rd metacarpal head)"},
)
PLUG_IN_GAIT = MarkerSet(
    "plug-in-gait",
    "Vicon Plug-in Gait (upper-case names, L/R prefix)",
    {
        "hip": (harrington("LASI", "RASI", "LPSI", "RPSI"), harrington("LASI", "RASI", "SACR")),
        "knee": (marker("{S}KNE", "lateral femoral epicondyle"),),
        "ankle": (marker("{S}ANK", "lateral malleolus"),),
        "heel": (marker("{S}HEE", "calcaneus"),),
        "shoulder": (marker("{S}SHO", "acromio-clavicular joint"),),
        "elbow": (marker("{S}ELB", "lateral humeral epicondyle"),),
        "wrist": (midpoint("{S}WRA", "{S}WRB", "midpoint of the wrist-bar markers"),),
        "knuckle": (marker("{S}FIN", "2nd metacarpal head"),),
        "cervicale": (marker("C7", "C7 spinous process"),),
    },
    {"toe": "Plug-in Gait's TOE marker is on the 2nd metatarsal head, not the toe tip"},
)
MEDIAL_LATERAL = MarkerSet(
    "medial-lateral",
    "pelvis + medial and lateral knee and ankle markers (LASIS, LKL/LKM, LAL/LAM, LH, LFM/LFL;"
    " the Qualisys lower-limb set of ezc3d's FP_Type3.c3d)",
    {
        "hip": (harrington("LASIS", "RASIS", "LPSIS", "RPSIS"),),
        "knee": (midpoint("{S}KL", "{S}KM", "midpoint of the femoral epicondyles"),),
        "ankle": (marker("{S}AL", "lateral malleolus"),),
        "heel": (marker("{S}H", "heel"),),
    },
    {"toe": "the set's forefoot markers (FM, FL) are on the metatarsal heads, not the toe tip"},
)
MARKER_SETS = (LATERAL, PLUG_IN_GAIT, MEDIAL_LATERAL)


@dataclass(frozen=True)
class SideLength:
    """A segment on one side: median length, interquartile range, frames used, markers."""

    length_m: float
    spread_m: float
    n_frames: int
    markers: tuple[str, ...]


@dataclass(frozen=True)
class SegmentLength(SideLength):
    side: str  # "left", "right" or "central"
    ends: tuple[str, str]  # what each end is, in words
    by_side: dict[str, SideLength]


@dataclass(frozen=True)
class NotMeasured:
    reason: str
    # by side ("central" for the trunk): markers that would have to be in the file (empty:
    # no marker of the set would do, e.g. the set has no toe-tip marker)
    missing: dict[str, tuple[str, ...]]


@dataclass(frozen=True)
class Measurement:
    marker_set: str
    segments: dict[str, SegmentLength]
    not_measured: dict[str, NotMeasured]
    n_frames: int


class MarkersUnmapped(ValueError):
    """No known set gives the required segments. `missing`: per set (closest first: the most
    of its markers in the file), per side, the absent markers those segments need."""

    def __init__(self, missing: dict[str, dict[str, list[str]]], detail: str) -> None:
        super().__init__(detail)
        self.missing = missing


class MarkerTable:
    """The markers of a stream table, looked up by name ignoring case and subject prefix."""

    def __init__(self, frame: pd.DataFrame) -> None:
        self.frame = frame
        bases = [c[: -len("_x_m")] for c in frame.columns if c.endswith("_x_m")]
        self.names = {b.lower(): b for b in bases}

    def find(self, name: str) -> str | None:
        """The file's name of marker `name`: exact (ignoring case), else the one name ending
        in "_<name>" (a C3D subject prefix)."""
        key = name.lower()
        if key in self.names:
            return self.names[key]
        hits = [b for k, b in self.names.items() if k.endswith("_" + key)]
        return hits[0] if len(hits) == 1 else None

    def xyz(self, name: str) -> np.ndarray:
        return self.frame[[f"{name}_{a}_m" for a in "xyz"]].to_numpy(dtype=float)


def _unit(v: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore", divide="ignore"):
        return v / np.linalg.norm(v, axis=1, keepdims=True)


def harrington_hjc(pelvis: list[np.ndarray], side: str) -> np.ndarray:
    """(n, 3) hip joint centre (m) from LASI, RASI and LPSI, RPSI or a sacral marker, each
    (n, 3) in m: the pelvic-width-and-depth regression of Harrington et al. 2007 (mm)."""
    lasi, rasi, *back = pelvis
    mid_asis = 0.5 * (lasi + rasi)
    mid_psis = np.mean(back, axis=0)
    z = _unit(rasi - lasi)  # to the right
    y = _unit(np.cross(z, mid_asis - mid_psis))  # up
    x = np.cross(y, z)  # forward
    pw = 1000.0 * np.linalg.norm(rasi - lasi, axis=1, keepdims=True)
    pd_ = 1000.0 * np.linalg.norm(mid_asis - mid_psis, axis=1, keepdims=True)
    sign = 1.0 if side == "right" else -1.0
    mm = x * (-0.24 * pd_ - 9.9) + y * (-0.30 * pw - 10.9) + z * sign * (0.33 * pw + 7.3)
    return mid_asis + mm / 1000.0


@dataclass
class Located:
    """A point found in the file: (n, 3) positions and the file's marker names."""

    xyz: np.ndarray
    markers: tuple[str, ...]
    what: str


@dataclass
class Absent:
    reason: str
    missing: tuple[str, ...]


def _locate_one(table: MarkerTable, p: Point, side: str) -> Located | Absent:
    wanted = p.names(side)
    found = [table.find(n) for n in wanted]
    missing = tuple(n for n, f in zip(wanted, found, strict=True) if f is None)
    if missing:
        return Absent(f"{p.what}: {', '.join(missing)} not in the file", missing)
    names = tuple(f for f in found if f is not None)
    xyz = [table.xyz(n) for n in names]
    if p.rule == "harrington":
        pos = harrington_hjc(xyz, side)
        what = f"{p.what} from {', '.join(names)}"
    else:
        pos = np.mean(xyz, axis=0)
        what = f"{p.what} ({' + '.join(names)})" if len(names) > 1 else f"{p.what} ({names[0]})"
    return Located(pos, names, what)


def locate(table: MarkerTable, mset: MarkerSet, point: str, side: str) -> Located | Absent:
    """A point of `mset` on `side`: the first definition whose markers are in the file; if
    none, the absent markers of the definition closest to complete."""
    if point == "mid_hip":
        hips = [locate(table, mset, "hip", s) for s in SIDES]
        if all(isinstance(h, Located) for h in hips):
            left, right = hips
            return Located(
                0.5 * (left.xyz + right.xyz),
                tuple(dict.fromkeys(left.markers + right.markers)),
                f"mid-hip: mean of the {left.what} and the {right.what}",
            )
        missing = tuple(dict.fromkeys(m for h in hips if isinstance(h, Absent) for m in h.missing))
        return Absent(f"mid-hip needs both hips; {', '.join(missing)} not in the file", missing)
    options = mset.points.get(point, ())
    if not options:
        return Absent(mset.lacks.get(point, f"the {mset.name} set has no {point} marker"), ())
    tried = [_locate_one(table, p, side) for p in options]
    for t in tried:
        if isinstance(t, Located):
            return t
    closest = min(tried, key=lambda a: len(a.missing))
    return Absent("; or ".join(a.reason for a in tried), closest.missing)


def side_length(a: Located, b: Located) -> SideLength | Absent:
    d = np.linalg.norm(b.xyz - a.xyz, axis=1)
    d = d[np.isfinite(d)]
    markers = tuple(dict.fromkeys(a.markers + b.markers))
    if d.size == 0:
        return Absent(f"no frame has all of {', '.join(markers)}", ())
    q1, med, q3 = np.percentile(d, [25, 50, 75])
    return SideLength(float(med), float(q3 - q1), int(d.size), markers)


def _segment_on(
    table: MarkerTable, mset: MarkerSet, segment: str, side: str
) -> tuple[SideLength | Absent, tuple[str, str] | None]:
    """The segment on one side, with what its two ends are; or why it cannot be measured."""
    ends = [locate(table, mset, p, side) for p in SEGMENT_ENDS[segment]]
    absent = [e for e in ends if isinstance(e, Absent)]
    if absent:
        missing = tuple(dict.fromkeys(m for e in absent for m in e.missing))
        return Absent("; ".join(e.reason for e in absent), missing), None
    a, b = ends
    return side_length(a, b), (a.what, b.what)


def _pick(found: dict[str, SideLength], side: str) -> str | None:
    if side in found:
        return side
    if side != "auto" or not found:
        return None
    # more usable frames first; a tie goes to the right side (the side Sec. 4.1 measures)
    return max(found, key=lambda s: (found[s].n_frames, s == "right"))


def measure_with(table: MarkerTable, mset: MarkerSet, side: str = "auto") -> Measurement:
    """Every segment `mset` can give from the markers in `table` (side: auto/left/right)."""
    segments: dict[str, SegmentLength] = {}
    not_measured: dict[str, NotMeasured] = {}
    for segment in SEGMENT_ENDS:
        sides = (CENTRAL,) if segment in CENTRAL_SEGMENTS else SIDES
        found: dict[str, SideLength] = {}
        ends: dict[str, tuple[str, str]] = {}
        why: dict[str, Absent] = {}
        for s in sides:
            r, what = _segment_on(table, mset, segment, s)
            if isinstance(r, SideLength) and what is not None:
                found[s], ends[s] = r, what
            elif isinstance(r, Absent):
                why[s] = r
        chosen = CENTRAL if CENTRAL in found else _pick(found, side)
        if chosen is None:
            not_measured[segment] = _not_measured(why, found, side)
            continue
        r = found[chosen]
        by_side = {s: v for s, v in found.items() if s != CENTRAL}
        segments[segment] = SegmentLength(
            r.length_m, r.spread_m, r.n_frames, r.markers, chosen, ends[chosen], by_side
        )
    return Measurement(mset.name, segments, not_measured, len(table.frame))


def _not_measured(why: dict[str, Absent], found: dict[str, SideLength], side: str) -> NotMeasured:
    if found:  # measured only on the other side than asked for
        other = ", ".join(found)
        missing = {s: a.missing for s, a in why.items()}
        return NotMeasured(f"asked for the {side} side; measured only on the {other}", missing)
    texts = {a.reason for a in why.values()}
    if len(texts) == 1:  # the same on both sides (or central): said once
        reasons = texts.pop()
    else:
        reasons = "; ".join(f"{s}: {a.reason}" for s, a in why.items())
    return NotMeasured(reasons, {s: a.missing for s, a in why.items()})


def _markers_found(table: MarkerTable, mset: MarkerSet) -> int:
    names = {n for opts in mset.points.values() for p in opts for s in SIDES for n in p.names(s)}
    return sum(table.find(n) is not None for n in names)


def _complete(m: Measurement) -> bool:
    return all(s in m.segments for s in REQUIRED)


def measure(frame: pd.DataFrame, side: str = "auto") -> Measurement:
    """Segment lengths from a marker table with the known set that measures the most
    segments (the required ones first). MarkersUnmapped when no set gives thigh and shank."""
    table = MarkerTable(frame)
    tried = [(measure_with(table, s, side), _markers_found(table, s)) for s in MARKER_SETS]
    best = max(tried, key=lambda t: (_complete(t[0]), len(t[0].segments), t[1]))
    if _complete(best[0]):
        return best[0]
    tried.sort(key=lambda t: (sum(r in t[0].segments for r in REQUIRED), t[1]), reverse=True)
    missing = {m.marker_set: _required_missing(m) for m, _ in tried}
    lacking = " and ".join(r for r in REQUIRED if r not in tried[0][0].segments)
    listed = " | ".join(
        f"{name}: "
        + "; ".join(
            f"{s} {', '.join(v) or '(none: no frame has them all)'}" for s, v in by_side.items()
        )
        for name, by_side in missing.items()
    )
    raise MarkersUnmapped(
        missing,
        f"cannot measure the {lacking}: no known marker set maps these markers. Missing, "
        f"closest set first: {listed}",
    )


def _required_missing(m: Measurement) -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for segment in REQUIRED:
        if segment not in m.segments:
            for s, names in m.not_measured[segment].missing.items():
                out[s] = sorted({*out.get(s, []), *names})
    return out


def model_lengths(measured: dict[str, float], table: dict[str, float]) -> dict[str, float]:
    """Length overrides (m) by model segment: the limb segments as measured; the trunk
    (MIDH-CERV) split over TRUNK_ROWS in the proportions of `table` (the athlete's scaled de
    Leva lengths), so that the three rows end to end have the measured length."""
    out = {k: v for k, v in measured.items() if k not in CENTRAL_SEGMENTS}
    if "trunk" in measured:
        total = sum(table[r] for r in TRUNK_ROWS)
        out.update({r: measured["trunk"] * table[r] / total for r in TRUNK_ROWS})
    return out
