"""Replay controls: pause, speed and seek of a paced replay (the dashboard's replay panel),
and the monitor restarting its detectors at a seek so that a replay sought to t gives the
detections of a replay started at t."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest

from telemetry_tools.monitor import Monitor, open_source
from telemetry_tools.sources import RecordingSource, ReplayControl

FLIGHT = Path(__file__).resolve().parents[1] / "sample_flights" / "sim_b_lco.mcap"


def _play(src, out, stop=None):
    def run():
        for b in src:
            out.append((time.monotonic(), b))
            if stop is not None and stop.is_set():
                break
    th = threading.Thread(target=run, daemon=True)
    th.start()
    return th


def _wait(cond, timeout=30.0):
    t0 = time.monotonic()
    while not cond():
        assert time.monotonic() - t0 < timeout, "timed out"
        time.sleep(0.02)


def test_pause_holds_speed_bounds_the_pace_and_seek_goes_back():
    ctl = ReplayControl(20.0)
    src = RecordingSource(FLIGHT, control=ctl)
    assert (ctl.start_ns, ctl.end_ns) == (0, 144_000_000_000)
    seen, seeks, stop = [], [], threading.Event()
    src.on_seek = seeks.append
    th = _play(src, seen, stop)
    _wait(lambda: (ctl.position_ns or 0) > 3e9)
    ctl.pause()
    time.sleep(0.3)  # a block already due may still come out
    p1 = ctl.position_ns
    time.sleep(0.6)
    assert ctl.position_ns == p1 and ctl.status().paused
    ctl.set_speed(2.0)
    ctl.resume()
    w0, n0 = time.monotonic(), len(seen)
    time.sleep(1.0)
    adv = (seen[-1][1].end_ns - seen[n0 - 1][1].end_ns) / 1e9
    wall = time.monotonic() - w0
    assert 0 < adv <= 2.0 * wall + 0.2  # never faster than 2x once set (20x before)
    # back to 1 s: the next block starts there and the seek is reported first
    n1 = len(seen)
    ctl.set_speed(16.0)
    ctl.seek(1_000_000_000)
    _wait(lambda: len(seeks) == 1 and len(seen) > n1 + 2)
    after = [b for _, b in seen[n1:] if b.t0_ns < p1]
    assert seeks == [1_000_000_000] and after
    assert 1_000_000_000 <= after[0].t0_ns < 1_100_000_000
    assert ctl.status().n_seeks == 1
    ctl.seek(-5e9)  # clamped to the recording
    _wait(lambda: len(seeks) == 2)
    assert seeks[1] == 0
    stop.set()
    th.join(10)
    with pytest.raises(ValueError, match="replay speed"):
        ctl.set_speed(0)


def test_held_at_the_end_a_replay_waits_for_a_seek_back_then_stops_on_request():
    ctl = ReplayControl(16.0)
    ctl.hold_at_end = True
    src = RecordingSource(FLIGHT, control=ctl, start_ns=130_000_000_000)
    seen = []
    th = _play(src, seen)
    _wait(lambda: ctl.status().at_end)
    assert seen[-1][1].end_ns == 144_000_000_000 and th.is_alive()
    n = len(seen)
    ctl.seek(ctl.end_ns)  # the slider's far end: still held, nothing to play
    _wait(lambda: ctl.status().n_seeks == 1 and ctl.status().at_end)
    ctl.seek(140_000_000_000)
    _wait(lambda: len(seen) > n + 2)
    assert 140_000_000_000 <= seen[n][1].t0_ns < 140_100_000_000
    ctl.pause()
    ctl.stop()  # also while paused
    th.join(5)
    assert not th.is_alive()


def test_a_replay_sought_to_t_detects_what_a_replay_started_at_t_does():
    t_seek = 60_000_000_000  # before test point 2 (its LCO is at about 95 s)
    ref_src = RecordingSource(FLIGHT, start_ns=t_seek)
    ref = Monitor(ref_src).run().events

    src = open_source(f"replay:{FLIGHT}", speed=400.0)
    ctl = src.control
    assert isinstance(ctl, ReplayControl)
    mon = Monitor(src)
    th = threading.Thread(target=mon.run, daemon=True)
    th.start()
    _wait(lambda: (ctl.position_ns or 0) > 100e9)  # past TP2: detectors hold state
    ctl.seek(t_seek)
    th.join(60)
    assert not th.is_alive() and mon.n_seeks == 1
    events = list(mon.events)
    k = next(i for i, e in enumerate(events) if e.kind.value == "note"
             and "replay seek" in e.message)
    assert events[k].t_ns == t_seek
    before, after = events[:k], events[k + 1:]
    assert any(e.kind.value == "lco_onset" for e in before)  # TP1/TP2 were played first
    # the segment before the seek was closed by the detectors' finish, then the restart:
    # from the seek on, the same detections as a replay that started there
    key = [(e.kind.value, e.t_ns, e.channels, e.message) for e in after]
    ref_key = [(e.kind.value, e.t_ns, e.channels, e.message) for e in ref]
    assert key == ref_key
    assert sum(e.kind.value == "lco_onset" for e in ref) >= 2  # TP2 and TP3


def test_dashboard_replay_panel_drives_the_control():
    pytest.importorskip("dash")
    from telemetry_tools.dashboard.app import build_app, replay_text, seek_replay
    from telemetry_tools.live_state import LiveState

    ctl = ReplayControl(4.0)
    RecordingSource(FLIGHT, control=ctl)
    app = build_app(LiveState(), replay=ctl)
    ids = set()

    def walk(n):
        if getattr(n, "id", None):
            ids.add(n.id)
        kids = getattr(n, "children", None)
        for c in (kids if isinstance(kids, (list, tuple)) else [kids] if kids is not None
                  else []):
            walk(c)
    walk(app.layout)
    assert {"replay-play", "replay-speed", "replay-seek-to", "replay-slider",
            "replay-status"} <= ids
    ctl.position_ns = 50_000_000_000
    assert seek_replay(ctl, "replay-back") == 40_000_000_000
    assert seek_replay(ctl, "replay-fwd") == 60_000_000_000
    assert seek_replay(ctl, "replay-seek-to", to_s="12.5") == 12_500_000_000
    assert seek_replay(ctl, "replay-slider", slider_s=300.0) == 144_000_000_000  # clamped
    assert seek_replay(ctl, "replay-seek-to", to_s=None) is None
    ctl.pause()
    assert replay_text(ctl.status()).startswith("replay PAUSED at 4x | t = 50.0 s of 0.0-144.0")
    live = build_app(LiveState())  # a live source: the panel is there but hidden
    assert live.layout.children[0].style == {"display": "none"}
