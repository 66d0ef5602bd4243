"""Locating a mismatch: the static restoring-force line and the windowed spectral fits.

References: the restoring line is checked on moments made from exact laws (a dead band,
a bias, a cubic spring, a gauge's tanh nonlinearity) of a known displacement history; the
spectral likelihood against the time-domain flight of a model whose joint stiffness was
changed, driven by the simulator's own Dryden gust generator (a separate implementation
of the spectrum the likelihood assumes).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from telemetry_tools.explain import ScheduledMatrix, simulate_linear
from telemetry_tools.explain._restoring import restoring_line
from telemetry_tools.explain._whittle import fit_window, joint_matrices

K = 1.2e5  # N·m/rad
FS = 2000.0


def _history(seed: int, n_s: float = 120.0):
    """A wind-up turn's slow sweep of the joint displacement through zero (+-0.5 deg) with
    a random vibration on it (0.01 deg rms, 20-30 Hz)."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(n_s * FS)) / FS
    slow = math.radians(0.5) * np.sin(2 * np.pi * t / n_s)
    from scipy import signal

    sos = signal.butter(4, [20, 30], "bandpass", fs=FS, output="sos")
    vib = signal.sosfilt(sos, rng.standard_normal(t.size))
    vib *= math.radians(0.01) / vib.std()
    return t, slow + vib, rng


def _noisy(m, rng, rms=4.0):
    return m + rms * rng.standard_normal(m.size)


def test_a_dead_band_parts_the_loaded_lines_by_2_k_delta():
    t, d, rng = _history(1)
    delta = math.radians(0.05)
    m = K * (np.clip(d - delta, 0, None) + np.clip(d + delta, None, 0))
    r = restoring_line(d, _noisy(m, rng), K, FS)
    assert r.split == pytest.approx(2 * K * delta, rel=0.02)
    assert abs(r.offset) < 4 * r.offset_se + 1.0
    assert r.slope_ratio == pytest.approx(1.0, abs=0.01)
    assert r.central_slope_ratio < 0.3


@pytest.mark.parametrize("centre_deg", [0.01, 0.03])
def test_an_off_centre_dead_band_with_a_gauge_bias_is_read_where_the_surface_floats(
        centre_deg):
    """The band's centre in moment is the gauge's bias (the surface floats there), not
    the lines' mean intercept (the bias less K times the gap's centre)."""
    t, d, rng = _history(7)
    delta, c, b = math.radians(0.05), math.radians(centre_deg), 12.0
    x = d - c
    m = K * (np.clip(x - delta, 0, None) + np.clip(x + delta, None, 0)) + b
    r = restoring_line(d, _noisy(m, rng), K, FS)
    assert r.split == pytest.approx(2 * K * delta, rel=0.03)
    assert r.offset == pytest.approx(b - K * c, abs=2.0)
    assert r.band_centre == pytest.approx(b, abs=3.0)
    assert r.central_slope_ratio < 0.3


def test_a_gauge_bias_moves_both_intercepts_and_parts_nothing():
    t, d, rng = _history(2)
    r = restoring_line(d, _noisy(K * d + 40.0, rng), K, FS)
    assert r.offset == pytest.approx(40.0, abs=1.0)
    assert abs(r.split) < 4 * r.split_se + 1.0
    assert r.slope_ratio == pytest.approx(1.0, abs=0.005)
    assert r.central_slope_ratio == pytest.approx(1.0, abs=0.1)


def test_a_cubic_spring_bends_the_loaded_lines():
    t, d, rng = _history(3)
    k3 = 0.1 * K / math.radians(0.5) ** 2  # the slope 3 k3 d^2 30 % up at 0.5 deg
    r = restoring_line(d, _noisy(K * d + k3 * d**3, rng), K, FS)
    assert r.cubic_ratio == pytest.approx(k3 / K, rel=0.05)
    assert abs(r.split) < 4 * r.split_se + 1.0


def test_a_gauge_near_zero_nonlinearity_parts_the_lines_the_other_way():
    t, d, rng = _history(4)
    a, w = 15.0, 30.0
    hm = K * d
    r = restoring_line(d, _noisy(hm + a * np.tanh(hm / w), rng), K, FS)
    assert r.split < -20 * r.split_se  # the positive side's intercept above the negative's
    assert r.split == pytest.approx(-2 * a, rel=0.15)
    assert r.central_slope_ratio > 1.2


