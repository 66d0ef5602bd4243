"""The live monitor end to end: simulator -> UDP -> monitor -> recording; every accepted
sample recorded, replay of the recording gives the live run's events; sinks that are slow
or fail never stall or stop ingest."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import numpy as np
import pytest

from simulator import load_scenario
from telemetry_tools import Block
from telemetry_tools.mcap_io import open_recording
from telemetry_tools.monitor import Monitor, QueuedSink, open_source, stream_scenario
from telemetry_tools.pipeline import Pipeline
from telemetry_tools.sources import RecordingSource, SimulatorSource
from telemetry_tools.transfer import LinkRecorder

FLIGHT_B = Path(__file__).resolve().parents[1] / "sample_flights" / "sim_b_lco.mcap"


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


def test_link_delay_is_measured_above_its_floor():
    """Blocks paced at real time, one held back 0.3 s: the status after it shows that
    delay over the floor, and the next on-time block shows the floor again."""
    from telemetry_tools.channels import ChannelRegistry, ChannelSpec

    reg = ChannelRegistry([ChannelSpec("a_g", "g", "acceleration", 2000.0)])
    seen = {}

    class Src:
        registry = reg

        def __iter__(self):
            w0 = time.monotonic()
            for k in range(40):
                due = w0 + 0.05 * (k + 1) + (0.3 if k == 20 else 0.0)
                time.sleep(max(0.0, due - time.monotonic()))
                if k in (21, 39):  # the status of the block before is published now
                    seen[k] = mon.status()
                yield Block("fast", k, k * 50_000_000, 2000.0, ("a_g",), np.zeros((100, 1)))

    mon = Monitor(Src())
    mon.run()
    assert seen[21].delay_s >= 0.25 and seen[21].delay_p95_s <= seen[21].delay_s  # the worst
    assert seen[39].delay_s < 0.2 and seen[39].delay_p95_s >= seen[39].delay_s


def test_operator_marks_and_acknowledgements_are_recorded(tmp_path):
    """A test-point mark and an alarm acknowledgement made in the dashboard (another
    thread) reach the recording as events at the data time they were made."""
    from telemetry_tools.live_state import LiveState

    src = RecordingSource(FLIGHT_B, end_ns=55_000_000_000, speed=20.0)
    rec = LinkRecorder(tmp_path / "ops.mcap", registry=src.registry)
    state = LiveState()
    mon = Monitor(src, recorder=rec, sinks=[state])
    state.on_operator = mon.inject
    done = {}

    def operator():
        while (state.latest_ns or 0) < 30e9:
            time.sleep(0.02)
        done["mark"] = state.mark("TP 1 M0.60")
        while state.alarm is None:
            time.sleep(0.02)
        done["ack"] = state.acknowledge()

    th = threading.Thread(target=operator, daemon=True)
    th.start()
    report = mon.run()
    th.join(10)
    assert done["ack"] >= 1
    with open_recording(tmp_path / "ops.mcap") as r:
        ev = r.events
    marks = [e for e in ev if e.kind.value == "test_point"]
    assert [(e.t_ns, e.message, e.source) for e in marks] == [
        (done["mark"].t_ns, "test-point mark: TP 1 M0.60", "operator")]
    acks = [e for e in ev if e.kind.value == "note" and "acknowledged" in e.message]
    onset = next(e for e in report.events if e.kind.value == "lco_onset")
    assert len(acks) == 1 and acks[0].t_ns >= onset.t_ns
    assert any(e.kind.value == "test_point" for e in state.event_list())  # and in the log


def test_a_sender_restart_restarts_the_detectors():
    """The same 55 s sent twice (a sender restarted, time going back): after the restart
    the detectors find exactly what they found the first time."""
    with open_recording(FLIGHT_B) as r:
        blocks = list(r.iter_blocks(end_ns=55_000_000_000))
        reg = r.registry

    class Twice:
        registry = reg

        def __iter__(self):
            return iter(blocks + blocks)

    events = Monitor(Twice()).run().events
    k = next(i for i, e in enumerate(events) if e.kind.value == "note"
             and "time went back" in e.message)
    once = Monitor(RecordingSource(FLIGHT_B, end_ns=55_000_000_000)).run().events

    def key(evs):
        return [(e.kind.value, e.t_ns, e.channels, e.message) for e in evs]
    assert key(events[k + 1:]) == key(once)
    assert sum(e.kind.value == "lco_onset" for e in once) >= 1


def _start_monitor(tmp_path, *args):
    import subprocess
    import sys
    from pathlib import Path

    lco = Path(sys.executable).parent / "lco"
    proc = subprocess.Popen([str(lco), "monitor", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    return proc


def _free_port():
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def test_sigkill_of_the_monitor_loses_at_most_one_second(tmp_path):
    """The monitor records a real-time stream; SIGKILL after 4 s of data; `lco recover`
    restores everything up to at most 1 s before the kill."""
    import os
    import signal

    from telemetry_tools.mcap_io import recover
    from telemetry_tools.udp import UdpSender

    port = _free_port()
    out = tmp_path / "killed.mcap"
    proc = _start_monitor(tmp_path, "--source", f"udp://127.0.0.1:{port}", "-o", str(out),
                          "--quiet", "--headless")
    assert proc.stdout.readline().startswith("monitoring")
    src = SimulatorSource(load_scenario("ht_clearance_lco"), duration_s=10.0)
    sent_end = 0
    with UdpSender("127.0.0.1", port, registry=src.registry, speed=1.0) as tx:
        tx.announce(src.groups)
        for b in src:
            tx.send_block(b)
            if b.group == "fast":
                sent_end = b.end_ns
            if sent_end >= 4e9:
                break
        time.sleep(0.05)  # the last datagrams on loopback
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait(10)
    report = recover(out, tmp_path / "recovered.mcap")
    lost_s = (sent_end - report.t_end_ns_by_group["fast"]) / 1e9
    assert 0 <= lost_s <= 1.0, lost_s


def test_monitor_survives_garbage_on_its_port_and_counts_it(tmp_path):
    """Malformed, oversized, truncated and foreign datagrams in the middle of a stream:
    the monitor goes on, counts each kind, and records every good sample."""
    import socket

    src = open_source("udp://127.0.0.1:0", idle_timeout_s=2.0)
    host, port = src.receiver.address
    rec = LinkRecorder(tmp_path / "g.mcap", receiver=src.receiver)
    rng = np.random.default_rng(14)

    def send():
        from telemetry_tools.udp import UdpSender

        s = SimulatorSource(load_scenario("ht_clearance_lco_free"), duration_s=2.0)
        junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        with UdpSender(host, port, registry=s.registry, speed=20.0) as tx:
            tx.announce(s.groups)
            for k, b in enumerate(s):
                tx.send_block(b)
                if k % 50 == 25:
                    junk.sendto(b"GET / HTTP/1.1\r\n\r\n", (host, port))         # foreign
                    junk.sendto(rng.bytes(1400), (host, port))                     # malformed
                    junk.sendto(b"\x00" * 9000, (host, port))                       # oversize
                    junk.sendto(b"LCO1", (host, port))                              # truncated
        junk.close()

    th = threading.Thread(target=send, daemon=True)
    th.start()
    report = Monitor(src, recorder=rec).run()
    th.join(30)
    st = src.stats
    src.receiver.close()
    assert st.lost == 0 and report.n_blocks == st.delivered > 100
    assert st.rejected >= 4 * 3 and st.foreign + st.malformed + st.oversize + st.corrupt == st.rejected
    assert "link: received" in str(report)
    with open_recording(tmp_path / "g.mcap") as r:
        assert sum(g.n_samples for g in r.groups.values()) == report.n_samples


def test_port_in_use_and_unreadable_replay_are_clear_errors(tmp_path):
    import socket
    import subprocess
    import sys
    from pathlib import Path

    lco = Path(sys.executable).parent / "lco"
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    res = subprocess.run([str(lco), "monitor", "--source", f"udp://127.0.0.1:{port}", "-o",
                          str(tmp_path / "x.mcap"), "--headless"], capture_output=True, text=True,
                         timeout=60)
    s.close()
    assert res.returncode == 2 and "Traceback" not in res.stderr
    assert f"udp://127.0.0.1:{port}" in res.stderr and "another process" in res.stderr
    bad = tmp_path / "not_a_flight.mcap"
    bad.write_bytes(b"this is not an mcap file")
    res = subprocess.run([str(lco), "monitor", "--source", f"replay:{bad}", "-o",
                          str(tmp_path / "y.mcap"), "--headless"], capture_output=True, text=True,
                         timeout=60)
    assert res.returncode == 2 and "Traceback" not in res.stderr and str(bad) in res.stderr


def test_lco_demo_headless_prints_the_crossing_the_alarm_and_the_recording(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    lco = Path(sys.executable).parent / "lco"
    res = subprocess.run([str(lco), "demo", "--headless", "--duration", "10", "--speed", "10"],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert "zero_crossing" in out and "KNOCK IT OFF" in out and "ZERO LOAD" in out
    assert out.index("ZERO LOAD") < out.index("KNOCK IT OFF")
    rec = out.strip().splitlines()[-1]
    assert rec.startswith("recording: ")
    with open_recording(rec.split(": ", 1)[1]) as r:
        assert r.integrity.complete and r.events


def test_lco_demo_gvt_replays_the_real_sample_bit_for_bit(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    lco = Path(sys.executable).parent / "lco"
    res = subprocess.run([str(lco), "demo", "--gvt", "--duration", "5"], capture_output=True,
                         text=True, timeout=120, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert "bit-exact" in res.stdout and "DIFFERENT" not in res.stdout


def test_link_delay_is_measured_on_data_that_was_sent_not_across_a_pause():
    """Issue 10 row 4: the demo's shortened ground-to-flight gap (20 s of data time sent in
    2 s) read "delay +1 ms over its floor (95th +18138 ms)" with nothing lost."""
    class Paced:
        def __iter__(self):
            rng = np.random.default_rng(1)
            t0 = time.monotonic()
            for k in range(40):  # 20 ms blocks: 0.4 s, a 10 s skip, 0.4 s more
                t_ns = k * 20_000_000 + (10_000_000_000 if k >= 20 else 0)
                due = t0 + (k + 1) * 0.02
                time.sleep(max(0.0, due - time.monotonic()))
                yield Block("fast", k, t_ns, 1000.0, ("accel_pilot_seat_g",),
                            rng.standard_normal((20, 1)))

    from telemetry_tools import default_registry

    src = Paced()
    src.registry = default_registry()
    mon = Monitor(src)
    mon.run()
    st = mon.status()
    # before the fix the floor came from after the skip: every earlier block was 10 s late
    assert st.delay_p95_s < 1.0 and st.delay_s < 1.0


def test_link_delay_excess_at_the_streams_own_pace():
    """A replay at 8x (data time 8 times faster than the wall clock) has no link delay; a
    block 50 ms late has 50 ms; a delay that grows reads as it grows. Without the pace the
    8x replay read +45 s at its 95th percentile."""
    from telemetry_tools.monitor import link_delay_excess

    rng = np.random.default_rng(3)
    arr = np.arange(400) * 0.0125 + 100.0              # a block every 12.5 ms of wall time
    t = np.arange(400) * 0.1                           # 100 ms of data each: 8x
    jitter = rng.uniform(0, 0.002, 400)
    jitter[200] += 0.050
    ex = link_delay_excess(np.column_stack([arr + jitter, t]), pace=8.0)
    assert ex[200] == pytest.approx(0.050, abs=0.003)
    assert np.percentile(ex, 95) < 0.004
    ramp = link_delay_excess(np.column_stack([t + np.linspace(0, 0.3, 400), t]))  # 1x
    assert ramp[-1] == pytest.approx(0.3) and np.percentile(ramp, 95) > 0.25


def test_a_configured_channel_missing_from_a_live_stream_is_said_once(tmp_path):
    """Review: a [lco] channel absent from a UDP stream's registry gave one "monitor
    failed" event per block, forever. Now one warning; every sample is still recorded."""
    from telemetry_tools import default_registry
    from telemetry_tools.lco_detector import LcoConfig
    from telemetry_tools.pipeline import PipelineConfig

    class Src:
        registry = default_registry()

        def __iter__(self):
            for k in range(50):
                yield Block("fast", k, k * 10**8, 100.0, ("accel_pilot_seat_g",),
                            np.zeros((10, 1)))

    rec = LinkRecorder(tmp_path / "r.mcap", registry=Src.registry)
    mon = Monitor(Src(), recorder=rec, config=PipelineConfig(lco=LcoConfig(
        channels=("accel_nowhere_g",))))
    report = mon.run()
    warn = [e for e in report.events if "detectors not running" in e.message]
    assert len(warn) == 1 and "accel_nowhere_g" in warn[0].message
    assert report.n_recorded_samples == 500 and report.monitor_errors == 0
