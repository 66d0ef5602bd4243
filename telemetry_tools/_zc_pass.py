"""One zero crossing per pass of the static hinge moment (private).

The smoothed moment (as the zero-crossing detector publishes it, about 50 Hz) still carries
a dynamic part: turbulence and the modes below the smoothing cut-off. A pass through zero
is confirmed only when the moment has moved from beyond ``-h`` to beyond ``+h`` (or back),
with ``h = k_sigma * sigma`` and ``sigma`` the robust level of the dynamic part (the median
over the last minute of the residual rms of straight lines fitted to 4 s segments), and
stayed there for a second (the swing of a rap or a gust comes back sooner), so the dynamic
part cannot make several crossings of one pass however large it is against the near-zero
band. The crossing is the zero of a robust straight line (Huber) fitted to the
moment over the pass; its standard error comes from a Newey-West (HAC) covariance, since
the residuals are the correlated dynamic part, not white noise.

Pure functions (:func:`robust_line`, :func:`line_zero`) and a bounded streaming tracker
(:class:`PassTracker`) whose results do not depend on how the stream is cut into blocks.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

__all__ = ["LineFit", "PassFit", "PassTracker", "robust_line", "line_zero", "line_at",
           "ci95_half_width", "MIN_N_EFF"]

SEGMENT_N = 200        # samples of one segment of the dynamic-level estimate (4 s at 50 Hz)
SEGMENTS_KEPT = 15     # the level is the median over this many segments (a minute)
K_SIGMA = 4.0          # a pass must go from -h to +h, h = K_SIGMA * level
MIN_SIDE_N = 10        # samples needed on each side of zero for a fit
MIN_SIDE_NS = 1_000_000_000  # a pass holds its new side this long (a rap's swing does not)
#: The 95 % intervals use Student's t on the effective number of independent samples, at
#: least this many (a residual correlated over the whole stretch gives an n_eff near 1,
#: whose t quantile, 12.7, says more about the estimate of n_eff than about the error).
MIN_N_EFF = 6.0


def ci95_half_width(sd: float, n_eff: float) -> float:
    """Half-width of a 95 % interval from a standard error ``sd`` on ``n_eff`` effective
    samples (Student's t with ``max(n_eff, MIN_N_EFF) - 2`` degrees of freedom: a line has
    two parameters)."""
    from scipy import stats

    return sd * float(stats.t.ppf(0.975, max(n_eff, MIN_N_EFF) - 2))


@dataclass(frozen=True)
class LineFit:
    """``y = a + b (x - x_ref)`` (``coef = (a, b)``), with the HAC covariance of ``coef``
    and the robust residual scale."""

    x_ref: float
    coef: np.ndarray
    cov: np.ndarray
    scale: float
    n: int
    #: integrated correlation time of the residuals, in samples (1: white)
    tau_int: float = 1.0

    @property
    def a(self) -> float:
        return float(self.coef[0])

    @property
    def b(self) -> float:
        return float(self.coef[1])


def robust_line(x: np.ndarray, y: np.ndarray, c: float = 1.345, iterations: int = 20) -> LineFit:
    """Huber M-estimate of a straight line by iteratively reweighted least squares, with a
    Newey-West covariance (Bartlett kernel; the lag is four times the residuals' 1/e
    correlation length, at most a third of the data).

    Parameters
    ----------
    x, y : arrays
        At least 3 finite pairs.
    c : float
        Huber constant in units of the residual scale (1.4826 * MAD): 1.345 gives 95 %
        efficiency on Gaussian residuals.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    n = len(x)
    if n < 3:
        raise ValueError(f"robust_line needs at least 3 points, got {n}")
    x_ref = float(np.mean(x))
    X = np.column_stack([np.ones(n), x - x_ref])
    w = np.ones(n)
    beta = np.linalg.lstsq(X, y, rcond=None)[0]
    scale = 0.0
    for _ in range(iterations):
        r = y - X @ beta
        scale = 1.4826 * float(np.median(np.abs(r - np.median(r))))
        if scale <= 0:
            break
        u = np.abs(r) / (c * scale)
        w_new = np.where(u <= 1, 1.0, 1.0 / np.maximum(u, 1e-300))
        sw = np.sqrt(w_new)
        beta_new = np.linalg.lstsq(X * sw[:, None], y * sw, rcond=None)[0]
        done = np.allclose(beta_new, beta, rtol=1e-10, atol=1e-12 * (1 + np.abs(beta).max()))
        beta, w = beta_new, w_new
        if done:
            break
    r = y - X @ beta
    bread = np.linalg.pinv((X * w[:, None]).T @ X)
    g = X * (w * r)[:, None]  # score contributions
    lag, tau_int = _hac_lag(r, n)
    S = g.T @ g
    for l in range(1, lag + 1):
        k = 1.0 - l / (lag + 1.0)
        G = g[l:].T @ g[:-l]
        S += k * (G + G.T)
    cov = bread @ S @ bread
    return LineFit(x_ref, np.asarray(beta, dtype=float), cov, scale, n, tau_int)


