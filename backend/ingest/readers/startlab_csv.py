"""StartLab CSV schemas for device kinds without a public file format (docs/csv-schemas.md).

A file starts with ``# startlab-schema: <name>/1`` then optional ``# key: value`` metadata
lines, then a header row. Column names carry their unit; each quantity accepts a small
set of units, converted once to SI here (deg -> rad, g -> m/s^2, rpm -> rad/s).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

import numpy as np
import pandas as pd

from backend.ingest.errors import IngestError
from backend.ingest.parsed import (
    TIME,
    ParsedRecording,
    ParsedStream,
    check_finite,
    check_time,
    make_stream,
)
from backend.ingest.readers.imu import G, axis_quality
from backend.ingest.readers.table import decode_text, numeric, read_table
from backend.ingest.registry import Reader, register
from worker.sim.units import DEG

# quantity -> {unit suffix in the file: factor to SI}; SI column = f"{quantity}_{si}"
UNITS: dict[str, tuple[str, dict[str, float]]] = {
    "time": ("s", {"s": 1.0, "ms": 1e-3}),
    "torque": ("Nm", {"Nm": 1.0}),
    "angle": ("rad", {"deg": DEG, "rad": 1.0}),
    "accel": ("m_s2", {"g": G, "m_s2": 1.0}),
    "volt": ("V", {"V": 1.0, "mV": 1e-3}),
    "distance": ("m", {"m": 1.0}),
}


@dataclass(frozen=True)
class Schema:
    name: str
    device_kind: str
    stream: str
    required: tuple[tuple[str, str], ...]  # (column stem, quantity)
    optional: tuple[tuple[str, str], ...] = ()
    events: bool = False
    pattern: tuple[str, str] | None = None  # (regex for extra channel stems, quantity)
    nominal_rate_hz: float | None = None


SCHEMAS = {
    s.name: s
    for s in (
        Schema(
            "ergometer_torque",
            "ergometer",
            "torque",
            (("time", "time"), ("crank_torque", "torque")),
            nominal_rate_hz=200.0,
        ),
        Schema(
            "ergometer_angle",
            "ergometer",
            "crank_events",
            (("time", "time"), ("crank_angle", "angle")),
            events=True,
        ),
        Schema(
            "crank_pm",
            "crank_power_meter",
            "torque",
            (("time", "time"), ("left_torque", "torque"), ("right_torque", "torque")),
            (("accel_x", "accel"), ("accel_y", "accel"), ("accel_z", "accel")),
            nominal_rate_hz=80.0,
        ),
        Schema("crank_reed", "crank_power_meter", "reed", (("time", "time"),), events=True),
        Schema(
            "goniometer",
            "goniometer",
            "goniometer",
            (("time", "time"),),
            (("accel_x", "accel"), ("accel_y", "accel"), ("accel_z", "accel")),
            pattern=(r"gonio_[0-9A-Za-z]+", "volt"),
        ),
        Schema(
            "timing", "timing", "gates", (("time", "time"), ("distance", "distance")), events=True
        ),
        Schema("goniometer_calibration", "goniometer", "calibration", ()),
    )
}


def _header(text: str) -> tuple[dict[str, str], int]:
    meta, n = {}, 0
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        n += 1
        if ":" in line:
            k, v = line[1:].split(":", 1)
            meta[k.strip()] = v.strip()
    return meta, n


def _sniff(head: bytes, filename: str) -> bool:
    return head.lstrip(b"\xef\xbb\xbf").startswith(b"# startlab-schema:")


def _unit_column(df: pd.DataFrame, file: str, stem: str, quantity: str) -> tuple[str, float] | None:
    si, accepted = UNITS[quantity]
    for c in df.columns:
        if c.startswith(stem + "_") and c[len(stem) + 1 :] in accepted:
            return c, accepted[c[len(stem) + 1 :]]
    near = [c for c in df.columns if c.startswith(stem + "_") or c == stem]
    if near:
        unit = near[0][len(stem) + 1 :] or "(none)"
        raise IngestError(
            file,
            f"unknown unit '{unit}'",
            column=near[0],
            expected=f"{stem}_" + f" or {stem}_".join(accepted),
        )
    return None


def _read(data: bytes, file: str) -> ParsedRecording:
    text = decode_text(data[:65536])  # header lines only; the body is parsed as bytes
    meta, n_head = _header(text)
    m = re.fullmatch(r"([a-z_]+)/(\d+)", meta.get("startlab-schema", ""))
    if not m or m.group(1) not in SCHEMAS:
        raise IngestError(
            file,
            f"unknown schema '{meta.get('startlab-schema')}'",
            expected="one of " + ", ".join(f"{k}/1" for k in SCHEMAS),
        )
    if m.group(2) != "1":
        raise IngestError(
            file, f"schema version {m.group(2)} is not supported", expected=f"{m.group(1)}/1"
        )
    schema = SCHEMAS[m.group(1)]
    if schema.name == "timing":
        return _read_timing(data, file, meta, n_head)
    if schema.name == "goniometer_calibration":
        return _read_gonio_calibration(data, file, meta, n_head)
    df = read_table(data, file, skiprows=n_head)
    del data
    cols: dict[str, np.ndarray] = {}
    for stem, q in schema.required + schema.optional:
        found = _unit_column(df, file, stem, q)
        if found is None:
            if (stem, q) in schema.required:
                si, acc = UNITS[q]
                raise IngestError(
                    file,
                    f"missing column {stem}_<unit>",
                    column=stem,
                    expected=f"a column {' or '.join(stem + '_' + u for u in acc)}",
                )
            continue
        c, k = found
        name = TIME if q == "time" else f"{stem}_{UNITS[q][0]}"
        v = numeric(df, file, c)
        cols[name] = v * k if k != 1.0 else v
    if schema.pattern:
        rx, q = schema.pattern
        for c in df.columns:
            mm = re.fullmatch(rf"({rx})_(\w+)", c)
            if mm and not c.startswith("accel"):
                si, acc = UNITS[q]
                if mm.group(2) not in acc:
                    raise IngestError(
                        file, f"unknown unit '{mm.group(2)}'", column=c, expected=" or ".join(acc)
                    )
                v = numeric(df, file, c)
                k = acc[mm.group(2)]
                cols[f"{mm.group(1)}_{si}"] = v * k if k != 1.0 else v
        if len(cols) == 1 + sum(1 for k in cols if k.startswith("accel")):
            raise IngestError(file, "no goniometer channels", expected="columns gonio_<id>_V")
    del df
    out = pd.DataFrame(cols, copy=False)
    del cols
    check_time(file, out[TIME].to_numpy(), "time_s", max_gap_factor=None if schema.events else 5.0)
    check_finite(file, out, [c for c in out.columns if c != TIME])
    extra = {k: v for k, v in meta.items() if k != "startlab-schema"}
    if schema.name == "ergometer_angle":
        step = np.diff(out["crank_angle_rad"].to_numpy()) / DEG
        off = np.abs(step - 5 * np.round(step / 5)) > 0.01
        if off.any():
            i = int(np.argmax(off)) + 2
            raise IngestError(
                file,
                f"crank angle steps by {step[i - 2]:.3g} deg",
                column="crank_angle_deg",
                row=i,
                expected="multiples of 5 deg between events",
            )
    if "reed_angle_deg" in extra:
        extra["reed_angle_rad"] = float(extra.pop("reed_angle_deg")) * DEG
    nominal = (
        float(extra["nominal_rate_hz"]) if "nominal_rate_hz" in extra else schema.nominal_rate_hz
    )
    st = make_stream(
        schema.stream,
        out,
        None if schema.events else nominal,
        kind="events" if schema.events else "samples",
    )
    if any(c.startswith("accel") for c in out.columns):
        st.metadata["axis_quality"] = {
            c: axis_quality(out[c].to_numpy()) for c in out.columns if c.startswith("accel")
        }
    return ParsedRecording(
        file,
        f"startlab_{schema.name}",
        schema.device_kind,
        {schema.stream: st},
        metadata={"schema": schema.name, **extra},
    )


def _read_timing(text: bytes, file: str, meta: dict, n_head: int) -> ParsedRecording:
    df = read_table(text, file, skiprows=n_head)
    for c in ("event", "time_s", "distance_m"):
        if c not in df.columns:
            raise IngestError(
                file, f"missing column {c}", column=c, expected="columns event, time_s, distance_m"
            )
    t = numeric(df, file, "time_s")
    d = numeric(df, file, "distance_m")
    out = pd.DataFrame({TIME: t, "distance_m": d, "event": df["event"].astype(str).str.strip()})
    check_time(file, t, "time_s", max_gap_factor=None)
    check_finite(file, out, ["distance_m"])
    if (np.diff(d) < 0).any():
        i = int(np.argmax(np.diff(d) < 0)) + 2
        raise IngestError(
            file,
            "distance decreases",
            column="distance_m",
            row=i,
            expected="landmarks in order along the track",
        )
    extra = {k: v for k, v in meta.items() if k != "startlab-schema"}
    st: ParsedStream = make_stream("gates", out, None, kind="events")
    return ParsedRecording(
        file, "startlab_timing", "timing", {"gates": st}, metadata={"schema": "timing", **extra}
    )


register(Reader("startlab_csv", "", ("csv",), _sniff, _read, "a StartLab schema CSV"))


def _read_gonio_calibration(text: bytes, file: str, meta: dict, n_head: int) -> ParsedRecording:
    """Static jig holds: one row per (channel, known endblock angle, mean volts)."""
    df = read_table(text, file, skiprows=n_head)
    for c in ("channel", "angle_deg", "volts_V"):
        if c not in df.columns:
            raise IngestError(
                file,
                f"missing column {c}",
                column=c,
                expected="columns channel, angle_deg, volts_V",
            )
    out = pd.DataFrame(
        {
            "channel": df["channel"].astype(str).str.strip(),
            "angle_rad": numeric(df, file, "angle_deg") * DEG,
            "volts_V": numeric(df, file, "volts_V"),
        }
    )
    check_finite(file, out, ["angle_rad", "volts_V"])
    for ch, g in out.groupby("channel"):
        if g["angle_rad"].nunique() < 2:
            raise IngestError(
                file,
                f"channel {ch} is held at only one angle",
                column="angle_deg",
                expected="at least two different known angles per channel",
            )
    st = ParsedStream("calibration", out, None, None, kind="table")
    return ParsedRecording(
        file,
        "startlab_goniometer_calibration",
        "goniometer",
        {"calibration": st},
        metadata={"schema": "goniometer_calibration"},
    )
