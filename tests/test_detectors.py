"""Online detectors: zero hinge moment, LCO, data quality, pipeline chunk invariance."""

from __future__ import annotations

import dataclasses
import math
import types
from dataclasses import replace

import numpy as np
import pytest

from simulator import FlightSimulator, load_scenario
from telemetry_tools import Block, ConfigError
from telemetry_tools.blocks import concat_blocks
from telemetry_tools.data_quality import DataQuality, DataQualityConfig
from telemetry_tools.lco_detector import LcoConfig, LcoDetector
from telemetry_tools.pipeline import Pipeline, PipelineConfig
from telemetry_tools.zero_crossing import ZeroCrossingConfig

from _streams import rechunk


def fly(name, **changes):
    sc = load_scenario(name)
    if changes.pop("linear_hinge", False):
        sc = replace(sc, elements=tuple(replace(e, enabled=False) for e in sc.elements))
    sc = replace(sc, **changes)
    sim = FlightSimulator(sc)
    return sim, sim.run()


@pytest.fixture(scope="module")
def flight_b():
    return fly("ht_clearance_lco")


@pytest.fixture(scope="module")
def flight_a():
    return fly("ht_clearance_lco_free")


def kinds(events, kind):
    return [e for e in events if e.kind.value == kind]


@pytest.mark.parametrize("name", ["ht_clearance_lco_free", "ht_clearance_lco"])
def test_zero_crossings_within_a_tenth_of_a_second(name):
    """Under the simulator's strain-gauge noise, 1 % gain error, near-zero nonlinearity and
    35 N·m offset (taken from the ground reading), every crossing of the static hinge moment
    is found within 0.1 s. Smooth air and a linear hinge: with turbulence the true load
    itself fluctuates by tens of N·m, and in a freeplay the gauge reads a flat zero while
    the surface floats, which limits any estimate (see the closing note)."""
    sim, blocks = fly(name, turbulence_sigma_mps=0.0, linear_hinge=True)
    events = Pipeline(sim.registry).run(blocks)
    truth = np.array([z["t_ns"] for z in sim.truth.zero_crossings])
    found = np.array([e.t_ns for e in kinds(events, "zero_crossing")])
    assert len(found) == len(truth) == 5
    assert np.max(np.abs(found - truth)) < 0.1e9
    for e, z in zip(kinds(events, "zero_crossing"), sim.truth.zero_crossings):
        assert abs(e.value("nz").value - z["nz_g"]) < 0.05
        assert np.sign(e.value("rate").value) == np.sign(z["rate_nm_per_s"])


def test_calibration_offset_is_reported_as_such_not_as_a_crossing(flight_a):
    sim, blocks = flight_a
    events = Pipeline(sim.registry).run(blocks)
    (off,) = kinds(events, "zero_offset")
    assert off.value("offset").value == pytest.approx(sim.scenario.strain_gauge.offset_nm, abs=1.0)
    # nothing happens on the ground: no crossing, no band events before the flight
    t_flight = sim.t_flight0_ns
    assert not [e for e in events if e.kind.value.startswith("zero_") and e.kind.value !=
                "zero_offset" and e.t_ns < t_flight]


def test_offset_given_in_the_config_is_used(flight_a):
    """The configured zero replaces the ground reading: 35 N·m (the gauge's true offset,
    measured on the ground as 34.99) gives the same crossings as the measured zero; -80 N·m
    moves every crossing by the time the load takes to change by 115 N·m."""
    sim, blocks = flight_a

    def crossings(offset):
        cfg = PipelineConfig(zero_crossing=(ZeroCrossingConfig(offset_nm=offset),))
        ev = Pipeline(sim.registry, cfg).run(blocks)
        return ev, np.array([e.t_ns for e in kinds(ev, "zero_crossing")]) / 1e9

    auto = np.array([e.t_ns for e in kinds(Pipeline(sim.registry).run(blocks),
                                            "zero_crossing")]) / 1e9
    ev, t35 = crossings(35.0)
    assert not kinds(ev, "zero_offset") and len(t35) == len(auto) == 5
    assert np.max(np.abs(t35 - auto)) < 0.01
    assert all(e.value("offset").value == 35.0 for e in kinds(ev, "zero_crossing"))
    ev, t80 = crossings(-80.0)
    rates = np.array([e.value("rate").value for e in kinds(ev, "zero_crossing")])
    assert len(t80) == 5
    # a zero 115 N·m lower is reached earlier on a rising load, later on a falling one
    assert np.all(np.abs(t80 - auto) > 0.05) and np.all(np.sign(auto - t80) == np.sign(rates))


def test_lco_detected_near_zero_hinge_moment_only(flight_b):
    sim, blocks = flight_b
    events = Pipeline(sim.registry).run(blocks)
    onsets = kinds(events, "lco_onset")
    truth = sim.truth.lco_intervals
    assert len(truth) == 3
    for lco in truth:
        hits = [e for e in onsets if lco["t_start_ns"] - 2e9 <= e.t_ns <= lco["t_end_ns"]]
        assert hits, lco
        first = min(hits, key=lambda e: e.t_ns)
        declared = first.t_ns + first.value("declared_after").value * 1e9
        assert declared - lco["t_start_ns"] < 2.5e9
        # (the truth averages the whole interval, the detector its first 8 steady cycles)
        assert abs(first.value("frequency").value / lco["frequency_hz"] - 1) < 0.05
        assert first.value("in_zero_band").value == 1.0
    # no onset outside the true LCO intervals
    for e in onsets:
        assert any(l["t_start_ns"] - 2e9 <= e.t_ns <= l["t_end_ns"] for l in truth), e
    assert len(kinds(events, "lco_end")) == len(onsets)


def test_one_oscillation_is_one_event_naming_every_channel(flight_b):
    """Issue 10 row 8: one LCO gave four ``lco_onset`` events, one per accelerometer, and
    event lines of over 300 characters. Now: one onset (the alarm, at the first channel's
    declaration) and one end per oscillation, the end naming every channel, largest
    first; each line fits a terminal."""
    sim, blocks = flight_b
    events = Pipeline(sim.registry).run(blocks)
    onsets, ends = kinds(events, "lco_onset"), kinds(events, "lco_end")
    truth = sim.truth.lco_intervals
    for lco in truth:
        hits = [e for e in onsets if lco["t_start_ns"] - 2e9 <= e.t_ns <= lco["t_end_ns"]]
        assert len(hits) == 1, hits
    assert len(onsets) == len(ends) == len(truth)
    accels = {s.name for s in sim.registry.by_quantity("acceleration")}
    for e in ends:
        assert len(e.channels) == len(set(e.channels)) and set(e.channels) <= accels
    widest = max(ends, key=lambda e: len(e.channels))
    assert set(widest.channels) == accels  # the strong LCO shows on every accelerometer
    # largest first: the surface tip moves most, the pilot seat least
    assert widest.channels[0] == "accel_surface_tip_g" and widest.channels[-1] == \
        "accel_pilot_seat_g"
    assert f"; {len(accels)} channels, peak" in widest.message
    assert max(len(str(e)) for e in events) <= 160
    assert all(e.channels[0] in str(e) for e in events if e.channels)


