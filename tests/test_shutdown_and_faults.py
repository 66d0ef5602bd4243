"""Stopping and failing like a ground station must (issue 10, rows 5 and 14): SIGTERM and
SIGINT close the recording and print the summary; a full disk stops the recording, not
detection and alarms; every output file is written atomically."""

from __future__ import annotations

import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from telemetry_tools.mcap_io import open_recording

ROOT = Path(__file__).resolve().parents[1]
LCO = [sys.executable, "-m", "telemetry_tools.cli"]
FLIGHT_B = ROOT / "sample_flights" / "sim_b_lco.mcap"


def _env():
    return dict(os.environ, RERUN_ANALYTICS="0", PYTHONUNBUFFERED="1")


def _limit_file_size(n_bytes):
    """preexec_fn: files of the child cannot grow beyond ``n_bytes`` (EFBIG, as a full disk
    gives ENOSPC), and the signal that would kill it is ignored."""
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (n_bytes, n_bytes))
    return apply


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_closes_the_recording_and_prints_the_summary(tmp_path, sig):
    """Row 5: SIGTERM (and `timeout`) left the MCAP without its footer; SIGINT closed it
    but printed only "interrupted"."""
    out = tmp_path / "mon.mcap"
    proc = subprocess.Popen(LCO + ["monitor", "--source", f"replay:{FLIGHT_B}", "--speed", "4",
                                   "--headless", "-o", str(out)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=_env(), cwd=ROOT)
    lines = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # until the monitor has detected something
        line = proc.stdout.readline()
        lines.append(line)
        if "zero_offset" in line or not line:
            break
    time.sleep(0.5)
    proc.send_signal(sig)
    rest, err = proc.communicate(timeout=60)
    text = "".join(lines) + rest
    assert proc.returncode == 0, err
    assert "monitored " in text and "samples" in text and f"recording: {out}" in text
    assert "Traceback" not in err and "received: closing the recording" in err
    with open_recording(out) as rec:
        assert rec.integrity.complete, rec.integrity.reason  # the footer is there
        n = sum(g.n_samples for g in rec.groups.values())
        assert n > 0 and f"({n} samples" in text


def test_a_full_disk_stops_the_recording_not_detection(tmp_path):
    """Row 14: at a full disk `lco monitor` died with ENOSPC tracebacks and detection
    stopped. Now the loss is shown and the alarms go on."""
    out = tmp_path / "mon.mcap"
    r = subprocess.run(LCO + ["monitor", "--source", f"replay:{FLIGHT_B}", "--speed", "0",
                              "--headless", "-o", str(out)],
                       capture_output=True, text=True, env=_env(), cwd=ROOT, timeout=300,
                       preexec_fn=_limit_file_size(400_000))
    assert r.returncode == 0, r.stderr
    assert "Traceback" not in r.stderr
    lines = r.stdout.splitlines()
    failed = [i for i, ln in enumerate(lines) if "RECORDING FAILED" in ln]
    assert failed, r.stdout
    # detection went on after the recording failed: alarms later in the flight
    t_fail = float(lines[failed[0]].split()[0])
    later = [ln for ln in lines[failed[0]:] if ln.split()[3:4] == ["lco_onset"]
             and float(ln.split()[0]) > t_fail]
    assert later, r.stdout
    summary = next(ln for ln in lines if ln.startswith("recording: "))
    assert "RECORDING FAILED" in summary and "samples and" in summary and "not recorded" in summary


def test_outputs_are_atomic_under_a_full_disk(tmp_path):
    """Row 14: `lco rerun` replaced an existing .rrd with a partial one; `lco simulate` left
    a partial truth JSON. A failed write leaves the old file (or none), never a part."""
    rrd = tmp_path / "b.rrd"
    rrd.write_bytes(b"the previous view")
    r = subprocess.run(LCO + ["rerun", str(FLIGHT_B), "-o", str(rrd)], capture_output=True,
                       text=True, env=_env(), cwd=ROOT, timeout=300,
                       preexec_fn=_limit_file_size(200_000))
    assert r.returncode == 2 and "cannot write the Rerun view" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr
    assert rrd.read_bytes() == b"the previous view"
    assert [p.name for p in tmp_path.iterdir()] == ["b.rrd"]  # no temporary left behind
    truth = tmp_path / "s.truth.json"
    truth.write_text("{}")
    r = subprocess.run(LCO + ["simulate", "ht_clearance_lco", "--duration", "30", "-o",
                              str(tmp_path / "s.mcap")], capture_output=True, text=True,
                       env=_env(), cwd=ROOT, timeout=300, preexec_fn=_limit_file_size(100_000))
    assert r.returncode != 0 and "Traceback" not in r.stderr, r.stderr
    assert truth.read_text() == "{}" and not (tmp_path / "s.mcap").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["b.rrd", "s.truth.json"]


def test_the_demo_closes_its_recording_on_sigterm(tmp_path):
    """`timeout` on `lco demo` left the recording without its footer (row 1 and 5)."""
    proc = subprocess.Popen(LCO + ["demo", "--headless", "--speed", "4"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=_env(), cwd=ROOT)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if "zero_offset" in line or not line:  # data is flowing through the detectors
            break
    proc.send_signal(signal.SIGTERM)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    rec_line = next(ln for ln in out.splitlines() if ln.startswith("recording: "))
    path = rec_line.split()[1]
    assert "monitored " in out and "link: received" in out
    with open_recording(path) as rec:
        assert rec.integrity.complete and sum(g.n_samples for g in rec.groups.values()) > 0


def test_an_idle_udp_monitor_ends_after_its_idle_timeout_and_says_so(tmp_path):
    """`--idle-timeout` also holds when no datagram ever comes (row 10)."""
    t0 = time.monotonic()
    r = subprocess.run(LCO + ["monitor", "--source", "udp://127.0.0.1:0", "--headless",
                              "--idle-timeout", "1.5", "-o", str(tmp_path / "idle.mcap")],
                       capture_output=True, text=True, env=_env(), cwd=ROOT, timeout=120)
    assert r.returncode == 0 and time.monotonic() - t0 < 60, r.stderr
    assert "monitored 0 blocks" in r.stdout and "link: received 0 datagrams" in r.stdout


def test_stream_reports_its_progress():
    """`lco stream` printed nothing while it ran (row 10): a progress callback, every
    ``progress_every_s`` of wall time, with what was sent and how far the data is."""
    import socket as so

    from telemetry_tools.monitor import stream_scenario

    rx = so.socket(so.AF_INET, so.SOCK_DGRAM)
    rx.bind(("127.0.0.1", 0))
    seen = []
    try:
        st = stream_scenario("ht_clearance_lco", "127.0.0.1", rx.getsockname()[1], speed=None,
                             duration_s=8.0, progress=lambda s, t: seen.append((s.packets, t)),
                             progress_every_s=0.0)
    finally:
        rx.close()
    assert len(seen) > 10 and seen[-1][0] <= st.packets
    assert [p for p, _ in seen] == sorted(p for p, _ in seen)
    assert seen[-1][1] == max(t for _, t in seen) and seen[-1][1] > 5e9
