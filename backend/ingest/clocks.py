"""Clock alignment between device streams (Sec. 4.1 and 5.1.1).

A ``ClockMap`` maps a stream's device time onto the trial (reference) clock,
``t_trial = offset_s + (1 + drift) * t_device``; raw streams are never rewritten.
Methods: accelerometer-magnitude cross-correlation (the thesis put an accelerometer on
the crank for this), any-signal cross-correlation (e.g. cadence), mocap foot marker vs
ergometer crank angle, timing-gate release vs crank-motion onset. Every map carries a
quality figure; ``TrialClocks.override`` records a manual correction. A method whose data
cannot time a stream reliably raises ``NotSynchronisable`` (with the reason) instead of
returning an offset: no correlation above chance, a stationary accelerometer.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from backend.ingest.parsed import ParsedStream


@dataclass(frozen=True)
class ClockMap:
    """Device -> trial clock. ``quality`` is the correlation peak (or method-specific, 0..1).

    ``drift`` None: not estimated (the record is too short to show one, or the method gives
    an offset only; ``details["drift_reason"]`` says which); the map then applies none."""

    offset_s: float
    drift: float | None = 0.0
    quality: float | None = None
    method: str = "identity"
    manual: bool = False
    details: dict = field(default_factory=dict)

    @property
    def rate(self) -> float:
        """Trial seconds per device second (1 + drift; 1 when the drift is not estimated)."""
        return 1.0 + (self.drift or 0.0)

    def to_trial(self, t_device: np.ndarray | float) -> np.ndarray | float:
        return self.offset_s + self.rate * np.asarray(t_device)

    def to_device(self, t_trial: np.ndarray | float) -> np.ndarray | float:
        return (np.asarray(t_trial) - self.offset_s) / self.rate

    def then(self, outer: ClockMap) -> ClockMap:
        """Compose: this map into an intermediate clock, then ``outer`` into the trial clock.
        The drift is not estimated only when neither map estimated one."""
        drift = None if self.drift is None and outer.drift is None else outer.rate * self.rate - 1
        return ClockMap(
            outer.offset_s + outer.rate * self.offset_s,
            drift,
            min(q for q in (self.quality, outer.quality) if q is not None)
            if self.quality is not None or outer.quality is not None
            else None,
            f"{self.method}+{outer.method}",
        )


IDENTITY = ClockMap(0.0, 0.0, 1.0, "reference")


@dataclass
class TrialClocks:
    """Clock maps of all streams of a trial onto the reference stream's clock.

    ``unsynchronised``: recording -> why it has no clock map ("cannot synchronise: ...").
    """

    reference: str
    clocks: dict[str, ClockMap] = field(default_factory=dict)
    unsynchronised: dict[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.clocks.setdefault(self.reference, IDENTITY)

    def to_trial(self, key: str, t_device: np.ndarray | float) -> np.ndarray | float:
        return self.clocks[key].to_trial(t_device)

    def override(self, key: str, offset_s: float, drift: float = 0.0, note: str = "") -> None:
        """Manual correction by a scientist; the automatic estimate is kept in ``details``."""
        old = self.clocks.get(key)
        auto = asdict(old) if old is not None else None
        self.clocks[key] = ClockMap(
            offset_s, drift, None, "manual", True, {"automatic": auto, "note": note}
        )
        self.unsynchronised.pop(key, None)

    def to_dict(self) -> dict:
        return {
            "reference": self.reference,
            "clocks": {k: asdict(v) for k, v in self.clocks.items()},
            "unsynchronised": dict(self.unsynchronised),
        }

    @classmethod
    def from_dict(cls, d: dict) -> TrialClocks:
        return cls(
            d["reference"],
            {k: ClockMap(**v) for k, v in d["clocks"].items()},
            dict(d.get("unsynchronised", {})),
        )


def accel_magnitude(
    stream: ParsedStream, drop_saturated: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """|a| of a stream with accel_x/y/z_m_s2 columns (specific force, m/s^2).

    ``drop_saturated``: leave out samples with an axis pinned at a standard full-scale
    range (``readers.imu.axis_quality``): a clipped sample is not a measurement of |a|."""
    t, a = accel_axes(stream, drop_saturated)
    return t, np.sqrt((a * a).sum(axis=1))


def accel_axes(stream: ParsedStream, drop_saturated: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """(t, (n, 3) accel_x/y/z_m_s2) of a stream; ``drop_saturated``: without the samples
    that have an axis pinned at a standard full-scale range (not a measurement)."""
    cols = [f"accel_{a}_m_s2" for a in "xyz"]
    missing = [c for c in cols if c not in stream.data.columns]
    if missing:
        raise ValueError(f"stream '{stream.name}' has no accelerometer columns {missing}")
    a = stream.data[cols].to_numpy()
    t = stream.time
    if drop_saturated:
        from backend.ingest.readers.imu import axis_quality

        bad = np.zeros(len(t), dtype=bool)
        for j in range(3):
            fs = axis_quality(a[:, j], "accel")["full_scale"]
            if fs is not None:
                bad |= np.abs(a[:, j]) >= fs * (1 - 1e-3)
        if bad.any() and (~bad).sum() >= 2:
            t, a = t[~bad], a[~bad]
    return t, a


# sync_by_signal refuses a peak correlation below MIN_QUALITY, or one whose Fisher z x
# sqrt(effective samples - 3) is below MIN_SIGNIFICANCE (3 standard deviations of a chance
# correlation at one lag; no correction for the number of lags searched). Measured on
# synthetic sweeps (10 seeds x 5-30 s per scenario): pairs that share motion peak at
# r >= 0.31 (the track frame IMU, the weakest; crank sensors and cadence >= 0.95) and
# z >= 3.6; a stationary ergometer frame IMU, which shares none, peaks at r <= 0.22 (but
# z up to 3.7): the quality floor is what refuses it, the significance floor guards
# short records and records that share only a rhythm. The real rock-no-rock sprint
# (crank vs frame IMU) peaks at r = 0.50, z = 40; its static capture at r = 0.06.
MIN_QUALITY = 0.3
MIN_SIGNIFICANCE = 3.0
MIN_MOCAP_QUALITY = 0.9  # mean resultant length of marker angle - crank angle
# With the marker-crank angle known (a pedal spindle), the offset is pinned within a
# revolution, but which revolution only by the slow changes of cadence: the best whole-
# revolution shift must fit at least this much worse (mean squared angle residual, 1 - q).
# On the sit-stand trial (70 rpm held within ~2 rpm over 10 s of mocap) it fits 2.1x worse.
MIN_REVOLUTION_CONTRAST = 1.5
CRANK_RADIUS_RANGE_M = (0.12, 0.22)  # pedal marker path radius accepted by pedal_marker
STATIONARY_RMS_M_S2 = 0.1  # |a| varying less than this (above the high-pass): no motion


# Clock drift is fitted to offsets measured in windows along a record (`drift_from_windows`):
# at least DRIFT_MIN_WINDOWS of them, and only kept when their line pins the drift to within
# MAX_DRIFT_SE (crystal clocks drift by 10-100 ppm; 40 ppm is 0.4 ms over a 10-s sprint, far
# below a sample, so a sprint shows none: its drift is reported as not estimated, never 0).
DRIFT_MIN_WINDOWS = 3
MAX_DRIFT_SE = 10e-6


@dataclass(frozen=True)
class DriftFit:
    """A line through windowed offsets, ``offset = intercept_s + drift * t_device``; drift
    None when not estimated (``details["drift_reason"]`` says why)."""

    drift: float | None
    intercept_s: float | None
    details: dict


def drift_from_windows(
    centres_s: np.ndarray, offsets_s: np.ndarray, *, window_s: float, span_s: float
) -> DriftFit:
    """Clock drift = slope of the offsets found in windows of the record against the
    windows' centres (device clock), least squares, with its standard error.

    Not estimated (drift None, with the reason) when fewer than DRIFT_MIN_WINDOWS windows
    fit in the record, or when the standard error exceeds MAX_DRIFT_SE."""
    c, o = np.asarray(centres_s, float), np.asarray(offsets_s, float)
    need = f"at least {DRIFT_MIN_WINDOWS} windows of {window_s:g} s"
    if len(c) < DRIFT_MIN_WINDOWS:
        reason = (
            f"not estimated: the record spans {span_s:.1f} s, and a drift is fitted to the "
            f"offsets of {need} ({DRIFT_MIN_WINDOWS * window_s:g} s of record); over "
            f"{span_s:.1f} s a 40 ppm drift moves the clocks by {40e-3 * span_s:.2f} ms"
        )
        return DriftFit(None, None, {"drift_reason": reason})
    A = np.column_stack([np.ones_like(c), c])
    coef, *_ = np.linalg.lstsq(A, o, rcond=None)
    resid = o - A @ coef
    s2 = float(resid @ resid) / max(len(c) - 2, 1)
    se = math.sqrt(s2 / max(float(((c - c.mean()) ** 2).sum()), 1e-12))
    details = {
        "window_offsets_s": o.tolist(),
        "window_centres_s": c.tolist(),
        "drift_se": se,
        "drift_significant": bool(abs(coef[1]) > 3 * se),
    }
    if se > MAX_DRIFT_SE:
        details["drift_reason"] = (
            f"not estimated: the offsets of {len(c)} windows over {span_s:.1f} s pin the drift "
            f"only to +/-{se * 1e6:.0f} ppm (at most {MAX_DRIFT_SE * 1e6:g} ppm needed)"
        )
        return DriftFit(None, None, details)
    return DriftFit(float(coef[1]), float(coef[0]), details)


class NotSynchronisable(ValueError):
    """The records hold no reliable common timing: refused rather than a wrong offset.

    The message says why ("the best correlation is only r = 0.12 ...")."""


def _nfft(n: int) -> int:
    return 1 << (n - 1).bit_length()


def correlate_full(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """sum_n a[n + k] * conj(b[n]) for k = -(len(b) - 1) .. len(a) - 1, by FFT.

    (numpy only: importing scipy.signal costs more than the whole correlation.)
    """
    n = _nfft(len(a) + len(b) - 1)
    if np.iscomplexobj(a) or np.iscomplexobj(b):
        c = np.fft.ifft(np.fft.fft(a, n) * np.conj(np.fft.fft(b, n)))
    else:
        c = np.fft.irfft(np.fft.rfft(a, n) * np.conj(np.fft.rfft(b, n)), n)
    return np.concatenate([c[n - (len(b) - 1) :], c[: len(a)]])


def highpass(x: np.ndarray, fs: float, cutoff_hz: float, order: int = 2) -> np.ndarray:
    """Zero-phase high-pass with the magnitude response of a forward-backward Butterworth
    filter, applied in the frequency domain.

    The record is extended at both ends by its edge level (mean of the first / last
    ~0.1 filter time constant) before filtering, so the filter sees no step at the edges:
    zero padding after removing the mean would put a step of (edge value - mean) at each
    end, and its filtered transient is an artefact at the record's start and end times
    that cross-correlates with the other record's edge artefact (an ergometer cadence
    that starts mid-ramp at the first crank event has a step of about the mean cadence).
    """
    pad = int(8 * fs / cutoff_hz)  # several time constants against wrap-around
    k = max(1, min(len(x), int(0.1 * fs / cutoff_hz)))
    xp = np.concatenate([np.full(pad, x[:k].mean()), x, np.full(pad, x[-k:].mean())])
    n = _nfft(len(xp))
    f = np.fft.rfftfreq(n, 1 / fs)
    h = 1.0 / (1.0 + (cutoff_hz / np.maximum(f, 1e-12)) ** (2 * order))
    y = np.fft.irfft(np.fft.rfft(xp - xp.mean(), n) * h, n)
    return y[pad : pad + len(x)]


def _grid(
    t: np.ndarray, x: np.ndarray, fs: float, highpass_hz: float | None
) -> tuple[float, np.ndarray]:
    t0 = t[0]
    n = int(math.floor((t[-1] - t0) * fs)) + 1
    g = np.interp(t0 + np.arange(n) / fs, t, x)
    if highpass_hz:
        g = highpass(g, fs, highpass_hz)
    g = g - g.mean()
    return t0, g


def _peak(c: np.ndarray, i: int) -> float:
    """Parabolic sub-sample refinement of a correlation peak at index i."""
    if 0 < i < len(c) - 1:
        y0, y1, y2 = c[i - 1], c[i], c[i + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            return i + 0.5 * (y0 - y2) / den
    return float(i)


def _xcorr(ref: np.ndarray, oth: np.ndarray, fs: float, lag0: float, max_lag: float):
    """Best lag L (s) with ref(t) ~ oth(t - L) searched in lag0 +/- max_lag; (L, peak r,
    overlap in samples).

    The peak is the lag with the most significant correlation, Fisher z = atanh(r) x
    sqrt(overlap), not the largest r: chance correlations grow as the overlap shrinks
    (std ~ 1/sqrt(overlap)), so the largest r of two unrelated records sits at one of the
    smallest overlaps allowed."""
    full = correlate_full(ref, oth)
    lags = np.arange(-(len(oth) - 1), len(ref))
    # normalise by overlap energy so the peak is a correlation coefficient
    e_ref = np.concatenate([[0], np.cumsum(ref**2)])
    e_oth = np.concatenate([[0], np.cumsum(oth**2)])
    lo = np.clip(lags, 0, None)
    hi = np.clip(lags + len(oth), None, len(ref))
    ov = hi - lo
    er = e_ref[hi] - e_ref[lo]
    o_lo = lo - lags
    eo = e_oth[o_lo + ov] - e_oth[o_lo]
    with np.errstate(invalid="ignore", divide="ignore"):
        r = full / np.sqrt(er * eo)
    min_overlap = max(int(2 * fs), min(len(ref), len(oth)) // 4)
    ok = (ov >= min_overlap) & (np.abs(lags / fs - lag0) <= max_lag) & np.isfinite(r)
    if not ok.any():
        raise ValueError("signals do not overlap enough for cross-correlation")
    z = np.where(ok, np.arctanh(np.clip(r, -0.999999, 0.999999)) * np.sqrt(ov), -np.inf)
    i = int(np.argmax(z))
    sub = _peak(np.where(np.isfinite(z), z, z[i] - 1), i)
    return (lags[0] + sub) / fs, float(r[i]), int(ov[i])


def effective_samples(a: np.ndarray, b: np.ndarray) -> float:
    """Number of independent sample pairs in the correlation of two aligned records
    (Bartlett): n / sum_k rho_a(k) rho_b(k). Chance correlations of independent records
    have a standard deviation of about 1/sqrt(this); records that share a rhythm (two
    signals of the same cadence) have few independent samples however long they are."""
    n = min(len(a), len(b))
    a, b = a[:n] - a[:n].mean(), b[:n] - b[:n].mean()
    m = _nfft(2 * n)  # zero-padded: linear (not circular) autocorrelations
    pp = (np.abs(np.fft.rfft(a, m)) * np.abs(np.fft.rfft(b, m))) ** 2
    # sum_k R_a(k) R_b(k) over all lags = (1/m) sum over the full spectrum of Pa Pb (Parseval)
    num = (2 * pp.sum() - pp[0] - pp[-1]) / m
    den = float(a @ a) * float(b @ b)  # R_a(0) R_b(0)
    return n * den / num if num > 0 else float(n)


def _local_lag(
    ref: np.ndarray, oth: np.ndarray, k_centre: int, half: int, i0: int = 0, i1: int | None = None
) -> tuple[float, float]:
    """Lag k (samples, sub-sample by parabola) maximising the normalised correlation of
    ref[n + k] with oth[n] for n in [i0, i1), searching k_centre +/- half."""
    i1 = len(oth) if i1 is None else i1
    ks = np.arange(k_centre - half, k_centre + half + 1)
    r = np.full(len(ks), -np.inf)
    for j, k in enumerate(ks):
        lo, hi = max(i0, -k), min(i1, len(ref) - k)
        if hi - lo < 10:
            continue
        a, b = ref[lo + k : hi + k], oth[lo:hi]
        den = math.sqrt(float(a @ a) * float(b @ b))
        if den > 0:
            r[j] = float(a @ b) / den
    j = int(np.argmax(r))
    if not np.isfinite(r[j]):
        raise ValueError("signals do not overlap")
    return float(ks[0] + _peak(np.where(np.isfinite(r), r, r[j] - 1), j)), float(r[j])


def sync_by_signal(
    ref_t: np.ndarray,
    ref_x: np.ndarray,
    t: np.ndarray,
    x: np.ndarray,
    *,
    highpass_hz: float | None = 3.0,
    max_lag_s: float = 30.0,
    fs: float | None = None,
    fit_drift: bool = True,
    window_s: float = 20.0,
    method: str = "xcorr",
    min_quality: float = MIN_QUALITY,
    min_significance: float = MIN_SIGNIFICANCE,
) -> ClockMap:
    """Cross-correlate two signals of the same physical quantity on different clocks.

    Returns the map of the second clock onto the first. Coarse lag by FFT correlation on a
    decimated grid, then the normalised correlation at full grid rate around it (parabolic
    sub-sample peak). Drift: the lag is re-estimated in windows and regressed on device
    time; it is kept when the drift over the recording exceeds half a sample of the
    slower stream and > 3 standard errors.

    Raises ``NotSynchronisable`` rather than return an offset the records cannot support:
    when the peak correlation is below ``min_quality``, or when it is not significant,
    i.e. its Fisher z times sqrt(effective samples - 3) (``effective_samples``: Bartlett's
    count for records with their own autocorrelation) is below ``min_significance``.
    Both figures are in ``details`` of the returned map.
    """
    rate = lambda tt: 1 / np.median(np.diff(tt))  # noqa: E731
    r_ref, r_oth = rate(ref_t), rate(t)
    fs = fs or min(1000.0, 5 * min(r_ref, r_oth))
    g0_ref, g_ref = _grid(ref_t, ref_x, fs, highpass_hz)
    g0_oth, g_oth = _grid(t, x, fs, highpass_hz)
    # ref(g0_ref + n/fs) ~ oth(g0_oth + (n - k)/fs): offset = g0_ref - g0_oth + k/fs
    base = g0_ref - g0_oth
    dec = max(1, int(fs // min(200.0, 2 * min(r_ref, r_oth))))
    a, b = g_ref[::dec], g_oth[::dec]
    lag_c, _, _ = _xcorr(a, b, fs / dec, -base, max_lag_s)
    k_fine, q = _local_lag(g_ref, g_oth, int(round(lag_c * fs)), 2 * dec + 2)
    # _local_lag correlates ref[n + k] with oth[n]: oth sample n at ref sample n + k
    offset = base + k_fine / fs
    k_c = int(round(lag_c * fs / dec))  # overlap of the two records at this lag (coarse grid)
    lo, hi = max(0, k_c), min(len(a), len(b) + k_c)
    n_eff = effective_samples(a[lo:hi], b[lo - k_c : hi - k_c])
    z = math.atanh(min(max(q, -0.999999), 0.999999)) * math.sqrt(max(n_eff - 3.0, 1.0))
    details: dict = {"grid_hz": fs, "effective_samples": n_eff, "significance": z}
    if q < min_quality:
        raise NotSynchronisable(
            f"the best correlation is only r = {q:.2f} (at least {min_quality:g} needed): "
            "the two records share too little common signal to time one on the other"
        )
    if z < min_significance:
        raise NotSynchronisable(
            f"the correlation peak (r = {q:.2f}) is not significant: z = {z:.1f} < "
            f"{min_significance:g} with {n_eff:.0f} independent samples (the records are "
            "too short, or share only a rhythm that repeats every crank revolution)"
        )
    dur = float(t[-1] - t[0])
    if not fit_drift:
        details["drift_reason"] = "not estimated: drift fitting was switched off"
        return ClockMap(float(offset), None, q, method, False, details)
    centres, offs, quals = [], [], []
    nw = int(window_s * fs)
    half = int(0.05 * fs) + 2
    for w in range(int(dur // window_s)):
        i0, i1 = w * nw, min((w + 1) * nw, len(g_oth))
        try:
            kw, qq = _local_lag(g_ref, g_oth, int(round(k_fine)), half, i0, i1)
        except ValueError:
            continue
        if i1 - i0 < nw // 2:
            continue
        centres.append(g0_oth + 0.5 * (i0 + i1) / fs)
        offs.append(base + kw / fs)
        quals.append(qq)
    fit = drift_from_windows(centres, offs, window_s=window_s, span_s=dur)
    details.update(fit.details)
    if quals:
        details["window_quality"] = quals
    if fit.drift is None:
        return ClockMap(float(offset), None, q, method, False, details)
    # t_ref = o0 + slope*t ; written as offset + (1 + drift) * t
    return ClockMap(fit.intercept_s, fit.drift, q, method, False, details)


def sync_by_accel(ref: ParsedStream, other: ParsedStream, **kw) -> ClockMap:
    """Offset (and drift) of ``other`` onto ``ref`` from accelerometer magnitudes.

    ``NotSynchronisable`` when the magnitudes do not correlate reliably; its message says
    when ``other`` is stationary (a frame IMU on an ergometer: |a| is gravity + noise,
    nothing to time it by)."""
    rt, ra = accel_magnitude(ref, drop_saturated=True)
    ot, oa = accel_magnitude(other, drop_saturated=True)
    try:
        return sync_by_signal(rt, ra, ot, oa, method="accel_xcorr", **kw)
    except NotSynchronisable as exc:
        hp = kw.get("highpass_hz", 3.0)
        for which, t, a in (("this", ot, oa), ("the reference", rt, ra)):
            rms = _motion_rms(t, a, hp)
            if rms < STATIONARY_RMS_M_S2:
                raise NotSynchronisable(
                    f"{exc}; {which} accelerometer is stationary (|a| varies by only "
                    f"{rms:.3f} m/s^2 "
                    f"RMS{f' above {hp:g} Hz' if hp else ''}): an accelerometer that does not "
                    "move (a frame IMU on an ergometer) has no motion to time it by"
                ) from None
        raise


def _motion_rms(t: np.ndarray, x: np.ndarray, highpass_hz: float | None) -> float:
    fs = float(1 / np.median(np.diff(t)))
    g = np.interp(t[0] + np.arange(int((t[-1] - t[0]) * fs) + 1) / fs, t, x)
    if highpass_hz and highpass_hz < fs / 2:
        g = highpass(g, fs, highpass_hz)
    return float(np.std(g))


def cadence_from_events(t: np.ndarray, angle: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Crank angular velocity at the midpoints of successive angle events (rad/s)."""
    return 0.5 * (t[1:] + t[:-1]), np.diff(angle) / np.diff(t)