def test_no_lco_alarm_in_the_lco_free_flight(flight_a):
    """Scenario (a): turbulence, a log sweep and raps; no LCO alarm."""
    sim, blocks = flight_a
    events = Pipeline(sim.registry).run(blocks)
    assert kinds(events, "lco_onset") == []


def signature(events):
    return sorted((e.kind.value, e.t_ns, e.t_end_ns, e.channels,
                   tuple((v.name, round(v.value, 9)) for v in e.values)) for e in events)


def test_pipeline_is_chunk_invariant(flight_b):
    """1-sample, 37-sample and whole-record blocks give the same events."""
    sim, blocks = flight_b
    # a 30 s window around the first LCO keeps the 1-sample run short
    t0 = sim.t_flight0_ns + int(14e9)
    win = [b for b in blocks if t0 <= b.t0_ns < t0 + 30e9]
    ref = signature(Pipeline(sim.registry).run(win))
    assert any(k == "lco_onset" for k, *_ in ref) and any(k == "zero_crossing" for k, *_ in ref)
    for size in (37, None):
        assert signature(Pipeline(sim.registry).run(rechunk(win, size))) == ref, size
    short = [b for b in win if b.t0_ns < t0 + 8e9]
    ref_short = signature(Pipeline(sim.registry).run(short))
    assert signature(Pipeline(sim.registry).run(rechunk(short, 1))) == ref_short


def test_whole_flight_is_chunk_and_interleaving_invariant(flight_a):
    """Flight (a) from the ground run through take-off, crossings, sweeps and raps: the
    simulator's blocks, 37-sample blocks, each group in one block, and the flight-data
    group arriving 3 s late give the same events (zero offset included)."""
    sim, blocks = flight_a
    ref = signature(Pipeline(sim.registry).run(blocks))
    got = {k for k, *_ in ref}
    assert {"zero_offset", "zero_crossing", "zero_band_enter", "zero_band_exit"} <= got
    for size, lag in ((37, None), (None, None), (None, {"flight": 3.0}), (37, {"fast": 3.0})):
        assert signature(Pipeline(sim.registry).run(rechunk(blocks, size, lag))) == ref, (size, lag)


def test_data_quality_is_chunk_invariant_and_counts_each_anomaly():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((20000, 3)).astype(np.float32) * 0.01
    x[5000, 0] = 2.0                 # a spike
    x[8000:9500, 1] = x[7999, 1]     # stuck at its last value for 0.75 s
    x[12000:12003, 2] = np.nan       # invalid samples
    chs = ("accel_surface_tip_g", "accel_surface_root_g", "accel_pilot_seat_g")

    def run(per):
        dq, ev, masks = DataQuality(), [], []
        for k, i in enumerate(range(0, 20000, per)):
            ev += dq.process(Block("fast", k, i * 500000, 2000.0, chs, x[i:i + per]))
            masks.append(dq.last_mask)
        return sorted((e.kind.value, e.t_ns, e.t_end_ns, e.channels) for e in ev + dq.finish()), \
            np.concatenate(masks)

    ref_ev, ref_mask = run(100)
    for per in (1, 37, 20000):
        ev, mask = run(per)
        assert ev == ref_ev and np.array_equal(mask, ref_mask), per
    # exactly the three anomalies, each once, where they were put
    assert [(k, ch[0]) for k, _, _, ch in ref_ev] == [
        ("data_gap", chs[2]), ("spike", chs[0]), ("stuck_sensor", chs[1])]
    t_of = {k: (t0, t1) for k, t0, t1, _ in ref_ev}
    assert t_of["spike"] == (5000 * 500000, 5000 * 500000)
    assert t_of["data_gap"] == (12000 * 500000, 12002 * 500000)
    # stuck from the n-th repeat on (0.5 s = 1000 samples): a causal check cannot know before
    assert t_of["stuck_sensor"] == (8998 * 500000, 9499 * 500000)  # run starts at 7999
    assert ref_mask.sum(axis=0).tolist() == [1, 502, 3]


def test_saturation_is_a_flat_top_of_a_moving_signal_not_a_quantised_sensor_at_rest():
    rng = np.random.default_rng(4)
    t = np.arange(20000) / 2000.0
    lsb = 0.001
    # a sensor at rest: two codes of noise; a clipped sine at +-0.5 g
    rest = np.round(0.4 * lsb * rng.standard_normal(len(t)) / lsb) * lsb
    clipped = np.clip(np.sin(2 * np.pi * 10 * t) * 0.8, -0.5, 0.5)
    x = np.column_stack([rest, clipped])
    dq = DataQuality()
    ev = dq.process(Block("fast", 0, 0, 2000.0, ("a_g", "b_g"), x)) + dq.finish()
    sat = dq.last_mask & ~dq.last_invalid_mask
    assert not sat[:, 0].any() and not any(e.channels == ("a_g",) for e in ev
                                             if e.kind.value == "saturation")
    # every clipped sample after the rail has been seen (and the run of 5 reached) is saturated
    on_rail = np.abs(clipped) >= 0.5
    assert sat[:, 1].sum() > 0.9 * on_rail[2000:].sum() and not sat[~on_rail, 1].any()
    # a bit error above the rail does not move the rail: the clipping is still seen
    spiked = clipped.copy()
    spiked[5000] = 3.0
    dq2 = DataQuality()
    dq2.process(Block("fast", 0, 0, 2000.0, ("b_g",), spiked[:, None]))
    sat2 = dq2.last_mask[:, 0] & ~dq2.last_invalid_mask[:, 0]
    assert sat2[6000:].sum() == sat[6000:, 1].sum() and dq2.last_invalid_mask[5000, 0]
    with pytest.raises(ConfigError, match="saturation_run=1 must be an integer >= 2"):
        DataQualityConfig(saturation_run=1)


def test_bad_detector_config_values_name_the_key_and_value():
    with pytest.raises(ConfigError, match=r"\[lco\]: k_sigma=-1 must be > 0; "
                                          r"filter_order=3 must be even"):
        PipelineConfig.from_dict({"lco": {"k_sigma": -1, "filter_order": 3}})
    with pytest.raises(ConfigError, match=r"\[zero_crossing\]: band_fraction=2 must be in"):
        PipelineConfig.from_dict({"zero_crossing": [{"band_fraction": 2}]})
    with pytest.raises(ConfigError, match=r"\[data_quality\]: saturation_run=0 must be"):
        PipelineConfig.from_dict({"data_quality": {"saturation_run": 0}})


def test_unknown_detector_config_keys_are_rejected():
    with pytest.raises(ConfigError, match=r"\[lco\]: unknown key\(s\) \['sensitivity'\]"):
        PipelineConfig.from_dict({"lco": {"sensitivity": 3}})
    with pytest.raises(ConfigError, match=r"unknown section\(s\) \['alarms'\]"):
        PipelineConfig.from_dict({"alarms": {}})


