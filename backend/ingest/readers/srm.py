"""SRM PowerControl .srm files, versions 5, 6 and 7 (per-interval summary data).

Layout (little-endian) as documented by GoldenCheetah's SrmRideFile reader: header
``SRMn`` + days since 1880, wheel circumference, recording interval recint1/recint2 s,
block and marker counts, 70-byte comment; markers (3-byte note in v5, 255 in v6/7);
blocks (start in 1/100 s since midnight, sample count); calibration (zero, slope,
data count); then samples: v5/v6 pack speed and power in 3 bytes + cadence + HR
(5 bytes), v7 stores power u16, cadence u8, HR u8, speed i32 (mm/s... /1000 m/s),
altitude i32 (m), temperature i16 (0.1 degC) (14 bytes).
Note: .srm stores recording-interval averages, never the 200 Hz ergometer torque.
"""

from __future__ import annotations

import datetime as dt
import struct

import numpy as np
import pandas as pd

from backend.ingest.errors import IngestError
from backend.ingest.parsed import TIME, ParsedRecording, check_time, make_stream
from backend.ingest.readers.table import decode_text
from backend.ingest.registry import Reader, register
from worker.sim.units import KMH, PER_MINUTE, RPM

_V7 = np.dtype(
    [("pwr", "<u2"), ("cad", "u1"), ("hr", "u1"), ("spd", "<i4"), ("alt", "<i4"), ("temp", "<i2")]
)
_V5 = np.dtype([("ps", "u1", (3,)), ("cad", "u1"), ("hr", "u1")])


def _sniff(head: bytes, filename: str) -> bool:
    return head[:3] == b"SRM"


def _read(data: bytes, file: str) -> ParsedRecording:
    version = data[3] - ord("0") if len(data) > 3 else -1
    if version not in (5, 6, 7):
        raise IngestError(
            file,
            f"unsupported SRM version '{data[:4].decode('latin-1')}'",
            expected="SRM5, SRM6 or SRM7",
        )
    pos = 4

    def take(fmt: str):
        nonlocal pos
        size = struct.calcsize(fmt)
        if pos + size > len(data):
            raise IngestError(
                file,
                f"SRM file is truncated at byte {pos}",
                expected="the complete file downloaded from PowerControl",
            )
        out = struct.unpack_from(fmt, data, pos)
        pos += size
        return out

    days, wheel, rec1, rec2, blockcnt, markcnt, _pad, clen = take("<HHBBHHBB")
    comment = decode_text(bytes(take("<70s")[0][: min(clen, 70)]))
    if rec2 == 0 or rec1 == 0:
        raise IngestError(file, "recording interval is zero", expected="recint1/recint2 > 0")
    recint = rec1 / rec2
    ncom = 3 if version < 6 else 255
    markers = []
    for _ in range(markcnt + 1):
        note, _active, start, end, *_avg = take(f"<{ncom}sBHHHHHHH")
        markers.append({"note": decode_text(note.split(b"\0")[0]), "start": start, "end": end})
    blocks = [take("<iH") for _ in range(blockcnt)]
    zero, slope, datacnt, _pad = take("<HHHB")
    n = max(sum(b[1] for b in blocks), datacnt)
    rec = _V5 if version < 7 else _V7
    need = n * rec.itemsize
    if len(data) - pos < need:
        raise IngestError(
            file,
            f"SRM file is truncated: {n} samples declared, "
            f"{(len(data) - pos) // rec.itemsize} present",
            expected="the complete file downloaded from PowerControl",
        )
    arr = np.frombuffer(data, rec, count=n, offset=pos)
    if version < 7:
        ps = arr["ps"].astype(np.int64)
        kph = (((ps[:, 1] & 0xF0) << 3) | (ps[:, 0] & 0x7F)) * 3.0 / 26.0
        watts = (ps[:, 1] & 0x0F) | (ps[:, 2] << 4)
        speed = kph * KMH
        alt = temp = None
    else:
        watts = arr["pwr"].astype(float)
        speed = np.maximum(arr["spd"].astype(float), 0) / 1000.0
        alt = arr["alt"].astype(float)
        temp = arr["temp"].astype(float) * 0.1
    # sample times: each block starts at its own clock time; within a block, recint steps
    if blocks:
        starts = np.array([b[0] for b in blocks], float) / 100.0
        counts = np.array([b[1] for b in blocks], int)
        if counts.sum() < n:
            counts[-1] += n - counts.sum()
        t = np.empty(n)
        i = 0
        prev_end = -np.inf
        for s, c in zip(starts - starts[0], counts, strict=True):
            s = max(s, prev_end)  # a block that starts early cannot overlap the previous one
            t[i : i + c] = s + recint * np.arange(c)
            prev_end = s + recint * c
            i += c
    else:
        t = recint * np.arange(n)
    check_time(file, t, "sample", max_gap_factor=None)
    cols = {
        TIME: t,
        "power_W": watts.astype(float),
        "cadence_rad_s": arr["cad"] * RPM,
        "heart_rate_hz": arr["hr"] * PER_MINUTE,
        "speed_m_s": speed,
    }
    if alt is not None:
        cols["altitude_m"] = alt
        cols["temperature_C"] = temp
    date = dt.date(1880, 1, 1) + dt.timedelta(days=days)
    start = (
        dt.datetime.combine(date, dt.time()) + dt.timedelta(seconds=blocks[0][0] / 100.0)
        if blocks
        else dt.datetime.combine(date, dt.time())
    )
    st = make_stream("record", pd.DataFrame(cols), 1.0 / recint, n_blocks=len(blocks))
    meta = {
        "version": version,
        "start_time": start.isoformat(),
        "wheel_circumference_m": wheel / 1000.0,
        "recording_interval_s": recint,
        "zero_offset": zero,
        "slope_Nm_per_Hz": 140.0 / 42781 * slope,
        "comment": comment,
        "athlete": markers[0]["note"],
        "intervals": markers[1:],
    }
    return ParsedRecording(file, "srm", "power_file", {"record": st}, metadata=meta)


register(Reader("srm", "power_file", ("srm",), _sniff, _read, "an SRM .srm file"))
