"""Live monitor latency and CPU: 32 channels at 2 kHz over UDP at real time.

    python benchmarks/bench_monitor.py [--seconds 40]

The 32-channel stream of ``bench_throughput.py`` (scenario (b) widened: 4 hinge-moment
gauges, 20 accelerometers, ...; the ground-to-flight gap taken out) is written to an MCAP
file and sent by a paced UdpSender in another process at 1x real time to the monitor, which
runs the full detector pipeline into a LiveState while a dashboard thread does what the
Dash callback does for one browser every 200 ms: ``render_fast`` from what that browser
holds (streamed min/max bins, or a full redraw) and the JSON encoding Dash sends. CPU is
each thread's own time. ``--browser`` adds a real headless Chromium (Debian's) on the
served dashboard and prints the updates per second it applied.

Printed:
* latency from packet arrival to event (the event's triggering block, median / 95th / max),
* latency from packet arrival to a dashboard update that carries it,
* the monitor process's CPU share of one core (detectors + renders), beside the reference:
  the same stream into a bare receiver (decode, reorder, no detectors) in the same process.

Send times are the sender's own schedule for each packet (its clock is the system-wide
CLOCK_MONOTONIC, shared by both processes), so the latencies include the receiver's reorder
hold and the interleaving of the groups.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_throughput import wide_stream  # noqa: E402

from plotly.io.json import to_json_plotly  # noqa: E402

from telemetry_tools.dashboard.app import FAST_CHARTS, render_fast  # noqa: E402
from telemetry_tools.live_state import LiveState  # noqa: E402
from telemetry_tools.monitor import Monitor, open_source  # noqa: E402


def compress_gap(blocks, after_ns: int, by_ns: int):
    """Blocks with the ground-to-flight gap taken out (the link would idle through it)."""
    from telemetry_tools import Block

    return [b if b.t0_ns < after_ns else
            Block(b.group, b.seq, b.t0_ns - by_ns, b.rate_hz, b.channels, b.data)
            for b in blocks]


def send(path: str, host: str, port: int) -> None:
    """The sender process: the recording at 1x real time; prints its schedule as JSON."""
    from telemetry_tools.mcap_io import open_recording
    from telemetry_tools.udp import UdpSender

    with open_recording(path) as rec:
        blocks = sorted(rec.iter_blocks(), key=lambda b: b.end_ns)
        reg = rec.registry
    groups = {}
    for b in blocks:
        groups.setdefault(b.group, (b.rate_hz, b.channels))
    tx = UdpSender(host, port, registry=reg, speed=1.0)
    tx.announce(groups)
    for b in blocks:
        tx.send_block(b)
    tx.close()
    print(json.dumps({"wall_ref": tx._wall_ref, "t_ref": tx._t_ref,
                      "max_lag_s": tx.stats.max_lag_s}))


def run_monitor(path: Path, with_detectors: bool, browser: bool = False) -> dict:
    src = open_source("udp://127.0.0.1:0", idle_timeout_s=2.0)
    host, port = src.receiver.address
    tx = subprocess.Popen([sys.executable, __file__, "--send", str(path), host, str(port)],
                          stdout=subprocess.PIPE, text=True)

    arrivals = []          # (wall, packet end ns)
    current = {}

    def tap(it):
        for b in it:
            arrivals.append((time.monotonic(), b.end_ns))
            current["end"] = b.end_ns
            yield b

    class Tapped:
        registry = property(lambda self: src.registry)
        stats = property(lambda self: src.stats)

        def __iter__(self):
            return tap(iter(src))

    events, renders, cpu, sizes = [], [], {}, []
    state = LiveState()
    stop = threading.Event()

    def dashboard():
        # one browser's requests: each update streams what that browser does not hold
        seen = {}
        while not stop.is_set():
            t0 = time.monotonic()
            latest = state.latest_ns
            if latest is not None:
                f = render_fast(state, 30.0, src.registry, seen)
                sizes.append(len(to_json_plotly([c.figure or c.extend for c in f.charts])))
                seen = {cid: c.have for cid, c in zip(FAST_CHARTS, f.charts)}
                renders.append((time.monotonic(), latest))
            time.sleep(max(0.0, 0.2 - (time.monotonic() - t0)))
        cpu["dashboard"] = time.thread_time()

    applied = {}
    if browser:
        th_b = threading.Thread(target=watch_browser, args=(state, src, stop, applied),
                                daemon=True)
        th_b.start()
    w0 = time.monotonic()
    c0 = time.thread_time()
    p0 = time.process_time()  # every thread: sinks, recorder flush, the Dash server
    if with_detectors:
        th = threading.Thread(target=dashboard, daemon=True)
        th.start()
        Monitor(Tapped(), sinks=[state],
                on_event=lambda e: events.append((time.monotonic(), current.get("end"), e))).run()
        stop.set()
        th.join()
    else:
        for _ in Tapped():
            pass
    cpu["monitor"] = time.thread_time() - c0  # this thread: receive, detect, feed the sinks
    cpu["process"] = time.process_time() - p0
    wall = time.monotonic() - w0 - 2.0        # less the idle timeout at the end
    out, _ = tx.communicate(timeout=60)
    sched = json.loads(out.strip().splitlines()[-1])
    src.receiver.close()
    if browser:
        stop.set()
        th_b.join(30)

    def sent(end_ns):  # the sender's own schedule for the packet ending at end_ns
        return sched["wall_ref"] + (end_ns - sched["t_ref"]) / 1e9

    ev_lat = [w - sent(end) for w, end, e in events if end is not None
              and e.kind.value not in ("data_gap", "link")]
    lco_lat = [w - sent(end) for w, end, e in events if end is not None
               and e.kind.value == "lco_onset"]
    r = np.array(renders, dtype=float) if renders else np.zeros((0, 2))
    dash_lat = []
    if len(r):
        o = np.argsort(r[:, 1], kind="stable")
        done_by = np.minimum.accumulate(r[o][::-1, 0])[::-1]  # earliest render with >= L
        for _, end in arrivals[::10]:
            k = np.searchsorted(r[o, 1], end)
            if k < len(r):
                dash_lat.append(done_by[k] - sent(end))
    return {"wall": wall, "cpu": cpu, "events": ev_lat, "lco": lco_lat, "dash": dash_lat,
            "renders": len(renders), "blocks": len(arrivals), "lag": sched["max_lag_s"],
            "arrival": [w - sent(e) for w, e in arrivals], "sizes": sizes, "browser": applied}


def watch_browser(state, src, stop, applied) -> None:
    """A headless Chromium on the served dashboard: updates it applied per second, and how
    far the hinge-moment chart's right edge trails the latest data."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    from test_dashboard_browser import _browser, _free_tcp_port

    from telemetry_tools.dashboard import build_app, serve_dashboard

    port = _free_tcp_port()
    serve_dashboard(build_app(state, registry_of=lambda: src.registry), port=port)
    drv = _browser()
    try:
        drv.get(f"http://127.0.0.1:{port}/")
        while state.latest_ns is None and not stop.is_set():
            time.sleep(0.2)
        time.sleep(5.0)  # past the first full redraws
        counts, trail = [], []
        while not stop.is_set():
            n, right = drv.execute_script(
                "var u = document.getElementById('updates').textContent;"
                "var g = document.querySelector('#hm .js-plotly-plot');"
                "return [parseInt(u), g && g._fullLayout ? g._fullLayout.xaxis.range[1] : null];")
            counts.append((time.monotonic(), n))
            if right is not None and state.latest_ns is not None:
                trail.append(state.latest_ns / 1e9 - float(right))
            time.sleep(1.0)
        if len(counts) > 2:
            (w0, n0), (w1, n1) = counts[0], counts[-3]  # the last ones: the stream ending
            applied["rate"] = (n1 - n0) / max(w1 - w0, 1e-9)
            applied["trail"] = trail[:-2]
    finally:
        drv.quit()


