"""The Rerun view (.rrd) read back with Rerun's own reader and checked with its CLI: every
channel sample for sample, every event with its level, modal bounds, the zero band."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

rr = pytest.importorskip("rerun")
from rerun.chunk import RrdReader  # noqa: E402

from telemetry_tools.mcap_io import open_recording  # noqa: E402
from telemetry_tools.channels import ChannelRegistry, ChannelSpec  # noqa: E402
from telemetry_tools.events import Event, EventKind, Quantity, Severity  # noqa: E402
from telemetry_tools.pipeline import Pipeline  # noqa: E402
from telemetry_tools.rerun_view import RerunLogger, entity_of, write_rrd  # noqa: E402
from telemetry_tools.sources import RecordingSource  # noqa: E402

SAMPLE = Path(__file__).resolve().parents[1] / "sample_flights" / "sim_b_lco.mcap"
os.environ.setdefault("RERUN_ANALYTICS", "0")


def read_rrd(path):
    """{entity: (times ns, values)} of the scalar series, and the event rows."""
    series, events = {}, []
    for ch in RrdReader(str(path)).stream():
        rb = ch.to_record_batch()
        names = rb.schema.names
        if "TextLog:text" in names:
            t = rb.column("flight_time").to_numpy().astype("timedelta64[ns]").astype(np.int64)
            for ti, txt, lvl in zip(t, rb.column("TextLog:text").to_pylist(),
                                    rb.column("TextLog:level").to_pylist()):
                events.append((int(ti), txt[0], lvl[0]))
        elif "Scalars:scalars" in names:
            t = rb.column("flight_time").to_numpy().astype("timedelta64[ns]").astype(np.int64)
            v = np.array([x[0] for x in rb.column("Scalars:scalars").to_pylist()])
            old = series.get(ch.entity_path)
            series[ch.entity_path] = (t, v) if old is None else (
                np.concatenate([old[0], t]), np.concatenate([old[1], v]))
    for k, (t, v) in series.items():
        o = np.argsort(t, kind="stable")
        series[k] = (t[o], v[o])
    return series, events


@pytest.fixture(scope="module")
def rrd(tmp_path_factory):
    out = tmp_path_factory.mktemp("rrd") / "b.rrd"
    summary = write_rrd(SAMPLE, out)
    return out, summary


def test_every_channel_sample_for_sample(rrd):
    out, summary = rrd
    series, _ = read_rrd(out)
    with open_recording(SAMPLE) as rec:
        reg = rec.registry
        blocks = list(rec.iter_blocks())
    assert summary.channels == len(reg) and summary.events_from == "detectors"
    n = 0
    for spec in reg:
        t = np.concatenate([b.times_ns() for b in blocks if spec.name in b.channels])
        x = np.concatenate([np.asarray(b.data[:, b.channels.index(spec.name)], float)
                            for b in blocks if spec.name in b.channels])
        got_t, got_x = series["/" + entity_of(spec)]
        assert np.array_equal(got_t, t), spec.name
        assert np.array_equal(got_x, x, equal_nan=True), spec.name  # float32 -> float64 exact
        n += len(x)
    assert summary.samples == n


def test_every_event_with_its_level_and_the_zero_band(rrd):
    out, summary = rrd
    series, events = read_rrd(out)
    src = RecordingSource(SAMPLE)
    ref = Pipeline(src.registry).run(src)
    src.close()
    assert len(events) == summary.events == len(ref)
    want = sorted((e.t_ns, f"[{e.kind.value}] {e.message}") for e in ref)
    assert sorted((t, txt) for t, txt, _ in events) == want
    level = {txt: lvl for _, txt, lvl in events}
    for e in ref:
        txt = f"[{e.kind.value}] {e.message}"
        assert level[txt] == {Severity.WARNING: "ERROR", Severity.CAUTION: "WARN"}.get(
            e.severity, "INFO")
    assert any(e.kind == EventKind.LCO_ONSET for e in ref)
    (off,) = [e for e in ref if e.kind == EventKind.ZERO_OFFSET]
    o = off.value("offset").value
    assert np.allclose(series["/hinge_moment/zero_band/upper"][1], o + 400.0)
    assert np.allclose(series["/hinge_moment/zero_band/lower"][1], o - 400.0)


def test_modal_estimates_with_their_bounds(tmp_path):
    out = tmp_path / "m.rrd"
    rec = rr.RecordingStream("lco-test", recording_id="m")
    rec.save(str(out))
    log = RerunLogger(rec, ChannelRegistry([ChannelSpec("a_g", "g", "acceleration", 100.0)]))
    e = Event(EventKind.MODAL_ESTIMATE, 5_000_000_000, "modal_tracker", Severity.INFO, ("a_g",),
              "bending: 10.20 ± 0.03 Hz, damping 3.0 ± 0.4 % (ambient, test point 1)",
              values=(Quantity("frequency", 10.2, "Hz", 0.03),
                      Quantity("damping_ratio", 0.03, "1", 0.004)))
    log.log_events([e])
    rec.flush()
    rec.disconnect()
    series, events = read_rrd(out)
    assert len(events) == 1
    for path, v in (("frequency_hz", 10.2), ("frequency_hz/upper", 10.23),
                    ("frequency_hz/lower", 10.17), ("damping_ratio/upper", 0.034)):
        t, x = series[f"/modal/bending/{path}"]
        assert t.tolist() == [5_000_000_000] and x[0] == pytest.approx(v)


def test_rerun_cli_verifies_the_file_and_lco_rerun_writes_it(tmp_path):
    out = tmp_path / "cli.rrd"
    lco = Path(sys.executable).parent / "lco"
    res = subprocess.run([str(lco), "rerun", str(SAMPLE), "-o", str(out), "--no-detect"],
                         capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert "14 channels" in res.stdout and "0 events (from the recording)" in res.stdout
    rerun_cli = Path(sys.executable).parent / "rerun"
    chk = subprocess.run([str(rerun_cli), "rrd", "verify", str(out)], capture_output=True,
                         text=True, timeout=300)
    assert chk.returncode == 0 and "verified without error" in (chk.stdout + chk.stderr)


def test_the_monitors_rerun_sink_saves_every_channel_and_event(tmp_path):
    """``lco monitor --rerun save:FILE``: the monitor's own Rerun sink, read back."""
    from telemetry_tools.monitor import Monitor, RerunSink

    # paced (20x real time): a replay as fast as the disk goes outruns any viewer, and the
    # sink would drop (and count) blocks by design
    src = RecordingSource(SAMPLE, end_ns=55_000_000_000, speed=20.0)  # TP1: LCO at 48 s
    out = tmp_path / "live.rrd"
    sink = RerunSink(f"save:{out}", lambda: src.registry)
    from telemetry_tools.transfer import LinkRecorder

    rec = LinkRecorder(tmp_path / "live.mcap", registry=src.registry)
    report = Monitor(src, recorder=rec, sinks=[sink]).run()
    assert not report.sink_errors and report.sink_drops["rerun"] == (0, 0)
    series, events = read_rrd(out)
    with open_recording(SAMPLE) as rec:
        blocks = list(rec.iter_blocks(end_ns=55_000_000_000))
    for spec in src.registry:
        x = np.concatenate([np.asarray(b.data[:, b.channels.index(spec.name)], float)
                            for b in blocks if spec.name in b.channels])
        got_t, got_x = series["/" + entity_of(spec)]
        assert np.array_equal(got_x, x, equal_nan=True), spec.name
    assert sorted((t, txt) for t, txt, _ in events) == sorted(
        (e.t_ns, f"[{e.kind.value}] {e.message}") for e in report.events)
    assert any(e.kind == EventKind.LCO_ONSET for e in report.events)
    # the live band: points at the gauge's zero +- its band, once the zero is measured
    off = next(e for e in report.events if e.kind == EventKind.ZERO_OFFSET)
    up = series["/hinge_moment/zero_band/upper"][1]
    lo = series["/hinge_moment/zero_band/lower"][1]
    assert len(up) >= 10 and np.allclose((up - lo)[-5:], 800.0)
    assert np.isclose(up[-1], off.value("offset").value + 400.0, atol=1.0)
    # `lco rerun` of the monitor's recording: its own events, and the band from them
    summary = write_rrd(tmp_path / "live.mcap", tmp_path / "again.rrd")
    assert summary.events_from == "recording" and summary.events == len(report.events)
    series2, _ = read_rrd(tmp_path / "again.rrd")
    assert np.allclose(series2["/hinge_moment/zero_band/upper"][1],
                       off.value("offset").value + 400.0)


