"""Zero crossings of slow manoeuvres (issue 11, row 3): one crossing per pass of the static
hinge moment through zero, at the zero of a robust trend fit with a 95 % interval on its
time and Nz; no chatter when the dynamic moment is many times the band; a band that covers
the whole recording is said once, naming the setting."""

from __future__ import annotations

import math

import numpy as np
import pytest

from telemetry_tools._zc_pass import PassTracker, line_at, line_zero, robust_line
from telemetry_tools.pipeline import Pipeline, PipelineConfig
from telemetry_tools.zero_crossing import ZeroCrossingConfig
from testgen import generate, slow_windup_spec


# -- the pure estimators ---------------------------------------------------------------------


def test_robust_line_matches_least_squares_on_gaussian_data_and_resists_outliers():
    rng = np.random.default_rng(4)
    x = np.linspace(0, 10, 400)
    y = 3.0 - 2.0 * x + rng.normal(0, 0.5, len(x))
    fit = robust_line(x, y)
    ols = np.polyfit(x - x.mean(), y, 1)
    assert fit.b == pytest.approx(ols[0], abs=0.01) and fit.a == pytest.approx(ols[1], abs=0.02)
    bad = y.copy()
    bad[::10] += 40.0  # 10 % gross errors, all one way
    rob, ls = robust_line(x, bad), np.polyfit(x - x.mean(), bad, 1)
    assert abs(rob.a - (3.0 - 2.0 * x.mean())) < 0.3 < abs(ls[1] - (3.0 - 2.0 * x.mean()))


def test_line_zero_is_exact_on_a_line_and_its_interval_covers_under_correlated_noise():
    """The zero of a noiseless line is exact; under AR(1) noise (rho = 0.95, as the
    smoothed dynamic moment) the 95 % interval built from the HAC error and Student's t on
    the effective sample count covers the true zero in 88-99 % of 300 seeded trials."""
    x = np.linspace(-5, 5, 500)
    t0, sd = line_zero(robust_line(x, 4.0 * (x - 1.25)))
    assert t0 == pytest.approx(1.25, abs=1e-9) and sd < 1e-6
    from scipy import stats

    rng = np.random.default_rng(21)
    hits = 0
    for _ in range(300):
        e = np.zeros(len(x))
        w = rng.normal(0, 1.0, len(x))
        for i in range(1, len(x)):
            e[i] = 0.95 * e[i - 1] + w[i]
        fit = robust_line(x, 2.0 * (x - 0.5) + e)
        z, s = line_zero(fit)
        half = s * stats.t.ppf(0.975, max(fit.n / fit.tau_int, 6.0) - 2)
        hits += abs(z - 0.5) <= half
    assert 0.88 <= hits / 300 <= 0.99


def test_line_at_matches_the_ordinary_least_squares_error_on_white_residuals():
    """On white Gaussian residuals the robust line's value and its standard error at x agree
    with the textbook OLS ones, sigma sqrt(1/n + (x - mean)^2 / Sxx)."""
    rng = np.random.default_rng(4)
    x = np.linspace(0, 10, 400)
    y = 2.0 + 3.0 * x + rng.normal(0, 0.5, len(x))
    fit = robust_line(x, y)
    A = np.column_stack([np.ones(len(x)), x])
    coef, res, *_ = np.linalg.lstsq(A, y, rcond=None)
    sigma = math.sqrt(res[0] / (len(x) - 2))
    for xv in (0.0, 5.0, 12.0):
        v, sd = line_at(fit, xv)
        ols_sd = sigma * math.sqrt(1 / len(x) + (xv - x.mean()) ** 2 / np.sum((x - x.mean()) ** 2))
        assert v == pytest.approx(coef[0] + coef[1] * xv, abs=3 * ols_sd)
        assert sd == pytest.approx(ols_sd, rel=0.2)


def test_pass_tracker_is_chunk_invariant():
    rng = np.random.default_rng(8)
    t = np.arange(0, 120, 0.02)
    y = 8.0 * (t - 40) * (t < 80) + 8.0 * (120 - t - 40) * (t >= 80) - 0.0
    y = y + np.convolve(rng.normal(0, 30, len(t)), np.ones(15) / 15, "same")
    t_ns = np.round(t * 1e9).astype(np.int64)

    def run(step):
        pt, out = PassTracker(60.0, 400.0, 100.0), []
        for i in range(0, len(t), step):
            out += pt.update(t_ns[i:i + step], y[i:i + step])
        return [(f.t_ns, f.rate_nm_s, f.t_sd_s) for f in out + pt.flush()]

    ref = run(len(t))
    assert len(ref) == 2
    assert run(7) == ref and run(1) == ref


# -- slow wind-up turns of the independent generator -----------------------------------------


def slow_windup(seed: int, low_mode_hz: float | None = None):
    return generate(slow_windup_spec(seed, low_mode_hz=low_mode_hz))


def crossings(events):
    return [e for e in events if e.kind.value == "zero_crossing"]


@pytest.mark.parametrize("seed", [2, 3, 5, 8, 11, 14])
def test_one_crossing_per_pass_at_the_trend_zero_with_its_interval(seed):
    rec = slow_windup(seed)
    truth = rec.truth.crossings
    found = crossings(Pipeline(rec.registry).run(rec.blocks))
    assert len(found) == len(truth) >= 1
    for e, z in zip(found, truth):
        err = e.value("nz").value - z["nz_g"]
        assert abs(err) <= 0.05 or abs(err) <= e.value("nz_ci95").value, (seed, err)
        assert abs(e.t_ns - z["t_ns"]) / 1e9 <= max(1.0, e.value("t_ci95").value)
        assert e.value("rate").value == pytest.approx(z["rate_nm_s"], rel=0.2)
        assert ("increasing" in e.message) == (z["direction"] > 0)


@pytest.mark.parametrize("seed", [3, 8, 11])
def test_no_chatter_with_a_band_many_times_smaller_than_the_dynamic_moment(seed):
    """A +-25 N·m band, the dynamic moment in a 2 Hz mode (little of it smoothed away): the
    sign-change detector made 10, 20 and 24 crossings of these two passes."""
    rec = slow_windup(seed, low_mode_hz=2.0)
    cfg = PipelineConfig(zero_crossing=(ZeroCrossingConfig(channel="HM_ELEV_L", band_nm=25.0),))
    found = crossings(Pipeline(rec.registry, cfg).run(rec.blocks))
    assert len(found) == len(rec.truth.crossings) == 2
    for e, z in zip(found, rec.truth.crossings):
        err = e.value("nz").value - z["nz_g"]
        assert abs(err) <= 0.05 or abs(err) <= e.value("nz_ci95").value, (seed, err)


def test_a_band_covering_the_whole_recording_is_said_once_naming_the_setting():
    """Testgen seed 6: a hinge moment within +-250 N·m against the default band of
    +-400 N·m (2 % of 20 kN·m): one note naming limit_load_nm, and the crossing still at
    the trend's zero, not before the first sample."""
    rec = slow_windup(6)
    ev = Pipeline(rec.registry).run(rec.blocks)
    notes = [e for e in ev if e.kind.value == "note" and "covers the whole recording" in e.message]
    assert len(notes) == 1 and "limit_load_nm" in notes[0].message
    t_first = min(b.t0_ns for b in rec.blocks)
    found = crossings(ev)
    assert len(found) == len(rec.truth.crossings)
    assert all(e.t_ns > t_first for e in found)
    assert all(abs(e.t_ns - z["t_ns"]) < 1e9 for e, z in zip(found, rec.truth.crossings))
