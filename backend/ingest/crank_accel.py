"""An ergometer's clock from an accelerometer on the crank (thesis Sec. 4.1: the SRM's crank
angle every 5 deg; Sec. 5.1.1: the streams "synchronized using the accelerometer data", with
a sensor on the crank).

A sensor fixed to the crank at radius r measures the specific force f = a - g of its point
in its own axes: -omega^2 r along the crank, alpha r across it, and gravity, which turns in
the sensor's axes with the crank angle. Whatever the radius, the mounting angle and the axis
signs, each axis is a linear combination of

    cos(theta), sin(theta), omega^2, alpha, 1 (the sensor's bias),

theta, omega and alpha being the crank's angle, rate and angular acceleration. With the
ergometer's crank angle (its events, on its own clock) shifted by a trial offset tau, the
five coefficients of each axis are a linear least-squares fit, and the offset is the tau of
the smallest residual. Gravity's turn pins tau to a small part of a revolution whatever the
cadence does. A cadence correlation has only the cadence's changes to go by, and a sprint
from rest on an ergometer's heavy flywheel is mostly an exponential ramp, which the scale
and offset a correlation leaves free turn into any time shift: it was 0.2 s off there.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from backend.ingest.clocks import (
    MIN_REVOLUTION_CONTRAST,
    ClockMap,
    NotSynchronisable,
    correlate_full,
    drift_from_windows,
    highpass,
)

# coarse search: every offset at once on a 50 Hz grid (gravity turns at the cadence, < 4 Hz),
# the accelerometer high-passed so the centripetal ramp does not mask gravity's turn; the
# best few are then fitted exactly
GRID_HZ = 50.0
COARSE_HIGHPASS_HZ = 0.5
N_CANDIDATES = 6
CANDIDATE_SEPARATION_S = 0.1
COARSE_STEP_S = 1.5 / GRID_HZ  # a coarse candidate is refined within +/- this
SEARCH_SAMPLES = 3000  # the candidates are compared on at most this many samples
FIT_SAMPLES = 20000  # the offset and drift are fitted on at most this many (~0.1 ms either way)
# the 5-deg cadence, smoothed by a local line through each interval and its 6 neighbours on
# either side (65 deg of crank; its slope is alpha): the events' 0.1 ms timer makes a raw
# second difference of the angle as large as alpha itself
CADENCE_NEIGHBOURS = 6
# gravity's share of what the centripetal and tangential terms leave unexplained: ~1 for a
# sensor on the crank (0.999 on the synthetic trials), small for one that does not turn
MIN_GRAVITY_SHARE = 0.5
DRIFT_WINDOW_S = 10.0  # the events span the record: offsets per 10 s give the drift
MAX_DRIFT_WINDOWS = 12  # spread over a long record: enough for the line, few for the cost


def local_line(t: np.ndarray, y: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(value, slope) at each sample of a least-squares line through it and its k neighbours
    on either side (fewer at the ends), by running sums: O(n) for a long record."""
    n = len(t)
    if n < 3:
        return y.astype(float), np.zeros(n)
    tc = t - t[n // 2]  # running sums of t^2 stay well-conditioned
    sums = [np.concatenate([[0.0], np.cumsum(v)]) for v in (np.ones(n), tc, tc * tc, y, tc * y)]
    i = np.arange(n)
    lo, hi = np.maximum(i - k, 0), np.minimum(i + k + 1, n)
    s0, s1, s2, sy, sty = (c[hi] - c[lo] for c in sums)
    det = s0 * s2 - s1 * s1
    slope = np.where(det > 0, (s0 * sty - s1 * sy) / np.where(det > 0, det, 1.0), 0.0)
    return (sy - slope * s1) / s0 + slope * tc, slope


@dataclass(frozen=True)
class CrankMotion:
    """The crank's angle, rate and angular acceleration from its angle events."""

    t: np.ndarray  # event times, device clock, s
    angle: np.ndarray  # total crank angle at the events, rad
    mid_t: np.ndarray  # interval midpoints, s
    omega: np.ndarray  # smoothed cadence at the midpoints, rad/s
    alpha: np.ndarray  # its slope, rad/s^2

    @classmethod
    def from_events(cls, t: np.ndarray, angle: np.ndarray) -> CrankMotion:
        t, angle = np.asarray(t, float), np.asarray(angle, float)
        mid = 0.5 * (t[1:] + t[:-1])
        omega, alpha = local_line(mid, np.diff(angle) / np.diff(t), CADENCE_NEIGHBOURS)
        return cls(t, angle, mid, omega, alpha)

    @property
    def span_s(self) -> float:
        return float(self.t[-1] - self.t[0])

    def regressors(self, t_device: np.ndarray) -> np.ndarray:
        """(n, 5): cos, sin of the angle, omega^2, alpha, 1 at device times (inside the
        events' span: the angle between events is linear, exact at each event)."""
        theta = np.interp(t_device, self.t, self.angle)
        omega = np.interp(t_device, self.mid_t, self.omega)
        alpha = np.interp(t_device, self.mid_t, self.alpha)
        return np.column_stack([np.cos(theta), np.sin(theta), omega**2, alpha, np.ones_like(theta)])


@dataclass(frozen=True)
class Fit:
    residual: float  # residual / total variance of the accelerometer, the full model
    trend_residual: float | None  # the same without the gravity terms (when asked for)
    n: int
    gravity: np.ndarray  # (2, 3): the cos and sin coefficients per axis (the mounting)

    @property
    def gravity_share(self) -> float:
        if not self.trend_residual:
            return 0.0
        return 1.0 - self.residual / self.trend_residual


def _lsq(X: np.ndarray, Y: np.ndarray) -> tuple[float, np.ndarray]:
    """(sum of squared residuals, coefficients) of Y ~ X, by the normal equations on columns
    scaled to unit RMS (a few regressors, many samples: far cheaper than an SVD)."""
    scale = np.sqrt((X * X).mean(axis=0))
    scale[scale == 0] = 1.0
    Xs = X / scale
    coef = np.linalg.solve(Xs.T @ Xs + 1e-12 * np.eye(X.shape[1]), Xs.T @ Y) / scale[:, None]
    r = Y - X @ coef
    return float((r * r).sum()), coef


def fit_at(
    motion: CrankMotion,
    t_device: np.ndarray,
    acc: np.ndarray,
    min_span_s: float,
    gravity: np.ndarray | None = None,
    trend: bool = False,
) -> Fit | None:
    """The least-squares fit of every accelerometer axis, its samples placed at
    ``t_device`` on the ergometer's clock, over those inside the events' span; None when
    they cover less than ``min_span_s`` of it. ``gravity`` (2, 3): the mounting known (from a
    fit of the whole record), only the other terms fitted: at a steady cadence a free
    mounting angle absorbs a time shift (cos(theta + omega dt) is a cos and a sin of theta),
    so only a known one times a stretch of steady pedalling. ``trend``: also fit without the
    gravity terms (for ``Fit.gravity_share``)."""
    ok = (t_device >= motion.t[0]) & (t_device <= motion.t[-1])
    n = int(ok.sum())
    if n < 20 or t_device[ok][-1] - t_device[ok][0] < min_span_s:
        return None
    X, Y = motion.regressors(t_device[ok]), acc[ok]
    sst = float(((Y - Y.mean(axis=0)) ** 2).sum())
    if sst <= 0:
        return None
    without = _lsq(X[:, 2:], Y)[0] / sst if trend else None
    if gravity is not None:
        sse, _ = _lsq(X[:, 2:], Y - X[:, :2] @ gravity)
        return Fit(sse / sst, without, n, gravity)
    sse, coef = _lsq(X, Y)
    return Fit(sse / sst, without, n, coef[:2])


@dataclass(frozen=True)
class Pairing:
    """A crank accelerometer (trial clock) beside the ergometer's crank motion."""

    motion: CrankMotion
    t: np.ndarray  # accelerometer sample times, trial clock
    acc: np.ndarray  # (n, 3), m/s^2

    def device_time(self, tau: float, drift: float = 0.0) -> np.ndarray:
        """The samples' times on the ergometer's clock: t_trial = tau + (1 + drift) t."""
        return (self.t - tau) / (1.0 + drift)

    def select(self, tau: float, lo: float, hi: float, drift: float = 0.0) -> np.ndarray:
        """The samples a search about ``tau`` fits, kept the same for every offset tried
        (samples entering and leaving would make the misfit jump)."""
        td = self.device_time(tau, drift)
        return (td >= lo) & (td <= hi)

    def fit(
        self,
        tau: float,
        sel: np.ndarray,
        span: float,
        drift: float = 0.0,
        gravity: np.ndarray | None = None,
        trend: bool = False,
    ) -> Fit | None:
        td = (self.t[sel] - tau) / (1.0 + drift)
        return fit_at(self.motion, td, self.acc[sel], span, gravity, trend)

    def thinned(self, max_samples: int) -> Pairing:
        """Every k-th sample, at most ``max_samples`` (a search's many trials)."""
        k = max(1, -(-len(self.t) // max_samples))
        return Pairing(self.motion, self.t[::k], self.acc[::k])

    def misfit(self, tau: float, sel: np.ndarray | None, span: float, **kw) -> float:
        """The fit's residual fraction (inf: no fit); ``sel`` None: every sample."""
        fit = self.fit(tau, slice(None) if sel is None else sel, span, **kw)
        return np.inf if fit is None else fit.residual

    def subset(self, sel: np.ndarray) -> Pairing:
        return Pairing(self.motion, self.t[sel], self.acc[sel])


def _golden(f, a: float, b: float, tol: float = 2e-5) -> float:
    """The minimiser of f on [a, b] by golden-section search, to ``tol`` (s; f may return
    inf). One new evaluation per step."""
    gr = (math.sqrt(5) - 1) / 2
    c, d = b - gr * (b - a), a + gr * (b - a)
    fc, fd = f(c), f(d)
    while b - a > tol:
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - gr * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + gr * (b - a)
            fd = f(d)
    return 0.5 * (a + b)


def _scan_golden(scan, f, a: float, b: float, step: float = 0.005) -> float:
    """The minimiser of f on [a, b]: the best of ``scan`` (a cheaper f) every ``step``, then
    golden-section search of f around it (the misfit repeats every revolution: one scan keeps
    to one valley)."""
    xs = np.arange(a, b + 0.5 * step, step)
    x0 = float(xs[int(np.argmin([scan(x) for x in xs]))])
    return _golden(f, x0 - step, x0 + step)


def coarse_offsets(
    motion: CrankMotion, t: np.ndarray, acc: np.ndarray, max_lag_s: float, min_span_s: float
) -> np.ndarray:
    """The most promising trial offsets, best first: gravity's share of the high-passed
    accelerometer explained by the crank angle's phasor, for every offset at once (FFT
    cross-correlation on a GRID_HZ grid), its best peaks CANDIDATE_SEPARATION_S apart."""
    fs = GRID_HZ
    ga = t[0] + np.arange(int((t[-1] - t[0]) * fs) + 1) / fs
    ge = motion.t[0] + np.arange(int(motion.span_s * fs) + 1) / fs
    if len(ga) < 4 or len(ge) < 4:
        raise NotSynchronisable("the records are too short to time one on the other")
    y = [highpass(np.interp(ga, t, acc[:, j]), fs, COARSE_HIGHPASS_HZ) for j in range(3)]
    u = np.exp(1j * np.interp(ge, motion.t, motion.angle))
    inside = np.ones(len(ge))
    count = correlate_full(np.ones(len(ga)), inside)
    energy = sum(correlate_full(yj * yj, inside) for yj in y)
    explained = sum(2 * np.abs(correlate_full(yj, u)) ** 2 for yj in y) / np.maximum(count, 1)
    taus = ga[0] - ge[0] + np.arange(-(len(ge) - 1), len(ga)) / fs
    valid = (count >= min_span_s * fs) & (np.abs(taus) <= max_lag_s) & (energy > 0)
    if not valid.any():
        raise NotSynchronisable("the accelerometer and the crank events do not overlap enough")
    score = np.where(valid, explained / np.where(valid, energy, 1.0), -np.inf)
    picked: list[float] = []
    for i in np.argsort(-score):
        if not np.isfinite(score[i]) or len(picked) == N_CANDIDATES:
            break
        if all(abs(taus[i] - p) >= CANDIDATE_SEPARATION_S for p in picked):
            picked.append(float(taus[i]))
    return np.array(picked)


def sync_events_to_crank_accel(
    event_t: np.ndarray,
    event_angle: np.ndarray,
    acc_t: np.ndarray,
    acc: np.ndarray,
    *,
    max_lag_s: float = 30.0,
    min_quality: float = MIN_GRAVITY_SHARE,
) -> ClockMap:
    """Map of an ergometer's clock (crank-angle events ``event_t``, total angles
    ``event_angle``) onto the clock of ``acc_t``, the trial clock of a crank accelerometer's
    (n, 3) samples ``acc`` (m/s^2), by the crank-frame model of the module docstring.

    The offset is the best of the coarse candidates refined by golden-section search; the
    quality is gravity's share of the residual the other terms leave (``Fit.gravity_share``).
    ``NotSynchronisable`` when it is below ``min_quality`` (a sensor that does not turn with
    the crank), or when the best whole-revolution shift fits less than
    MIN_REVOLUTION_CONTRAST times worse (a steady cadence). Drift: `_drift`."""
    pair = Pairing(
        CrankMotion.from_events(event_t, event_angle),
        np.asarray(acc_t, float),
        np.asarray(acc, float),
    ).thinned(FIT_SAMPLES)
    span = max(2.0, 0.5 * pair.motion.span_s)
    tau, best, details = _best_offset(pair, max_lag_s, span)
    if best.gravity_share < min_quality:
        raise NotSynchronisable(
            f"gravity turning with the crank explains only {best.gravity_share:.2f} of this "
            f"accelerometer's signal (at least {min_quality:g} needed): it is not on the crank"
        )
    contrast = details.get("revolution_contrast")
    if contrast is not None and contrast < MIN_REVOLUTION_CONTRAST:
        raise NotSynchronisable(
            f"the crank angle pins the offset within a revolution, but not which one: the "
            f"next candidate fits only {contrast:.2f}x worse (at least "
            f"{MIN_REVOLUTION_CONTRAST:g}x needed): the cadence is too steady"
        )
    tau, drift, best, drift_details = _drift(pair, tau, best, span)
    details.update(residual_fraction=best.residual, samples=best.n, **drift_details)
    method = "crank_angle_vs_crank_accel"
    return ClockMap(float(tau), drift, best.gravity_share, method, details=details)


def _inner(pair: Pairing) -> tuple[float, float]:
    return pair.motion.t[0] + COARSE_STEP_S, pair.motion.t[-1] - COARSE_STEP_S


def _refine(
    pair: Pairing,
    centre: float,
    span: float,
    drift: float = 0.0,
    reach: float = COARSE_STEP_S,
    tol: float = 2e-5,
) -> tuple[float, float]:
    """(offset, misfit) by golden-section search within ``reach`` of ``centre``, to ``tol``."""
    part = pair.subset(pair.select(centre, *_inner(pair), drift=drift))
    f = lambda x: part.misfit(x, None, span, drift=drift)  # noqa: E731
    tau = _golden(f, centre - reach, centre + reach, tol)
    return tau, pair.misfit(tau, pair.select(tau, *_inner(pair), drift=drift), span, drift=drift)


def _best_offset(pair: Pairing, max_lag_s: float, span: float) -> tuple[float, Fit, dict]:
    """The best refined coarse candidate (compared on a thinned record, then refined on
    all of it), its fit, and how much worse the best candidate half a revolution or more
    away fits (``revolution_contrast``)."""
    thin = pair.thinned(SEARCH_SAMPLES)
    found = [  # compared to 0.2 ms (1/25 of an SRM sample), the best then refined
        _refine(thin, c, span, tol=2e-4)
        for c in coarse_offsets(pair.motion, pair.t, pair.acc, max_lag_s, span)
    ]
    k = int(np.argmin([m for _, m in found]))
    tau, score = _refine(pair, found[k][0], span)  # (pair: already thinned to FIT_SAMPLES)
    best = pair.fit(tau, pair.select(tau, *_inner(pair)), span, trend=True)
    if best is None or not np.isfinite(score):
        raise NotSynchronisable("the accelerometer and the crank events do not overlap enough")
    details: dict = {"gravity_share": best.gravity_share, "candidates_s": [r for r, _ in found]}
    motion = pair.motion
    cadence = float(motion.angle[-1] - motion.angle[0]) / max(motion.span_s, 1e-9)
    far = [m for r, m in found if abs(r - tau) > math.pi / cadence and np.isfinite(m)]
    if far:
        details["revolution_contrast"] = min(far) / max(best.residual, 1e-12)
    return tau, best, details


def _window_offsets(
    pair: Pairing, tau: float, drift: float, gravity: np.ndarray, reach: float
) -> tuple[np.ndarray, list[float]]:
    """(centres, offsets) of DRIFT_WINDOW_S windows spread over the events (at most
    MAX_DRIFT_WINDOWS), each offset fitted with the sensor's mounting held at ``gravity`` and
    the clock running at 1 + ``drift``: the first within ``reach`` of ``tau``, each next one
    near the one before (a drift of up to 200 ppm walks it from window to window)."""
    motion = pair.motion
    n = int(motion.span_s // DRIFT_WINDOW_S)
    starts = np.linspace(motion.t[0], motion.t[-1] - DRIFT_WINDOW_S, min(n, MAX_DRIFT_WINDOWS))
    walk = 0.005 + 200e-6 * (starts[1] - starts[0] if len(starts) > 1 else 0.0)
    offsets, half, centre, within = [], 0.5 * DRIFT_WINDOW_S, tau, reach
    for lo in starts:
        hi = min(lo + DRIFT_WINDOW_S, motion.t[-1] - reach)
        part = pair.subset(pair.select(tau, max(lo, motion.t[0] + reach), hi, drift=drift))
        sparse = part.thinned(len(part.t) // 4 + 1)  # the scan: every 4th sample is plenty
        centre = _scan_golden(
            lambda x, p=sparse: p.misfit(x, None, half, drift=drift, gravity=gravity),
            lambda x, p=part: p.misfit(x, None, half, drift=drift, gravity=gravity),
            centre - within,
            centre + within,
            min(0.005, within),
        )
        offsets.append(centre)
        within = min(reach, walk)
    return starts + 0.5 * DRIFT_WINDOW_S, offsets


def _drift(
    pair: Pairing, tau: float, best: Fit, span: float
) -> tuple[float, float | None, Fit, dict]:
    """(offset, drift or None, fit, details): the offsets of DRIFT_WINDOW_S windows, the
    mounting held at the whole record's, fitted by a line (`clocks.drift_from_windows`);
    when it gives a drift, the record is refitted with it (a drifting clock walks the phase
    over a long record, which a mounting fitted without it absorbs) and the windows again,
    until the drift settles (within 0.1 ppm)."""
    drift, search, settled = 0.0, pair.thinned(SEARCH_SAMPLES), None
    reach = 0.02 + 200e-6 * pair.motion.span_s  # room for a 200 ppm drift across the record
    for _ in range(4):
        centres, offsets = _window_offsets(pair, tau, drift, best.gravity, reach)
        fit = drift_from_windows(
            centres, offsets, window_s=DRIFT_WINDOW_S, span_s=pair.motion.span_s
        )
        if fit.drift is None:  # none at all, or the last pass's (then the one before stands)
            return settled or (tau, None, best, fit.details)
        # offsets = intercept + fit.drift * t: t_trial = intercept + (1 + drift + fit.drift) t
        drift += fit.drift
        # the offset refitted with the drift (a free mounting: the sprint's changes of cadence
        # pin the offset, a known mounting would only repeat it), on a thinned record
        tau, _ = _refine(search, fit.intercept_s, span, drift, reach=0.005)
        best = pair.fit(
            tau, pair.select(tau, *_inner(pair), drift=drift), span, drift=drift, trend=True
        )
        reach = 0.005  # the drift applied: what is left of the walk is small
        settled = (tau, drift, best, fit.details)
        if abs(fit.drift) < 0.1e-6:
            break
    return settled