def _accel_blocks(x, rate=2000.0, block=100, drop=()):
    """One acceleration channel cut into blocks; blocks whose index is in ``drop`` are lost."""
    out = []
    for k, i in enumerate(range(0, len(x), block)):
        if k in drop:
            continue
        out.append(Block("fast", k, int(i * 1e9 / rate), rate, ("accel_g",),
                         x[i:i + block, None].astype(np.float32)))
    return out


#: The amplitude rules of issue 4 (the evidence test off). A clean sine switched on over
#: white sensor noise is ambiguous to the evidence test (every band sat at the noise floor,
#: which says nothing of a mode's random response: it waits for the default coherence time,
#: about 10 s at 10 Hz), so the tests of the mechanics (holes, episodes, the hinge-moment
#: hold, the excitation log) use these rules, under which such a sine is declared after 8
#: cycles and the holes fall inside the LCO.
AMPLITUDE_RULES = dict(bank_per_octave=0, coherence_times=0.0)


def _lco_events(blocks, **config):
    from telemetry_tools.lco_detector import LcoDetector

    det = LcoDetector(LcoConfig(**config), acceleration_channels=("accel_g",))
    ev = []
    for b in blocks:
        ev += det.process(b, None)
    return ev + det.finish()


def test_lco_on_a_steady_sine_with_a_lost_packet_is_one_lco():
    """10 Hz, 0.3 g over noise of 0.01 g (amplitude rules): declared after 8 cycles; a lost
    50 ms block is bridged (no end, no second onset); a 1 s hole ends it."""
    rng = np.random.default_rng(5)
    t = np.arange(int(20 * 2000)) / 2000
    x = np.where(t > 2.0, 0.3 * np.sin(2 * np.pi * 10 * t), 0.0) + 0.01 * rng.standard_normal(len(t))
    ev = _lco_events(_accel_blocks(x, drop={100}), **AMPLITUDE_RULES)  # 5.0-5.05 s lost
    on = kinds(ev, "lco_onset")
    ends = kinds(ev, "lco_end")
    assert len(on) == 1 and len(ends) == 1 and "end of data" in ends[0].message
    assert on[0].value("frequency").value == pytest.approx(10.0, rel=0.01)
    assert on[0].value("amplitude").value == pytest.approx(0.3, rel=0.05)
    assert abs(on[0].t_ns / 1e9 - 2.0) < 0.15 and on[0].value("declared_after").value < 1.0
    ev = _lco_events(_accel_blocks(x, drop=set(range(100, 120))), **AMPLITUDE_RULES)  # 1 s lost
    first_end = kinds(ev, "lco_end")[0]
    assert "data gap" in first_end.message and first_end.t_ns == 5_000_000_000  # data stopped
    assert len(kinds(ev, "lco_onset")) == 2


@pytest.mark.parametrize(("t_on_s", "cycles"), [(2.0, 10), (8.0, 20)])
def test_divergent_oscillation_is_declared_while_it_grows(t_on_s, cycles):
    """A 12 Hz oscillation growing 8 % per cycle (negative damping of -1.2 %) out of the
    sensor's noise never has a steady envelope; it is declared as divergent long before it
    would settle: within 10 cycles of the start of its growth while the bank's backgrounds
    are not ready (2 s into the record), and within 20 once they are, but sat at the noise
    floor (8 s): then no background says what the random response would be, and the growth
    must outlast the coherence of a 1 % mode's random response (16 cycles)."""
    rng = np.random.default_rng(6)
    t = np.arange(int((t_on_s + 4.0) * 2000)) / 2000
    a = 0.02 * np.exp(np.log(1.08) * 12 * np.clip(t - t_on_s, 0, None))
    x = np.where(t > t_on_s, a * np.sin(2 * np.pi * 12 * t), 0.0) \
        + 0.005 * rng.standard_normal(len(t))
    on = kinds(_lco_events(_accel_blocks(x)), "lco_onset")
    assert on and on[0].value("divergent").value == 1.0
    assert "DIVERGENT" in on[0].message
    declared = on[0].t_ns / 1e9 + on[0].value("declared_after").value
    assert declared < t_on_s + cycles / 12


@pytest.mark.parametrize("f_hz", [4.5, 36.0])
def test_lco_amplitude_in_g_at_the_band_edges_on_a_1g_offset(f_hz):
    """The band-pass (4-40 Hz) passes 0.7-0.9 of the amplitude near its edges; the reported
    amplitude is corrected by its gain at the LCO frequency. The accelerometer reads 1 g at
    rest and loses a packet: the filter restarts from rest at the offset, so the hole keeps
    the LCO (no end, no second onset) and leaves no step transient."""
    rng = np.random.default_rng(8)
    t = np.arange(int(20 * 2000)) / 2000
    x = 1.0 + np.where(t > 2.0, 0.3 * np.sin(2 * np.pi * f_hz * t), 0.0) \
        + 0.005 * rng.standard_normal(len(t))
    ev = _lco_events(_accel_blocks(x, drop={150}))
    on, ends = kinds(ev, "lco_onset"), kinds(ev, "lco_end")
    assert len(on) == 1 and len(ends) == 1 and "end of data" in ends[0].message
    assert on[0].value("amplitude").value == pytest.approx(0.3, rel=0.03)
    assert ends[0].value("peak_amplitude").value == pytest.approx(0.3, rel=0.05)
    assert on[0].value("frequency").value == pytest.approx(f_hz, rel=0.01)


def test_clipped_lco_is_declared_through_the_pipeline():
    """A 10 Hz, 3 g oscillation on a +-2 g accelerometer: data quality reports saturation,
    and the LCO detector still counts the cycles of the clipped signal (its amplitude is
    then a lower bound)."""
    from telemetry_tools.channels import ChannelRegistry, ChannelSpec

    reg = ChannelRegistry([ChannelSpec("accel_g", "g", "acceleration", 2000.0)])
    rng = np.random.default_rng(9)
    t = np.arange(int(12 * 2000)) / 2000
    x = 1.0 + np.where(t > 2.0, 3.0 * np.sin(2 * np.pi * 10 * t), 0.0) \
        + 0.01 * rng.standard_normal(len(t))
    ev = Pipeline(reg, PipelineConfig(zero_crossing=())).run(
        _accel_blocks(np.clip(x, -1.0, 3.0)))
    assert kinds(ev, "saturation")
    on = kinds(ev, "lco_onset")
    assert len(on) == 1 and abs(on[0].t_ns / 1e9 - 2.0) < 0.2
    assert on[0].value("frequency").value == pytest.approx(10.0, rel=0.01)
    assert on[0].value("amplitude").value > 1.5  # clipped at 2 g from the offset


def _emitted_when(pipe, blocks, kind):
    """(event, stream time of the block that produced it) for each event of ``kind``."""
    out = []
    for b in blocks:
        out += [(e, b.end_ns) for e in pipe.process(b) if e.kind.value == kind]
    return out + [(e, None) for e in pipe.finish() if e.kind.value == kind]


