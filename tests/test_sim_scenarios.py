"""Scenarios: the built-in flights, their truth, bad scenario files, determinism."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy import signal

from simulator import FlightSimulator, load_scenario, parse_scenario, simulate
from simulator.atmosphere import (FT_TO_M, KT_TO_MPS, cas_from_mach, isa, mach_from_cas)
from simulator.describing import preload_threshold
from simulator.flight import DrydenGust
from simulator.integrate import Integrator, propagate
from telemetry_tools import Block, ConfigError


@pytest.fixture(scope="module")
def flight_b():
    return simulate(load_scenario("ht_clearance_lco"))


@pytest.fixture(scope="module")
def flight_a():
    return simulate(load_scenario("ht_clearance_lco_free"))


def fast_series(blocks, channel):
    fast = [b for b in blocks if b.group == "fast"]
    j = fast[0].channels.index(channel)
    return (np.concatenate([b.times_ns() for b in fast]),
            np.concatenate([b.data[:, j] for b in fast]).astype(float))


def lco_band_amplitude(t, x, windows_ns, fs=2000.0, stat=np.max):
    """Peak (or ``stat``) of |x| band-passed 5-15 Hz inside each window."""
    sos = signal.butter(4, [5, 15], btype="band", fs=fs, output="sos")
    y = signal.sosfiltfilt(sos, x)
    return [float(stat(np.abs(y[(t >= a) & (t < b)]))) for a, b in windows_ns]


def rms(v):
    return np.sqrt(np.mean(v**2))


def test_scenario_a_has_no_lco(flight_a):
    """Seed 000: the mass-balanced HT with enlarged freeplay flies through zero hinge moment
    at three test points without LCO."""
    blocks, truth, sim = flight_a
    assert len(truth.zero_crossings) >= 3
    assert truth.lco_intervals == []
    t, tip = fast_series(blocks, "accel_surface_tip_g")
    # As the hinge moment crosses zero the surface vibration does not grow (seed 000, Fig.
    # 5): it stays at the turbulence level of the same point flown loaded.
    wut = [z for z in truth.zero_crossings if z["rate_nm_per_s"] < 0]  # in the turns
    near = lco_band_amplitude(t, tip, [(z["t_ns"] - 2e9, z["t_ns"] + 2e9) for z in wut],
                              stat=rms)
    loaded = lco_band_amplitude(t, tip, [(z["t_ns"] - 10e9, z["t_ns"] - 6e9) for z in wut],
                                stat=rms)
    # (softer in the band, the surface answers turbulence a little more; an LCO would be
    # several times the loaded level, as in scenario b)
    assert max(n / l for n, l in zip(near, loaded)) < 2.0


def test_scenario_b_lco_only_near_zero_hinge_moment(flight_b):
    blocks, truth, sim = flight_b
    s = sim.scenario
    assert len(truth.lco_intervals) >= 2
    crossings = np.array([z["t_ns"] for z in truth.zero_crossings])
    # DF suppression threshold (total over the span) at each test point
    thresholds = []
    for tp in s.test_points:
        T, _, rho = isa(tp.altitude_ft * FT_TO_M)
        U = tp.mach * 340.294 * np.sqrt(T / 288.15)
        thr = preload_threshold(s.structure, U, rho, np.radians(0.15), s.aero_scale(tp.mach))
        thresholds.append(thr.preload_nm * s.structure.span_m)
    for lco in truth.lco_intervals:
        # every LCO contains (or touches) a zero crossing of the static hinge moment ...
        assert np.any((crossings > lco["t_start_ns"] - 1e9) & (crossings < lco["t_end_ns"] + 1e9))
        # ... and lives where that moment is small: within twice the DF threshold (the
        # truth interval includes the growth and decay around the LCO proper)
        ts = truth.series["t_ns"]
        sel = (ts >= lco["t_start_ns"]) & (ts <= lco["t_end_ns"])
        hm = np.abs(truth.series["hinge_moment_static_nm"][sel]).max()
        assert hm < 2.0 * max(thresholds)
        assert abs(lco["hinge_moment_static_nm_at_onset"]) < 1.5 * max(thresholds)
        assert 8.0 < lco["frequency_hz"] < 13.0
        assert lco["amplitude_g"]["accel_surface_tip_g"] > 1.0
    # The recording shows it: strong 5-15 Hz tip vibration in the LCO, little elsewhere
    t, tip = fast_series(blocks, "accel_surface_tip_g")
    inside = lco_band_amplitude(t, tip, [(l["t_start_ns"], l["t_end_ns"])
                                         for l in truth.lco_intervals])
    quiet = [(a + 3e9, a + 6e9) for a in crossings[::2] - 12e9]  # well before each crossing
    outside = lco_band_amplitude(t, tip, quiet)
    assert min(inside) > 5 * max(outside)


def test_recording_does_not_carry_its_answer(flight_b):
    blocks, truth, sim = flight_b
    meta = json.dumps(sim.metadata.to_dict())
    assert "half_width" not in meta and "x_alpha" not in meta and "freeplay" not in meta.lower()
    card = json.loads(sim.metadata.scenario)
    assert [tp["name"] for tp in card["test_points"]] == ["TP1", "TP2", "TP3"]
    assert truth.parameters["elements"][0]["half_width_rad"] == pytest.approx(np.radians(0.15))


def test_simulated_blocks_pass_validation(flight_b):
    blocks, _, sim = flight_b
    seen = {}
    for b in blocks[::37]:
        Block(b.group, b.seq, b.t0_ns, b.rate_hz, b.channels, b.data).validate(sim.registry)
    for b in blocks:
        if b.group in seen:
            assert b.seq > seen[b.group][0] and b.t0_ns >= seen[b.group][1]
        seen[b.group] = (b.seq, b.end_ns)
        assert b.data.dtype == np.float32 and not b.data.flags.writeable


def test_same_seed_same_flight_other_seed_other_noise():
    sc = load_scenario("ht_clearance_lco_free")
    a = FlightSimulator(sc, duration_s=4).run()
    b = FlightSimulator(sc, duration_s=4).run()
    assert all(x.equals(y) for x, y in zip(a, b)) and len(a) == len(b)
    from dataclasses import replace
    c = FlightSimulator(replace(sc, seed=sc.seed + 1), duration_s=4).run()
    assert any(x.data.tobytes() != y.data.tobytes() for x, y in zip(a, c))


def test_integrator_wrapper_equals_pure_propagation():
    """Integrator.advance in pieces gives bit for bit what one propagate() call gives."""
    sc = load_scenario("ht_clearance_lco")
    it = Integrator(sc.model, 1 / 4000)
    it.set_condition(200.0, 0.9, 1.2)
    asm = it.asm
    rng = np.random.default_rng(3)
    U = np.zeros((4000, asm.m))
    U[:, asm.i_one] = 1
    U[:, asm.i_gust] = rng.standard_normal(4000)
    U[:, 1] = 50.0
    x0 = np.zeros(asm.n)
    x0[asm.pos_index[1]] = 0.01
    it.reset(x0, U[0])
    parts = [it.advance(U[i:i + 37]).x for i in range(0, 4000, 37)]
    from simulator.integrate import initial_state
    whole, _ = propagate(asm, it.disc, initial_state(asm, x0, U[0]), U)
    assert np.array_equal(np.concatenate(parts), whole.x)


def test_dryden_turbulence_intensity_and_spectrum():
    """MIL-F-8785C vertical Dryden: unit-variance scaling and the spectrum shape
    Phi(w) ~ (1 + 3 (L w / V)^2) / (1 + (L w / V)^2)^2."""
    h, V, L, sigma = 1 / 1000, 200.0, 533.0, 1.5
    g = DrydenGust(sigma, L, h, np.random.default_rng(11))
    y = np.concatenate([g.sample(100_000, V) for _ in range(20)])
    assert abs(np.std(y) / sigma - 1) < 0.05
    f, P = signal.welch(y, fs=1 / h, nperseg=2**15)
    w = 2 * np.pi * f
    shape = (1 + 3 * (L * w / V) ** 2) / (1 + (L * w / V) ** 2) ** 2
    band = (f > 0.2) & (f < 20)
    ratio = P[band] / shape[band]
    assert np.std(np.log(ratio)) < 0.25  # flat within the estimate's scatter


def test_patchy_turbulence_keeps_its_mean_square_and_drifts_in_intensity():
    """Issue 11: patchy turbulence (intensity log-normal, 0.6 in log, over 8 s) keeps the
    gust's mean square (the intensity's mean square is 1 by construction: within 10 % over
    40 min), makes the 5 s rms vary much more than the plain Dryden gust's, does not depend
    on how the samples are requested, and, switched off, is the plain gust bit for bit."""
    h, V, L = 1 / 1000, 200.0, 533.0
    plain = DrydenGust(1.0, L, h, np.random.default_rng(5)).sample(2_400_000, V)
    off = DrydenGust(1.0, L, h, np.random.default_rng(5), 0.0, 8.0,
                     np.random.default_rng(6)).sample(2_400_000, V)
    assert np.array_equal(plain, off)
    patchy = DrydenGust(1.0, L, h, np.random.default_rng(5), 0.6, 8.0,
                        np.random.default_rng(6)).sample(2_400_000, V)
    assert abs(np.mean(patchy ** 2) - 1.0) < 0.1
    cov = [np.std(r) / np.mean(r) for r in (
        np.sqrt(np.mean(x.reshape(-1, 5000) ** 2, axis=1)) for x in (plain, patchy))]
    assert cov[1] > 1.5 * cov[0]
    g = DrydenGust(1.0, L, h, np.random.default_rng(5), 0.6, 8.0, np.random.default_rng(6))
    parts = np.concatenate([g.sample(n, V) for n in (1, 7, 1000, 33_333) * 3])
    assert np.array_equal(parts, patchy[:len(parts)])
    with pytest.raises(ValueError, match="needs its own generator"):
        DrydenGust(1.0, L, h, np.random.default_rng(5), 0.6)


@pytest.mark.parametrize("alt_m, T, p, rho", [(0, 288.15, 101325.0, 1.2250),
                                               (5000, 255.65, 54019.9, 0.73612),
                                               (11000, 216.65, 22632.1, 0.36392),
                                               (15000, 216.65, 12044.6, 0.19367)])
def test_isa_table(alt_m, T, p, rho):
    """ISO 2533 / US Standard Atmosphere 1976 values at geopotential altitude (the
    altitude of pressure altimetry)."""
    t_, p_, r_ = isa(alt_m)
    assert abs(t_ - T) < 0.01 and abs(p_ / p - 1) < 1e-4 and abs(r_ / rho - 1) < 1e-4


def test_airspeed_conversions():
    # at sea level CAS equals TAS; Mach <-> CAS round trips sub- and supersonic
    assert abs(cas_from_mach(0.5, 0.0) - 0.5 * 340.294) < 0.01
    for m, alt in ((0.3, 3000.0), (0.8, 6000.0), (1.6, 12000.0)):
        assert abs(mach_from_cas(cas_from_mach(m, alt), alt) - m) < 1e-9
    # airspeed tables (e.g. the E6B / FAA flight computer): Mach 0.8 at FL300 is 304 kt CAS
    assert abs(cas_from_mach(0.8, 30000 * FT_TO_M) / KT_TO_MPS - 304) < 1.5


BASE = """
[scenario]
name = "t"
[surface]
kind = "pitch_plunge"
semichord_m = 0.5
pivot = -0.6
mass_kgpm = 30.0
r_alpha = 0.5
bending_hz = 12.0
rotation_hz = 26.0
[[elements]]
type = "freeplay"
half_width_deg = 0.2
[[test_points]]
mach = 0.6
altitude_ft = 10000.0
[[test_points.manoeuvres]]
type = "level"
duration_s = 2.0
"""


def test_base_scenario_is_valid():
    sc = parse_scenario(BASE, "base.toml")
    assert sc.elements[0].half_width_rad == pytest.approx(np.radians(0.2))


@pytest.mark.parametrize("edit, match", [
    (("kind = \"pitch_plunge\"", "kind = \"pitch_plunge\"\ncolour = \"red\""),
     r"bad.toml: unknown key\(s\) \['colour'\] in \[surface\]; allowed: "),
    (("name = \"t\"\n", ""), r"bad.toml: missing required key 'scenario.name'"),
    (("mass_kgpm = 30.0", "mass_kgpm = -30.0"),
     r"bad.toml: surface.mass_kgpm = -30.0 is outside the allowed range \(0.0, inf\] kg/m"),
    (("rotation_hz = 26.0", "rotation_hz = 0.0"), r"surface.rotation_hz = 0.0 is outside"),
    (("half_width_deg = 0.2", "half_width_deg = -0.2"),
     r"elements\[0\].half_width_deg = -0.2 is outside the allowed range \[0.0, inf\] deg"),
    (("half_width_deg = 0.2", "half_width_deg = 0.2\nstiffness = -5.0"),
     r"elements\[0\]\] stiffness = -5.0 is outside the allowed range"),
    (("[scenario]\nname = \"t\"", "[scenario]\nname = \"t\"\noutput_rate_hz = 40.0"),
     r"output_rate_hz = 40.0 is below twice the highest modelled mode \(26.0 Hz\): allowed "
     r"range \[52.0, 100000.0\] Hz"),
    (("mach = 0.6", "mach = 0.6\ntas_mps = 200.0"), r"give exactly one of 'mach'"),
    (("type = \"level\"", "type = \"barrel_roll\""), r"'barrel_roll' is not one of"),
    (("r_alpha = 0.5\n", ""), r"\[surface\] needs \['r_alpha'\]"),
    (("[[test_points]]", "[[test_point]]"), r"unknown key\(s\) \['test_point'\]"),
    (("mass_kgpm = 30.0", "mass_kgpm = \"heavy\""), r"surface.mass_kgpm = 'heavy' must be float"),
])
def test_bad_scenarios_name_file_key_and_range(edit, match):
    old, new = edit
    assert old in BASE
    with pytest.raises(ConfigError, match=match):
        parse_scenario(BASE.replace(old, new, 1), "bad.toml")


def test_unknown_scenario_name_lists_builtins():
    with pytest.raises(ConfigError, match="built-ins: .*ht_clearance_lco"):
        load_scenario("no_such_scenario")


@pytest.mark.parametrize("which, stem", [("flight_a", "sim_a_lco_free"), ("flight_b", "sim_b_lco")])
def test_committed_sample_flights_match_the_simulator(which, stem, request):
    """Golden files: sample_flights/sim_*.mcap are scenarios (a) and (b) as the simulator
    flies them (regenerate with sample_flights/make_samples.py after a deliberate physics
    change). A different CPU may move the last bits of a BLAS result, so samples may differ
    by an ADC step; events may move by a sample."""
    from pathlib import Path

    from simulator.run import TruthRecord
    from telemetry_tools.mcap_io import open_recording

    blocks, truth, sim = request.getfixturevalue(which)
    root = Path(__file__).resolve().parents[1] / "sample_flights"
    golden = TruthRecord.from_json((root / f"{stem}.truth.json").read_text())
    assert [round(z["t_ns"] / 1e6) for z in golden.zero_crossings] == \
        [round(z["t_ns"] / 1e6) for z in truth.zero_crossings]
    assert len(golden.lco_intervals) == len(truth.lco_intervals)
    for g, t in zip(golden.lco_intervals, truth.lco_intervals):
        assert abs(g["t_start_ns"] - t["t_start_ns"]) <= 20_000_000
    with open_recording(root / f"{stem}.mcap") as rec:
        assert rec.metadata == sim.metadata
        df = rec.to_dataframe("fast")
    t, tip = fast_series(blocks, "accel_surface_tip_g")
    assert np.array_equal(df.index.to_numpy(), t)
    diff = np.abs(df["accel_surface_tip_g"].to_numpy() - tip)
    assert np.mean(diff > 0.01) < 1e-3