def _listening(port):
    """Local addresses listening on TCP ``port`` (Linux /proc/net/tcp)."""
    out = []
    for line in Path("/proc/net/tcp").read_text().splitlines()[1:]:
        local, state = line.split()[1], line.split()[3]
        addr, p = local.split(":")
        if state == "0A" and int(p, 16) == port:
            out.append(".".join(str(int(addr[i:i + 2], 16)) for i in (6, 4, 2, 0)))
    return out


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc/net/tcp")
def test_rerun_serve_listens_on_localhost_only():
    import socket

    from telemetry_tools.monitor import RerunSink

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    reg = ChannelRegistry([ChannelSpec("a_g", "g", "acceleration", 100.0)])
    sink = RerunSink(f"serve:{port}", lambda: reg)
    try:
        assert sink.url == f"rerun+http://127.0.0.1:{port}/proxy"
        assert _listening(port) == ["127.0.0.1"]
        from telemetry_tools import Block

        sink.blocks([Block("g", 0, 0, 100.0, ("a_g",), np.zeros((10, 1)))])
        sink.close()
    finally:
        sink.stop_server()
    import time

    t0 = time.monotonic()  # the viewer binary under the wrapper stops too
    while _listening(port) and time.monotonic() - t0 < 10:
        time.sleep(0.1)
    assert _listening(port) == []
    with pytest.raises(Exception, match="port must be"):
        RerunSink("serve:http", lambda: reg)


@pytest.mark.skipif(not Path("/proc/net/tcp").exists(), reason="needs Linux /proc/net/tcp")
def test_rerun_serve_port_in_use_is_an_error_and_the_proxy_dies_with_a_killed_monitor():
    import signal
    import socket
    import time

    from telemetry_tools.errors import TransportError
    from telemetry_tools.monitor import RerunSink

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(TransportError, match=f"127.0.0.1:{port} is not free"):
            RerunSink(f"serve:{port}", lambda: None)
    # a monitor process holding a served view, killed with SIGKILL: no proxy is left
    code = ("import time; from telemetry_tools.monitor import RerunSink; "
            f"s = RerunSink('serve:{port}', lambda: None); print('up', flush=True); "
            "time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "up"
        assert _listening(port) == ["127.0.0.1"]
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    t0 = time.monotonic()
    while _listening(port) and time.monotonic() - t0 < 10:
        time.sleep(0.1)
    assert _listening(port) == []
