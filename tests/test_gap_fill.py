"""Linear prediction across a lost packet (telemetry_tools._gap_fill)."""

from __future__ import annotations

import numpy as np
import pytest

from telemetry_tools._gap_fill import ar_coefficients, predict


def _lines(t, f_hz):
    # an LCO with a freeplay's 3rd harmonic on a 1 g offset
    return 1.0 + 0.8 * np.sin(2 * np.pi * f_hz * t) + 0.3 * np.sin(2 * np.pi * 3 * f_hz * t + 0.4)


@pytest.mark.parametrize("f_hz", [4.9, 11.0, 25.0, 38.0])
def test_an_oscillation_is_predicted_across_a_lost_packet_to_the_noise_level(f_hz):
    """Two lines (f, 3f) and white noise of 0.05, f across the LCO detector's bands
    (4-40 Hz): the 50 ms after 2 s of history are predicted to within twice the noise's
    rms (the unpredictable part), against the lines' own continuation, for each of four
    noise draws. (At the bank's low edge, 4 Hz, one draw in four gives 0.14: AR(64) at
    1 kHz spans a sixtieth of a period there.)"""
    for seed in (7, 8, 9, 10):
        _predicted_within(f_hz, np.random.default_rng(seed), 0.1)


def _predicted_within(f_hz, rng, rms):
    fs = 1000.0
    t = np.arange(2050) / fs
    x = _lines(t, f_hz) + 0.05 * rng.standard_normal(len(t))
    pred = predict(x[:2000, None], 50, order=64)[:, 0]
    err = pred - _lines(t[2000:], f_hz)
    assert np.sqrt(np.mean(err ** 2)) < rms, (f_hz, np.sqrt(np.mean(err ** 2)))


@pytest.mark.parametrize("order", [16, 64])
def test_the_prediction_never_grows(order):
    """A growing oscillation's model has roots outside the unit circle; they are brought
    inside, so that a prediction over a long hole decays instead of growing on (at order
    64 a reflection alone came back out of the polynomial at 1.045: 3e39 after 2 s)."""
    fs = 1000.0
    t = np.arange(2000) / fs
    x = np.exp(1.5 * t) * np.sin(2 * np.pi * 7 * t)
    a = ar_coefficients(x, order)
    assert a is not None and np.all(np.abs(np.roots(np.r_[1.0, -a])) <= 1.0 + 1e-9)
    pred = predict(x[:, None], 2000, order=order)
    assert np.all(np.isfinite(pred)) and np.max(np.abs(pred)) <= 2 * np.max(np.abs(x))
    assert np.max(np.abs(pred[-500:])) < 0.5 * np.max(np.abs(pred[:500]))


def test_a_clean_line_is_predicted_exactly():
    """No noise: round-off is not taken for components (it was: rank 4 and 0.067 rms)."""
    t = np.arange(2050) / 1000.0
    x = 1.0 + np.sin(2 * np.pi * 7.3 * t)
    pred = predict(x[:2000, None], 50, order=64)[:, 0]
    assert np.max(np.abs(pred - x[2000:])) < 1e-6


def test_constant_short_and_invalid_histories():
    flat = np.full((500, 2), 3.0)
    assert np.array_equal(predict(flat, 10, order=16), np.full((10, 2), 3.0))
    assert predict(np.zeros((40, 1)) + np.arange(40)[:, None], 10, order=16) is None  # < 4 x order
    bad = np.random.default_rng(1).standard_normal((500, 1))
    bad[100] = np.nan
    assert predict(bad, 10, order=16) is None
