"""The friction level read from the gauge against the sign of the rate
(``telemetry_tools.explain._friction``), on records whose friction is known exactly: a
joint driven by a swept command plus a random vibration, its moment ``K d + F law(v)``
read with white noise on the gauge and on the position."""

import math

import numpy as np
import pytest
from scipy import signal

from telemetry_tools.errors import ValidationError
from telemetry_tools.explain._friction import rate_noise_rms, sliding_friction

RATE = 1000.0
BAND = (4.0, 60.0)
K = 2.0e4  # N·m/rad


def _record(seed, level=0.0, follows="joint", law="sign", v_s=2e-3, n=30000,
            pos_noise=7e-5, gauge_noise=2.0):
    """A joint (displacement ``d`` = surface - command) under a log sweep of the command
    and a band-limited random vibration; the friction follows the joint's rate or the
    surface's. Returns measured (d, surface, m) and the true joint rate."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    # the surface lags the swept command (its actuator spring flexes), plus turbulence
    ph = 2 * np.pi * 3.0 * 6.0 / math.log(10.0) * (10.0 ** (t / 6.0) - 1)
    on = t < 6.0
    cmd = np.where(on, 2e-3 * np.sin(ph), 0.0)
    sos = signal.butter(2, (8.0, 25.0), "bandpass", fs=RATE, output="sos")
    turb = signal.sosfiltfilt(sos, rng.standard_normal(n))
    turb *= 1.5e-4 / np.std(turb)
    d = np.where(on, 4e-4 * np.sin(ph - 0.6), 0.0) + turb
    surface = d + cmd
    v = {"joint": np.gradient(d) * RATE, "surface": np.gradient(surface) * RATE}[follows]
    f = np.sign(v) if law == "sign" else np.tanh(v / v_s)
    m = K * d + level * f + gauge_noise * rng.standard_normal(n)
    noise = pos_noise * rng.standard_normal(n)
    return d + noise, surface + noise, m


def test_rate_noise_matches_white_noise_through_the_same_filters():
    rng = np.random.default_rng(3)
    x = 1e-4 * rng.standard_normal(200000)
    sos = signal.butter(2, BAND, "bandpass", fs=RATE, output="sos")
    measured = float(np.std(np.gradient(signal.sosfiltfilt(sos, x)) * RATE))
    assert rate_noise_rms(x, RATE, BAND, sos) == pytest.approx(measured, rel=0.05)
    # a recording too slow for a noise-only range above its band
    assert math.isnan(rate_noise_rms(x, 150.0, (4.0, 30.0),
                                     signal.butter(2, (4.0, 30.0), "bandpass", fs=150.0,
                                                   output="sos")))


@pytest.mark.parametrize("follows", ["joint", "surface"])
def test_level_and_where_it_sits(follows):
    d, s, m = _record(11, level=4.0, follows=follows)
    fr = sliding_friction(d, s, m, K, RATE, BAND)
    assert fr is not None and fr.rate == follows
    # a few per cent low: the regression's filter spreads the signs misread near zero
    # rate (where the noise is) onto the fast samples
    assert fr.level == pytest.approx(4.0, rel=0.08)
    # the friction shows as a step in the residual across zero rate
    lo, hi = np.nanmean(fr.r_bins[:4]), np.nanmean(fr.r_bins[-4:])
    assert hi - lo > 4.0


def test_held_out_the_true_level_fits_best():
    d, s, m = _record(13, level=4.0)
    fr = sliding_friction(d, s, m, K, RATE, BAND)
    levels = np.linspace(0.0, 8.0, 81)
    rms = np.array([fr.held_out_rms(x) for x in levels])
    # the held-out misfit, a parabola in the level, is least near the truth, and the
    # level fitted on the other half is near that least
    assert levels[np.argmin(rms)] == pytest.approx(4.0, abs=0.4)
    assert fr.level_fit_half == pytest.approx(4.0, rel=0.1)
    assert fr.held_out_rms(fr.level_fit_half) < fr.held_out_rms(0.0) < fr.misfit_analyst
    assert fr.delta_aic > 10


def test_a_regularised_law_reads_its_sliding_level():
    # tanh(v / v_s) with v_s well below the noise threshold: the fast samples slide
    d, s, m = _record(12, level=4.0, law="tanh", v_s=2e-3)
    fr = sliding_friction(d, s, m, K, RATE, BAND)
    assert fr.threshold_rate > 3 * 2e-3
    assert fr.level == pytest.approx(4.0, rel=0.1)


def test_no_friction_reads_zero_within_its_error_and_the_error_is_honest():
    levels, ses = [], []
    for seed in range(12):
        d, s, m = _record(100 + seed)
        # the surface's rate as the joint's (the command outside the joint), so that the
        # choice of rate, which favours the noisier reading, does not widen the scatter
        fr = sliding_friction(d, d, m, K, RATE, BAND)
        levels.append(fr.level)
        ses.append(fr.level_se)
    levels, ses = np.array(levels), np.array(ses)
    assert np.all(np.abs(levels) < 4 * ses)
    # with the choice of rate made: still nothing
    d, s, m = _record(99)
    fr = sliding_friction(d, s, m, K, RATE, BAND)
    assert abs(fr.level) < 4 * fr.level_se
    # the serial-correlation-aware standard error against the scatter over seeds (an
    # i.i.d. reading of the filtered residuals would be several times too small)
    ratio = float(np.std(levels, ddof=1) / np.mean(ses))
    assert 0.6 < ratio < 1.6, ratio


def test_too_quiet_a_record_gives_none():
    rng = np.random.default_rng(5)
    n = 20000
    d = 1e-6 * rng.standard_normal(n)  # all noise: no rate stands clear of it
    assert sliding_friction(d, d, K * d, K, RATE, BAND) is None


def test_bad_input_names_what_is_wrong():
    x = np.zeros(1000)
    with pytest.raises(ValidationError, match="same samples"):
        sliding_friction(x, x[:-1], x, K, RATE, BAND)
    with pytest.raises(ValidationError, match="stiffness"):
        sliding_friction(x, x, x, 0.0, RATE, BAND)
    with pytest.raises(ValidationError, match="band"):
        sliding_friction(x, x, x, K, RATE, (4.0, 600.0))
