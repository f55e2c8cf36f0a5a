"""The 3D scene of one or more results, drawn with viser from points files alone (no CasADi).

Coordinates: the model's sagittal plane is x (forward) - z (up); y goes across the bicycle
(right-handed, so the rider's right side is -y). The right leg is drawn in the plane
y = -SIDE, the left leg in y = +SIDE, trunk, arms and bicycle in y = 0. The camera looks from
the right side (side view, both legs visible).

Everything that travels with the rider (figures, wheels, ground marks) hangs under the
`/stage` frame, moved back by the first figure's distance, so a standing start stays in view
while the ground and its metre marks pass underneath. A readout label shows the time, the
crank angle and the distance.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

SIDE = 0.12  # m, half the distance between the legs' planes (about the pedals' Q-factor)
FPS = 50.0
BLUE, ORANGE, GREEN = (31, 119, 180), (255, 127, 14), (44, 160, 44)
GHOST = (214, 39, 40)  # measurement red, as on the plots
FIGURE_COLOURS = (BLUE, ORANGE, GREEN)
BIKE = (90, 90, 90)
WHEEL_SEGMENTS = 48
# (side, chain of points): a side's y is -SIDE (r), +SIDE (l) or 0 (c)
CHAINS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("r", ("hip_r", "knee_r", "ankle_r", "heel_r", "toe_r", "ankle_r")),
    ("l", ("hip_l", "knee_l", "ankle_l", "heel_l", "toe_l", "ankle_l")),
    ("r", ("bb", "pedal_r")),
    ("l", ("bb", "pedal_l")),
    ("c", ("hip_r", "xyph", "shoulder")),
    ("c", ("shoulder", "elbow", "wrist", "grip")),
)
FRAME_CHAINS: tuple[tuple[str, ...], ...] = (
    ("hub_rear", "bb", "saddle", "hub_rear"),
    ("saddle", "bar", "hub_front"),
    ("bb", "bar"),
)
Y = {"r": -SIDE, "l": SIDE, "c": 0.0}


@dataclass
class Figure:
    """One figure of the scene: a points frame (worker.problems.points), its colour, a name."""

    frame: pd.DataFrame
    colour: tuple[int, int, int] = BLUE
    name: str = "simulation"
    attrs: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.attrs = {**self.frame.attrs, **self.attrs}
        df = self.frame
        if "shoulder_x" not in df and "hip_r_x" in df:  # fixed trunk (ergometer): 45° lean
            lean = np.radians(45.0)
            df = df.assign(
                xyph_x=df["hip_r_x"] + 0.30 * np.sin(lean),
                xyph_z=df["hip_r_z"] + 0.30 * np.cos(lean),
                shoulder_x=df["hip_r_x"] + 0.55 * np.sin(lean),
                shoulder_z=df["hip_r_z"] + 0.55 * np.cos(lean),
            )
        self.frame = df
        self.segments = [
            (side, a, b)
            for side, chain in CHAINS
            for a, b in zip(chain, chain[1:], strict=False)
            if f"{a}_x" in df and f"{b}_x" in df
        ]
        self.frame_segments = [
            (a, b)
            for chain in FRAME_CHAINS
            for a, b in zip(chain, chain[1:], strict=False)
            if f"{a}_x" in df and f"{b}_x" in df
        ]
        self.wheels = [w for w in ("rear", "front") if f"hub_{w}_x" in df]

    @property
    def duration(self) -> float:
        return float(self.frame["t"].iloc[-1])

    def at(self, t: float) -> dict[str, float]:
        """Every numeric column at time t (linear between frames; held after the end)."""
        if not hasattr(self, "_values"):  # numpy once: a recording asks for every frame
            num = self.frame.select_dtypes("number")
            self._columns, self._values = list(num.columns), num.to_numpy(float)
            self._t = self.frame["t"].to_numpy(float)
        tt = self._t
        i = int(np.clip(np.searchsorted(tt, t), 1, len(tt) - 1))
        w = float(np.clip((t - tt[i - 1]) / max(tt[i] - tt[i - 1], 1e-12), 0.0, 1.0))
        row = self._values[i - 1] * (1 - w) + self._values[i] * w
        return dict(zip(self._columns, row.tolist(), strict=True))

    def body_points(self, row) -> np.ndarray:  # noqa: ANN001 - a dict or Series of a frame
        """(n_segments, 2, 3) float32 of the body, crank and frame segments."""
        out = [
            [(row[f"{a}_x"], Y[side], row[f"{a}_z"]), (row[f"{b}_x"], Y[side], row[f"{b}_z"])]
            for side, a, b in self.segments
        ]
        out += [
            [(row[f"{a}_x"], 0.0, row[f"{a}_z"]), (row[f"{b}_x"], 0.0, row[f"{b}_z"])]
            for a, b in self.frame_segments
        ]
        if "bb_x" in row:  # the crank spindle across the bicycle
            out.append([(row["bb_x"], -SIDE, row["bb_z"]), (row["bb_x"], SIDE, row["bb_z"])])
        return np.asarray(out, np.float32)

    def body_colours(self) -> np.ndarray:
        """(n_segments, 2, 3) uint8: the figure's colour, the left side paler, the frame grey."""
        pale = tuple(int(c + 0.45 * (255 - c)) for c in self.colour)
        body = [pale if side == "l" else self.colour for side, _, _ in self.segments]
        frame = [BIKE] * (len(self.frame_segments) + ("bb_x" in self.frame))
        return np.repeat(np.asarray(body + frame, np.uint8)[:, None, :], 2, axis=1)