def motion_onset(
    t: np.ndarray, omega: np.ndarray, *, threshold: float = 1.0, fit_up_to: float = 3.0
) -> float:
    """Time the crank starts turning: quadratic fit of |omega| rising through
    [threshold/2, fit_up_to] rad/s, extrapolated back to zero.

    The bias is the median angular velocity before the first threshold crossing.
    """
    w = np.abs(omega)
    above = np.flatnonzero(w > threshold)
    if len(above) == 0:
        raise ValueError("the crank never turns (angular velocity stays below threshold)")
    i = above[0]
    bias = float(np.median(omega[: max(i - 5, 1)])) if i > 5 else 0.0
    w = np.abs(omega - bias)
    j = i
    while j < len(w) - 1 and w[j] < fit_up_to:
        j += 1
    k = i
    while k > 0 and w[k - 1] > threshold / 2:
        k -= 1
    tt, ww = t[k : j + 1], w[k : j + 1]
    if len(tt) < 4:
        return float(
            t[i]
            - w[i]
            / max(
                (w[min(i + 1, len(w) - 1)] - w[i]) / max(t[min(i + 1, len(t) - 1)] - t[i], 1e-9),
                1e-9,
            )
        )
    c = np.polyfit(tt - tt[0], ww, 2)
    roots = np.roots(c)
    real = roots[np.isreal(roots)].real
    cand = real[real <= 0.05 * (tt[-1] - tt[0])]
    if len(cand) == 0:
        return float(tt[0] - ww[0] / max(c[1], 1e-9))
    return float(tt[0] + cand.max())


