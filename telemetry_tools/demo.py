"""The demonstrations run by ``lco demo``.

:func:`run_demo` (the README's main command): built-in scenario (b), the flight with an
LCO, streamed over UDP on loopback into the live monitor, with the dashboard at a printed
URL; the zero crossings and the LCO alarm appear as they happen, every sample is recorded.
:func:`run_gvt_demo` (``lco demo --gvt``): the committed real F-16 ground-vibration
recording replayed over UDP into a recorder and checked bit for bit.
"""

from __future__ import annotations

import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from .mcap_io import open_recording
from .reporting import describe_recording
from .sources import RecordingSource
from .transfer import receive_to_recording
from .udp import UdpSender

__all__ = ["run_demo", "run_gvt_demo", "sample_flight_path", "DEMO_GAP_WAIT_S"]

_SAMPLE = "f16_gvt_multisine.mcap"


def sample_flight_path(name: str = _SAMPLE) -> Path:
    """Path of a committed sample flight (in ``sample_flights/`` of the source tree)."""
    path = Path(__file__).resolve().parents[1] / "sample_flights" / name
    if not path.exists():
        raise FileNotFoundError(f"sample flight {path} is missing: run "
                                "`python sample_flights/make_samples.py` in the source tree")
    return path


def run_gvt_demo(duration_s: float | None = None, speed: float = 20.0,
                 out_dir: str | None = None) -> int:
    """Replay the sample flight over UDP into a recorder; print the result. Returns 0 if
    the recording matches the source sample for sample."""
    sample = sample_flight_path()
    with open_recording(sample) as rec:
        print("== sample flight ==")
        print(describe_recording(rec))
        end_ns = None
        if duration_s is not None:
            t0 = min(g.t_start_ns for g in rec.groups.values())
            end_ns = t0 + int(duration_s * 1e9)
    out_dir = Path(out_dir or tempfile.mkdtemp(prefix="lco-demo-"))
    out = out_dir / "received.mcap"
    src = RecordingSource(sample, end_ns=end_ns)
    ready = threading.Event()
    address: list = []

    def announce(addr):
        address.append(addr)
        ready.set()

    def send() -> None:
        ready.wait(10)
        with UdpSender(address[0][0], address[0][1], registry=src.registry, speed=speed) as tx:
            st = tx.send(src)
        print(f"\n== sender == {st.packets} datagrams, {st.bytes_sent / 1e6:.2f} MB at "
              f"{speed:g}x real time")

    print(f"\n== replaying over UDP loopback at {speed:g}x real time ==", flush=True)
    tx = threading.Thread(target=send, daemon=True)
    tx.start()
    t_start = time.monotonic()
    report = receive_to_recording("127.0.0.1", 0, str(out), idle_timeout_s=1.0,
                                  flight_id="demo-replay", announce=announce)
    tx.join()
    print(f"\n== receiver == ({time.monotonic() - t_start:.1f} s wall)\n{report}")
    with open_recording(out) as got, open_recording(sample) as ref:
        ok = True
        for g in ref.groups:
            a = ref.to_dataframe(g, end_ns=end_ns)
            b = got.to_dataframe(g)
            same = (np.array_equal(a.index, b.index)
                    and a.to_numpy(np.float32).tobytes() == b.to_numpy(np.float32).tobytes())
            ok &= same
            print(f"group {g}: {len(b)} of {len(a)} samples received, "
                  + ("bit-exact" if same else "DIFFERENT"))
        print("\n== recording ==")
        print(describe_recording(got, stats=False))
    print(f"\nrecording: {out}")
    return 0 if ok else 1


#: Wall seconds the demo waits through a gap in the flight's data (the recorder is off
#: between the ground run and take-off: 20 s of data time in scenario (b)).
DEMO_GAP_WAIT_S = 2.0

#: The demo's limit lines (an example test card): the hinge moment's limit load (the
#: near-zero band is 2 % of it), the surface accelerometers' range and a trainer's
#: load-factor envelope.
DEMO_LIMITS = {"hm": (-20000.0, 20000.0), "surface": (-10.0, 10.0), "nz": (-3.0, 8.0)}

#: What the demo prints as it happens (the rest is in the dashboard and the recording).
_SHOWN = {"zero_offset", "zero_band_enter", "zero_crossing", "zero_band_exit", "lco_onset",
          "lco_end", "link", "data_gap", "test_point", "note"}