def align_by_crank(ghost: pd.DataFrame, reference: pd.DataFrame) -> pd.DataFrame:
    """The ghost re-timed so that it reaches each crank angle (from its start) when the
    reference does: the measured trial at the same crank angle, not the same time."""
    turn_g = np.maximum.accumulate(ghost["crank"].to_numpy() - ghost["crank"].iloc[0])
    turn_r = reference["crank"].to_numpy() - reference["crank"].iloc[0]
    t_g = np.interp(np.clip(turn_r, turn_g[0], turn_g[-1]), turn_g, ghost["t"].to_numpy())
    num = ghost.select_dtypes("number")
    out = pd.DataFrame(
        {c: np.interp(t_g, ghost["t"].to_numpy(), num[c].to_numpy()) for c in num.columns}
    )
    out["t"] = reference["t"].to_numpy()
    out.attrs = dict(ghost.attrs)
    return out


def wheel_circle(radius: float) -> np.ndarray:
    """(WHEEL_SEGMENTS + 2, 2, 3): rim and two crossed spokes in the wheel's own frame."""
    a = np.linspace(0.0, 2 * np.pi, WHEEL_SEGMENTS + 1)
    rim = np.stack([np.cos(a), np.zeros_like(a), np.sin(a)], axis=1) * radius
    segs = np.stack([rim[:-1], rim[1:]], axis=1)
    spokes = np.array([[(-radius, 0, 0), (radius, 0, 0)], [(0, 0, -radius), (0, 0, radius)]])
    return np.concatenate([segs, spokes]).astype(np.float32)


def y_rotation(angle: float) -> tuple[float, float, float, float]:
    """wxyz quaternion of a CCW rotation by `angle` in the x-z plane seen from -y (the
    model's convention seen from the right side): a rotation about +y by -angle."""
    return (float(np.cos(-angle / 2)), 0.0, float(np.sin(-angle / 2)), 0.0)


