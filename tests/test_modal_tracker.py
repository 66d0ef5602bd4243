"""Online modal tracking on scenario (d), against the aeroelastic model's own eigenvalues at
each test point and its flutter point; chunk invariance; estimates never span a gap."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from simulator import FlightSimulator, load_scenario
from simulator.atmosphere import FT_TO_M, isa, tas_from_mach
from simulator.flutter import modal_eigs
from telemetry_tools import ConfigError
from telemetry_tools.modal_id import au_uncertainty
from telemetry_tools.modal_tracker import ModalTrackerConfig
from telemetry_tools.pipeline import Pipeline, PipelineConfig

from _streams import rechunk

MODAL = {"modes": [{"name": "bending", "f_lo_hz": 7.0, "f_hi_hz": 13.5},
                   {"name": "rotation", "f_lo_hz": 13.5, "f_hi_hz": 30.0, "ambient": False}],
         "channels": ["accel_surface_tip_g", "accel_surface_root_g"],
         "flutter_pair": ["bending", "rotation"]}


def config(**changes):
    return PipelineConfig(lco=None, zero_crossing=(),
                          modal=ModalTrackerConfig.from_dict({**MODAL, **changes}))


def truth_modes(sc):
    """(q, bending (f, zeta), rotation (f, zeta)) of the linear model at each test point."""
    out = []
    for tp in sc.test_points:
        h = tp.altitude_ft * FT_TO_M
        rho = isa(h)[2]
        U = tas_from_mach(tp.mach, h)
        ev = modal_eigs(sc.structure, U, rho, 1.0, sc.aero_scale(tp.mach))
        f, z = np.abs(ev) / (2 * math.pi), -ev.real / np.abs(ev)
        i_b = int(np.argmin(f))
        out.append((0.5 * rho * U * U, (f[i_b], z[i_b]), (f[1 - i_b], z[1 - i_b])))
    return out


@pytest.fixture(scope="module")
def smooth():
    sc = replace(load_scenario("ht_envelope_expansion"), turbulence_sigma_mps=0.0)
    sim = FlightSimulator(sc)
    blocks = sim.run()
    p = Pipeline(sim.registry, config())
    p.run(blocks)
    return sc, sim, blocks, p


@pytest.fixture(scope="module")
def turbulent():
    sc = load_scenario("ht_envelope_expansion")
    sim = FlightSimulator(sc)
    blocks = sim.run()
    p = Pipeline(sim.registry, config())
    events = p.run(blocks)
    return sc, sim, blocks, p, events


def test_decays_in_smooth_air_match_the_models_eigenvalues(smooth):
    sc, sim, _, p = smooth
    truth = truth_modes(sc)
    decays = [e for e in p.modal.history if e.method == "decay"]
    assert len({e.test_point for e in decays}) == 5
    for e in decays:
        _, bend, rot = truth[e.test_point - 1]
        f0, z0 = bend if e.mode == "bending" else rot
        if e.mode == "bending":
            assert e.frequency_hz == pytest.approx(f0, rel=0.005)
            assert e.damping_ratio == pytest.approx(z0, abs=0.0025)
        else:  # 20-45 % damped: a fraction of a cycle is visible
            assert e.frequency_hz == pytest.approx(f0, rel=0.03)
            assert e.damping_ratio == pytest.approx(z0, rel=0.1)


def test_flutter_margin_trend_predicts_the_flutter_dynamic_pressure(smooth):
    """Zimmerman-Weissenburger from the decays of test points at 35-90 % of the flutter
    dynamic pressure predicts it within 3 %; the model's own flutter point is the reference."""
    sc, sim, _, p = smooth
    h = 15000 * FT_TO_M
    rho = isa(h)[2]

    def q_of_mach(m):
        return 0.5 * rho * tas_from_mach(m, h) ** 2

    # flutter Mach at 15 000 ft by bisection on the model's damping
    lo, hi = 0.8, 0.9
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        ev = modal_eigs(sc.structure, tas_from_mach(mid, h), rho, 1.0, sc.aero_scale(mid))
        lo, hi = (mid, hi) if np.all(ev.real < 0) else (lo, mid)
    q_f = q_of_mach(lo)
    pts = p.modal.flutter_margins
    assert len(pts) == 5
    assert all(a.margin > b.margin > 0 for a, b in zip(pts, pts[1:]))
    for pt in pts[2:]:
        assert pt.predicted_flutter_q_pa == pytest.approx(q_f, rel=0.03)


