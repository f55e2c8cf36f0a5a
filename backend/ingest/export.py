"""Export streams and results: CSV / Parquet, OpenSim .mot (joint angles), .trc (markers).

Internal SI/radians are converted once here: .mot angles in degrees (inDegrees=yes),
.trc marker positions in mm.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from backend.ingest.parsed import ParsedStream
from worker.sim.units import KMH, RPM


def export_table(data: pd.DataFrame | ParsedStream, path: str | Path) -> Path:
    """Write a DataFrame or ParsedStream as .csv or .parquet (chosen by suffix). Parquet keeps the
    stream's rates and metadata in the file's key-value metadata under "startlab"."""
    path = Path(path)
    df = data.data if isinstance(data, ParsedStream) else data
    if path.suffix == ".csv":
        df.to_csv(path, index=False)
    elif path.suffix == ".parquet":
        table = pa.Table.from_pandas(df, preserve_index=False)
        if isinstance(data, ParsedStream):
            meta = {
                "name": data.name,
                "nominal_rate_hz": data.nominal_rate_hz,
                "measured_rate_hz": data.measured_rate_hz,
                "kind": data.kind,
                "metadata": data.metadata,
            }
            table = table.replace_schema_metadata(
                {**(table.schema.metadata or {}), b"startlab": json.dumps(meta, default=str)}
            )
        pq.write_table(table, path)
    else:
        raise ValueError(f"unsupported export type '{path.suffix}' (use .csv or .parquet)")
    return path


def write_mot(
    path: str | Path, t: np.ndarray, angles_rad: dict[str, np.ndarray], name: str = "joint_angles"
) -> Path:
    """OpenSim motion file (version 1, tab-separated, degrees)."""
    path = Path(path)
    cols = list(angles_rad)
    arr = np.column_stack([t] + [np.degrees(np.asarray(angles_rad[c])) for c in cols])
    with open(path, "w", newline="\n") as fh:
        fh.write(
            f"{name}\nversion=1\nnRows={len(t)}\nnColumns={len(cols) + 1}\n"
            "inDegrees=yes\nendheader\n"
        )
        fh.write("\t".join(["time"] + cols) + "\n")
        np.savetxt(fh, arr, delimiter="\t", fmt="%.8f")
    return path


def write_trc(
    path: str | Path, t: np.ndarray, markers_m: dict[str, np.ndarray], units: str = "mm"
) -> Path:
    """OpenSim/Motion Analysis TRC; ``markers_m``: name -> (n, 3) positions in metres.
    DataRate is written from the time column, so header and Time agree."""
    path = Path(path)
    scale = {"mm": 1000.0, "m": 1.0}[units]
    names = list(markers_m)
    rate = 1.0 / float(np.median(np.diff(t))) if len(t) > 1 else 0.0
    n = len(t)
    data = [np.arange(1, n + 1), t] + [np.asarray(markers_m[m]) * scale for m in names]
    arr = np.column_stack(data)
    with open(path, "w", newline="\n") as fh:
        fh.write(f"PathFileType\t4\t(X/Y/Z)\t{path.name}\n")
        fh.write(
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\t"
            "OrigDataStartFrame\tOrigNumFrames\n"
        )
        fh.write(f"{rate:.6g}\t{rate:.6g}\t{n}\t{len(names)}\t{units}\t{rate:.6g}\t1\t{n}\n")
        fh.write("Frame#\tTime\t" + "\t\t\t".join(names) + "\t\t\n")
        fh.write(
            "\t\t" + "\t".join(f"{a}{i + 1}" for i in range(len(names)) for a in "XYZ") + "\n\n"
        )
        np.savetxt(fh, arr, delimiter="\t", fmt=["%d", "%.6f"] + ["%.6f"] * (arr.shape[1] - 2))
    return path


def markers_from_stream(
    stream: ParsedStream, names: list[str] | None = None
) -> dict[str, np.ndarray]:
    """Marker dict (name -> (n, 3) m) from a stream with ``<name>_x/y/z_m`` columns."""
    cols = stream.data.columns
    names = names or sorted({c[:-4] for c in cols if c.endswith("_x_m")})
    return {m: stream.data[[f"{m}_{a}_m" for a in "xyz"]].to_numpy() for m in names}


_DISPLAY = {  # SI suffix -> (display suffix, factor): the one conversion at the edge
    "_rad_s": ("_rpm", 1 / RPM),
    "_rad": ("_deg", 180 / np.pi),
    "_m_s": ("_km_h", 1 / KMH),
    "_hz": ("_bpm", 60.0),
}


def _display_name(c: str) -> tuple[str, float]:
    for si, (disp, k) in _DISPLAY.items():
        if not c.endswith(si) or (si == "_rad" and c.endswith("_rad_s")):
            continue
        if si == "_hz" and not c.startswith("heart_rate"):
            return c, 1.0
        return c[: -len(si)] + disp, k
    return c, 1.0


def display_units(df: pd.DataFrame) -> pd.DataFrame:
    """Copy of a result table for coaches: rad -> deg, rad/s -> rpm (cadence), m/s -> km/h,
    heart rate Hz -> bpm; column names say the new unit. Other columns are unchanged."""
    out = {}
    for c in df.columns:
        name, k = _display_name(c)
        out[name] = df[c] * k if k != 1.0 else df[c]
    return pd.DataFrame(out)
