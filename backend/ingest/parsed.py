"""Common parsed-recording structure returned by every reader.

Each ``ParsedStream`` keeps its samples on the device's own clock (``time_s``); sync produces
offsets per stream (``backend.ingest.clocks``) and never rewrites these frames.
Column names carry SI units (``crank_torque_Nm``, ``cadence_rad_s``, ``accel_x_m_s2``);
degrees and rpm exist only in files and are converted once by the readers.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pandas as pd

from backend.ingest.errors import IngestError

TIME = "time_s"


@dataclass
class ParsedStream:
    """One uniformly-clocked table of samples (or events) from one device.

    ``data`` always has a ``time_s`` column (device clock, seconds, strictly increasing).
    ``nominal_rate_hz`` is what the file/device claims (None for event streams or when
    unstated); ``measured_rate_hz`` is 1 / median(dt) of the time column.
    """

    name: str
    data: pd.DataFrame
    nominal_rate_hz: float | None
    measured_rate_hz: float | None
    kind: str = "samples"  # "samples" | "events"
    metadata: dict[str, Any] = field(default_factory=dict)

    @property
    def time(self) -> np.ndarray:
        return self.data[TIME].to_numpy()

    @property
    def channels(self) -> list[str]:
        return [c for c in self.data.columns if c != TIME]

    @property
    def duration_s(self) -> float:
        t = self.time
        return float(t[-1] - t[0]) if len(t) else 0.0


@dataclass
class ParsedRecording:
    """What a reader returns for one uploaded file."""

    source: str
    format: str
    device_kind: str
    streams: dict[str, ParsedStream]
    metadata: dict[str, Any] = field(default_factory=dict)
    sha256: str | None = None

    def stream(self, name: str) -> ParsedStream:
        try:
            return self.streams[name]
        except KeyError:
            raise KeyError(
                f"{self.source} has no stream {name!r}; has {sorted(self.streams)}"
            ) from None

    @property
    def n_samples(self) -> int:
        return sum(len(s.data) for s in self.streams.values())


def measured_rate(t: np.ndarray) -> float | None:
    """1 / median sample interval, or None with fewer than two samples."""
    if len(t) < 2:
        return None
    dt = float(np.median(np.diff(t)))
    return 1.0 / dt if dt > 0 else None


def check_time(
    file: str,
    t: np.ndarray,
    column: str,
    *,
    max_gap_factor: float | None = 5.0,
    row_offset: int = 1,
) -> None:
    """Raise IngestError unless ``t`` is finite and strictly increasing without big gaps.

    ``max_gap_factor``: an interval longer than this many median intervals is a gap
    (None disables the check: summary power files pause legitimately).
    ``row_offset``: added to the 0-based index to report the row a coach sees.
    """
    if len(t) == 0:
        raise IngestError(file, "no data rows", expected="at least 2 samples")
    _refuse_non_finite(file, t, column, row_offset, "time", "a finite time in seconds")
    if len(t) < 2:
        raise IngestError(file, "only one sample", expected="at least 2 samples")
    dt = np.diff(t)
    nonpos = dt <= 0
    if nonpos.any():
        i = int(np.argmax(nonpos)) + 1
        what = "duplicate time" if dt[i - 1] == 0 else "time goes backwards"
        raise IngestError(
            file,
            f"{what} ({t[i - 1]:.6g} s then {t[i]:.6g} s)",
            column=column,
            row=i + row_offset,
            expected="strictly increasing time",
        )
    if max_gap_factor is not None:
        med = float(np.median(dt))
        big = dt > max_gap_factor * med
        if big.any():
            i = int(np.argmax(big)) + 1
            raise IngestError(
                file,
                f"gap of {dt[i - 1]:.4g} s in the recording (sample interval {med:.4g} s)",
                column=column,
                row=i + row_offset,
                expected=f"no interval longer than {max_gap_factor:g} sample intervals",
            )


def check_finite(file: str, df: pd.DataFrame, columns: list[str], *, row_offset: int = 1) -> None:
    """Raise IngestError naming the first NaN/inf cell among ``columns``."""
    for c in columns:
        _refuse_non_finite(file, df[c].to_numpy(dtype=float), c, row_offset, "value", "a number")


def _refuse_non_finite(
    file: str, v: np.ndarray, column: str, row_offset: int, what: str, want: str
) -> None:
    bad = ~np.isfinite(v)
    if bad.any():
        raise IngestError(
            file,
            f"{what} is missing or not a number",
            column=column,
            row=int(np.argmax(bad)) + row_offset,
            expected=f"{want} on every row",
        )


def merge_duplicate_times(
    file: str, df: pd.DataFrame, column: str = TIME, label: str | None = None
) -> tuple[pd.DataFrame, int]:
    """Merge rows that repeat a timestamp (head units re-write a record at lap/resume).

    Later non-missing values win. Time that goes backwards is still an IngestError.
    """
    t = df[column].to_numpy(dtype=float)
    dt = np.diff(t)
    if (dt < 0).any():
        i = int(np.argmax(dt < 0)) + 1
        raise IngestError(
            file,
            f"time jumps backwards by {t[i - 1] - t[i]:.6g} s (device clock reset?)",
            column=label or column,
            row=i + 1,
            expected="non-decreasing time",
        )
    n_dup = int((dt == 0).sum())
    if n_dup:
        df = df.groupby(column, sort=True).last().reset_index()
    return df, n_dup


def make_stream(
    name: str,
    data: pd.DataFrame,
    nominal_rate_hz: float | None = None,
    kind: str = "samples",
    **metadata: Any,
) -> ParsedStream:
    """Build a ParsedStream and measure its rate from the time column."""
    idx = data.index
    if not (isinstance(idx, pd.RangeIndex) and idx.start == 0 and idx.step == 1):
        data = data.reset_index(drop=True)
    t = data[TIME].to_numpy(dtype=float)
    rate = measured_rate(t) if kind == "samples" else None
    return ParsedStream(name, data, nominal_rate_hz, rate, kind, dict(metadata))
