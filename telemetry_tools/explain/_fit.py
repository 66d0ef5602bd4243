"""Model: fit the named mechanism's law and show the fit improve on held-out data.

The static mechanisms (a freeplay, a gauge bias, a gauge's near-zero nonlinearity, a
cubic spring) are laws of the joint's quasi-static moment against its displacement,
fitted to the static line's slow averages by least squares, the non-smooth parameters (a
gap's half-width and centre, a tanh's width) by profile likelihood on a grid, with 95 %
intervals where the profile rises by 1.92 (a chi-square of one degree of freedom over
two). The averages are split in alternate 2 s blocks: the law is fitted on one set and
the misfit (rms of the measured moment less the law's) measured on the other, before
(the analyst's ``K d``) and after. A command-path delay is fitted to the command
transfer's phase on alternate groups of frequency bins and shown on the others
(:func:`fit_delay`).

A friction's fit is its reading against the rate's sign (``_friction``), held out on the
same blocks (:func:`fit_friction`). A missing mode is fitted to the windows' residual
spectra as an added resonance by Whittle likelihood on alternate windows and measured on
the others (:func:`fit_missing_mode`). The named joint element is written back into the
model by :func:`flight_fitted_model`.

Pure: arrays in, a :class:`MechanismFit` out.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Mapping

import numpy as np

from ._locate import Evidence
from ._model import JointLaw, LinearModel
from ._name import Hypothesis

__all__ = ["MechanismFit", "static_law", "fit_static", "fit_friction", "fit_missing_mode",
           "fit_delay", "held_out_split", "WindowPrediction", "equivalent_joint",
           "flight_fitted_model"]

STATIC = ("freeplay", "freeplay_with_friction", "gauge_bias", "gauge_nonlinearity",
          "cubic_hardening", "cubic_softening")


@dataclass(frozen=True)
class MechanismFit:
    """A fitted mechanism: its parameters with 95 % intervals (``intervals``, where the
    profile gives one), the held-out misfit before (the analyst's model) and after, the
    misfit's ``metric`` and ``unit``, and ``delta_aic``, the Akaike criterion of the
    analyst's model less the augmented one's on the fitting half (positive: the
    mechanism earns its parameters)."""

    mechanism: str
    parameters: Mapping[str, float]
    intervals: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    misfit_before: float = float("nan")
    misfit_after: float = float("nan")
    metric: str = ""
    unit: str = ""
    delta_aic: float = float("nan")

    @property
    def improvement(self) -> float:
        """The share of the held-out misfit the fit removes (1: all of it)."""
        if not (self.misfit_before > 0):
            return float("nan")
        return 1.0 - self.misfit_after / self.misfit_before

    def to_dict(self) -> dict:
        return {"mechanism": self.mechanism, "parameters": dict(self.parameters),
                "intervals": {k: list(v) for k, v in self.intervals.items()},
                "misfit_before": self.misfit_before, "misfit_after": self.misfit_after,
                "improvement": self.improvement, "metric": self.metric, "unit": self.unit,
                "delta_aic": self.delta_aic}


def static_law(mechanism: str, p: Mapping[str, float], d: np.ndarray, K: float
               ) -> np.ndarray:
    """The joint's quasi-static measured moment under ``mechanism`` with parameters ``p``
    (angles in deg, as the naming reports them) at displacements ``d`` (rad); K the
    nominal stiffness. The analyst's model is ``K d``."""
    d = np.asarray(d, float)
    k = p.get("stiffness_ratio", 1.0) * K
    b = p.get("gauge_bias", p.get("bias", 0.0))
    if mechanism in ("freeplay", "freeplay_with_friction"):
        delta = math.radians(p["half_width_deg"])
        x = d - math.radians(p.get("centre_deg", 0.0))
        return k * np.sign(x) * np.clip(np.abs(x) - delta, 0, None) + b
    if mechanism == "gauge_bias":
        return k * d + b
    if mechanism == "gauge_nonlinearity":
        return k * d + p["amplitude"] * np.tanh(K * d / p["width"]) + b
    if mechanism.startswith("cubic"):
        return k * d + p["k_cubic_ratio"] * K * d**3 + b
    return K * d


def held_out_split(t_s: np.ndarray, block_s: float = 2.0) -> np.ndarray:
    """True for the averages of the fitting half: alternate ``block_s`` blocks of time."""
    return (np.floor((t_s - t_s[0]) / block_s).astype(np.int64) % 2) == 0


def _lsq(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, float]:
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = y - X @ coef
    return coef, float(r @ r)


def _interval(grid: np.ndarray, rss: np.ndarray, n: int) -> tuple[float, float]:
    """The 95 % profile-likelihood interval on a grid: where n log(RSS) rises by 3.84
    above its minimum (Gaussian errors, their variance profiled out)."""
    ll = n * np.log(np.maximum(rss, 1e-300))
    ok = ll <= ll.min() + 3.84
    return float(grid[ok].min()), float(grid[ok].max())


def _gap_grid(d: np.ndarray, m: np.ndarray, hw: np.ndarray, cs: np.ndarray):
    """The dead-band law fitted at every (half-width, centre) of the grid (deg), its
    stiffness and offset by least squares: the best (rss, half-width, centre, [K', b])
    and the residual sum of squares over the grid."""
    best, surf = None, np.empty((hw.size, cs.size))
    ones = np.ones(d.size)
    for i, h in enumerate(hw):
        for jj, c in enumerate(cs):
            x = d - math.radians(c)
            z = np.sign(x) * np.clip(np.abs(x) - math.radians(h), 0, None)
            coef, rss = _lsq(np.column_stack([z, ones]), m)
            surf[i, jj] = rss
            if best is None or rss < best[0]:
                best = (rss, h, c, coef)
    return best, surf


def fit_static(ev: Evidence, hyp: Hypothesis) -> MechanismFit | None:
    """Fit ``hyp``'s static law to the static line of ``ev`` (see the module docstring);
    None for a mechanism that is not static or without a line."""
    line = ev.line
    if hyp.mechanism not in STATIC or line is None or line.d.size < 16:
        return None
    K = line.nominal_stiffness
    d, m = line.d, line.m
    t = line.t_s if line.t_s is not None else np.arange(d.size) * line.average_s
    fit = held_out_split(t)
    if fit.all() or not fit.any():
        return None  # the line is too short to hold a half out
    hold = ~fit
    df, mf = d[fit], m[fit]
    n = int(fit.sum())
    mech = hyp.mechanism
    params: dict[str, float] = {}
    intervals: dict[str, tuple[float, float]] = {}
    if mech in ("freeplay", "freeplay_with_friction"):
        h0 = max(hyp.parameters.get("half_width_deg", 0.01), 1e-4)
        c0 = hyp.parameters.get("centre_deg", 0.0)
        hw = np.linspace(0.3 * h0, 1.7 * h0, 57)
        cs = np.linspace(c0 - 0.5 * h0, c0 + 0.5 * h0, 21)
        coarse, surf0 = _gap_grid(df, mf, hw, cs)
        # a finer grid about the best point; an interval reaching its edge is read on the
        # coarse one instead
        step_h, step_c = hw[1] - hw[0], cs[1] - cs[0]
        hw1 = np.linspace(max(coarse[1] - 3 * step_h, 1e-5), coarse[1] + 3 * step_h, 61)
        cs1 = np.linspace(coarse[2] - 3 * step_c, coarse[2] + 3 * step_c, 25)
        best, surf = _gap_grid(df, mf, hw1, cs1)
        rss, h, c, coef = best
        params = {"half_width_deg": float(h), "centre_deg": float(c),
                  "stiffness_ratio": float(coef[0] / K), "gauge_bias": float(coef[1])}
        for key, grid1, grid0, prof1, prof0 in (
                ("half_width_deg", hw1, hw, surf.min(axis=1), surf0.min(axis=1)),
                ("centre_deg", cs1, cs, surf.min(axis=0), surf0.min(axis=0))):
            lo, hi = _interval(grid1, prof1, n)
            if lo <= grid1[0] or hi >= grid1[-1]:
                lo, hi = _interval(grid0, prof0, n)
            # (a gap's centre trades off against a gauge bias when the band is narrow: only
            # b - K centre is well read, and the interval then spans the coarse grid)
            best_v = params[key]
            intervals[key] = (min(lo, best_v), max(hi, best_v))
        k_extra = 4
    elif mech == "gauge_bias":
        coef, rss = _lsq(np.column_stack([df, np.ones(n)]), mf)
        params = {"stiffness_ratio": float(coef[0] / K), "bias": float(coef[1])}
        k_extra = 2
    elif mech == "gauge_nonlinearity":
        m_span = float(np.max(np.abs(mf))) or 1.0
        widths = np.geomspace(m_span / 200, m_span / 2, 40)
        best, prof = None, []
        for w in widths:
            X = np.column_stack([df, np.tanh(K * df / w), np.ones(n)])
            coef, rss = _lsq(X, mf)
            prof.append(rss)
            if best is None or rss < best[0]:
                best = (rss, w, coef)
        rss, w, coef = best
        params = {"stiffness_ratio": float(coef[0] / K), "amplitude": float(coef[1]),
                  "width": float(w), "gauge_bias": float(coef[2])}
        intervals["width"] = _interval(widths, np.array(prof), n)
        k_extra = 4
    else:  # cubic
        coef, rss = _lsq(np.column_stack([df, df**3, np.ones(n)]), mf)
        params = {"stiffness_ratio": float(coef[0] / K), "k_cubic_ratio": float(coef[1] / K),
                  "gauge_bias": float(coef[2])}
        k_extra = 3
    pred = static_law(mech, params, d[hold], K)
    before = float(np.sqrt(np.mean((m[hold] - K * d[hold]) ** 2)))
    after = float(np.sqrt(np.mean((m[hold] - pred) ** 2)))
    rss0 = float(np.sum((mf - K * df) ** 2))
    aic = n * math.log(rss0 / n) - (n * math.log(max(rss, 1e-300) / n) + 2 * k_extra)
    split = ev.finding("restoring_line", "split")
    return MechanismFit(mech, params, intervals, before, after,
                        "held-out rms of the static moment", split.unit if split else "",
                        float(aic))


def flight_fitted_model(model: LinearModel, mechanism: str, parameters: Mapping[str, float],
                        evidence: Evidence, joint: str | None = None
                        ) -> tuple[LinearModel | None, tuple[str, ...]]:
    """``model`` with the flight path's named mechanism written into its joint's ``law``
    (docs/model_format.md), and notes on what could not be written.

    ``parameters`` are the fit's (or the hypothesis's) in the naming's units (angles in
    deg). A freeplay becomes a ``freeplay`` law, a cubic spring a ``cubic`` law, a friction
    a ``friction`` law whose ``smoothing_rate`` (the v_s of tanh(d' / v_s), which flight
    data at these rates do not read) is a tenth of the rate above which the level was read,
    so that the law has slid at every rate it was read at. The linear part is left as the
    analyst wrote it: the static fits' stiffness ratio holds the gauge's gain with the
    joint's stiffness, and the two are not separable from the line. A joint carries one law:
    freeplay with friction is written as its freeplay, with a note. A gauge's bias or
    nonlinearity, a delay and a missing mode are not joint elements: the model is None,
    with a note saying so."""
    j = model.joint(joint)
    p = parameters
    notes: list[str] = []
    if mechanism in ("freeplay", "freeplay_with_friction"):
        law = JointLaw("freeplay", {"half_width": math.radians(p["half_width_deg"]),
                                    "centre": math.radians(p.get("centre_deg", 0.0))})
        if mechanism == "freeplay_with_friction":
            notes.append(f"joint {j.name!r} carries one law: its freeplay is written, its "
                         f"friction ({p.get('coulomb_moment', float('nan')):.3g}) is not")
    elif mechanism.startswith("cubic"):
        law = JointLaw("cubic", {"cubic_stiffness": p["k_cubic_ratio"] * j.stiffness})
    elif mechanism == "friction" and "coulomb_moment" in p:
        fr = evidence.friction
        if fr is None:
            notes.append("the friction's level is the equivalent damping's lower bound; its "
                         "law is written with a smoothing rate of a tenth of the joint's "
                         "rate rms")
            rates = [w.rate_amplitude for w in evidence.windows
                     if math.isfinite(w.rate_amplitude) and w.rate_amplitude > 0]
            v_s = 0.1 * float(np.median(rates)) if rates else 1e-3
        else:
            v_s = 0.1 * fr.threshold_rate
            if fr.rate == "surface":
                notes.append("the friction follows the surface's rate (a hinge bearing), not "
                             "the joint's: the model's joint carries it on the joint's rate, "
                             "which differs from it only while the command moves")
        law = JointLaw("friction", {"level": max(float(p["coulomb_moment"]), 0.0),
                                    "smoothing_rate": v_s})
    elif mechanism == "friction":
        return None, ("the friction has no level to write (none was read): no fitted model "
                      "is written",)
    else:
        return None, (f"{mechanism} is not an element of joint {j.name!r} (an output map, a "
                      "delay or a missing mode): no fitted model is written",)
    nj = replace(j, law=law)
    meta = dict(model.meta)
    meta["description"] = (str(meta.get("description", "")) + f" + {mechanism} fitted by "
                           "lco explain (flight path)").strip(" +")
    return replace(model, joints=tuple(nj if x is j else x for x in model.joints), meta=meta,
                   name=f"{model.name}+{mechanism}"), tuple(notes)


def fit_friction(ev: Evidence, hyp: Hypothesis) -> MechanismFit | None:
    """A named friction's fit from the gauge against the rate's sign (``ev.friction``): the
    level with its 95 % interval (1.96 standard errors allowing for serial correlation),
    the held-out rms of the gauge beyond ``K d`` on the fast samples before (the stiffness
    and viscous terms refitted, no friction) and after (with the level, all fitted on the
    other blocks), and ΔAIC of the level on the fitting blocks. None for another
    mechanism, without a significant reading (z < 3, as the naming), or with too few fast
    samples to hold half out."""
    fr = ev.friction
    # the same gate as the naming's: a reading that is not significant is not the level
    if hyp.mechanism != "friction" or fr is None or not math.isfinite(fr.level_fit_half) \
            or not fr.z >= 3:
        return None
    lo, hi = fr.level - 1.96 * fr.level_se, fr.level + 1.96 * fr.level_se
    split = ev.finding("restoring_line", "split")
    # before: the stiffness and viscous terms refitted with no friction (the gain from
    # them alone is the null's, not the friction's)
    return MechanismFit("friction", {"coulomb_moment": fr.level},
                        {"coulomb_moment": (lo, hi)}, fr.held_out_rms(0.0),
                        fr.held_out_rms(fr.level_fit_half),
                        "held-out rms of the gauge beyond K d (fast samples, filtered)",
                        split.unit if split else "", fr.delta_aic)


_OVER = 16  # the fine grid's points per Welch bin


@functools.lru_cache(maxsize=4)  # the same kernel for every likelihood evaluation
def _hann_kernel(n_bins: int = 4) -> np.ndarray:
    """A Hann-windowed segment's power response, on a grid of 1/_OVER bin over +-n_bins
    bins, normalised to sum 1: how a Welch bin sees the frequencies about it (in bin
    units, nearly the same for any segment length)."""
    n = 256
    w = np.hanning(n)
    W = np.abs(np.fft.fft(w, n * _OVER)) ** 2
    W = np.fft.fftshift(W)
    mid = W.size // 2
    k = W[mid - n_bins * _OVER: mid + n_bins * _OVER + 1] / W[mid - n_bins * _OVER:
                                                              mid + n_bins * _OVER + 1].sum()
    k.setflags(write=False)  # shared by the cache
    return k


def _resonance(f: np.ndarray, f_e: float, zeta: float) -> np.ndarray:
    """|1 / (1 - x^2 + 2 j zeta x)|^2, x = f / f_e, as Welch bins at ``f`` see it (the mode
    can be narrower than a bin): averaged through the Hann segment's power response."""
    df = float(f[1] - f[0])
    kern = _hann_kernel()
    half = (kern.size - 1) // 2
    nu = (f[0] - half * df / _OVER) + np.arange((f.size - 1) * _OVER + kern.size) * df / _OVER
    x = nu / f_e
    fine = 1.0 / ((1 - x * x) ** 2 + (2 * zeta * x) ** 2)
    return np.convolve(fine, kern[::-1], mode="valid")[::_OVER][: f.size]


def _mode_deviance(r: np.ndarray, k: np.ndarray, e: np.ndarray) -> np.ndarray:
    """Whittle deviance of Welch ratios ``r`` (bins x outputs) with ``k`` segments against
    their expectation ``e``: 2 k (r/e - log(r/e) - 1), 0 where they agree."""
    q = np.maximum(r, 1e-300) / e
    return 2.0 * k * (q - np.log(q) - 1.0)


def fit_missing_mode(ev: Evidence, hyp: Hypothesis) -> MechanismFit | None:
    """A named missing mode's fit to the windows' residual spectra (measured over fitted,
    each output): an added resonance, ``1 + a_k |L(f; f_e, zeta)|^2`` per output ``k``,
    fitted by Whittle likelihood (Gamma-distributed Welch ratios) on alternate windows and
    measured on the others as the deviance per bin before (the model: ratio 1) and after;
    the frequency's 95 % interval by profile likelihood; ΔAIC on the fitting windows. The
    resonance sits on a smooth fitted spectrum (the mode is away from the modelled ones),
    so its height ``a_k`` is relative to it. None for another mechanism or with fewer than
    two windows."""
    from scipy import optimize

    if hyp.mechanism != "missing_mode" or "frequency_hz" not in hyp.parameters:
        return None
    ws = [w.fit for w in ev.windows if w.fit.ratio is not None]
    if len(ws) < 2:
        return None
    f = ws[0].f_hz
    ws = [w for w in ws if w.f_hz.shape == f.shape and np.allclose(w.f_hz, f)]
    R = np.array([w.ratio for w in ws])  # windows x bins x outputs
    K = np.array([float(w.n_segments) for w in ws])[:, None, None]
    fit_w = np.arange(len(ws)) % 2 == 0
    f0 = float(hyp.parameters["frequency_hz"])
    n_out = R.shape[2]
    df = float(f[1] - f[0])

    def expect(theta):
        lf, lz = theta[:2]
        a = np.exp(theta[2:])
        return 1.0 + _resonance(f, math.exp(lf), math.exp(lz))[:, None] * a[None, :]

    def nll(theta, sel):
        e = expect(theta)[None]
        return float(np.sum(K[sel] * (np.log(e) + R[sel] / e)))

    peak = np.max(R[fit_w][:, np.abs(f - f0) <= 1.5 * df + 1e-9], axis=(0, 1)) \
        if np.any(np.abs(f - f0) <= 1.5 * df + 1e-9) else np.ones(n_out)
    a0 = np.log(np.maximum(peak - 1.0, 1e-3) * (2 * 0.03) ** 2)
    bounds = [(math.log(max(f0 - 3 * df, f[0])), math.log(min(f0 + 3 * df, f[-1]))),
              (math.log(0.002), math.log(0.3))] + [(math.log(1e-8), math.log(1e3))] * n_out
    best = None
    for z0 in (0.005, 0.03):
        th0 = np.concatenate([[math.log(f0), math.log(z0)], a0 + 2 * math.log(z0 / 0.03)])
        th0 = np.clip(th0, [b[0] for b in bounds], [b[1] for b in bounds])
        res = optimize.minimize(nll, th0, args=(fit_w,), method="L-BFGS-B", bounds=bounds)
        if best is None or res.fun < best.fun:
            best = res
    th = best.x
    # the frequency's profile: the rest refitted at each frequency on a grid of a tenth of
    # a bin about the fit
    f_fit = math.exp(best.x[0])
    grid = np.clip(f_fit + df * np.linspace(-1.5, 1.5, 31), math.exp(bounds[0][0]),
                   math.exp(bounds[0][1]))
    prof = []
    for fg in grid:
        b2 = [(math.log(fg), math.log(fg))] + bounds[1:]
        t0 = th.copy()
        t0[0] = math.log(fg)
        prof.append(optimize.minimize(nll, t0, args=(fit_w,), method="L-BFGS-B",
                                      bounds=b2).fun)
    prof = np.array(prof)
    # The Whittle likelihood takes the bins as independent Gamma variates; the residual
    # spectrum holds more than the mode (the deviance per bin left on the fitting windows
    # is well above its 1), so the profile's rise is scaled by that dispersion (a
    # quasi-likelihood interval, McCullagh & Nelder 1989, section 9.2).
    e_fit = expect(th)[None]
    disp = max(float(np.mean(_mode_deviance(R[fit_w], K[fit_w], e_fit))), 1.0)
    ok = prof <= prof.min() + 1.92 * disp
    f_e = math.exp(th[0])
    interval = (float(min(grid[ok].min(), f_e)), float(max(grid[ok].max(), f_e)))
    test = ~fit_w
    e1 = expect(th)[None]
    before = float(np.mean(_mode_deviance(R[test], K[test], np.ones_like(e1))))
    after = float(np.mean(_mode_deviance(R[test], K[test], e1)))
    nll0 = float(np.sum(K[fit_w] * R[fit_w]))  # e = 1
    # (the likelihood ratio over the same dispersion: a quasi-AIC)
    aic = 2.0 * (nll0 - best.fun) / disp - 2.0 * (2 + n_out)
    return MechanismFit("missing_mode", {"frequency_hz": f_e,
                                         "damping_ratio": math.exp(th[1])},
                        {"frequency_hz": interval}, before, after,
                        "held-out Whittle deviance per bin of the residual spectrum", "",
                        float(aic))


def fit_delay(ev: Evidence, hyp: Hypothesis, group_bins: int = 3) -> MechanismFit | None:
    """A named command-path delay fitted held out on the command transfer's coherent bins:
    the phase's slope -2 pi f tau fitted on alternate groups of ``group_bins`` frequency
    bins and the weighted rms phase residual measured on the others, before (tau 0) and
    after; a 95 % interval of 1.96 standard errors (a delete-one-group jackknife over the
    fitting groups); ΔAIC on the fitting groups (a frequency's bins across the outputs
    counted once). None for another mechanism or
    without the transfer's bins."""
    tr = ev.transfer
    if hyp.mechanism != "command_delay" or tr is None or tr.f_hz.size < 8:
        return None
    g = (np.floor(tr.f_hz / (group_bins * tr.df_hz)).astype(np.int64) % 2) == 0
    if g.sum() < 4 or (~g).sum() < 4:
        return None
    X, ph, w = -2 * np.pi * tr.f_hz, tr.phase_rad, tr.weight
    tau = float(np.sum(w[g] * X[g] * ph[g]) / np.sum(w[g] * X[g] ** 2))

    def wrms(res, sel):
        return math.sqrt(float(np.sum(w[sel] * res[sel] ** 2) / np.sum(w[sel])))

    before, after = wrms(ph, ~g), wrms(ph - X * tau, ~g)
    res_f = ph - X * tau
    # the error by a delete-one-group jackknife over the fitting groups: neighbouring bins
    # of a Hann segment are correlated, and the phase holds model error besides noise
    # (the weights' own scatter would make the interval too narrow)
    gid = np.floor(tr.f_hz / (group_bins * tr.df_hz)).astype(np.int64)
    groups = np.unique(gid[g])
    if groups.size >= 3:
        taus = np.array([np.sum((w * X * ph)[g & (gid != k)])
                         / np.sum((w * X * X)[g & (gid != k)]) for k in groups])
        se = math.sqrt((groups.size - 1) / groups.size
                       * float(np.sum((taus - taus.mean()) ** 2)))
    else:
        s2 = float(np.sum(w[g] * res_f[g] ** 2) / np.sum(w[g])) * tr.n_outputs
        se = math.sqrt(s2 / float(np.sum(X[g] ** 2 * w[g] / np.mean(w[g]))) + 1e-12)
    # the weighted sums as a Gaussian likelihood with the residual's own scale, the bins
    # counted at one per frequency
    n = g.sum() / tr.n_outputs
    rss0 = float(np.sum(w[g] * ph[g] ** 2))
    rss1 = float(np.sum(w[g] * res_f[g] ** 2))
    aic = float(n * math.log(rss0 / rss1) - 2) if rss1 > 0 else float("nan")
    return MechanismFit("command_delay", {"delay_s": tau}, {"delay_s": (tau - 1.96 * se,
                                                                      tau + 1.96 * se)},
                        before, after,
                        "held-out weighted rms phase of the command transfer over the model's",
                        "rad", aic)


@dataclass(frozen=True)
class WindowPrediction:
    """What a fitted law predicts for one quiet window, in the spectral fit's terms: the
    joint's equivalent stiffness over nominal ``psi`` and added loss factor ``eta`` (its
    statistical linearisation at the window's slow displacements and vibration), the
    joint mode's frequency (Hz) and damping ratio they give, and the window's spectral
    likelihood with the joint held there: ``share_of_gain`` is (nominal - this) / (nominal
    - free), 1 where the law explains all that a free joint stiffness and damping would,
    0 where it explains nothing, negative where it is worse than the analyst's joint."""

    t_start_ns: int
    moment_mean: float
    psi: float
    eta: float
    mode_hz: float
    mode_damping: float
    # the window's spectral likelihood (negative log) with the joint held there, and the
    # share of the free joint's gain over the nominal one that this recovers
    nll: float = float("nan")
    share_of_gain: float = float("nan")


_GH_X, _GH_W = np.polynomial.hermite.hermgauss(48)


def equivalent_joint(mechanism: str, parameters: Mapping[str, float], d_slow: np.ndarray,
                     sigma_d: float, sigma_v: float, omega_j: float, stiffness: float,
                     v_s: float) -> tuple[float, float]:
    """The statistical linearisation of a joint law under a Gaussian vibration (Roberts &
    Spanos 1990, ch. 5; Caughey 1963): ``psi`` = E[f'(d)] / K over the vibration (rms
    ``sigma_d``) about each slow displacement of ``d_slow`` (rad), averaged over them,
    and ``eta`` = E[g'(v)] omega_j / K for a friction g(v) = F tanh(v / v_s) under a rate
    of rms ``sigma_v``. A freeplay of half-width delta about its centre c: psi = 1 -
    P(|d - c| < delta); a cubic k3 = r K: psi = 1 + 3 r (sigma^2 + mu^2); friction adds
    eta. Parameters in the naming's units (angles in deg, moments in the joint's). A
    mechanism with no joint law gives (1, 0)."""
    from scipy.special import erf

    mu = np.asarray(d_slow, float)
    if mu.size == 0 or not (sigma_d > 0):
        return float("nan"), float("nan")
    p = parameters
    psi, eta = 1.0, 0.0
    if mechanism in ("freeplay", "freeplay_with_friction") and "half_width_deg" in p:
        delta = math.radians(p["half_width_deg"])
        x = mu - math.radians(p.get("centre_deg", 0.0))
        s = math.sqrt(2.0) * sigma_d
        inside = 0.5 * (erf((delta - x) / s) + erf((delta + x) / s))
        psi = float(np.mean(1.0 - inside))
    elif mechanism.startswith("cubic") and "k_cubic_ratio" in p:
        psi = float(np.mean(1.0 + 3.0 * p["k_cubic_ratio"] * (sigma_d**2 + mu**2)))
    if mechanism in ("friction", "freeplay_with_friction") and "coulomb_moment" in p:
        if sigma_v > 0 and v_s > 0:
            # E[g'(v)] by Stein's identity, E[v g(v)] / sigma_v^2: a smooth integrand
            # (g' itself is a spike of width v_s that the quadrature's nodes can miss)
            v = math.sqrt(2.0) * sigma_v * _GH_X
            vg = v * p["coulomb_moment"] * np.tanh(v / v_s)
            c_eq = float(np.sum(_GH_W * vg) / math.sqrt(math.pi)) / sigma_v**2
            eta = c_eq * omega_j / stiffness
        else:
            eta = float("nan")
    return psi, eta