def sync_gates_to_onset(
    gate_release_device_s: float, t_trial: np.ndarray, omega: np.ndarray
) -> ClockMap:
    """Timing-system clock onto the trial clock: gate release = crank-motion onset
    (the thesis did this by eye, Sec. 5.1.1). ``t_trial``/``omega``: a crank angular
    velocity already on the trial clock (crank IMU gyro or ergometer cadence)."""
    onset = motion_onset(t_trial, omega)
    why = "not estimated: the timing system is timed by one instant, the gate release"
    return ClockMap(
        onset - gate_release_device_s,
        None,
        None,
        "gate_onset",
        details={"onset_trial_s": onset, "drift_reason": why},
    )


def fit_circle(xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares (Kasa) circle through 2-D points: centre, radius."""
    x, y = xy[:, 0], xy[:, 1]
    A = np.column_stack([x, y, np.ones_like(x)])
    b = x**2 + y**2
    (cx2, cy2, c), *_ = np.linalg.lstsq(A, b, rcond=None)
    cx, cy = cx2 / 2, cy2 / 2
    return np.array([cx, cy]), float(math.sqrt(c + cx**2 + cy**2))


def sagittal_projection(xyz: np.ndarray) -> np.ndarray:
    """Project 3-D marker positions onto the plane of their motion (first two principal
    axes), for a pedal marker whose lab axes are unknown."""
    c = xyz - xyz.mean(axis=0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    return c @ vt[:2].T


def pedal_marker(
    markers: dict[str, np.ndarray], radius_m: tuple[float, float] = CRANK_RADIUS_RANGE_M
) -> str | None:
    """The marker that circles the bottom bracket on the pedal (toe marker on the spindle):
    of the markers whose path, projected on its plane of motion, fits a circle of a crank's
    radius, the one that fits best (RMS residual below 5 % of the radius). ``markers``:
    name -> (n, 3) lab positions, m. None when no marker moves on a crank circle."""
    best, best_fit = None, 0.05
    for name, xyz in markers.items():
        p = xyz[np.isfinite(xyz).all(axis=1)]
        if len(p) < 10:
            continue
        xy = sagittal_projection(p)
        centre, radius = fit_circle(xy)
        if not radius_m[0] <= radius <= radius_m[1]:
            continue
        fit = float(np.sqrt(np.mean((np.linalg.norm(xy - centre, axis=1) - radius) ** 2)))
        # a short arc also fits a circle: ask for at least one revolution about the centre
        ang = np.unwrap(np.arctan2(xy[:, 1] - centre[1], xy[:, 0] - centre[0]))
        if abs(ang[-1] - ang[0]) < 2 * math.pi:
            continue
        if fit / radius < best_fit:
            best, best_fit = name, fit / radius
    return best


@dataclass(frozen=True)
class PedalSpindle:
    """The pedal spindle's sagittal path found from two foot markers (`pedal_spindle`)."""

    xy: np.ndarray  # (n, 2) path, m, in the plane the markers were given in (NaN: no markers)
    centre: np.ndarray  # the bottom bracket, m
    radius_m: float  # crank length as the markers see it
    rms_m: float  # RMS distance of the path from its circle
    in_foot_m: tuple[float, float]  # spindle from the heel: along heel->toe, and normal to it


def pedal_spindle(heel_xy: np.ndarray, toe_xy: np.ndarray) -> PedalSpindle:
    """The pedal spindle from the heel and toe markers' sagittal (forward, up) paths.

    A shoe clipped to its pedal turns about the spindle, and the spindle about the bottom
    bracket: the one point fixed in the foot that moves on a circle is the spindle. It is
    found as the point (a along heel->toe, b normal to it, from the heel) whose path fits a
    circle best (least squares on the distances, 5 unknowns: a, b, centre, radius), started
    from the best of a 1-cm grid of points over the foot. Its angle about the centre is the
    crank angle of that side (0 = up, forward positive) with no marker-dependent offset; a
    single foot marker's angle differs from it by a few degrees that vary with the ankle
    (on the sit-stand trial the toe, heel and 5th-metatarsal markers time the mocap up to
    30 ms apart). Frames missing a marker are left out of the fit and NaN in the path.
    """
    from scipy.optimize import least_squares  # a heavy import, only here

    heel, toe = np.asarray(heel_xy, float), np.asarray(toe_xy, float)
    ok = np.isfinite(heel).all(axis=1) & np.isfinite(toe).all(axis=1)
    if ok.sum() < 10:
        raise NotSynchronisable("fewer than 10 frames have both foot markers")
    with np.errstate(invalid="ignore"):
        u = (toe - heel) / np.linalg.norm(toe - heel, axis=1, keepdims=True)
    n = np.column_stack([-u[:, 1], u[:, 0]])  # u turned +90 deg: up for a level foot

    def path(a: float, b: float) -> np.ndarray:
        return heel + a * u + b * n

    def misfit(ab: tuple[float, float]) -> float:
        xy = path(*ab)[ok]
        c, r = fit_circle(xy)
        return float(np.mean((np.linalg.norm(xy - c, axis=1) - r) ** 2))

    length = float(np.median(np.linalg.norm(toe - heel, axis=1)[ok]))
    grid = [
        (float(a), float(b))
        for a in np.arange(0.0, length + 1e-9, 0.01)
        for b in np.arange(-0.5 * length, 0.5 * length + 1e-9, 0.01)
    ]
    a0, b0 = min(grid, key=misfit)
    c0, r0 = fit_circle(path(a0, b0)[ok])

    def resid(x: np.ndarray) -> np.ndarray:
        return np.linalg.norm(path(x[0], x[1])[ok] - x[2:4], axis=1) - x[4]

    fit = least_squares(resid, np.array([a0, b0, *c0, r0]))
    a, b, cx, cy, r = (float(v) for v in fit.x)
    return PedalSpindle(
        path(a, b), np.array([cx, cy]), abs(r), float(np.sqrt(np.mean(fit.fun**2))), (a, b)
    )


def sync_mocap_to_crank(
    marker_t: np.ndarray,
    foot_xy: np.ndarray,
    crank_t: np.ndarray,
    crank_angle: np.ndarray,
    *,
    max_lag_s: float = 30.0,
    step_s: float | None = None,
    window_s: float = 20.0,
    angle_offset_rad: float | None = None,
    min_quality: float = MIN_MOCAP_QUALITY,
    monotonic: bool = True,
) -> ClockMap:
    """Mocap clock onto the ergometer clock by matching the foot (pedal) marker's angle
    about the bottom bracket with the ergometer crank angle (Sec. 4.1).

    ``foot_xy``: sagittal (forward, up) positions of the toe marker, which sits about on
    the pedal spindle, or (n, 3) lab positions (projected onto their plane of motion, and
    both senses of rotation tried). ``crank_angle`` may be total or wrapped (0..2*pi, as
    a Spike2 angle channel); it is unwrapped. Both the time offset and the constant angle
    between marker and crank are estimated; quality = mean resultant length of the angle
    residual (1 = perfect). At a steady cadence a free marker-crank angle trades off against
    the time offset (only cadence changes pin it down); pass ``angle_offset_rad`` (marker
    angle minus crank angle) when the marker placement is known (a pedal spindle:
    `pedal_spindle`), or include the start. With it the quality is the mean cosine of the
    residual, and the offset is known within a revolution; the revolution is the one whose
    slow cadence changes match best, refused when the next best whole-revolution shift fits
    less than MIN_REVOLUTION_CONTRAST times worse. ``monotonic``: the crank angle is events
    of a crank that only turns forward (running maximum against jitter); False for a
    continuous angle that may turn back (rocking after a trial). ``details`` also give the
    RMS angle residual and the runner-up revolution.
    ``NotSynchronisable`` when the best quality is below ``min_quality``.
    """
    ok = np.isfinite(foot_xy).all(axis=1)
    mt, xy = marker_t[ok], foot_xy[ok]
    unknown_axes = xy.shape[1] == 3
    if unknown_axes:
        xy = sagittal_projection(xy)
    centre, radius = fit_circle(xy)
    phi = np.arctan2(xy[:, 0] - centre[0], xy[:, 1] - centre[1])
    th_crank = np.unwrap(crank_angle)
    if monotonic:
        th_crank = np.maximum.accumulate(th_crank)
    kw = {
        "max_lag_s": max_lag_s,
        "step_s": step_s,
        "window_s": window_s,
        "centre": centre,
        "radius": radius,
        "fixed": angle_offset_rad,
    }
    best = _mocap_lag(mt, phi, crank_t, th_crank, **kw)
    if unknown_axes:
        mirrored = _mocap_lag(mt, -phi, crank_t, th_crank, **kw)
        if (mirrored.quality or 0) > (best.quality or 0):
            best = mirrored
    if (best.quality or 0) < min_quality:
        raise NotSynchronisable(
            f"the foot marker's angle follows the crank angle only loosely (mean resultant "
            f"length {best.quality:.2f} < {min_quality:g}): not a pedal marker, or the "
            "records do not overlap"
        )
    contrast = best.details.get("revolution_contrast")
    if angle_offset_rad is not None and contrast is not None and contrast < MIN_REVOLUTION_CONTRAST:
        shift = best.details["runner_up_offset_s"] - best.offset_s
        raise NotSynchronisable(
            f"the crank angle pins the offset within a revolution, but not which revolution: "
            f"shifted by {shift:+.3f} s it fits only {contrast:.2f}x worse (at least "
            f"{MIN_REVOLUTION_CONTRAST:g}x needed): the cadence is too steady over the record"
        )
    return best


def _mocap_lag(
    mt, phi, crank_t, th_crank, *, max_lag_s, step_s, window_s, centre, radius, fixed=None
) -> ClockMap:
    z = np.exp(1j * phi)
    rot = None if fixed is None else np.exp(-1j * fixed)

    def val(m):
        """Score of mean phasor(s): free marker-crank angle -> |m|; fixed -> Re(m e^-i phi0)."""
        return np.abs(m) if rot is None else np.real(m * rot)

    def score(tau: float, sel: slice = slice(None)) -> tuple[float, complex]:
        th = np.interp(mt[sel] + tau, crank_t, th_crank)
        m = np.mean(z[sel] * np.exp(-1j * th))
        return float(val(m)), m

    def best(a: float, b: float, sel: slice = slice(None)) -> float:
        gr = (math.sqrt(5) - 1) / 2
        for _ in range(25):  # golden-section search on the full-resolution score
            c1, c2 = b - gr * (b - a), a + gr * (b - a)
            if score(c1, sel)[0] > score(c2, sel)[0]:
                b = c2
            else:
                a = c1
        return 0.5 * (a + b)

    def local_peak(tau0: float, sel: slice, half: float = 0.02, n: int = 9) -> float:
        """Parabolic peak of the score sampled at n offsets around tau0 (one window)."""
        taus_w = tau0 + np.linspace(-half, half, n)
        th = np.interp(mt[sel][None, :] + taus_w[:, None], crank_t, th_crank)
        sc_w = val(np.mean(z[sel][None, :] * np.exp(-1j * th), axis=1))
        j = int(np.argmax(sc_w))
        return float(tau0 - half + _peak(sc_w, j) * (2 * half / (n - 1)))

    # coarse: every lag at once by FFT cross-correlation of unit phasors on a common grid
    fs = 1.0 / (step_s or 0.5 * float(np.median(np.diff(mt))))
    gm = mt[0] + np.arange(int((mt[-1] - mt[0]) * fs) + 1) / fs
    zm = np.exp(1j * np.interp(gm, mt, np.unwrap(phi)))
    ge = (
        crank_t[0]
        - max_lag_s
        + np.arange(int((crank_t[-1] - crank_t[0] + 2 * max_lag_s) * fs) + 1) / fs
    )
    inside = (ge >= crank_t[0]) & (ge <= crank_t[-1])
    ze = np.where(inside, np.exp(1j * np.interp(ge, crank_t, th_crank)), 0)
    nv = len(ze) - len(zm) + 1  # 'valid' lags k = 0..nv-1: sum ze[n+k] conj(zm[n])
    c = correlate_full(ze, zm)[len(zm) - 1 : len(zm) - 1 + nv]
    cnt = correlate_full(inside.astype(float), np.ones(len(zm)))[len(zm) - 1 : len(zm) - 1 + nv]
    taus = ge[0] - gm[0] + np.arange(len(c)) / fs
    valid = (cnt > 0.5 * len(zm)) & (np.abs(taus) <= max_lag_s)
    if not valid.any():
        raise ValueError("mocap and crank-angle recordings do not overlap")
    sc = np.where(valid, val(c) / np.maximum(cnt, 1), -np.inf)
    i = int(np.argmax(sc))
    tau = best(taus[i] - 2 / fs, taus[i] + 2 / fs)
    q, m = score(tau)
    details = {}
    ends = np.interp([mt[0] + tau, mt[-1] + tau], crank_t, th_crank)
    cadence = float(ends[1] - ends[0]) / float(mt[-1] - mt[0])  # over the matched record
    j = _runner_up(taus, sc, tau, cadence)
    if j is not None:  # the next-best revolution, refined as the best was
        tau2 = best(taus[j] - 2 / fs, taus[j] + 2 / fs)
        q2 = score(tau2)[0]
        details = {
            "runner_up_offset_s": float(tau2),
            "runner_up_quality": float(q2),
            "revolution_contrast": float((1.0 - q2) / max(1.0 - q, 1e-12)),
        }
    phase = np.exp(-1j * np.angle(m)) if rot is None else rot
    resid = np.angle(z * np.exp(-1j * np.interp(mt + tau, crank_t, th_crank)) * phase)
    details["residual_rms_rad"] = float(np.sqrt(np.mean(resid**2)))
    dur = float(mt[-1] - mt[0])
    # drift: re-fit the offset per window, regress on mocap time
    edges = np.searchsorted(mt, mt[0] + window_s * np.arange(int(dur // window_s) + 1))
    spans = list(zip(edges[:-1], edges[1:], strict=True))
    fit = drift_from_windows(
        [0.5 * (mt[i0] + mt[i1 - 1]) for i0, i1 in spans],
        [local_peak(tau, slice(i0, i1)) for i0, i1 in spans],
        window_s=window_s,
        span_s=dur,
    )
    details.update(fit.details)
    drift = fit.drift
    if drift is not None:
        tau = fit.intercept_s
    return ClockMap(
        float(tau),
        drift,
        float(q),
        "crank_angle_vs_foot_marker",
        details={
            "marker_angle_offset_rad": float(np.angle(m)),
            "bb_centre_m": centre.tolist(),
            "crank_radius_m": radius,
            **details,
        },
    )


def _runner_up(taus: np.ndarray, sc: np.ndarray, tau: float, cadence_rad_s: float) -> int | None:
    """Index of the best coarse offset at least half a revolution from ``tau``: the next-best
    whole-revolution shift (at a steady cadence the score repeats every revolution)."""
    if not cadence_rad_s > 0:
        return None
    far = np.isfinite(sc) & (np.abs(taus - tau) > math.pi / cadence_rad_s)
    return int(np.argmax(np.where(far, sc, -np.inf))) if far.any() else None


def with_reference_clock(m: ClockMap, ref: ClockMap) -> ClockMap:
    """A map found against a non-reference stream, re-expressed on the trial clock."""
    return replace(m.then(ref), quality=m.quality, method=m.method, details=m.details)