def test_a_straight_line_through_the_origin_finds_nothing():
    t, d, rng = _history(5)
    r = restoring_line(d, _noisy(K * d, rng), K, FS)
    for value, se in ((r.split, r.split_se), (r.offset, r.offset_se),
                      (r.slope_ratio - 1, r.slope_ratio_se), (r.cubic_ratio, r.cubic_ratio_se)):
        assert abs(value) < 4 * se, (value, se)


def test_excited_stretches_are_left_out_of_the_static_line():
    t, d, rng = _history(6)
    m = _noisy(K * d, rng)
    quiet = np.ones(t.size, bool)
    quiet[: t.size // 2] = False
    r = restoring_line(d, m, K, FS, quiet=quiet)
    assert r.d.size == pytest.approx(t.size / 2 / (0.1 * FS), abs=1)


# -- the spectral likelihood ------------------------------------------------------------


@pytest.fixture(scope="module")
def ht():
    from simulator.atmosphere import FT_TO_M, isa, speed_of_sound_mps
    from simulator.export import export_linear_model
    from simulator.scenario import load_scenario

    s = load_scenario("ht_clearance_lco_free")
    model = export_linear_model(s)
    T, _, rho = isa(10000 * FT_TO_M)
    a = float(speed_of_sound_mps(T))
    V = 0.6 * a
    p = model.schedule_values({"density_kgpm3": rho, "true_airspeed_mps": V,
                               "prandtl_glauert": 1 / math.sqrt(1 - 0.36)})
    return s, model, {k: float(v) for k, v in p.items()}, V


def _with_joint(model, p, psi):
    """The model with its joint's stiffness times psi, written into its matrices."""
    (j,) = model.joints
    dk = (psi - 1) * j.stiffness
    A = ScheduledMatrix(model.A.const + np.outer(j.feedback, dk * j.displacement),
                        model.A.terms)
    B = ScheduledMatrix(model.B.const + np.outer(j.feedback, dk * j.displacement_input),
                        model.B.terms)
    C = ScheduledMatrix(model.C.const + np.outer(j.output_feedback, dk * j.displacement))
    D = ScheduledMatrix(model.D.const + np.outer(j.output_feedback, dk * j.displacement_input))
    return replace(model, A=A, B=B, C=C, D=D)


def _random_flight(s, model, p, V, psi, seed, duration_s=16.0):
    from simulator.flight import DrydenGust

    rng = np.random.default_rng(seed)
    n = int(duration_s * FS)
    gust = DrydenGust(s.turbulence_sigma_mps, s.turbulence_length_m, 1 / FS, rng).sample(n, V)
    m = _with_joint(model, p, psi)
    u = np.zeros((n, len(m.inputs)))
    u[:, m.input_index("gust")] = gust
    sched = {k: np.full(n, v) for k, v in p.items()}
    r = simulate_linear(m, np.arange(n) * 500_000, u, sched)
    noise = np.array([o.noise_rms / o.scale for o in m.outputs])
    return r.y + noise * rng.standard_normal(r.y.shape)


@pytest.mark.parametrize("psi", [1.0, 0.6])
def test_the_spectral_fit_finds_the_joint_stiffness_of_a_flown_model(ht, psi):
    s, model, p, V = ht
    y = _random_flight(s, model, p, V, psi, seed=31 + int(10 * psi))
    outs = [0, 1, 2, len(model.outputs) - 1]
    r = fit_window(model, p, y, FS, "hinge", (2.0, 60.0), outs, nperseg=int(2 * FS))
    assert abs(r.psi - psi) < max(4 * r.psi_se, 0.01), (r.psi, r.psi_se)
    assert abs(r.eta) < max(4 * r.eta_se, 0.01)
    assert r.gust_scale == pytest.approx(1.0, abs=0.1)
    lr = 2 * (r.nll_nominal - r.nll)
    if psi == 1.0:
        assert lr < 15  # chi-square, 2 degrees of freedom: 15 is p ~ 5e-4
    else:
        assert lr > 100


def test_joint_matrices_with_the_stiffness_taken_out_are_the_section_without_its_spring(ht):
    s, model, p, V = ht
    (j,) = model.joints
    A, B, C, D = joint_matrices(model, p, {"hinge": (-j.stiffness, 0.0)})
    d0 = s.structure.descriptor_terms(hinge_stiffness=False)
    rho_pg = p["rho_pg"]
    E, A0, Bf, Bg = d0.at(V, rho_pg, 1.0)  # rho and PG together: the schedule's rho_pg
    assert np.allclose(A, np.linalg.solve(E, A0), rtol=0, atol=1e-9 * abs(A).max())
    g = model.output_index("hinge_moment")
    assert np.allclose(C[g], 0, atol=1e-9 * j.stiffness)  # the gauge reads no spring
