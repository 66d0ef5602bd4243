"""The live monitor end to end: simulator -> UDP -> monitor -> recording; every accepted
sample recorded, replay of the recording gives the live run's events; sinks that are slow
or fail never stall or stop ingest."""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from simulator import load_scenario
from telemetry_tools import Block
from telemetry_tools.mcap_io import open_recording
from telemetry_tools.monitor import Monitor, QueuedSink, open_source, stream_scenario
from telemetry_tools.pipeline import Pipeline
from telemetry_tools.sources import RecordingSource, SimulatorSource
from telemetry_tools.transfer import LinkRecorder


def signature(events):
    return sorted((e.kind.value, e.t_ns, e.t_end_ns, e.channels,
                   tuple((v.name, round(v.value, 6)) for v in e.values)) for e in events)


@pytest.fixture(scope="module")
def live_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("mon") / "live.mcap"
    src = open_source("udp://127.0.0.1:0", idle_timeout_s=3.0)
    host, port = src.receiver.address
    rec = LinkRecorder(out, receiver=src.receiver)
    sender = threading.Thread(target=stream_scenario, args=("ht_clearance_lco", host, port),
                              kwargs=dict(speed=40.0, duration_s=40.0), daemon=True)
    sender.start()
    report = Monitor(src, recorder=rec).run()
    sender.join(30)
    src.receiver.close()
    return out, report, src


def test_every_accepted_sample_is_recorded(live_run):
    out, report, src = live_run
    st = src.stats
    assert st.lost == 0 and st.delivered == report.n_blocks > 500
    with open_recording(out) as r:
        n = sum(g.n_samples for g in r.groups.values())
        assert r.integrity.complete
        events = r.events
    assert n == report.n_samples == report.n_recorded_samples
    assert len(events) == len(report.events)


def test_replay_of_the_recording_gives_the_live_events(live_run):
    out, report, _ = live_run
    live = signature(report.events)
    kinds = {k for k, *_ in live}
    assert {"lco_onset", "zero_crossing", "zero_offset"} <= kinds
    src = RecordingSource(out)
    replay = signature(Pipeline(src.registry).run(src))
    src.close()
    assert replay == live


def test_simulator_source_interleaves_groups_and_keeps_every_sample():
    sc = load_scenario("ht_clearance_lco")
    src = SimulatorSource(sc, duration_s=5.0)
    blocks = list(src)
    assert set(src.groups) == {b.group for b in blocks}
    for g in src.groups:
        gb = [b for b in blocks if b.group == g]
        assert all(b.n_samples / b.rate_hz <= 0.1 + 1e-9 for b in gb)
        assert all(a.end_ns == b.t0_ns or b.t0_ns > a.end_ns for a, b in zip(gb, gb[1:]))
    ref = list(src.sim.__class__(sc, duration_s=5.0))
    for g in src.groups:
        a = np.concatenate([b.data for b in blocks if b.group == g])
        r = np.concatenate([b.data for b in ref if b.group == g])
        assert np.array_equal(a, r)
    # the flight group is never more than its block behind the fast group
    ends = [b.end_ns for b in blocks]
    assert max(np.maximum.accumulate(ends) - ends) <= 0.1e9 + 1


class _Slow:
    name = "slow"

    def __init__(self):
        self.n_blocks = 0
        self.n_events = 0

    def blocks(self, blocks):
        time.sleep(0.05)
        self.n_blocks += len(blocks)

    def events(self, events):
        self.n_events += len(events)

    def close(self):
        pass


class _Broken(_Slow):
    name = "broken"

    def blocks(self, blocks):
        raise RuntimeError("viewer went away")


def test_slow_and_failing_sinks_never_stall_or_stop_ingest(tmp_path):
    """A sink that takes 50 ms per call and one that raises: the monitor records every
    block, the slow sink's overflow is dropped and counted, the broken one is reported."""
    blocks = [Block("fast", k, k * 50_000_000, 2000.0, ("a_g",),
                    np.zeros((100, 1), np.float32)) for k in range(3000)]

    class Src:
        registry = None

        def __iter__(self):
            return iter(blocks)

    from telemetry_tools.channels import ChannelRegistry, ChannelSpec

    Src.registry = ChannelRegistry([ChannelSpec("a_g", "g", "acceleration", 2000.0)])
    slow, broken = _Slow(), _Broken()
    rec = LinkRecorder(tmp_path / "s.mcap", registry=Src.registry)
    t0 = time.perf_counter()
    report = Monitor(Src(), recorder=rec, sinks=[QueuedSink(slow, max_blocks=50), broken]).run()
    wall = time.perf_counter() - t0
    assert report.n_recorded_samples == 300000
    b_drop, _ = report.sink_drops["slow"]
    assert b_drop > 0 and slow.n_blocks + b_drop == 3000
    assert "viewer went away" in report.sink_errors["broken"]
    assert "dropped" in str(report) and "stopped on error" in str(report)
    # ingest did not wait for the slow sink (3000 x 50 ms would be 150 s)
    assert wall < 60