def test_ambient_estimates_in_turbulence_agree_with_the_model_within_their_uncertainty(turbulent):
    """The last ambient estimate of each test point (30 s window): frequency within 1.5 %
    (Au's law gives 0.3-0.8 % here) and damping within 3 sigma of the model's values."""
    sc, sim, _, p, _ = turbulent
    truth = truth_modes(sc)
    last = {}
    for e in p.modal.history:
        if e.method == "ambient" and e.mode == "bending":
            last[e.test_point] = e
    assert sorted(last) == [1, 2, 3, 4, 5]
    for tp, e in last.items():
        f0, z0 = truth[tp - 1][1]
        assert e.frequency_hz == pytest.approx(f0, rel=0.015)
        assert abs(e.damping_ratio - z0) < 3 * e.sigma_damping_ratio
        assert e.sigma_damping_ratio < 0.5 * max(z0, 0.01)
        # Au's law for the same window is reported beside the fit's own sigma, its
        # wide-band limit (a finite band and coloured forcing make the fit's larger)
        s_f, s_z = au_uncertainty(e.frequency_hz, e.damping_ratio, e.duration_s)
        assert (e.sigma_frequency_au_hz, e.sigma_damping_au) == pytest.approx((s_f, s_z), rel=1e-3)
        assert 0.7 < e.sigma_damping_ratio / s_z < 3.0


def test_trend_from_point_to_point_is_flagged_against_the_flight_baseline(turbulent):
    """Envelope expansion in turbulence. The model's bending mode stiffens by 3.4, 6.6, 8.0
    and 9.2 % from test point 1 and loses 17, 49, 68 and 86 % of its damping (0.8 % at the
    last point). Against the flight baseline (test point 1): a frequency shift (limit 5 %)
    exactly at points 3-5, damping drops (limit 40 %) at points 4 and 5 at least and never
    at 2; the minimum-damping warning (1 %) never before the last point. At the last point
    (0.78 %) no estimate's 95 % upper bound is below 1 %: the ambient ones are +-0.2-0.3 %,
    and the decays that stand less than 10x out of the random response (one gave
    0.36 +- 0.15 %, a decay held up by the turbulence under it) are not used (issue 11,
    row 2), so the warning is not raised at any point of this flight (that it is raised
    when a bound is below the limit is tested on given estimates below). Within a point the condition is held, and nothing is raised against the point's own
    baseline."""
    sc, sim, _, p, events = turbulent
    truth = truth_modes(sc)
    f1, z1 = truth[0][1]
    assert [round(100 * (t[1][0] / f1 - 1), 1) for t in truth[1:]] == [3.4, 6.6, 8.0, 9.2]
    windows = sim.truth.test_point_windows

    def points(kind, text):
        return {k + 1 for e in events if e.kind.value == kind and text in e.message
                for k, w in enumerate(windows) if w["t_start_ns"] <= e.t_ns <= w["t_end_ns"]}

    assert points("frequency_shift", "flight baseline") == {3, 4, 5}
    drops = points("damping_drop", "flight baseline")
    assert {4, 5} <= drops <= {3, 4, 5}
    assert points("damping_drop", "below the minimum") == set()
    assert not [e for e in events if "test point's baseline" in e.message]
    # each raised once per point, baseline and mode
    keys = [(e.kind.value, e.message.split(",")[0], next(k for k, w in enumerate(windows)
             if w["t_start_ns"] <= e.t_ns <= w["t_end_ns"]), "minimum" in e.message)
            for e in events if e.kind.value in ("frequency_shift", "damping_drop")]
    assert len(keys) == len(set(keys))


def signature(tracker):
    # iterative fits: equal to round-off (the filters are bitwise equal, the least-squares
    # iterations amplify the last bit)
    return [(e.mode, e.t_ns, e.method, round(e.frequency_hz, 6), round(e.damping_ratio, 6))
            for e in tracker.history]


