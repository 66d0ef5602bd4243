"""A joint's friction read from the fast samples: the moment the strain gauge reads beyond
the spring's ``K d``, against the sign of the rate.

The analyst's model says the gauge reads ``K d``. A Coulomb friction of level ``F`` adds
``F sign(v)``, so the residual ``r = m - K d`` regressed on ``[d, v, sign(v)]`` gives
``F`` directly, whatever the structure's damping (which the gauge does not read: it acts
on the surface, not through the joint) and whatever the stiffness error (in phase with
``d``, not with ``sign(v)``). This is the restoring-force surface of Masri & Caughey
(1979) cut along the rate axis (Kerschen et al. 2006, MSSP 20, section 4).

Two things make the regression honest on flight data:

- **The rate is a differentiated position** whose sensor noise, differentiated, can be
  larger than the surface's own rate in quiet flight. Only samples whose band-passed rate
  stands ``threshold`` times clear of that noise are used (the sign is then read right),
  and at those rates a regularised law (``tanh(v / v_s)``, LuGre's Stribeck curve) has
  reached its sliding level when ``v_s`` is small against them. The excitation (a sweep,
  raps) supplies most such samples; a flight of turbulence alone may have too few.
- **Which rate.** A friction in the actuator path follows the joint's rate (the surface
  relative to the command); one in the hinge bearing the surface's rate (relative to the
  structure). The two differ only while the command moves. Both are fitted on the samples
  both read clearly; the one that leaves the smaller residual names where it sits.

The noise of the rate comes from the position's spectrum far above the band (white
there), through the same band-pass and differentiator.

Pure numpy and scipy.signal: arrays in, a frozen dataclass out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from ..errors import ValidationError

__all__ = ["SlidingFriction", "sliding_friction", "rate_noise_rms"]


@dataclass(frozen=True)
class SlidingFriction:
    """The friction level read from the fast samples.

    ``level`` is the Coulomb moment (the gauge's unit) with its standard error ``level_se``
    (allowing for the residuals' serial correlation); ``rate`` says
    which rate it follows ("joint": an element in the actuator path; "surface": the hinge
    bearing), ``residual_joint`` / ``residual_surface`` the rms the two regressions leave
    on the samples both read clearly (``n_common``); ``n_samples`` the samples the level
    was fitted on; ``threshold_rate`` the rate (rad/s) below which a sample was left out
    (``threshold`` times the band-passed rate's noise rms); ``damping`` the viscous term
    fitted beside it (moment per rad/s). ``v_bins``, ``r_bins``: the residual's mean in
    bins of the chosen rate (for the report's plot). The held-out check: the level fitted
    on alternate ``block_s`` blocks (``level_fit_half``), the rms it leaves on the others
    (:meth:`held_out_rms`; at 0 the stiffness and viscous terms alone), the rms there with
    the analyst's ``K d`` alone (``misfit_analyst``), and the Akaike criterion of those
    terms alone less the fit's on the fitting half (``delta_aic``, the level's one
    parameter; samples counted at their effective number).
    """

    level: float
    level_se: float
    rate: str
    residual_joint: float
    residual_surface: float
    n_common: int
    n_samples: int
    threshold_rate: float
    damping: float
    v_bins: np.ndarray
    r_bins: np.ndarray
    held_out_moments: tuple[float, float, float] = (float("nan"),) * 3
    level_fit_half: float = float("nan")
    delta_aic: float = float("nan")
    misfit_analyst: float = float("nan")  # the held-out rms with K d alone (nothing fitted)

    @property
    def z(self) -> float:
        return self.level / self.level_se if self.level_se > 0 else float("nan")

    def held_out_rms(self, level: float) -> float:
        """The rms the regression leaves on the held-out fast samples with the level set to
        ``level`` (its other terms fitted on the fitting half): 0 is the analyst's model
        with its stiffness and viscous terms refitted, ``level_fit_half`` the fit."""
        a, b, c = self.held_out_moments
        return math.sqrt(max(a - 2 * level * b + level * level * c, 0.0))



def _rate(x: np.ndarray, sos: np.ndarray, rate_hz: float) -> np.ndarray:
    return np.gradient(signal.sosfiltfilt(sos, x)) * rate_hz


def rate_noise_rms(x: np.ndarray, rate_hz: float, band_hz: tuple[float, float],
                   sos: np.ndarray, derivative: bool = True) -> float:
    """The rms that a white noise on ``x`` leaves in its rate band-passed by ``sos``
    (zero-phase) and differentiated (or, with ``derivative`` False, in ``x`` filtered by
    ``sos``), the noise's level read from ``x``'s spectrum between three times the band's
    top and 0.35 of the sample rate; NaN when that range is empty (a recording too slow
    for its band to have a noise-only range above it)."""
    lo, hi = 3.0 * band_hz[1], 0.35 * rate_hz
    nper = int(min(x.size, 2 ** int(math.log2(max(rate_hz, 64.0)) + 2)))
    if not lo < hi or x.size < 64:
        return float("nan")
    f, P = signal.welch(x, fs=rate_hz, nperseg=nper)
    sel = (f > lo) & (f < hi)
    if sel.sum() < 4:
        return float("nan")
    floor = float(np.median(P[sel]))
    _, h = signal.sosfreqz(sos, worN=f, fs=rate_hz)
    # sosfiltfilt applies |H|^2; np.gradient's response is sin(omega dt) / dt
    g = np.abs(h) ** 4 * ((rate_hz * np.sin(2 * np.pi * f / rate_hz)) ** 2 if derivative
                          else 1.0)
    return math.sqrt(float(np.trapezoid(floor * g, f)))


def _hac_se(X: np.ndarray, y: np.ndarray, mask: np.ndarray, coef: np.ndarray,
            lags: int) -> float:
    """The last coefficient's standard error allowing for the residuals' serial
    correlation (filtered noise is correlated over many samples): the Newey-West (1987)
    estimator with a Bartlett window of ``lags`` samples, on that coefficient's score
    (its regressor with the others partialled out, times the residual; zero for a sample
    left out)."""
    Xm = X[mask]
    others = Xm[:, :-1]
    z = Xm[:, -1] - others @ np.linalg.lstsq(others, Xm[:, -1], rcond=None)[0]
    score = np.zeros(X.shape[0])
    score[mask] = z * (y[mask] - Xm @ coef)
    n = score.size
    lags = min(lags, n - 1)
    spec = np.fft.rfft(score, 2 * n)
    acov = np.fft.irfft(spec * np.conj(spec))[: lags + 1]
    w = 1.0 - np.arange(lags + 1) / (lags + 1)
    var = float(acov[0] + 2.0 * np.sum(w[1:] * acov[1:])) / float(z @ z) ** 2
    return math.sqrt(max(var, 0.0))


def sliding_friction(d: np.ndarray, surface: np.ndarray, m: np.ndarray, stiffness: float,
                     rate_hz: float, band_hz: tuple[float, float], *, threshold: float = 3.0,
                     min_samples: int = 200, block_s: float = 2.0,
                     noise_rms: float | None = None) -> SlidingFriction | None:
    """Fit the Coulomb level of a joint's friction from its measured relative
    displacement ``d``, the surface's position ``surface`` (relative to the structure;
    equal to ``d`` when the command does not enter the joint) and the moment ``m`` the
    gauge reads, all at ``rate_hz``.

    Parameters
    ----------
    band_hz : the band the structure responds in (the rate is band-passed to it; the
        regression is filtered from half its lower edge, which leaves the static load out,
        to twice its top).
    threshold : a sample is used when its band-passed rate exceeds this many times the
        rate's noise rms.
    noise_rms : the rate's noise rms (rad/s) when known; by default read from the
        position's high band (:func:`rate_noise_rms`), the larger of the two rates'.
    block_s : the level is also fitted on alternate blocks of this length and its misfit
        measured on the others (``held_out_rms``, ``misfit_analyst``, ``delta_aic``).

    Returns
    -------
    SlidingFriction, or None when fewer than ``min_samples`` samples read a clear rate
    (a flight too quiet for this reading) or the noise cannot be read.
    """
    d, surface, m = (np.asarray(a, float) for a in (d, surface, m))
    if not (d.shape == surface.shape == m.shape) or d.ndim != 1:
        raise ValidationError(f"sliding friction: displacement {d.shape}, surface "
                              f"{surface.shape} and moment {m.shape} must be 1-D arrays of "
                              "the same samples")
    if not stiffness > 0:
        raise ValidationError(f"sliding friction: stiffness {stiffness!r} must be > 0")
    if not 0 < band_hz[0] < band_hz[1] < rate_hz / 2:
        raise ValidationError(f"sliding friction: band {band_hz} Hz must lie within "
                              f"(0, {rate_hz / 2:g}) Hz")
    if d.size < 2 * min_samples:
        return None
    sos_bp = signal.butter(2, band_hz, "bandpass", fs=rate_hz, output="sos")
    # The regression is filtered as a whole (a linear filter keeps a linear-in-parameters
    # relation): above half the band's lower edge, to leave the static load out, and below
    # twice its upper edge, where the differentiated position noise that K d carries into
    # the residual is most of what there is.
    top = min(2.0 * band_hz[1], 0.45 * rate_hz)
    sos_hp = signal.butter(2, (0.5 * band_hz[0], top), "bandpass", fs=rate_hz, output="sos")
    if noise_rms is None:
        noise_rms = max(rate_noise_rms(d, rate_hz, band_hz, sos_bp),
                        rate_noise_rms(surface, rate_hz, band_hz, sos_bp))
    if not math.isfinite(noise_rms):
        return None
    thr = threshold * noise_rms
    v_j, v_s = _rate(d, sos_bp, rate_hz), _rate(surface, sos_bp, rate_hz)

    def hp(x):
        return signal.sosfiltfilt(sos_hp, x)

    y = hp(m - stiffness * d)
    base = [hp(d), hp(v_j)]  # the stiffness error and a viscous term at the joint
    cols = {"joint": hp(np.sign(v_j)), "surface": hp(np.sign(v_s))}
    sel = {"joint": np.abs(v_j) > thr, "surface": np.abs(v_s) > thr}
    common = sel["joint"] & sel["surface"]
    if common.sum() < min_samples:
        return None

    def fit(which, mask):
        X = np.column_stack(base + [cols[which]])[mask]
        coef, *_ = np.linalg.lstsq(X, y[mask], rcond=None)
        return coef, float(np.sqrt(np.mean((y[mask] - X @ coef) ** 2)))

    res = {w: fit(w, common)[1] for w in cols}
    which = min(res, key=res.get)
    mask = sel[which]
    coef, _ = fit(which, mask)
    se = _hac_se(np.column_stack(base + [cols[which]]), y, mask, coef,
                 lags=int(math.ceil(rate_hz / (0.5 * band_hz[0]))))
    # held out: fitted on alternate blocks of block_s, measured on the others. Given a
    # level F, the nuisance terms refitted on the fitting half leave on the held-out half
    # the residual e0 - F g (both linear in F), so three moments give its rms at any F.
    blk = (np.arange(d.size) // max(int(round(block_s * rate_hz)), 1)) % 2 == 0
    fit_m, test_m = mask & blk, mask & ~blk
    held = (float("nan"),) * 3
    level_fit = aic = before = float("nan")
    Xb, sc = np.column_stack(base), cols[which]
    if fit_m.sum() >= min_samples // 2 and test_m.sum() >= min_samples // 2:
        a = np.linalg.lstsq(Xb[fit_m], y[fit_m], rcond=None)[0]
        b = np.linalg.lstsq(Xb[fit_m], sc[fit_m], rcond=None)[0]
        e0, g = y[test_m] - Xb[test_m] @ a, sc[test_m] - Xb[test_m] @ b
        held = (float(np.mean(e0 * e0)), float(np.mean(e0 * g)), float(np.mean(g * g)))
        before = float(np.sqrt(np.mean(y[test_m] ** 2)))
        # the level from the fitting half alone (Frisch-Waugh: on the partialled sign)
        ef, gf = y[fit_m] - Xb[fit_m] @ a, sc[fit_m] - Xb[fit_m] @ b
        level_fit = float(ef @ gf / (gf @ gf)) if gf @ gf > 0 else float("nan")
        # Akaike of the level on the fitting half (against the stiffness and viscous terms
        # alone), its samples counted as independent ones at the ratio of the i.i.d. to
        # the serial-correlation-aware variance of the level
        rss0 = float(ef @ ef)
        rss1 = float(np.sum((ef - level_fit * gf) ** 2))
        se_iid = math.sqrt(rss1 / max(fit_m.sum() - 3, 1) / float(gf @ gf))
        se_hac = _hac_se(np.column_stack(base + [sc]), y, fit_m,
                         np.concatenate([a - level_fit * b, [level_fit]]),
                         lags=int(math.ceil(rate_hz / (0.5 * band_hz[0]))))
        n_eff = fit_m.sum() * min((se_iid / se_hac) ** 2, 1.0) if se_hac > 0 else 0.0
        aic = float(n_eff * math.log(rss0 / rss1) - 2) if rss1 > 0 and n_eff else aic
    v = v_j if which == "joint" else v_s
    edges = np.quantile(v[mask], np.linspace(0, 1, 17))
    k = np.clip(np.searchsorted(edges, v[mask], side="right") - 1, 0, 15)
    r_part = y[mask] - np.column_stack(base)[mask] @ coef[:2]
    v_bins = np.array([float(np.mean(v[mask][k == i])) if np.any(k == i) else np.nan
                       for i in range(16)])
    r_bins = np.array([float(np.mean(r_part[k == i])) if np.any(k == i) else np.nan
                       for i in range(16)])
    return SlidingFriction(float(coef[2]), se, which, res["joint"], res["surface"],
                           int(common.sum()), int(mask.sum()), float(thr), float(coef[1]),
                           v_bins, r_bins, held, level_fit, aic, before)