class Scene:
    """The viser scene of `figures` on `server`; `show(t)` poses everything at time t."""

    def __init__(self, server, figures: list[Figure], title: str = "") -> None:  # noqa: ANN001
        self.server, self.figures = server, figures
        scene = server.scene
        scene.set_up_direction("+z")
        first = figures[0]
        self.track = bool(first.wheels)
        self.stage = scene.add_frame("/stage", show_axes=False)
        self._ground(first)
        self.bodies, self.wheels = [], []
        for k, fig in enumerate(figures):
            row = fig.at(0.0)
            self.bodies.append(
                scene.add_line_segments(
                    f"/stage/figure_{k}/body",
                    points=fig.body_points(row),
                    colors=fig.body_colours(),
                    line_width=5.0 if k == 0 else 3.5,
                )
            )
            wheels = {}
            for w in fig.wheels:
                handle = scene.add_frame(f"/stage/figure_{k}/wheel_{w}", show_axes=False)
                scene.add_line_segments(
                    f"/stage/figure_{k}/wheel_{w}/rim",
                    points=wheel_circle(fig.attrs.get("wheel_radius", 0.34)),
                    colors=BIKE,
                    line_width=2.0,
                )
                wheels[w] = handle
            self.wheels.append(wheels)
        self.title = title
        self.crank0 = float(first.frame["crank"].iloc[0]) if "crank" in first.frame else 0.0
        self.x0 = float(first.frame["bb_x"].iloc[0]) if "bb_x" in first.frame else 0.0
        self.top = float(first.frame.filter(regex="_z$").iloc[0].max()) + 0.3
        self.readout = scene.add_label("/readout", title, position=(self.x0, 0.0, self.top))

    def _ground(self, fig: Figure) -> None:
        scene, df = self.server.scene, fig.frame
        bb_z = float(df["bb_z"].iloc[0]) if "bb_z" in df else 0.0
        floor = 0.0 if self.track else bb_z - fig.attrs.get("bb_height", 0.28)
        x0 = float(df["bb_x"].iloc[0]) if "bb_x" in df else 0.0
        far = x0 + max(float(df["distance"].max()) if "distance" in df else 0.0, 0.0) + 6.0
        start = x0 - 4.0
        end = start + 2.0 * np.ceil((far - start) / 2.0)  # even length: grid lines on the marks
        # a floor with a line every 0.5 m (and every metre darker) across 1.2 m of track
        scene.add_grid(
            "/stage/ground/grid",
            width=end - start,
            height=1.2,
            plane="xy",
            cell_size=0.5,
            section_size=1.0,
            position=((start + end) / 2, 0.0, floor),
        )
        if not self.track:
            return
        marks = np.arange(0, int(far - x0) + 1)
        ticks = np.array([[(x0 + m, -0.6, floor), (x0 + m, 0.6, floor)] for m in marks], np.float32)
        scene.add_line_segments(
            "/stage/ground/marks", points=ticks, colors=(120, 120, 120), line_width=1.5
        )
        for m in marks:
            scene.add_label(f"/stage/ground/mark_{m}", f"{m} m", position=(x0 + m, -0.7, floor))
        if (df["phase"] == "prelaunch").any() if "phase" in df else False:
            hub = float(df["hub_rear_x"].iloc[0])
            gate = np.array(
                [[(hub - 0.05, y, floor), (hub - 0.05, y, floor + 0.9)] for y in (-0.25, 0.25)]
            )
            gate = np.concatenate(
                [gate, [[(hub - 0.05, -0.25, floor + 0.9), (hub - 0.05, 0.25, floor + 0.9)]]]
            )
            scene.add_line_segments(
                "/stage/gate", points=gate.astype(np.float32), colors=(0, 0, 0), line_width=4.0
            )

    @property
    def duration(self) -> float:
        return max(f.duration for f in self.figures)

    def show(self, t: float) -> None:
        first = self.figures[0].at(t)
        for fig, body, wheels in zip(self.figures, self.bodies, self.wheels, strict=True):
            row = fig.at(t)
            body.points = fig.body_points(row)
            for w, handle in wheels.items():
                handle.position = (float(row[f"hub_{w}_x"]), 0.0, float(row[f"hub_{w}_z"]))
                handle.wxyz = y_rotation(float(row[f"{w}_wheel_angle"]))
        travelled = float(first.get("distance", 0.0))
        self.stage.position = (-travelled, 0.0, 0.0)
        crank = float(first.get("crank", float("nan")))
        turns = (crank - self.crank0) / (2 * np.pi)
        text = f"t {t:5.2f} s · crank {np.degrees(crank) % 360:3.0f}° · {turns:4.2f} rev"
        if self.track:
            text += f" · {travelled:5.2f} m"
        self.readout.text = f"{self.title}  {text}" if self.title else text

    def timeline(self, fps: float = FPS) -> Iterator[float]:
        n = int(np.floor(self.duration * fps + 1e-9))
        for k in range(n + 1):
            yield k / fps