def _hac_lag(r: np.ndarray, n: int) -> tuple[int, float]:
    """Newey-West lag and the integrated correlation time (1 + 2 sum of the ACF up to its
    first negative value, or (1 + rho1) / (1 - rho1)), both in samples."""
    r = r - r.mean()
    v = float(r @ r)
    if v <= 0 or n < 6:
        return 0, 1.0
    top = max(1, n // 3)
    spec = np.fft.rfft(r, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[: top + 1] / v
    below = np.flatnonzero(acf < 1 / math.e)
    tau = int(below[0]) if len(below) else top
    neg = np.flatnonzero(acf[1:] <= 0)
    stop = int(neg[0]) + 1 if len(neg) else top + 1
    # The sum of a sample ACF stops early on a few effective samples; the AR(1) value from
    # the first lag is the steadier one then. The larger of the two is used.
    rho = float(min(max(acf[1], 0.0), 0.999)) if top >= 1 else 0.0
    tau_int = float(max(1.0, 1.0 + 2.0 * acf[1:stop].sum(), (1 + rho) / (1 - rho)))
    return int(min(top, max(1, 4 * tau))), tau_int


def line_zero(fit: LineFit) -> tuple[float, float]:
    """Where the line crosses zero and the standard error of that point (delta method)."""
    a, b = fit.a, fit.b
    if b == 0 or not math.isfinite(b):
        return math.nan, math.nan
    x0 = fit.x_ref - a / b
    # d x0 / d(a, b) = (-1/b, a/b^2)
    gvec = np.array([-1.0 / b, a / b ** 2])
    # at least the error of a mean of n / tau_int independent residuals (see line_at)
    var = max(float(gvec @ fit.cov @ gvec), fit.scale ** 2 * fit.tau_int / fit.n / b ** 2)
    return x0, math.sqrt(max(var, 0.0))


def line_at(fit: LineFit, x: float) -> tuple[float, float]:
    """The line's value at ``x`` and its standard error. The error is at least that of a
    mean of ``n / tau_int`` independent residuals: with residuals correlated over a good
    part of the stretch the HAC covariance alone is too small."""
    gvec = np.array([1.0, x - fit.x_ref])
    var = max(float(gvec @ fit.cov @ gvec), fit.scale ** 2 * fit.tau_int / fit.n)
    return float(gvec @ fit.coef), math.sqrt(max(var, 0.0))


@dataclass(frozen=True)
class PassFit:
    """One pass of the static moment through zero.

    ``t_ns``/``t_sd_s``: the zero of the trend and its standard error; ``rate_nm_s`` the
    trend's slope (its sign is the direction); ``window_ns`` the stretch fitted;
    ``level_nm`` the dynamic level and ``hysteresis_nm`` the ``h`` in use;
    ``fitted``: False when too few samples allowed a fit (the time is then the sign change
    and its error a quarter of the pass).
    """

    t_ns: int
    t_sd_s: float
    rate_nm_s: float
    window_ns: tuple[int, int]
    level_nm: float
    hysteresis_nm: float
    fitted: bool
    #: effective number of independent samples in the fit (n / tau_int)
    n_eff: float = math.inf


class PassTracker:
    """Confirms passes of the smoothed moment through zero and fits each (module doc).

    Feed :meth:`update` with the smoothed, offset-corrected moment in time order; it returns
    the passes whose fit is complete. :meth:`flush` (a gap, the end of data) fits what is
    pending. State is bounded by ``fit_window_s``.

    Parameters
    ----------
    fit_window_s : float
        Longest stretch of one fit.
    fit_limit_nm : float
        Samples further than this from zero are not fitted (the trend need only be straight
        near zero); raised to ``4 h`` when the dynamic level is large.
    inner_nm : float
        Samples closer than this to zero are left out when enough remain (a freeplay makes
        the gauge read a flat zero over a range of load).
    min_hysteresis_nm : float
        Floor of ``h``.
    """

    def __init__(self, fit_window_s: float, fit_limit_nm: float, inner_nm: float,
                 min_hysteresis_nm: float = 0.0):
        self.fit_window_ns = int(fit_window_s * 1e9)
        self.fit_limit_nm = float(fit_limit_nm)
        self.inner_nm = float(inner_nm)
        self.min_h = float(min_hysteresis_nm)
        self._t: deque[int] = deque()
        self._y: deque[float] = deque()
        self._seg_t: list[int] = []
        self._seg_y: list[float] = []
        self._levels: deque[float] = deque(maxlen=SEGMENTS_KEPT)
        self._level = math.nan   # median of _levels, renewed with each segment
        self._side = 0
        self._last_out = {1: None, -1: None}   # last time beyond +-h on each side
        self._after_ns: int | None = None       # fits start after the previous pass
        self._pending: dict | None = None

    @property
    def level_nm(self) -> float:
        """Robust level of the dynamic part (NaN until the first 4 s segment)."""
        return self._level

    @property
    def hysteresis_nm(self) -> float:
        lv = self.level_nm
        return max(self.min_h, K_SIGMA * lv) if math.isfinite(lv) else math.nan

    def update(self, t_ns: np.ndarray, y: np.ndarray) -> list[PassFit]:
        out: list[PassFit] = []
        for ti, yi in zip(np.asarray(t_ns).tolist(), np.asarray(y, dtype=float).tolist()):
            out += self._sample(ti, yi)
        return out

    def flush(self) -> list[PassFit]:
        """Fit the pending pass with the samples there are (a gap or the end of data); the
        sides start again."""
        out = []
        if self._pending is not None:
            f = self._fit(self._pending, self._t[-1] if self._t else self._pending["t_hi"])
            out += [f] if f is not None else []
            self._pending = None
        self._side = 0
        self._last_out = {1: None, -1: None}
        self._seg_t, self._seg_y = [], []
        return out

    # -- internals ---------------------------------------------------------------------------

    def _sample(self, ti: int, yi: float) -> list[PassFit]:
        out: list[PassFit] = []
        self._t.append(ti)
        self._y.append(yi)
        horizon = ti - 2 * self.fit_window_ns
        while self._t and self._t[0] < horizon:
            self._t.popleft()
            self._y.popleft()
        self._seg_t.append(ti)
        self._seg_y.append(yi)
        if len(self._seg_t) >= SEGMENT_N:
            self._levels.append(_segment_level(self._seg_t, self._seg_y))
            self._level = float(np.median(self._levels))
            self._seg_t, self._seg_y = [], []
        h = self.hysteresis_nm
        if not math.isfinite(h):
            return out
        p = self._pending
        if p is not None:
            if p["end"] is None and abs(yi) > p["limit"] and (yi > 0) == (p["side"] > 0):
                p["end"] = ti  # the fit stops where the moment leaves the fitted range
            if ti >= p["t_hi"] + MIN_SIDE_NS and (p["end"] is not None or ti >= p["deadline"]):
                out += self._close(p["end"] or ti)
        s = 1 if yi > h else (-1 if yi < -h else 0)
        if s == 0:
            return out
        if self._side != 0 and s != self._side:
            p = self._pending
            if p is not None and ti - p["t_hi"] < MIN_SIDE_NS:
                # back within a second: a transient (a rap, a gust), not a pass either way
                self._pending = None
                self._side = s
                self._last_out[s] = ti
                return out
            if p is not None:  # the moment turned back before the fit was done
                out += self._close(p["end"] or self._last_out[-s] or ti)
            t_lo = self._last_out[self._side]
            if t_lo is not None:
                span = ti - t_lo
                d = int(min(max(span, 2e9), self.fit_window_ns / 2))
                start = t_lo - d
                if self._after_ns is not None:
                    start = max(start, self._after_ns)
                self._pending = {"t_lo": t_lo, "t_hi": ti, "start": start, "deadline": ti + d,
                                 "side": s, "h": h, "level": self.level_nm, "end": None,
                                 "limit": max(self.fit_limit_nm, 4 * h)}
        self._side = s
        self._last_out[s] = ti
        return out

    def _close(self, end_ns: int) -> list[PassFit]:
        p, self._pending = self._pending, None
        f = self._fit(p, end_ns)
        self._after_ns = p["t_hi"]
        return [f] if f is not None else []

    def _fit(self, p: dict, end_ns: int) -> PassFit | None:
        t = np.fromiter(self._t, dtype=np.int64, count=len(self._t))
        y = np.fromiter(self._y, dtype=float, count=len(self._y))
        # as long on the old side as on the new: a fast pass leaves the fitted range soon
        # after zero, and seconds of the curved approach would tilt its line
        start = max(p["start"], p["t_lo"] - max(end_ns - p["t_hi"], 200_000_000))
        sel = (t >= start) & (t <= end_ns) & (np.abs(y) <= p["limit"])
        inner = sel & (np.abs(y) >= self.inner_nm)
        if (np.count_nonzero(inner & (y > 0)) >= MIN_SIDE_N
                and np.count_nonzero(inner & (y < 0)) >= MIN_SIDE_N):
            sel = inner
        ts, ys = t[sel], y[sel]
        sign_t = self._sign_change(t, y, p)
        if np.count_nonzero(ys > 0) >= MIN_SIDE_N and np.count_nonzero(ys < 0) >= MIN_SIDE_N:
            fit = robust_line((ts - ts[0]) / 1e9, ys)
            t0, sd = line_zero(fit)
            t0_ns = ts[0] + t0 * 1e9 if math.isfinite(t0) else math.nan
            if (math.isfinite(t0_ns) and ts[0] <= t0_ns <= ts[-1]
                    and (fit.b > 0) == (p["side"] > 0)):
                return PassFit(int(round(t0_ns)), sd, fit.b, (int(ts[0]), int(ts[-1])),
                               p["level"], p["h"], True, fit.n / fit.tau_int)
        span = (p["t_hi"] - p["t_lo"]) / 1e9
        rate = 2 * p["h"] / span * p["side"] if span > 0 else math.nan
        return PassFit(sign_t, span / 4, rate, (int(p["t_lo"]), int(p["t_hi"])),
                       p["level"], p["h"], False, math.inf)

    @staticmethod
    def _sign_change(t: np.ndarray, y: np.ndarray, p: dict) -> int:
        """The sign change nearest the middle of the pass (interpolated)."""
        sel = np.flatnonzero((t >= p["t_lo"]) & (t <= p["t_hi"]))
        mid = (p["t_lo"] + p["t_hi"]) / 2
        if len(sel) < 2:
            return int(mid)
        yy, tt = y[sel], t[sel]
        k = np.flatnonzero(np.sign(yy[:-1]) != np.sign(yy[1:]))
        if not len(k):
            return int(mid)
        tc = tt[k] + (tt[k + 1] - tt[k]) * (yy[k] / np.where(yy[k] != yy[k + 1],
                                                               yy[k] - yy[k + 1], 1.0))
        return int(round(tc[np.argmin(np.abs(tc - mid))]))


def _segment_level(t: list[int], y: list[float]) -> float:
    """Residual rms of a least-squares line through one segment."""
    tt = (np.asarray(t, dtype=float) - t[0]) / 1e9
    yy = np.asarray(y, dtype=float)
    A = np.column_stack([np.ones(len(tt)), tt])
    coef = np.linalg.lstsq(A, yy, rcond=None)[0]
    r = yy - A @ coef
    return float(np.sqrt(np.mean(r * r)))