def test_tracker_is_chunk_invariant(turbulent):
    """An 18 s stretch of test point 1 (10 s windows, then a rap): 1-sample, 37-sample and
    whole blocks give the same estimates."""
    sc, sim, blocks, _, _ = turbulent
    tp = sim.truth.test_point_windows[0]
    t0 = tp["t_start_ns"] + int(28e9)
    win = [b for b in blocks if t0 <= b.t0_ns < t0 + 18e9]
    cfg = config(window_s=10.0)
    ref = Pipeline(sim.registry, cfg)
    ref.run(win)
    sig = signature(ref.modal)
    assert {m for m, _, meth, *_ in sig if meth == "decay"} == {"bending", "rotation"}
    assert any(meth == "ambient" for _, _, meth, *_ in sig)
    for size in (1, 37, None):
        p = Pipeline(sim.registry, cfg)
        p.run(rechunk(win, size))
        assert signature(p.modal) == sig, size


def test_estimates_never_span_a_gap(turbulent):
    sc, sim, blocks, _, _ = turbulent
    tp = sim.truth.test_point_windows[1]
    t_gap = tp["t_start_ns"] + int(3e9)
    cut = [b for b in blocks if not (t_gap <= b.t0_ns < t_gap + int(1e9))]
    p = Pipeline(sim.registry, config())
    p.run(cut)
    amb = [e for e in p.modal.history if e.method == "ambient"]
    assert amb
    for e in amb:
        assert not (e.t_ns - 30e9 <= t_gap + 1e9 and t_gap <= e.t_ns), e
    # the test point gets estimates again once 30 s of data follow the gap (before its raps)
    assert any(t_gap + 31e9 <= e.t_ns <= tp["t_start_ns"] + 42e9 for e in amb)


def test_modal_config_errors_name_the_problem():
    with pytest.raises(ConfigError, match="unknown key"):
        ModalTrackerConfig.from_dict({"modes": [{"name": "a", "f_lo_hz": 1, "f_hi_hz": 2,
                                                 "f_centre": 1.5}]})
    with pytest.raises(ConfigError, match="flutter_pair"):
        ModalTrackerConfig.from_dict({**MODAL, "flutter_pair": ["bending", "torsion"]})
    with pytest.raises(ConfigError, match="rate_hz"):
        ModalTrackerConfig.from_dict({**MODAL, "rate_hz": 50.0})
    with pytest.raises(ConfigError, match="at least one"):
        ModalTrackerConfig.from_dict({})
    with pytest.raises(ConfigError, match="unknown key"):
        PipelineConfig.from_dict({"modal": {**MODAL, "window": 20}})


def test_decay_after_a_sweep_longer_than_the_window_in_any_blocking():
    """A 20 s log sweep, then the free decay: its bound uses the ambient data before the
    sweep, which the tracker keeps while the decay is pending, so 50 ms blocks and one
    block give the same estimate and sigma."""
    from scipy import signal

    from telemetry_tools import Block
    from telemetry_tools.channels import ChannelRegistry, ChannelSpec

    fs, n = 2000.0, int(90 * 2000)
    t = np.arange(n) / fs
    rng = np.random.default_rng(3)
    w = 2 * np.pi * 10.0
    b, a = signal.cont2discrete(([w * w], [1, 2 * 0.03 * w, w * w]), 1 / fs, method="bilinear")[:2]
    cmd = np.zeros(n)
    on = (t >= 40) & (t < 60)
    cmd[on] = np.sin(2 * np.pi * 5 * (6 ** ((t[on] - 40) / 20)) * 20 / np.log(6))
    y = signal.lfilter(b.ravel(), a, 0.02 * rng.standard_normal(n) + 0.5 * cmd)
    x = np.column_stack([y + 1e-3 * rng.standard_normal(n), 0.5 * y + 1e-3 * rng.standard_normal(n),
                         cmd])
    chs = ("acc_tip_g", "acc_root_g", "excitation_cmd_deg")
    reg = ChannelRegistry([ChannelSpec(chs[0], "g", "acceleration", fs),
                           ChannelSpec(chs[1], "g", "acceleration", fs),
                           ChannelSpec(chs[2], "deg", "angle", fs)])
    cfg = PipelineConfig(zero_crossing=(), lco=None, modal=ModalTrackerConfig.from_dict(
        {"channels": list(chs[:2]), "modes": [{"name": "bending", "f_lo_hz": 7.0, "f_hi_hz": 13.5}]}))
    blocks = [Block("fast", k, int(i * 1e9 / fs), fs, chs, x[i:i + 100])
              for k, i in enumerate(range(0, n, 100))]

    def decays(stream):
        # (iterative fits agree to round-off, as in signature() above)
        return [(e.t_ns, round(e.value("damping_ratio").value, 6), round(e.value("damping_ratio").sigma, 6))
                for e in Pipeline(reg, cfg).run(stream)
                if e.kind.value == "modal_estimate" and "decay" in e.message]

    got = decays(blocks)
    assert len(got) == 1 and abs(got[0][1] - 0.03) < 3 * got[0][2]
    assert decays(rechunk(blocks, None)) == got