def test_lco_onset_waits_only_for_a_hinge_moment_that_is_published():
    """No hinge-moment gauge: the onset is emitted in the block that declares it. A gauge
    with its own name: the onset carries its value. A gauge whose telemetry stopped: a
    live pipeline (hold 0.5 s) still raises the alarm at once; a replay one waits."""
    from telemetry_tools.channels import ChannelRegistry, ChannelSpec

    rng = np.random.default_rng(10)
    t = np.arange(int(10 * 2000)) / 2000
    x = np.where(t > 2.0, 0.4 * np.sin(2 * np.pi * 10 * t), 0.0) + 0.01 * rng.standard_normal(len(t))
    acc = _accel_blocks(x)
    reg = ChannelRegistry([ChannelSpec("accel_g", "g", "acceleration", 2000.0)])
    cfg = PipelineConfig(lco=LcoConfig(**AMPLITUDE_RULES))  # a clean sine: see AMPLITUDE_RULES
    (on, at), = _emitted_when(Pipeline(reg, cfg), acc, "lco_onset")
    declared = on.t_ns + on.value("declared_after").value * 1e9
    assert at is not None and at - declared <= 0.05e9
    assert "hinge_moment" not in [q.name for q in on.values]

    reg.register(ChannelSpec("hm_left_nm", "N·m", "hinge_moment", 200.0))
    t_hm = np.arange(int(10 * 200)) / 200
    hm = 1000.0 * np.cos(2 * np.pi * t_hm / 40)  # ~+1000 N·m, out of its +-400 N·m band
    hm_blocks = [Block("hm", k, int(i * 5e6), 200.0, ("hm_left_nm",), hm[i:i + 10, None])
                 for k, i in enumerate(range(0, len(hm), 10))]
    both = [b for pair in zip(acc, hm_blocks) for b in pair]
    (on, at), = _emitted_when(Pipeline(reg, cfg), both, "lco_onset")
    assert on.value("hinge_moment").value == pytest.approx(1000.0 * np.cos(2 * np.pi * on.t_ns / 40e9), abs=10.0)
    assert on.value("in_zero_band").value == 0.0

    stopped = [b for b in both if b.group != "hm" or b.t0_ns < 1.0e9]  # gauge lost at 1 s
    (on, at), = _emitted_when(Pipeline(reg, cfg, max_hold_s=0.5), stopped, "lco_onset")
    declared = on.t_ns + on.value("declared_after").value * 1e9
    assert at is not None and at - declared <= 0.55e9
    (on, at), = _emitted_when(Pipeline(reg, cfg), stopped, "lco_onset")
    assert at is None  # replay: held for the gauge up to the end of this 10 s stream


def test_forced_response_to_many_dwells_is_never_an_lco_in_any_blocking():
    """60 FCS dwells at 10 Hz (1 s each, 2.5 s apart) with a 0.3 g forced response: no
    LCO, whether the 150 s arrive in 50 ms blocks or as one block (the excitation log keeps
    every interval of a block, however many)."""
    rate = 2000.0
    rng = np.random.default_rng(11)
    t = np.arange(int(150 * rate)) / rate
    cmd = np.zeros_like(t)
    acc = 0.005 * rng.standard_normal(len(t))
    for k in range(60):
        on = (t >= 1.0 + 2.5 * k) & (t < 2.0 + 2.5 * k)
        cmd[on] = np.sin(2 * np.pi * 10 * t[on])
        acc[on] += 0.3 * np.sin(2 * np.pi * 10 * t[on])
    x = np.column_stack([acc, cmd])
    from telemetry_tools.lco_detector import LcoDetector

    for per, rules in ((100, {}), (len(t), {}), (100, AMPLITUDE_RULES),
                       (len(t), AMPLITUDE_RULES)):
        det = LcoDetector(LcoConfig(**rules), acceleration_channels=("accel_g",))
        ev = []
        for k, i in enumerate(range(0, len(t), per)):
            ev += det.process(Block("fast", k, int(i * 1e9 / rate), rate,
                                    ("accel_g", "excitation_cmd_deg"), x[i:i + per]), None)
        assert kinds(ev + det.finish(), "lco_onset") == [], (per, rules)
    # the same response without the command on the stream is an LCO each time under the
    # amplitude rules (the evidence test sees 1 s dwells as too short to tell)
    det = LcoDetector(LcoConfig(**AMPLITUDE_RULES), acceleration_channels=("accel_g",))
    ev = det.process(Block("fast", 0, 0, rate, ("accel_g",), acc[:, None]), None) + det.finish()
    assert len(kinds(ev, "lco_onset")) >= 50


def test_spike_on_a_quantised_sensor_at_rest_needs_more_than_a_few_codes():
    """At rest a quantised sensor toggles between two codes; a load that moves it by 6 codes is
    not a spike, a bit error of 100 codes is (a range of one or two codes is no scale)."""
    rng = np.random.default_rng(12)
    lsb = 0.002
    x = np.round(0.25 * rng.standard_normal(4000)) * lsb
    x[2000:] += 6 * lsb        # a real step of 6 codes
    x[3000] += 100 * lsb       # a bit error
    dq = DataQuality()
    ev = dq.process(Block("fast", 0, 0, 2000.0, ("a_g",), x[:, None])) + dq.finish()
    spikes = kinds(ev, "spike")
    assert [e.t_ns for e in spikes] == [3000 * 500000]


def test_stream_filter_equals_scipy_sosfilt_across_blocks():
    """The compiled filter of the detectors against scipy's sosfilt started at rest at the
    first sample, over blocks of 1, 37 and all samples (a pure function and its wrapper)."""
    from scipy import signal

    from telemetry_tools.detector_base import StreamFilter

    rng = np.random.default_rng(13)
    x = 5.0 + rng.standard_normal((3000, 3))
    sos = signal.butter(4, (4.0, 40.0), btype="bandpass", fs=2000.0, output="sos")
    ref, _ = signal.sosfilt(sos, x, axis=0, zi=signal.sosfilt_zi(sos)[:, :, None] * x[0])
    for per in (1, 37, 3000):
        f = StreamFilter(sos, 3)
        got = np.concatenate([f(x[i:i + per]) for i in range(0, 3000, per)])
        np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12)