def run_demo(*, headless: bool = False, duration_s: float | None = None, speed: float = 1.0,
             dashboard: str = "127.0.0.1:8050", scenario: str = "ht_clearance_lco",
             out_dir: str | None = None, keep_serving: bool = True) -> int:
    """Stream ``scenario`` over UDP on loopback into the monitor (recorder, detectors,
    dashboard unless ``headless``) and print the detections as they happen.

    ``duration_s``: wall time to run (default: the whole flight); ``speed``: multiple of
    real time. With the dashboard, it stays up after the flight until Ctrl-C when
    ``keep_serving``. Ctrl-C or SIGTERM at any time closes the recording and prints the
    summary. Returns 0.
    """
    from ._signals import graceful_stop
    from ._warmup import uncached_kernels, warm_up
    from .monitor import Monitor, open_source, stream_scenario
    from .transfer import LinkRecorder

    todo = uncached_kernels()
    if todo:  # `make demo` compiles them during set-up; a pip install has not yet
        print(f"first run: compiling {len(todo)} numba kernels once (about 30 s on 2 cores; "
              f"`lco warmup` does it ahead) ...", flush=True)
        print(f"  {warm_up()}", flush=True)
    out_dir = Path(out_dir or tempfile.mkdtemp(prefix="lco-demo-"))
    out = out_dir / "demo_flight.mcap"
    # the stream ends when the sender is done (a flight's own data gaps, 20 s between the
    # ground run and the flight at real time, must not end it as an idle link would)
    done = threading.Event()
    src = open_source("udp://127.0.0.1:0", duration_s=duration_s, stop=done)
    host, port = src.receiver.address
    rec = LinkRecorder(out, receiver=src.receiver)
    sinks = []
    if not headless:
        print("starting the dashboard ...", flush=True)
        from .dashboard import build_app, serve_dashboard
        from .live_state import LiveState

        state = LiveState()
        sinks.append(state)
        h, _, p = dashboard.rpartition(":")
        _, url = serve_dashboard(build_app(state, registry_of=lambda: src.registry,
                                           limits=DEMO_LIMITS),
                                 host=h or "127.0.0.1", port=int(p))
        print(f"dashboard: {url}  (open it in a browser)", flush=True)
    stop = threading.Event()    # the sender
    ended = threading.Event()   # the operator's Ctrl-C or SIGTERM

    def send():
        try:
            # the flight's 20 s between ground run and take-off is 2 s of wall time here
            stream_scenario(scenario, host, port, speed=speed, stop=stop,
                            max_gap_wait_s=DEMO_GAP_WAIT_S)
        finally:
            time.sleep(0.5)  # the last datagrams on loopback
            done.set()

    def wind_down():
        ended.set()
        stop.set()
        done.set()

    sender = threading.Thread(target=send, daemon=True)
    print(f"streaming scenario {scenario} at {speed:g}x real time to udp://{host}:{port}; "
          f"recording to {out}\n  the ground run (5 s, the gauges' zero), then the recorder "
          f"is off until take-off ({DEMO_GAP_WAIT_S:g} s here for 20 s of flight time), then "
          f"the wind-up turns: ZERO LOAD near 40 s, the LCO alarm near 48 s of flight time",
          flush=True)

    def show(e):
        if e.kind.value in _SHOWN:
            print(f"  t = {e.t_ns / 1e9:7.2f} s  {e.kind.value:<16} {e.message}", flush=True)

    with graceful_stop(wind_down, "closing the recording"):
        sender.start()
        try:
            mon = Monitor(src, recorder=rec, sinks=sinks, on_event=show)
            for s in sinks:
                s.on_operator = mon.inject  # marks and acknowledgements go to the recording
            report = mon.run()
        finally:
            stop.set()
            src.receiver.close()
        onsets = [e for e in report.events if e.kind.value == "lco_onset"]
        crossings = [e for e in report.events if e.kind.value == "zero_crossing"]
        print(f"\n{report}\n\ndetections: {len(crossings)} zero crossing(s), {len(onsets)} "
              f"LCO onset(s){' (KNOCK IT OFF)' if onsets else ''}\nrecording: {out}",
              flush=True)
        if sinks and keep_serving and not ended.is_set():
            print("the dashboard stays up: Ctrl-C to stop", flush=True)
            while not ended.wait(0.5):
                pass
    return 0
