"""Issue 11 row 4: held (sample-and-hold) flight parameters inside a fast table are
recognised as such, not flagged as saturation, spikes or stuck sensors; real faults on held
data are still found; commands and clamped air data are not stuck."""

import numpy as np
import pytest

from telemetry_tools.blocks import Block
from telemetry_tools.data_quality import DataQuality
from telemetry_tools.pipeline import Pipeline
from testgen import draw_spec, generate

FS, UPD = 1000.0, 50.0


def _held(values_50hz):
    """A 50 Hz series held in a 1 kHz table."""
    return np.repeat(values_50hz, int(FS / UPD))


def _run(x, per, chans=("NZ_CG",), **kw):
    dq, ev, masks = DataQuality(**kw), [], []
    x = np.asarray(x, float).reshape(len(x), -1)
    for k, i in enumerate(range(0, len(x), per)):
        ev += dq.process(Block("table", k, int(i * 1e6), FS, chans, x[i:i + per]))
        masks.append(dq.last_mask)
    ev += dq.finish()
    return sorted((e.kind.value, e.t_ns, e.t_end_ns, e.channels, e.message) for e in ev), \
        np.concatenate(masks), dq


def test_a_held_load_factor_in_a_wind_up_turn_is_not_saturated_and_is_named_held():
    rng = np.random.default_rng(3)
    t = np.arange(3000) / UPD                     # 60 s of a wind-up turn: a new max each update
    nz = 1.0 + 3.0 * np.clip((t - 5) / 40, 0, 1) + 0.01 * rng.standard_normal(len(t))
    ev, mask, dq = _run(_held(nz), 250)
    kinds = [e[0] for e in ev]
    assert "saturation" not in kinds and "spike" not in kinds and "stuck_sensor" not in kinds
    assert not mask.any()
    assert dq.held == {"NZ_CG": 20}
    note = [e for e in ev if e[0] == "note"]
    assert len(note) == 1 and "a new value every 20 samples (50 Hz in a 1000 Hz table)" in note[0][4]


def test_faults_on_held_data_are_still_found_and_the_checks_are_chunk_invariant():
    rng = np.random.default_rng(5)
    v = np.sin(2 * np.pi * 0.5 * np.arange(1500) / UPD) + 0.01 * rng.standard_normal(1500)
    v = np.minimum(v, 0.9)                        # clipped at 0.9: 10+ updates flat at the top
    v[710] = 25.0                                 # a corrupted update (held, as it came)
    x = _held(v)
    ref = _run(x, 500)
    for per in (1, 37, len(x)):
        ev, mask, _ = _run(x, per)
        assert ev == ref[0] and np.array_equal(mask, ref[1]), per
    ev, mask, dq = ref
    spikes = [e for e in ev if e[0] == "spike"]
    assert len(spikes) == 1 and spikes[0][1] == 710 * 20 * 1_000_000   # the whole update, once
    assert spikes[0][2] == (710 * 20 + 19) * 1_000_000
    sat = [e for e in ev if e[0] == "saturation"]
    assert sat and all(e[3] == ("NZ_CG",) for e in sat)
    assert dq.held == {"NZ_CG": 20}


def test_a_command_at_rest_and_air_data_clamped_on_the_ground_are_not_stuck():
    rec = generate(draw_spec(3, flight_held=True, rate_hz=1000.0))
    assert rec.spec.ground_s > 0 and rec.spec.sweeps            # a ground run and a sweep
    p = Pipeline(rec.registry)
    ev = p.run(rec.blocks)
    bad = [e for e in ev if e.kind.value in ("saturation", "stuck_sensor", "spike")]
    assert bad == []
    assert set(p.data_quality.held) == {"NZ_CG", "qbar_Pa", "MACH_NO", "KCAS", "ALT_PRESS"}
    # a dynamic pressure stuck at a value in flight is still stuck
    x = np.r_[np.linspace(0, 21000, 400), np.linspace(21000, 20000, 200), np.full(1000, 2e4),
              np.linspace(20000, 20500, 400)]
    ev, _, _ = _run(x, 100, chans=("qbar_Pa",), air_data=("qbar_Pa",))
    assert [e[0] for e in ev] == ["stuck_sensor"]


def test_noise_that_repeats_values_by_chance_is_not_taken_for_held():
    rng = np.random.default_rng(8)
    # a slowly moving quantised sensor: runs of one code of irregular length
    x = np.round(np.cumsum(rng.standard_normal(20000)) * 0.05) * 1.0
    _, _, dq = _run(x, 1000)
    assert dq.held == {}