def test_zero_from_a_long_taxi_with_q_clamped_at_zero_in_any_blocking(flight_a):
    """Air-data computers clamp a low dynamic pressure to 0 Pa: on a 165 s taxi that is a
    reading of 'on the ground', not a stuck sensor (issue 11 row 4). The zero is the
    ground reading (35 N·m) and the crossings are the same in 50 ms blocks and in one
    block per group (replay never gives up waiting for the dynamic pressure)."""
    sim, blocks = flight_a
    pre = [b for b in blocks if b.end_ns <= 5e9]
    extra = int(160e9)
    out = [Block(b.group, 0, b.t0_ns + r * int(5e9), b.rate_hz, b.channels, b.data)
           for r in range(32) for b in pre]
    out += [Block(b.group, 0, b.t0_ns + extra, b.rate_hz, b.channels, b.data) for b in blocks]
    out.sort(key=lambda b: (b.t0_ns, b.group))
    seq, taxi = {}, []
    for b in out:
        d = np.array(b.data)
        if b.group == "flight":
            j = b.channels.index("dynamic_pressure_pa")
            d[:, j] = np.where(d[:, j] < 100.0, 0.0, d[:, j])
        seq[b.group] = seq.get(b.group, -1) + 1
        taxi.append(Block(b.group, seq[b.group], b.t0_ns, b.rate_hz, b.channels, d))

    def zero_and_crossings(stream):
        ev = Pipeline(sim.registry).run(stream)
        return ([(e.severity.name, round(e.value("offset").value, 3)) for e in kinds(ev, "zero_offset")],
                [e.t_ns for e in kinds(ev, "zero_crossing")], ev)

    zo, zc, ev = zero_and_crossings(taxi)
    assert not any(e.kind.value == "stuck_sensor" and e.channels == ("dynamic_pressure_pa",)
                   for e in ev)
    assert len(zo) == 1 and zo[0][0] == "INFO" and zo[0][1] == pytest.approx(35.0, abs=1.0)
    ref = [e.t_ns for e in kinds(Pipeline(sim.registry).run(blocks), "zero_crossing")]
    assert np.allclose(np.array(zc) - extra, ref, atol=2e6)
    assert zero_and_crossings(rechunk(taxi, None))[:2] == (zo, zc)


def test_live_hold_never_reports_stale_flight_values(flight_a):
    """Live pipeline (hold 0.5 s), flight data arriving 5 s late: a crossing either carries
    the flight values of its own time or says it has none, never older ones; its Nz is the
    fit over the whole stretch (as in replay) or absent, never a fit on part of it."""
    sim, blocks = flight_a
    ref = kinds(Pipeline(sim.registry).run(blocks), "zero_crossing")
    live = kinds(Pipeline(sim.registry, max_hold_s=0.5).run(rechunk(blocks, 100, {"flight": 5.0})),
                 "zero_crossing")
    assert [e.t_ns for e in live] == [e.t_ns for e in ref]
    for r, e in zip(ref, live):
        names = [q.name for q in e.values]
        if "nz" in names:
            assert e.value("nz").value == pytest.approx(r.value("nz").value, abs=1e-9)
        else:
            assert "[Nz not fitted: flight data late or missing]" in e.message
        if "mach" not in names:
            assert "[no flight data at this time]" in e.message


def test_growth_is_reported_after_the_first_channel_of_an_oscillation_ends():
    """Review of row 8: growth was said only on the episode's first channel, so if that
    one went quiet while the oscillation grew elsewhere no lco_growth WARNING came."""
    from telemetry_tools.lco_detector import LcoDetector

    rng = np.random.default_rng(12)
    rate = 2000.0
    t = np.arange(int(16 * rate)) / rate
    s = np.sin(2 * np.pi * 10 * t)
    a = np.where((t > 2.0) & (t < 6.0), 0.3 * s, 0.0)   # the first to qualify, then quiet
    amp_b = np.where(t > 2.3, 0.25 * np.minimum(1 + np.clip(t - 7.0, 0, None) / 2, 3.0), 0.0)
    b = amp_b * s                                         # later, then grows to 3x
    x = np.column_stack([a, b]) + 0.005 * rng.standard_normal((len(t), 2))
    det = LcoDetector(LcoConfig(**AMPLITUDE_RULES), acceleration_channels=("acc_a_g", "acc_b_g"))
    ev = []
    for k in range(0, len(t), 100):
        ev += det.process(Block("fast", k, int(k * 1e9 / rate), rate, ("acc_a_g", "acc_b_g"),
                                x[k:k + 100].astype(np.float32)), None)
    ev += det.finish()
    onsets = [e for e in ev if e.kind.value == "lco_onset"]
    growth = [e for e in ev if e.kind.value == "lco_growth"]
    assert len(onsets) == 1 and onsets[0].channels == ("acc_a_g",)
    assert growth and all(e.channels == ("acc_b_g",) for e in growth)
    ends = [e for e in ev if e.kind.value == "lco_end"]
    assert len(ends) == 1 and ends[0].channels == ("acc_b_g", "acc_a_g")


# -- issue 11: LCO versus narrow-band random response (the evidence test, the default) -----

EVIDENCE = dict(bank_per_octave=6, bank_width_octaves=0.25, coherence_times=6.0)  # the defaults, said out loud


def test_coherence_time_of_a_mode_s_random_response_is_one_over_two_pi_zeta():
    """The kernel's coherence estimate against theory: the complex envelope of a mode's
    random response decorrelates as exp(-zeta w t), so its autocorrelation falls to 1/e
    after 1 / (2 pi zeta) cycles (16 at 1 %, 6.4 at 2.5 %). Measured on a band centred on
    the mode, with the Dryden-shaped forcing of the independent generator."""
    from telemetry_tools._lco_kernels import coherence_cycles
    from testgen import Mode, RecordingSpec, Turbulence, generate

    for zeta in (0.01, 0.025):
        spec = RecordingSpec(seed=11, duration_s=400.0, rate_hz=1000.0,
                             modes=(Mode(10.0, zeta, 0.3, 0.1),),
                             turbulence=Turbulence(sigma_log=0.0), accel_noise_g=0.001)
        rec = generate(spec)
        cfg = LcoConfig(bank_hz=(10.0 / math.sqrt(2), 12.0), bank_per_octave=1, bank_width_octaves=0.5,
                        coherence_times=6.0,
                        coherence_memory_cycles=3000.0, coherence_lag_max=80,
                        channels=("AZ_ELEV_TIP",))
        det = LcoDetector(cfg, acceleration_channels=("AZ_ELEV_TIP",))
        for b in rec.blocks:
            if b.group == "fast":
                det.process(b)
        (g,) = det._groups.values()
        st = g.state
        tr = next(k for k, (_, b) in enumerate(g.tracks) if b == 1)
        fc = math.sqrt(cfg.track_bands[1][0] * cfg.track_bands[1][1])
        tau = coherence_cycles(tr, st["s_re"], st["s_im"], st["s_w"], st["s_e"], st["s_n"],
                               10.0, -1.0, 0.0, 1e9)
        # in cycles of the band's centre (10 Hz); one sample a cycle, each the mean over
        # its cycle, so neighbours share a little: the estimate is never short of the
        # theory (which would let random response through sooner), and at most 40 % long
        theory = fc / 10.0 / (2 * math.pi * zeta)
        assert 0.9 * theory <= tau <= 1.4 * theory, (zeta, tau, theory)