def _server():  # noqa: ANN202
    import viser

    # never on 0.0.0.0: the recording server only serialises, nobody connects to it
    return viser.ViserServer(host="127.0.0.1", port=0, verbose=False)


def record(figures: list[Figure], title: str = "", fps: float = FPS, html: bool = False):  # noqa: ANN201
    """A `.viser` recording of the scene at `fps` frames per second of real time (bytes), or
    with html=True the standalone page of viser's `as_html` (str) that plays offline."""
    server = _server()
    try:
        scene = Scene(server, figures, title)
        serializer = server.get_scene_serializer()
        for t in scene.timeline(fps):
            scene.show(t)
            serializer.insert_sleep(1.0 / fps)
        return serializer.as_html() if html else serializer.serialize()
    finally:
        server.stop()


TORQUE_FULL = 150.0  # N m drawn as a three-quarter circle
FORCE_SCALE = 0.0005  # m per N of pedal force (1000 N: 0.5 m)
POSITIVE, NEGATIVE = (44, 160, 44), (214, 39, 40)


def torque_arcs(row: pd.Series, side: str = "r") -> tuple[np.ndarray, np.ndarray]:
    """Arcs around the joints of a leg: span ∝ |active torque|, green + / red − (live view)."""
    segs, cols = [], []
    for joint in ("hip", "knee", "ankle"):
        tau = row.get(f"active_torque_{joint}_{side}")
        if tau is None or not np.isfinite(tau):
            continue
        span = 1.5 * np.pi * min(abs(tau) / TORQUE_FULL, 1.0) * np.sign(tau)
        a = np.linspace(0.0, span, 13)
        cx, cz = row[f"{joint}_{side}_x"], row[f"{joint}_{side}_z"]
        pts = np.stack([cx + 0.07 * np.cos(a), np.full_like(a, Y[side]), cz + 0.07 * np.sin(a)], 1)
        segs.append(np.stack([pts[:-1], pts[1:]], 1))
        cols += [POSITIVE if tau >= 0 else NEGATIVE] * (len(a) - 1)
    if not segs:
        return np.zeros((0, 2, 3), np.float32), np.zeros((0, 2, 3), np.uint8)
    colours = np.repeat(np.asarray(cols, np.uint8)[:, None], 2, 1)
    return np.concatenate(segs).astype(np.float32), colours


def pedal_forces(row: pd.Series) -> np.ndarray:
    """Force vectors at both pedals from their radial and propulsive parts (live view): radial
    along the crank, propulsive perpendicular to it in the forward pedalling sense."""
    out = []
    for side in ("r", "l"):
        fr, fp = row.get(f"pedal_force_radial_{side}"), row.get(f"pedal_force_propulsive_{side}")
        if fr is None or fp is None:
            continue
        px, pz = row[f"pedal_{side}_x"], row[f"pedal_{side}_z"]
        e = np.array([px - row["bb_x"], pz - row["bb_z"]])
        e /= max(np.linalg.norm(e), 1e-9)
        tangent = np.array([e[1], -e[0]])  # clockwise seen from the right: forward pedalling
        f = (fr * e + fp * tangent) * FORCE_SCALE
        out.append([(px, Y[side], pz), (px + f[0], Y[side], pz + f[1])])
    return np.asarray(out, np.float32).reshape(-1, 2, 3)