def test_damping_alarms_need_the_confidence_bound_past_the_limit():
    """Issue 11 row 2: decay fits gave 0.2-1.3 % damping with large sigmas where the truth
    was 2.8-3.9 %, and every one below 1 % raised the minimum-damping WARNING. The WARNING
    (and a damping_drop) now needs the estimate's upper 95 % bound past the limit."""
    from telemetry_tools.modal_tracker import ModalEstimate, ModalTracker, ModalTrackerConfig, \
        _TestPoint

    cfg = ModalTrackerConfig.from_dict({"modes": [{"name": "bending", "f_lo_hz": 5.0,
                                                   "f_hi_hz": 15.0,
                                                   "baseline_damping": 0.03}]})

    def alarms(z, sz):
        e = ModalEstimate("bending", 0, "decay", 10.0, z, 0.05, sz, "a_g", 3.0)
        return [ev.message for ev in ModalTracker(cfg)._check(_TestPoint(1, 1e4, 0), e)]

    # 0.6 +- 0.9 %: the bound (2.1 %) is above both limits (1 % and 60 % of 3 % = 1.8 %)
    assert alarms(0.006, 0.009) == []
    # 0.6 +- 0.2 %: bound 0.93 %, below both: the WARNING (the drop is said by it)
    msg = alarms(0.006, 0.002)
    assert len(msg) == 1 and "upper bound 0.9 %" in msg[0] and "below the minimum 1.0 %" in msg[0]
    # 1.2 +- 0.3 %: bound 1.7 % < 1.8 %: a drop from the baseline, no WARNING
    msg = alarms(0.012, 0.003)
    assert len(msg) == 1 and "below the configured baseline 3.0 %" in msg[0]
    # 1.2 +- 0.5 %: bound 2.0 %: neither
    assert alarms(0.012, 0.005) == []


@pytest.mark.parametrize("seed", [2, 7, 9, 11, 20, 27])
def test_no_damping_alarm_without_evidence_on_the_independent_family(seed):
    """Issue 11, row 2, on recordings of the independent generator (testgen, modes of 1-5 %
    in patchy turbulence, a sweep and a rap near the end), which raised 1-2 damping alarms
    each: the decays after the sweep and the rap stood 4-6x out of the random response and
    gave 0.5-1.4 % for true 1.3-4.8 % (7, 9, 11); a first ambient estimate of +-3 % taken
    as the baseline made a "drop" (20); at a true 1.1-1.4 % one estimate in a run of
    overlapping windows had its 95 % bound under 1 % (2, 20, 27). Now: none, and every
    estimate used is ambient."""
    from testgen import draw_spec, generate, modal_bands

    rec = generate(draw_spec(seed, band_rms_g=0.3 if seed % 2 else None))
    cfg = PipelineConfig(lco=None, modal=ModalTrackerConfig.from_dict(
        {"modes": modal_bands(rec.truth), "channels": ["AZ_ELEV_TIP", "AZ_FUS_AFT"]}))
    p = Pipeline(rec.registry, cfg)
    events = p.run(rec.blocks)
    assert not [e for e in events if e.kind.value == "damping_drop"]
    assert p.modal.history and all(e.method == "ambient" for e in p.modal.history)