def test_evidence_test_is_chunk_invariant():
    from testgen import draw_spec, generate

    rec = generate(draw_spec(500, lco=True, lco_ratio=6.0, rate_hz=1000.0, flight_held=False))
    fast = [b for b in rec.blocks if b.group == "fast"]
    cfg = PipelineConfig(lco=LcoConfig(**EVIDENCE))

    def run(blocks):
        return [(e.kind.value, e.t_ns, e.channels, e.message)
                for e in Pipeline(rec.registry, cfg).run(blocks) if e.source == "lco"]

    whole = run([concat_blocks(fast)])
    assert any(k == "lco_onset" for k, *_ in whole)
    small = [b.slice_samples(i, min(i + 37, b.n_samples)) for b in fast
             for i in range(0, b.n_samples, 37)]
    small = [dataclasses.replace(b, seq=k) for k, b in enumerate(small)]
    assert run(small) == whole


def test_random_response_that_fooled_the_amplitude_rules_is_not_an_lco():
    """Issue 11 row 1: independent recordings (a 9-11 Hz mode of 1.3-2 % damping at 0.3 g
    band rms in patchy turbulence) on which the amplitude rules of issue 4 raise a false
    KNOCK IT OFF; the evidence test raises none, and still finds an inserted LCO of 6x the
    band rms."""
    from testgen import draw_spec, generate

    for seed in (8, 10):
        rec = generate(draw_spec(seed, band_rms_g=0.3 if seed % 2 else None))
        old = [e for e in Pipeline(rec.registry, PipelineConfig(lco=LcoConfig(**AMPLITUDE_RULES)))
               .run(rec.blocks) if e.kind.value == "lco_onset"]
        new = [e for e in Pipeline(rec.registry, PipelineConfig(lco=LcoConfig(**EVIDENCE)))
               .run(rec.blocks) if e.kind.value == "lco_onset"]
        assert old and not new, (seed, [e.message for e in old], [e.message for e in new])
    # (505, used here before the beat rule, is now missed: its band's coherence was read
    # short from the beat of two modes, and it is too unsteady for the default's 96 cycles)
    rec = generate(draw_spec(501, lco=True, lco_ratio=6.0))
    iv = rec.truth.lco_intervals[0]
    on = [e for e in Pipeline(rec.registry, PipelineConfig(lco=LcoConfig(**EVIDENCE)))
          .run(rec.blocks) if e.kind.value == "lco_onset"]
    assert len(on) == 1 and iv["t_start_ns"] - 1e9 <= on[0].t_ns <= iv["t_end_ns"]
    assert on[0].value("frequency").value == pytest.approx(iv["frequency_hz"], rel=0.03)


def test_evidence_test_declares_an_lco_at_its_fundamental_not_its_third_harmonic():
    """An LCO whose acceleration carries a strong 3rd harmonic (60 %, as a freeplay LCO's
    impacts give): the harmonic's narrow band completes its run first (its cycles are three
    times shorter) and, before the harmonic check, was declared first (scenario (b): 32 Hz
    for a 10.2 Hz LCO). Now the one onset is at the fundamental."""
    from testgen import LcoInsert, Mode, RecordingSpec, generate

    li = LcoInsert(40.0, 70.0, 9.0, 0.5, airframe_ratio=0.2, rise_s=0.3, jitter=0.002,
                   harmonic3=0.6)
    spec = RecordingSpec(seed=21, duration_s=80.0, modes=(Mode(17.0, 0.03, 0.02, 0.01),),
                         lcos=(li,))
    rec = generate(spec)
    on = [e for e in Pipeline(rec.registry, PipelineConfig(lco=LcoConfig(**EVIDENCE)))
          .run(rec.blocks) if e.kind.value == "lco_onset"]
    assert len(on) == 1 and on[0].value("frequency").value == pytest.approx(9.0, rel=0.03)
    assert 39e9 <= on[0].t_ns <= 70e9


def _declared_after_80_percent(rec, onsets, f_hz):
    """Seconds from the inserted LCO's reaching 80 % of its amplitude to the declaration of
    the one onset, which must be at ``f_hz``."""
    iv = rec.truth.lco_intervals[0]
    assert len(onsets) == 1 and onsets[0].value("frequency").value == pytest.approx(f_hz, rel=0.03)
    on = onsets[0]
    return (on.t_ns + on.value("declared_after").value * 1e9 - iv["t_ref_ns"]) / 1e9


def _evidence_onsets(rec, **extra):
    cfg = PipelineConfig(lco=LcoConfig(**{**EVIDENCE, **extra}))
    return [e for e in Pipeline(rec.registry, cfg).run(rec.blocks) if e.kind.value == "lco_onset"]


def test_a_line_standing_alone_is_declared_without_waiting_for_coherence_times():
    """A 0.5 g LCO at 11 Hz, far from the two modes (5 and 25 Hz, 2 % damping, 0.05 g) whose random
    response in patchy turbulence fills the other bands: its band rises some 30 times while
    the others do not, which the random response of a damped mode cannot do under the same
    turbulence. It starts 8 s into the recording, when the band's coherence time is not
    yet measured. It is declared from its first steady run (within 2 s of reaching 80 %
    of its amplitude); with the rule off (``line_excess = 0``) it waits for the default
    coherence time (16 cycles, six times)."""
    from testgen import LcoInsert, Mode, RecordingSpec, Turbulence, generate

    li = LcoInsert(8.0, 28.0, 11.0, 0.5, rise_s=0.5, jitter=0.005, harmonic3=0.05)
    spec = RecordingSpec(seed=31, duration_s=40.0,
                         modes=(Mode(5.0, 0.02, 0.05, 0.02), Mode(25.0, 0.02, 0.05, 0.02)),
                         turbulence=Turbulence(sigma_log=0.5, patch_time_s=8.0), lcos=(li,))
    rec = generate(spec)
    fast = _declared_after_80_percent(rec, _evidence_onsets(rec), 11.0)
    slow = _evidence_onsets(rec, line_excess=0.0)
    assert fast <= 2.0, fast
    assert not slow or _declared_after_80_percent(rec, slow, 11.0) > fast + 4.0, (fast, slow)



def test_take_off_out_of_the_sensor_noise_is_not_a_line_standing_alone():
    """Independent recording 1271 (tuning seeds): a ground run, then a 1.2 % mode at 7.9 Hz
    rises out of the sensor noise with the turbulence while the bands far from it stay
    near the noise floor. Judged against those, the mode's band rose alone, and the line
    rule raised a false KNOCK IT OFF 1.9 s after take-off. Its band's background was the
    sensor's noise floor (as every band's was on the ground), which says nothing of how
    a mode there responds to turbulence: now no alarm (``line_floor_ratio = 0`` shows the
    old behaviour)."""
    from testgen import draw_spec, generate

    rec = generate(draw_spec(1271, band_rms_g=0.3))
    # the half-octave bank (3 to the octave) of the time, whose background was ready after 1 s
    assert _evidence_onsets(rec, line_floor_ratio=0.0, bank_per_octave=3,
                            bank_width_octaves=None, line_ready_s=1.0)
    assert not _evidence_onsets(rec)


