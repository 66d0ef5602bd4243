"""Modal identification against independent references: Au's uncertainty law (ambient), the
Cramér–Rao bound computed at the true parameters (decays), Routh–Hurwitz and the aeroelastic
model's own flutter point (Zimmerman–Weissenburger margin)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from simulator import load_scenario
from simulator.flutter import flutter_point, modal_eigs
from telemetry_tools.modal_id import (au_uncertainty, fit_ambient_mode, fit_decay,
                                      flutter_margin, ssi_cov)


def ambient_acceleration(rng, modes, T_s, fs=100.0, fs_hi=1000.0, noise=0.05):
    """Acceleration of uncoupled modes [(f_hz, zeta, gain)] under white forcing: exact
    discrete poles at ``fs_hi`` (zero-order hold), then decimated to ``fs``, plus white
    measurement noise of ``noise`` times the response rms."""
    n = int(T_s * fs_hi) + 4000
    y = np.zeros(n)
    for f_hz, zeta, gain in modes:
        w = 2 * math.pi * f_hz
        A = np.array([[0.0, 1.0], [-w * w, -2 * zeta * w]])
        sysd = signal.cont2discrete((A, np.array([[0.0], [1.0]]),
                                     np.array([[-w * w, -2 * zeta * w]]), np.array([[1.0]])),
                                    1 / fs_hi, method="zoh")
        b, a = signal.ss2tf(*sysd[:4])
        y += gain * signal.lfilter(b[0], a, rng.standard_normal(n))
    y = signal.decimate(y[4000:], int(fs_hi / fs), ftype="fir", zero_phase=True)
    return y + noise * np.std(y) * rng.standard_normal(len(y))


def test_ssi_cov_finds_both_modes_of_a_two_mode_response():
    rng = np.random.default_rng(11)
    y = ambient_acceleration(rng, [(8.0, 0.02, 1.0), (21.0, 0.03, 0.7)], 120.0)
    poles = ssi_cov(y, 100.0, orders=(4, 6, 8, 10, 12))
    for f0, z0 in ((8.0, 0.02), (21.0, 0.03)):
        p = min(poles, key=lambda p: abs(p.frequency_hz - f0))
        assert p.frequency_hz == pytest.approx(f0, rel=0.01)
        assert p.damping_ratio == pytest.approx(z0, rel=0.4)


def test_ambient_damping_attains_aus_uncertainty_law():
    """Au (2014), Uncertainty law in ambient modal identification, Part I, MSSP 48:
    c.o.v.(zeta) -> 1/sqrt(2 pi zeta f T) for a wide band. Sixty seeded 60 s records of a
    10 Hz, 2 % mode: the spread of the estimates is that of the law (the band factor of a
    +-20 zeta band adds about 10 %), the stated sigma matches the spread, about 95 % of the
    estimates lie within 2 sigma, and the frequency is within 0.5 % in at least 95 % of them
    (Au's law itself gives sigma_f = 0.23 % here, so no estimator can do it in all)."""
    rng = np.random.default_rng(2024)
    f0, z0, T = 10.0, 0.02, 60.0
    fits = []
    for _ in range(60):
        y = ambient_acceleration(rng, [(f0, z0, 1.0)], T)
        poles = ssi_cov(y, 100.0, orders=(2, 4, 6, 8, 10))
        p = min(poles, key=lambda p: abs(p.frequency_hz - f0))
        fits.append(fit_ambient_mode(y, 100.0, p.frequency_hz, p.damping_ratio))
    z = np.array([f.damping_ratio for f in fits])
    f = np.array([f.frequency_hz for f in fits])
    s_z = np.array([f.sigma_damping_ratio for f in fits])
    _, sz_au = au_uncertainty(f0, z0, T)
    assert 0.8 < np.std(z) / sz_au < 1.35
    assert abs(np.mean(z) - z0) < 0.4 * sz_au
    assert 0.8 < np.std(z) / np.mean(s_z) < 1.25
    assert np.mean(np.abs(z - z0) <= 2 * s_z) >= 0.9
    assert np.mean(np.abs(f / f0 - 1) <= 0.005) >= 0.95
    assert fits[0].sigma_damping_au == pytest.approx(au_uncertainty(
        fits[0].frequency_hz, fits[0].damping_ratio, T)[1])


def test_ambient_fit_beats_ssi_alone():
    """The likelihood refinement is what reaches Au's law: SSI-cov poles scatter more."""
    rng = np.random.default_rng(7)
    z_ssi, z_ml = [], []
    for _ in range(30):
        y = ambient_acceleration(rng, [(10.0, 0.02, 1.0)], 60.0)
        p = min(ssi_cov(y, 100.0, orders=(2, 4, 6, 8, 10)), key=lambda p: abs(p.frequency_hz - 10))
        z_ssi.append(p.damping_ratio)
        z_ml.append(fit_ambient_mode(y, 100.0, p.frequency_hz, p.damping_ratio).damping_ratio)
    assert np.std(z_ml) < np.std(z_ssi)


def _crb_at_truth(A, f, z, ph, fs, n, sigma):
    """Cramér–Rao bound of (A, f, zeta, phase, offset) for a damped sine in white noise,
    evaluated at the true parameters (independent of any fit)."""
    t = np.arange(n) / fs

    def model(p):
        a, fr, ze, phi, c = p
        w = 2 * math.pi * fr
        return a * np.exp(-ze * w * t) * np.cos(w * math.sqrt(1 - ze * ze) * t + phi) + c

    p0 = np.array([A, f, z, ph, 0.0])
    J = np.empty((n, 5))
    for i in range(5):
        h = 1e-6 * max(abs(p0[i]), 1e-3)
        d = np.zeros(5)
        d[i] = h
        J[:, i] = (model(p0 + d) - model(p0 - d)) / (2 * h)
    return np.sqrt(np.diag(np.linalg.inv(J.T @ J)) * sigma**2), model(p0)


def test_decay_damping_within_twice_the_cramer_rao_bound():
    rng = np.random.default_rng(99)
    fs, n, f0, z0, sigma = 200.0, 400, 12.0, 0.03, 0.05
    crb, clean = _crb_at_truth(1.0, f0, z0, 0.3, fs, n, sigma)
    fits = [fit_decay(clean + sigma * rng.standard_normal(n), fs) for _ in range(60)]
    z = np.array([f.damping_ratio for f in fits])
    f = np.array([f.frequency_hz for f in fits])
    s_z = np.array([f.sigma_damping_ratio for f in fits])
    assert np.std(z) <= 2 * crb[2]
    assert abs(np.mean(z) - z0) < 2 * crb[2] / math.sqrt(len(z)) * 3
    assert np.mean(s_z) == pytest.approx(crb[2], rel=0.15)  # the stated sigma is the bound
    assert np.mean(np.abs(z - z0) <= 2 * s_z) >= 0.9
    assert np.max(np.abs(f / f0 - 1)) < 0.005


def test_decay_fit_returns_none_for_a_flat_record():
    assert fit_decay(np.zeros(50), 200.0) is None


def test_flutter_margin_is_the_routh_determinant():
    """F = 0 exactly when one mode is undamped; positive for two damped modes."""
    assert flutter_margin(10.0, 0.0, 15.0, 0.03) == pytest.approx(0.0, abs=1e-6)
    assert flutter_margin(10.0, 0.02, 15.0, 0.03) > 0
    assert flutter_margin(10.0, -0.01, 15.0, 0.03) < 0


@pytest.mark.parametrize("scale", [0.3, 0.1, 0.0])
def test_flutter_margin_trend_predicts_the_models_flutter_point(scale):
    """Zimmerman & Weissenburger (1964): the margin of a binary flutter mechanism is close to
    quadratic in dynamic pressure, so a quadratic through points at 20-70 % of the flutter
    dynamic pressure extrapolates to it; here within 5 % of the aeroelastic model's own
    flutter point (scenario (b)'s tailplane, hinge stiffness scaled)."""
    s = load_scenario("ht_clearance_lco").structure
    rho = 0.8
    fp = flutter_point(s, rho, 800.0, hinge_stiffness_scale=scale)
    q_f = 0.5 * rho * fp.speed_mps**2
    qs = np.linspace(0.2, 0.7, 8) * q_f
    F = []
    for q in qs:
        ev = modal_eigs(s, math.sqrt(2 * q / rho), rho, scale)
        fr, ze = np.abs(ev) / (2 * math.pi), -ev.real / np.abs(ev)
        F.append(flutter_margin(fr[0], ze[0], fr[1], ze[1]))
    roots = np.roots(np.polyfit(qs, F, 2))
    roots = roots[np.isreal(roots)].real
    q_pred = roots[roots > qs[-1]].min()
    assert q_pred == pytest.approx(q_f, rel=0.05)


def test_decay_bound_in_turbulence_uses_the_ambient_level_before_the_rap():
    """A rap's decay (20x the ambient rms) on top of the same mode's random response, as in
    flight in turbulence. The fit absorbs part of that response, so a bound from the
    residual understates the scatter (by about 1.5x here); with the noise level taken from
    the 15 s before the rap, the stated sigma matches the scatter of 100 seeded decays and
    about 95 % fall within 2 sigma."""
    from telemetry_tools.modal_id import fit_decay_modes

    rng = np.random.default_rng(2024)
    fs, f0, z0 = 100.0, 10.0, 0.03
    w = 2 * math.pi * f0
    t = np.arange(300) / fs
    rows = []
    for _ in range(100):
        y = ambient_acceleration(rng, [(f0, z0, 1.0)], 18.0, fs=fs)
        rap = 20 * np.std(y) * np.exp(-z0 * w * t) * np.cos(
            w * math.sqrt(1 - z0 * z0) * t + rng.uniform(0, 2 * math.pi))
        seg = (y[1500:1800] + rap)[:, None]
        a = fit_decay_modes(seg, fs, [(1.02 * f0, 0.04)], bands_hz=[(7, 13)],
                            noise=y[:1500, None])[0]
        b = fit_decay_modes(seg, fs, [(1.02 * f0, 0.04)], bands_hz=[(7, 13)])[0]
        rows.append((a.damping_ratio, a.sigma_damping_ratio, b.sigma_damping_ratio,
                     a.frequency_hz))
    z, s_amb, s_res, f = np.array(rows).T
    spread = np.std(z - z0)
    assert 0.8 < spread / np.mean(s_amb) < 1.25
    assert spread / np.mean(s_res) > 1.25  # the residual alone understates it
    assert np.mean(np.abs(z - z0) <= 2 * s_amb) >= 0.88
    assert abs(np.mean(z) - z0) < 3 * spread / math.sqrt(len(z))
    assert np.max(np.abs(f / f0 - 1)) < 0.015


def test_a_decay_that_does_not_stand_out_of_the_random_response_is_not_used():
    """Issue 11, row 2: a "decay" window after a sweep that ended far above the mode holds
    only the mode's random response, and a weak rap's decay (5x the ambient rms) is held up
    by the random response under it; fitted as free decays they gave damping far below the
    truth. Both are refused (None) against the ambient record before the excitation; a rap
    at 20x is used, and its damping is within 2 sigma of the truth as often as honest
    2-sigma intervals would be (binomial, 60 seeded trials), while the 5x rap's estimates
    would sit low."""
    from telemetry_tools.modal_id import fit_decay_modes

    rng = np.random.default_rng(77)
    fs, f0, z0 = 100.0, 10.0, 0.025
    w = 2 * math.pi * f0
    t = np.arange(300) / fs
    refused = used_ok = low_bias = 0
    for _ in range(60):
        y = ambient_acceleration(rng, [(f0, z0, 1.0)], 18.0, fs=fs)
        kw = dict(bands_hz=[(7, 13)], noise=y[:1500, None])
        phase = rng.uniform(0, 2 * math.pi)
        rap = np.std(y) * np.exp(-z0 * w * t) * np.cos(w * math.sqrt(1 - z0 ** 2) * t + phase)
        none = fit_decay_modes(y[1500:1800, None], fs, [(f0, 0.04)], **kw)[0]
        weak = fit_decay_modes((y[1500:1800] + 5 * rap)[:, None], fs, [(f0, 0.04)], **kw)[0]
        strong = fit_decay_modes((y[1500:1800] + 20 * rap)[:, None], fs, [(f0, 0.04)], **kw)[0]
        refused += none is None and weak is None
        used_ok += strong is not None and abs(strong.damping_ratio - z0) <= \
            2 * strong.sigma_damping_ratio
        free = fit_decay_modes((y[1500:1800] + 5 * rap)[:, None], fs, [(f0, 0.04)],
                               min_ambient_ratio=0.0, **kw)[0]
        low_bias += free is not None and free.damping_ratio < z0
    from scipy.stats import binom

    assert refused == 60
    # 2-sigma intervals cover 95.4 %: at least the count 60 honest trials reach 99 % of
    # the time
    assert used_ok >= binom.ppf(0.01, 60, 0.954)
    # why the weak ones are refused: they come out low, more often below the truth than
    # an unbiased estimate would put there 95 % of the time (one-sided binomial test)
    assert low_bias > binom.ppf(0.95, 60, 0.5)


def test_ambient_sigma_holds_under_patchy_forcing():
    """Issue 11: forcing whose intensity drifts within the 30 s window (log-normal, 0.7 in
    log, correlated over 4 s, as patchy turbulence) spreads each FFT ordinate's power into
    its neighbours; the Fisher information of the Whittle fit then overstated the
    precision. With the quasi-likelihood dispersion of the residuals, the damping of 80
    seeded windows is within 2 sigma of the truth in >= 88 % of them; under stationary
    forcing the dispersion stays near 1 (the stated sigma is not inflated)."""
    from telemetry_tools.modal_id import _dispersion, fit_ambient_mode

    rng = np.random.default_rng(606)
    fs, f0, z0, T = 100.0, 10.0, 0.02, 30.0
    hits, n_fit, disp = 0, 0, []
    for _ in range(80):
        n_hi = int(T * 1000) + 4000
        slow = signal.lfilter([1 - math.exp(-1 / 4000.0)], [1, -math.exp(-1 / 4000.0)],
                              rng.standard_normal(n_hi))
        slow *= 0.7 / np.std(slow)
        w = 2 * math.pi * f0
        A = np.array([[0.0, 1.0], [-w * w, -2 * z0 * w]])
        sysd = signal.cont2discrete((A, np.array([[0.0], [1.0]]),
                                     np.array([[-w * w, -2 * z0 * w]]), np.array([[1.0]])),
                                    1e-3, method="zoh")
        b, a = signal.ss2tf(*sysd[:4])
        y = signal.lfilter(b[0], a, rng.standard_normal(n_hi) * np.exp(slow))
        y = signal.decimate(y[4000:], 10, ftype="fir", zero_phase=True)
        fit = fit_ambient_mode(y, fs, f0 * 1.02, 0.03, band_hz=(7, 13))
        if fit is None:
            continue
        n_fit += 1
        hits += abs(fit.damping_ratio - z0) <= 2 * fit.sigma_damping_ratio
    assert n_fit >= 75 and hits / n_fit >= 0.88
    for _ in range(20):
        disp.append(_dispersion(rng.exponential(1.0, 200) - 1.0))
    assert np.median(disp) < 1.25


def test_ambient_sigma_covers_the_floor_skirt_trade_off_in_a_narrow_band(monkeypatch):
    """Issue 11 (ambient damping within 2 sigma in >= 90 %): in a band only +-2 half-power
    widths wide (+-10 % of f at zeta = 5 %), a flat floor and the mode's skirts trade off,
    and the positive floor's estimate piles up against zero: the damping comes out ~15 %
    low while the Fisher sigma of the one model does not show it (2 sigma covered the
    truth in 83-84 % of the windows below). The reference is the Whittle model itself:
    FFT ordinates drawn as independent exponentials about the exact acceleration PSD of
    the mode (plus a floor of 3 % of the peak in the second case), so any shortfall is the
    estimator's. With the sigma widened by the distance to the fit without a floor, as far
    as it stands out of sampling noise (Akaike-weighted), coverage is >= 88 % in both; the
    estimate is still the one with the floor left free (low), and no sigma is below that
    fit's own (the second fit can only widen it)."""
    from telemetry_tools import modal_id
    from telemetry_tools.modal_id import _modal_psd, fit_ambient_mode

    score = modal_id._score

    def one_model(p, free, *args):  # the fit without a floor fails: the one model's sigma
        p, nll = score(p, free, *args)
        return (p, nll) if 3 in free else (p, math.inf)

    fs, n, f0, z0 = 100.0, 3000, 10.0, 0.05
    f = np.fft.rfftfreq(n, 1 / fs)
    for floor_rel in (0.0, 0.03):
        mean = _modal_psd(f + 1e-12, f0, z0, "acceleration")
        mean = mean + floor_rel * mean.max()
        rng = np.random.default_rng(11)
        z, s, s1 = [], [], []
        for _ in range(200):
            amp = np.sqrt(mean * n * fs * rng.exponential(size=len(f)))
            spec = amp * np.exp(1j * rng.uniform(0, 2 * np.pi, len(f)))
            spec[0] = 0.0
            x = np.fft.irfft(spec, n)
            fit = fit_ambient_mode(x, fs, f0, z0, band_hz=(9.0, 11.0))
            if fit is None:
                continue
            with monkeypatch.context() as m:
                m.setattr(modal_id, "_score", one_model)
                alone = fit_ambient_mode(x, fs, f0, z0, band_hz=(9.0, 11.0))
            assert alone.damping_ratio == fit.damping_ratio  # the estimate is unchanged
            z.append(fit.damping_ratio)
            s.append(fit.sigma_damping_ratio)
            s1.append(alone.sigma_damping_ratio)
        z, s, s1 = np.array(z), np.array(s), np.array(s1)
        assert len(z) >= 195
        assert np.all(s >= s1 * (1 - 1e-12))
        assert np.mean(np.abs(z - z0) <= 2 * s) >= 0.88, (floor_rel, np.mean(np.abs(z - z0) <= 2 * s))
        assert np.mean(np.abs(z - z0) <= 2 * s1) < 0.86  # what the one model's sigma gave