@pytest.mark.parametrize("upper_g", [0.15, 0.3])
def test_two_modes_in_one_band_are_two_tracks_not_a_jump(upper_g):
    """Issue 11, row 7: a band (13.5-30 Hz) holding two modes of similar strength (17 and
    24 Hz, testgen, patchy turbulence) gave one track that jumped between them, whichever
    was the stronger in the window, and raised "+44 % frequency shift". Now the named track
    follows one mode, the other is reported as a second track "rotation#2", and nothing is
    raised. With the upper mode twice as strong (0.3 g), each is still fitted in its own
    share of the band (the review found them swapped, losing both estimates)."""
    from testgen import Mode, draw_spec, generate

    modes = (Mode(17.0, 0.02, surface_g=0.15, airframe_g=0.1, hinge_nm=5.0,
                  position_deg=0.01, command_g_per_deg=0.01),
             Mode(24.0, 0.025, surface_g=upper_g, airframe_g=0.1, hinge_nm=5.0,
                  position_deg=0.01, command_g_per_deg=0.01))
    rec = generate(replace(draw_spec(1), modes=modes, sweeps=(), raps=(), duration_s=150.0))
    cfg = PipelineConfig(lco=None, modal=ModalTrackerConfig.from_dict(
        {"modes": [{"name": "rotation", "f_lo_hz": 13.5, "f_hi_hz": 30.0}],
         "channels": ["AZ_ELEV_TIP", "AZ_FUS_AFT"]}))
    p = Pipeline(rec.registry, cfg)
    events = p.run(rec.blocks)
    tracks: dict[str, list[float]] = {}
    for e in p.modal.history:
        tracks.setdefault(e.mode, []).append(e.frequency_hz)
    assert set(tracks) == {"rotation", "rotation#2"}
    assert {(e.band, e.second_track) for e in p.modal.history} == {("rotation", False),
                                                                   ("rotation", True)}
    near = {name: {round(min((17.0, 24.0), key=lambda f0: abs(f0 - f))) for f in fs}
            for name, fs in tracks.items()}
    assert near["rotation"] != near["rotation#2"] and all(len(v) == 1 for v in near.values())
    assert min(len(v) for v in tracks.values()) >= 20
    assert not [e for e in events if e.kind.value in ("frequency_shift", "damping_drop")]


def test_damping_alarm_rules_on_a_sequence_of_estimates():
    """Review of issue 11's row 2 (direct estimates into the tracker's check):
    (a) an isolated 95 % bound under the minimum, then clean windows, then another one four
    minutes later is no WARNING (the run of low windows must last a whole window);
    (b) a damping falling 3.0 -> 1.3 % in small steps over 100 s (sigma falling with it, as
    Au's law has it) is caught as a drop: a sharper estimate replaces the point's baseline
    only within the point's first window, so the baseline does not follow the drop down."""
    from telemetry_tools.modal_tracker import ModalEstimate, ModalTracker, _TestPoint

    cfg = ModalTrackerConfig.from_dict({"modes": [{"name": "bending", "f_lo_hz": 5.0,
                                                   "f_hi_hz": 15.0}]})

    def est(t_s, z, sz):
        return ModalEstimate("bending", int(t_s * 1e9), "ambient", 10.0, z, 0.05, sz, "a_g",
                             30.0)

    tr, tp = ModalTracker(cfg), _TestPoint(1, 1e4, 0)
    seq = [(0, 0.008, 0.0008)] + [(t, 0.014, 0.0008) for t in range(10, 240, 10)] + \
        [(240, 0.008, 0.0008)]
    assert not [m for t, z, s in seq for m in tr._check(tp, est(t, z, s))]
    # a whole window of low bounds is one
    tr, tp = ModalTracker(cfg), _TestPoint(1, 1e4, 0)
    low = [m for t in range(0, 40, 2) for m in tr._check(tp, est(t, 0.006, 0.0008))]
    assert [m.severity.name for m in low] == ["WARNING"] and low[0].t_ns == 30_000_000_000
    tr, tp = ModalTracker(cfg), _TestPoint(1, 1e4, 0)
    zs = [0.03 - 0.0017 * k for k in range(11)]
    out = [m for k, z in enumerate(zs)
           for m in tr._check(tp, est(10 * k, z, 0.0012 * math.sqrt(z / 0.03)))]
    assert any("below the test point's baseline" in m.message for m in out)