def pct(x, q):
    return float(np.percentile(x, q)) if len(x) else float("nan")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=40.0)
    ap.add_argument("--browser", action="store_true",
                    help="also measure a headless Chromium on the served dashboard")
    ap.add_argument("--send", nargs=3, metavar=("FILE", "HOST", "PORT"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.send:
        return send(args.send[0], args.send[1], int(args.send[2]))
    from telemetry_tools.mcap_io import write_recording

    reg, blocks, dur = wide_stream(args.seconds, 0.05)
    first_flight = min(b.t0_ns for b in blocks if b.t0_ns > 5e9)
    blocks = compress_gap(blocks, first_flight, first_flight - int(5e9))
    # at most 0.1 s per block, as SimulatorSource cuts them: a real encoder sends the slow
    # group as it samples, not in the simulator's one-second bursts (which the sender
    # would send only once the burst's end is due, seconds behind its first sample)
    from telemetry_tools import Block

    cut, seq = [], {}
    for b in blocks:
        step = max(1, int(0.1 * b.rate_hz))
        for i in range(0, b.n_samples, step):
            p = b.slice_samples(i, i + step)
            seq[b.group] = seq.get(b.group, -1) + 1
            cut.append(Block(p.group, seq[b.group], p.t0_ns, p.rate_hz, p.channels, p.data))
    blocks = cut
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "wide.mcap"
        write_recording(path, blocks, registry=reg)
        ref = run_monitor(path, with_detectors=False)
        mon = run_monitor(path, with_detectors=True, browser=args.browser)
    b = mon["browser"]
    print(f"32 channels at 2 kHz over UDP at 1x real time (sender in another process), "
          f"{mon['blocks']} packets-blocks, {mon['wall']:.0f} s")
    print(f"  arrival (receiver reorder hold + scheduling): median "
          f"{1e3 * pct(mon['arrival'], 50):.1f} ms, 95th {1e3 * pct(mon['arrival'], 95):.1f} ms")
    print(f"  packet -> event: {len(mon['events'])} events, median "
          f"{1e3 * pct(mon['events'], 50):.1f} ms, 95th {1e3 * pct(mon['events'], 95):.1f} ms, "
          f"max {1e3 * max(mon['events'], default=float('nan')):.1f} ms (an event waits up to "
          f"LIVE_HOLD_S = 2 s for the other group's values); LCO alarms ({len(mon['lco'])}): "
          f"median {1e3 * pct(mon['lco'], 50):.1f} ms, max "
          f"{1e3 * max(mon['lco'], default=float('nan')):.1f} ms")
    print(f"  packet -> dashboard update carrying it: median {1e3 * pct(mon['dash'], 50):.0f} "
          f"ms, 95th {1e3 * pct(mon['dash'], 95):.0f} ms ({mon['renders']} updates, "
          f"{mon['renders'] / mon['wall']:.1f} per s; target >= 4); update size median "
          f"{pct(mon['sizes'], 50) / 1e3:.1f} kB, first (full) {mon['sizes'][0] / 1e3:.0f} kB")
    share = mon["cpu"]["process"] / mon["wall"]
    ref_share = ref["cpu"]["process"] / ref["wall"]
    print(f"  CPU share of one core, the whole monitor process: {100 * share:.1f} % (of it: "
          f"ingest thread {100 * mon['cpu']['monitor'] / mon['wall']:.1f} %, dashboard "
          f"updates {100 * mon['cpu'].get('dashboard', 0.0) / mon['wall']:.1f} %, the rest "
          f"sink threads, recorder flush{', Dash server' if b else ''}); reference, a bare "
          f"receiver of the same stream: {100 * ref_share:.1f} % (ratio "
          f"{share / max(ref_share, 1e-9):.1f}x); sender max lag {1e3 * mon['lag']:.1f} ms")
    if b:
        print(f"  headless Chromium (software rendering, same 2 cores): {b['rate']:.1f} updates "
              f"applied per s; hinge-moment chart's right edge behind the latest data: median "
              f"{1e3 * pct(b['trail'], 50):.0f} ms, max {1e3 * max(b['trail']):.0f} ms")


if __name__ == "__main__":
    main()