def test_an_lco_with_a_phase_locked_harmonic_is_declared_without_waiting_for_coherence_times():
    """A 7 Hz LCO with a 3rd harmonic of 40 % (a freeplay's impacts) in calm air, where every
    band sat at the sensor's noise floor (as in a wind tunnel, scenario ``conner_tunnel_sweep``,
    whose first test point's LCO the evidence test used to miss): the floor says nothing of
    how a mode there would respond, so the line cannot be judged to stand alone, but its
    band passing 21 Hz runs at exactly three times its frequency and phase, which no linear
    mode's random response does. Declared within 2.5 s of reaching 80 % of its amplitude;
    with ``harmonic_lock_tolerance = 0`` it waits for the default coherence time (16
    cycles, six times)."""
    from testgen import LcoInsert, Mode, RecordingSpec, generate

    li = LcoInsert(8.0, 30.0, 7.0, 0.3, rise_s=0.3, jitter=0.003, harmonic3=0.4)
    spec = RecordingSpec(seed=41, duration_s=40.0, modes=(Mode(16.0, 0.03, 0.005, 0.002),),
                         lcos=(li,))
    rec = generate(spec)
    fast = _declared_after_80_percent(rec, _evidence_onsets(rec), 7.0)
    assert fast <= 2.5, fast
    slow = _evidence_onsets(rec, harmonic_lock_tolerance=0.0)
    assert _declared_after_80_percent(rec, slow, 7.0) > fast + 4.0


def test_a_chance_phase_lock_after_take_off_is_judged_against_the_common_rise():
    """Independent recording 610157 (a 13.9 Hz mode of 1.7 % damping, a 10 s ground run):
    4.7 s after take-off, with the quarter-octave bank, the band passing 28 Hz held the
    mode's skirt, rising with the turbulence out of the ground run's sensor noise, and ran
    19 cycles at 2.02 times the mode's frequency with a mean resultant of 0.91 (0.9
    needed) at 4.0 times its background (4 needed): the phase-locked harmonic rule raised a
    false KNOCK IT OFF at 14.7 s. Every band of the channel had risen with it; judged
    against that common rise (as the line rule judges a line), it is no harmonic. The
    first 20 s, so that the test stays short: no alarm."""
    from testgen import draw_spec, generate

    rec = generate(draw_spec(610157, band_rms_g=0.3))
    assert rec.truth.modes == ((pytest.approx(13.91, abs=0.01), pytest.approx(0.0173, abs=1e-4)),)
    blocks = [b for b in rec.blocks if b.end_ns <= 20_000_000_000]
    cfg = PipelineConfig(lco=LcoConfig(**EVIDENCE))
    assert not [e for e in Pipeline(rec.registry, cfg).run(blocks) if e.kind.value == "lco_onset"]


def test_a_track_that_joins_an_lco_through_another_track_raises_no_second_alarm():
    """Independent recording 753001 (held out until this test used it): an LCO at 10.9 Hz
    (4.4 times the band rms) beside a 2 % mode at 11.3 Hz. The kernel lets a track join an
    oscillation in progress when it runs within 5 % of any track in LCO, so the mode's
    random response at 11.38 Hz joined through a track that had joined before it, 0.7 s
    after the LCO ended. Matched against the episode's first frequency (10.76 Hz, 5.8 % away) alone,
    that join was a second KNOCK IT OFF outside the LCO. One alarm, and the episode names
    both channels."""
    from testgen import draw_spec, generate

    rec = generate(draw_spec(753001, lco=True, lco_ratio=3.0))
    iv = rec.truth.lco_intervals[0]
    ev = Pipeline(rec.registry, PipelineConfig(lco=LcoConfig(**EVIDENCE))).run(rec.blocks)
    on = [e for e in ev if e.kind.value == "lco_onset"]
    assert len(on) == 1 and iv["t_start_ns"] <= on[0].t_ns <= iv["t_end_ns"]
    ends = [e for e in ev if e.kind.value == "lco_end"]
    assert len(ends) == 1 and set(ends[0].channels) == {"AZ_ELEV_TIP", "AZ_FUS_AFT"}


def test_two_modes_at_three_to_one_are_not_a_phase_locked_harmonic():
    """Random response of two 1.2 % modes at 6 and 18 Hz (exactly 3:1) for 600 s of patchy
    turbulence: the 18 Hz band now and then runs at three times the 6 Hz band's frequency,
    but its phase wanders within a coherence time. No alarm; with the phase and level tests
    off (the 0.5 % frequency lock alone) the same recording alarms."""
    from testgen import Mode, RecordingSpec, generate

    rec = generate(RecordingSpec(seed=52, duration_s=600.0,
                                 modes=(Mode(6.0, 0.012, 0.25, 0.1), Mode(18.0, 0.012, 0.25, 0.1))))
    assert not _evidence_onsets(rec)
    assert _evidence_onsets(rec, harmonic_excess=1.0, harmonic_phase_r=0.0)


def test_random_response_rising_out_of_a_fade_is_not_a_divergent_oscillation():
    """Independent recording 100039 (held out until this test used it): a 1 % mode at
    10.9 Hz whose envelope, rising out of a fade, grew at each of 8 cycles by 1.5 times in
    all to 0.47 g, 6 times the quietest second of the last 20: the divergence rule of issue 4
    raised KNOCK IT OFF: DIVERGENT OSCILLATION. In its narrow band it stood 1.2 times above
    the band's background level, well within the random response: no alarm now
    (``divergent_excess = 0`` shows the old behaviour)."""
    from testgen import draw_spec, generate

    rec = generate(draw_spec(100039, band_rms_g=0.3))
    old = _evidence_onsets(rec, divergent_excess=0.0)
    assert old and "DIVERGENT" in old[0].message
    assert not _evidence_onsets(rec)


def test_a_mode_rising_with_the_turbulence_after_take_off_is_not_a_divergent_oscillation():
    """Independent recording 900212 (a fresh seed, run once before this test used it): a
    ground run, then one 1.4 % mode at 13.0 Hz whose response builds up with the
    turbulence over 5 s. Out of its first fade its envelope grew at each of 8 cycles, 2.9
    times to 0.15 g, 2 s after take-off: KNOCK IT OFF: DIVERGENT OSCILLATION. Its band's
    background stood just above the sensor's floor (2.2 times in rms, the ground run and
    the first second of turbulence), and the other bands, holding nothing but the
    sensor's noise and the mode's skirt, had risen 1.5-2.9 times, under-reading the
    turbulence's rise. A divergent run is now judged against the other bands only when at
    least two of them stand above the floor; otherwise it must keep growing for 16 cycles.
    ``line_floor_ratio = 0`` (no floor guard) shows the old behaviour."""
    from testgen import draw_spec, generate

    rec = generate(draw_spec(900212))
    old = _evidence_onsets(rec, line_floor_ratio=0.0)
    assert old and "DIVERGENT" in old[0].message and 11.0 < old[0].t_ns / 1e9 < 13.0
    assert not _evidence_onsets(rec)


