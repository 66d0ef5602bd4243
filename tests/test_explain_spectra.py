"""The model's side of the statistical comparison: output spectra under process noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from telemetry_tools.explain import input_psd, output_psd, parse_model, simulate_linear


def _oscillator(f_n=10.0, zeta=0.02, psd=1e-3):
    """x'' + c x' + k x = w, w white of one-sided density ``psd`` per Hz."""
    w = 2 * math.pi * f_n
    c, k = 2 * zeta * w, w * w
    doc = {"model": {"name": "oscillator"},
           "states": {"names": ["x_dot", "x"]},
           "inputs": [{"name": "w", "unit": "1"}],
           "outputs": [{"name": "x", "unit": "1", "channel": "x"}],
           "matrices": {"A": {"const": [[-c, -k], [1.0, 0.0]]},
                        "B": {"const": [[1.0], [0.0]]},
                        "C": {"const": [[0.0, 1.0]]}},
           "noise": [{"input": "w", "spectrum": "white", "psd": psd}]}
    return parse_model(doc, "oscillator.toml"), c, k, psd


def test_the_response_of_a_mode_to_white_noise_has_the_textbook_variance():
    """Var x = S / (4 c k) for a one-sided white density S per Hz (the integral of
    1 / ((k - w^2)^2 + c^2 w^2) over w > 0 is pi / (2 c k))."""
    m, c, k, S = _oscillator()
    var, _ = quad(lambda f: output_psd(m, {}, np.array([f]))[0, 0], 0, 200, points=[10.0],
                  limit=400)
    assert var == pytest.approx(S / (4 * c * k), rel=1e-4)


def test_a_flight_of_the_model_under_sampled_white_noise_agrees_with_its_spectrum():
    """Batch against analytic: white samples of variance S fs / 2 (the one-sided density S
    per Hz over 0..fs/2) flown through the model give the variance its spectrum says."""
    m, c, k, S = _oscillator()
    fs, N = 1000.0, 400_000
    rng = np.random.default_rng(2024)
    u = rng.standard_normal((N, 1)) * math.sqrt(S * fs / 2)
    t = np.round(np.arange(N) * 1e9 / fs).astype(np.int64)
    r = simulate_linear(m, t, u, x0=np.zeros(2))
    var = np.var(r.y[20_000:, 0])
    # 400 s of a 10 Hz mode at 2 % damping: ~500 independent coherence times, ~6 % scatter
    assert var == pytest.approx(S / (4 * c * k), rel=0.15)


def test_the_dryden_spectrum_integrates_to_sigma_squared_and_moves_with_airspeed():
    doc = {"model": {"name": "gust"},
           "states": {"names": ["dummy"]},
           "schedule": {"u": {"true_airspeed_mps": 1}},
           "inputs": [{"name": "w", "unit": "m/s"}],
           "outputs": [{"name": "w", "unit": "m/s", "channel": "w"}],
           "matrices": {"A": {"const": [[-1.0]]}, "B": {"const": [[0.0]]},
                        "C": {"const": [[0.0]]}, "D": {"const": [[1.0]]}},
           "noise": [{"input": "w", "spectrum": "dryden", "sigma": 1.5, "length_m": 533.0,
                      "airspeed": "u"}]}
    m = parse_model(doc, "gust.toml")
    for u in (100.0, 250.0):
        total, _ = quad(lambda f: output_psd(m, {"u": u}, np.array([f]))[0, 0], 0, np.inf,
                        limit=400)
        assert total == pytest.approx(1.5 ** 2, rel=1e-6)
    # the break frequency U / (2 pi L) scales with airspeed: the same shape at f U2 / U1
    s1 = input_psd(m.noise[0], np.array([0.05]), {"u": 100.0})[0]
    s2 = input_psd(m.noise[0], np.array([0.125]), {"u": 250.0})[0]
    assert s2 == pytest.approx(s1 * 100.0 / 250.0, rel=1e-12)
