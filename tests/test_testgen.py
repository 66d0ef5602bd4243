"""The independent generator (testgen/) against what its spec says, by analysis."""

import math

import numpy as np
import pytest
from scipy import signal

from testgen import LcoInsert, Mode, RecordingSpec, Turbulence, WindUp, draw_spec, generate
from testgen import _response as R


@pytest.mark.parametrize("f_hz,zeta,fs", [(9.0, 0.025, 1000.0), (3.0, 0.01, 2000.0),
                                           (27.0, 0.05, 1000.0)])
def test_mode_filter_has_the_stated_frequency_and_damping(f_hz, zeta, fs):
    sos = R.mode_sos(f_hz, zeta, fs, dryden_time_s=2.5)
    z, p, _ = signal.sos2zpk(sos)
    p = p[np.abs(np.angle(p)) > 1e-6]          # the mode's pair (the gust poles are real)
    s = np.log(p[np.angle(p) > 0][0]) * fs      # exact pole mapping: z = exp(s T)
    assert abs(s) / (2 * math.pi) == pytest.approx(f_hz, rel=1e-9)
    assert -s.real / abs(s) == pytest.approx(zeta, rel=1e-9)


def test_stationary_band_rms_is_the_stated_one():
    spec = RecordingSpec(seed=3, duration_s=400.0, modes=(Mode(10.0, 0.02, 0.3, 0.1),),
                         turbulence=Turbulence(sigma_log=0.0), accel_noise_g=0.0)
    rec = generate(spec)
    fast = np.concatenate([b.data for b in rec.blocks if b.group == "fast"])
    x = fast[:, 1]
    assert np.sqrt(np.mean(x[20000:] ** 2)) == pytest.approx(0.3, rel=0.08)
    # and its spectrum peaks at the mode
    f, pxx = signal.welch(x, fs=1000.0, nperseg=8192)
    assert f[np.argmax(pxx)] == pytest.approx(10.0, abs=0.15)


def test_crossings_are_the_zeros_of_the_trend_and_nz_is_the_stated_zero():
    spec = RecordingSpec(seed=1, duration_s=100.0, windups=(WindUp(10.0, 30.0, 1.0, 4.0),),
                         hinge_nm_per_g=80.0, nz_zero_g=2.2, ground_s=5.0)
    rec = generate(spec)
    cr = rec.truth.crossings
    assert [c["direction"] for c in cr] == [1, -1]
    for c in cr:
        assert c["nz_g"] == pytest.approx(2.2, abs=1e-3)
    # the rate is the slope of the ramp in its linear part: eased over 10 % at each end,
    # the middle runs at 1 / (1 - 0.1) of the mean rate: 80 N·m/g x 3 g / (0.9 x 30 s)
    assert cr[0]["rate_nm_s"] == pytest.approx(80 * 3.0 / (0.9 * 30.0), rel=1e-3)


def test_lco_insert_has_its_amplitude_frequency_and_reference_onset():
    li = LcoInsert(20.0, 40.0, 8.0, 0.4, airframe_ratio=0.25, rise_s=0.6, jitter=0.0,
                   harmonic3=0.0)
    spec = RecordingSpec(seed=2, duration_s=60.0, lcos=(li,), accel_noise_g=0.0)
    rec = generate(spec)
    fast = np.concatenate([b.data for b in rec.blocks if b.group == "fast"])
    t = np.arange(len(fast)) / 1000.0
    sel = (t > 25) & (t < 39)
    assert np.max(np.abs(fast[sel, 1])) == pytest.approx(0.4, rel=0.1)   # 3 % wander
    assert np.max(np.abs(fast[sel, 2])) == pytest.approx(0.1, rel=0.1)
    up = np.flatnonzero((fast[sel, 1][:-1] < 0) & (fast[sel, 1][1:] >= 0))
    assert 1000.0 / np.mean(np.diff(up)) == pytest.approx(8.0, rel=2e-3)
    iv = rec.truth.lco_intervals[0]
    # 80 % of the envelope 1 - exp(-3 t / rise): t = -ln(0.2) rise / 3
    assert iv["t_ref_ns"] / 1e9 == pytest.approx(20.0 + math.log(5) * 0.6 / 3, abs=0.05)


def test_held_flight_parameters_repeat_between_updates_and_draws_are_seeded():
    a = generate(draw_spec(5, flight_held=True, rate_hz=1000.0))
    b = generate(draw_spec(5, flight_held=True, rate_hz=1000.0))
    assert all(x.equals(y) for x, y in zip(a.blocks, b.blocks))
    assert {blk.group for blk in a.blocks} == {"table"}
    nz = np.concatenate([blk.column("NZ_CG") for blk in a.blocks])
    runs = np.diff(np.flatnonzero(np.r_[True, np.diff(nz) != 0, True]))
    assert np.median(runs) == 20  # 1000 Hz / 50 Hz


def test_windup_ramp_is_continuous_and_reaches_its_end_value():
    t = np.linspace(0, 30, 300001)
    nz = 1.0 + R.windup_nz(t, 5.0, 10.0, 1.0, 4.0, hold_s=2.0)
    assert np.max(np.abs(np.diff(nz))) < 1e-3       # no step anywhere
    assert nz[np.searchsorted(t, 16.0)] == pytest.approx(4.0, abs=1e-9)   # the hold
    assert nz[-1] == pytest.approx(1.0, abs=1e-9) and nz[0] == 1.0