def test_a_beat_of_two_modes_in_one_band_gives_the_default_coherence_time():
    """The coherence estimate on the exact envelope autocorrelation of a band holding two
    modes (fractions a and 1 - a of its power, coherence times tau1, tau2 cycles, 0.15 cycle
    per cycle apart): |r(k)| = |a exp(-k / tau1) + (1 - a) exp(-k / tau2 + 2 pi i 0.15 k)|. It
    drops to 1/e at the first null of the beat, shorter than either mode's coherence
    (independent seed 1092: 2.8 cycles measured in a band of modes of 4.3 and 12.7, and a
    false alarm after 17 cycles), then revives: the default is used. A single mode's
    exp(-k / tau) gives tau."""
    from telemetry_tools._lco_kernels import coherence_cycles

    L = 60

    def sums(r):
        # the kernel's weighted sums for an autocorrelation r(k) of a long, stationary record
        s_re, s_im = np.real(r)[None, :] * 1.0, np.imag(r)[None, :] * 1.0
        s_e = np.ones((1, L + 1))
        return s_re, s_im, np.array([1e-6]), s_e, np.array([1.0])

    k = np.arange(L + 1)
    for tau in (4.3, 12.7):
        got = coherence_cycles(0, *sums(np.exp(-k / tau)), 10.0, -1.0, 0.0, 1e9)
        assert got == pytest.approx(tau, rel=0.05)
    a = 1 / 3
    beat = a * np.exp(-k / 12.7) + (1 - a) * np.exp(-k / 4.3 + 2j * np.pi * 0.15 * k)
    assert np.flatnonzero(np.abs(beat) < math.exp(-1))[0] < 4.3  # the first null: too short
    assert coherence_cycles(0, *sums(beat), 10.0, 16.0, 0.0, 1e9) == 16.0
    # a beat that climbs back above 1/e keeps the longer reading (the revivals' decay)
    slow = np.abs(np.cos(np.pi * k / 10)) * np.exp(-k / 200)
    assert coherence_cycles(0, *sums(slow), 10.0, 16.0, 0.0, 1e9) == L
    from testgen import draw_spec, generate

    assert not _evidence_onsets(generate(draw_spec(1092, band_rms_g=None)))


def test_an_lco_beside_two_beating_modes_is_found_in_the_quarter_octave_bank():
    """Tuning seed 505: a 1.7 g LCO at 14.6 Hz (6x the band rms) beside modes at 10.2 and
    11.4 Hz. In the half-octave bank (3 to the octave, issue 11's first bank) its band
    also passed both modes (at 0.10 and 0.26 of its gain at 14.6 Hz): its background level
    was a quarter of the LCO, too high for a line standing alone, and the two modes beat
    in it, so its coherence time was the default and the LCO (8.6 s, over random
    response) was not steady for 96 cycles: a known miss, kept as a strict expected
    failure. The quarter-octave band (the default since) passes them at 0.05 and 0.09,
    and the line stands alone there (declared 0.7 s after its first steady cycle)."""
    from testgen import draw_spec, generate

    rec = generate(draw_spec(505, lco=True, lco_ratio=6.0))
    iv = rec.truth.lco_intervals[0]

    def found(**extra):
        return [e for e in _evidence_onsets(rec, **extra)
                if iv["t_start_ns"] - 1e9 <= e.t_ns <= iv["t_end_ns"]]

    assert found()
    assert not found(bank_per_octave=3, bank_width_octaves=None, line_ready_s=1.0)


@pytest.mark.xfail(strict=True, raises=AssertionError,
                   reason="known miss of the quarter-octave bank (docs/detectors.md)")
def test_known_miss_the_first_tunnel_lco_at_4_9_hz():
    """The tunnel sweep of ``bench_detection.py`` (scenario ``conner_tunnel_sweep``, freeplay
    kick 1.5 x 2.12 deg, seed 2002): its first test point's LCO at 4.9 Hz (1.56 g on the
    trailing-edge accelerometer, 12 s, in calm air) was declared at 22.3 s by the
    half-octave bank (3 to the octave), through its phase-locked 3rd harmonic. The
    quarter-octave bank does not declare it within the test point (with
    ``harmonic_excess = 3`` it does, at 23.8 s): its harmonic stands less than 4 times
    above its band's background there. Strict: it fails when the detector finds it, so
    that this note is then removed."""
    c = load_scenario("conner_tunnel_sweep")
    sc = replace(c, test_points=tuple(replace(tp, kick_deg=1.5 * 2.12) for tp in c.test_points),
                 seed=2002)
    sim = FlightSimulator(sc)
    rec = types.SimpleNamespace(registry=sim.registry,
                                blocks=[b for b in sim.run() if b.end_ns <= 34_000_000_000])
    on = [e for e in _evidence_onsets(rec) if 20e9 <= e.t_ns <= 33e9]
    assert on


def test_lost_packets_are_carried_across_on_a_prediction_not_a_filter_restart():
    """A 5 Hz LCO with a 3rd harmonic of 40 % in calm air (the phase-locked harmonic case at
    a lower frequency, where a third-octave band settles for 1.5 s after a restart) loses a
    50 ms packet every 0.7 s from its start. Carried across on a prediction, the filters keep
    their cycles: declared within 2 s of the undamaged recording's declaration, and the
    detector counts the holes it filled. Restarting the filters after each hole
    (``gap_fill_order = 0``, the behaviour before) cut the run of steady cycles into pieces
    shorter than the harmonic test's, and the LCO waited for the coherence time."""
    from testgen import LcoInsert, Mode, RecordingSpec, generate

    li = LcoInsert(8.0, 30.0, 5.0, 0.3, rise_s=0.3, jitter=0.003, harmonic3=0.4)
    rec = generate(RecordingSpec(seed=43, duration_s=36.0, modes=(Mode(16.0, 0.03, 0.005, 0.002),),
                                 lcos=(li,)))
    fast = max(b.rate_hz for b in rec.blocks)
    whole_blocks = rechunk(rec.blocks, 50)  # 50 ms packets at 1 kHz
    lost = [b for b in whole_blocks if b.rate_hz == fast and 8.0e9 <= b.t0_ns <= 20e9
            and round(b.t0_ns / 50e6) % 14 == 0]
    assert 15 <= len(lost) <= 20 and all(b.end_ns - b.t0_ns == 50_000_000 for b in lost)
    blocks = [b for b in whole_blocks if all(b is not x for x in lost)]

    def declared(blocks, **extra):
        p = Pipeline(rec.registry, PipelineConfig(lco=LcoConfig(**extra)))
        on = [e for e in p.run(blocks) if e.kind.value == "lco_onset"]
        return p, (_declared_after_80_percent(rec, on, 5.0) if on else math.inf)

    _, whole = declared(whole_blocks)
    p, carried = declared(blocks)
    _, restarted = declared(blocks, gap_fill_order=0)
    # 2.2 s with the half-octave bank; a quarter-octave band at 5 Hz takes 1.2 s longer to
    # settle to a steady envelope
    assert whole <= 4.0, whole
    assert carried <= whole + 2.0, (whole, carried)  # 1.53 s later in the quarter-octave bank
    assert p.lco.filled_gaps == (len(lost), 50 * len(lost))
    assert restarted > carried + 4.0, (carried, restarted)
