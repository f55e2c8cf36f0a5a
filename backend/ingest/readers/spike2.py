"""CED Spike2 .smr via neo (Spike2IO), e.g. the sit-stand ergometer (crank forces, EMG).

Known ergometer channel names are mapped to SI columns; the rest keep their name with
the unit suffix. neo cannot map the units "Deg", "RPM", "Watts", so units come from the
raw header and are converted here (degrees -> rad, rpm -> rad/s).
"""

from __future__ import annotations

import os
import re
import tempfile
import warnings

import numpy as np
import pandas as pd

from backend.ingest.errors import IngestError
from backend.ingest.parsed import TIME, ParsedRecording, check_time, make_stream
from backend.ingest.registry import Reader, register
from worker.sim.units import DEG, RPM

_UNIT = {
    "deg": ("rad", DEG),
    "rpm": ("rad_s", RPM),
    "watts": ("W", 1.0),
    "w": ("W", 1.0),
    "n": ("N", 1.0),
    "v": ("V", 1.0),
    "mv": ("V", 1e-3),
    "nm": ("Nm", 1.0),
}
_NAMES = {
    "angle": "crank_angle",
    "r.rad": "right_radial_force",
    "l.rad": "left_radial_force",
    "r.tan": "right_tangential_force",
    "l.tan": "left_tangential_force",
    "rpm": "cadence",
    "pwr": "power",
}


def _sniff(head: bytes, filename: str) -> bool:
    return head[2:12] == b"(C) CED 87" or head.startswith(b"CEDResourceFile")


def _read(data: bytes, file: str) -> ParsedRecording:
    if data.startswith(b"CEDResourceFile"):
        raise IngestError(
            file,
            "this is a Spike2 resource file (display settings), not data",
            expected="the .smr data file it belongs to",
        )
    import neo  # heavy import, only when needed

    fd, path = tempfile.mkstemp(suffix=".smr")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            raw = neo.rawio.Spike2RawIO(filename=path)
            raw.parse_header()
            chans = raw.header["signal_channels"]
            streams_h = raw.header["signal_streams"]
            streams = {}
            for si in range(len(streams_h)):
                n = raw.get_signal_size(0, 0, si)
                fs = float(chans[chans["stream_id"] == streams_h[si]["id"]]["sampling_rate"][0])
                t0 = float(raw.get_signal_t_start(0, 0, si))
                sig = raw.get_analogsignal_chunk(0, 0, 0, n, si)
                sel = chans[chans["stream_id"] == streams_h[si]["id"]]
                vals = raw.rescale_signal_raw_to_float(sig, dtype="float64", stream_index=si)
                t = t0 + np.arange(n) / fs
                check_time(file, t, "time")
                cols = {TIME: t}
                names, bases = [], []
                for k, ch in enumerate(sel):
                    nm = str(ch["name"])
                    unit = str(ch["units"]).strip().lower()
                    base = _NAMES.get(nm.lower(), re.sub(r"[^0-9A-Za-z]+", "_", nm))
                    suffix, scale = _UNIT.get(unit, (re.sub(r"\W+", "", unit) or "raw", 1.0))
                    cols[f"{base}_{suffix}"] = vals[:, k] * scale
                    names.append(nm)
                    bases.append(re.sub(r"^(left|right)_", "", base))
                key = "_".join(dict.fromkeys(bases))[:40] or f"stream{si}"
                if len(bases) > 2 and all(c.endswith("_V") for c in list(cols)[1:]):  # EMG bank
                    key = "emg"
                streams[key] = make_stream(key, pd.DataFrame(cols), fs, channels=names)
    except IngestError:
        raise
    except Exception as exc:
        raise IngestError(
            file,
            f"not a readable Spike2 .smr file: {exc}",
            expected="a Spike2 32-bit .smr data file",
        ) from exc
    finally:
        os.unlink(path)
    return ParsedRecording(file, "smr", "ergometer", streams)


register(Reader("spike2", "ergometer", ("smr", "s2r"), _sniff, _read, "a CED Spike2 .smr file"))
