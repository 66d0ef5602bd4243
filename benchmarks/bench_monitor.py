"""Live monitor latency and CPU: 32 channels at 2 kHz over UDP at real time.

    python benchmarks/bench_monitor.py [--seconds 40]

The 32-channel stream of ``bench_throughput.py`` (scenario (b) widened: 4 hinge-moment
gauges, 20 accelerometers, ...; the ground-to-flight gap taken out) is sent by a paced
UdpSender thread at 1x real time to the monitor, which runs the full detector pipeline
into a LiveState while a dashboard thread renders the 4 Hz part of the dashboard
(``render_fast``) every 250 ms, as the Dash callback does. CPU is each thread's own time.

Printed:
* latency from packet arrival to event (the event's triggering block, median / 95th / max),
* latency from packet arrival to a dashboard render that shows it,
* the monitor process's CPU share of one core (detectors + renders), beside the reference:
  the same stream into a bare receiver (decode, reorder, no detectors) in the same process.

Send times are the sender's own schedule for each packet, so the latencies include the
receiver's reorder hold and the interleaving of the groups.
"""

from __future__ import annotations

import argparse
import sys
import threading
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_throughput import wide_stream  # noqa: E402

from telemetry_tools.dashboard.app import render_fast  # noqa: E402
from telemetry_tools.live_state import LiveState  # noqa: E402
from telemetry_tools.monitor import Monitor, open_source  # noqa: E402


def compress_gap(blocks, after_ns: int, by_ns: int):
    """Blocks with the ground-to-flight gap taken out (the link would idle through it)."""
    from telemetry_tools import Block

    return [b if b.t0_ns < after_ns else
            Block(b.group, b.seq, b.t0_ns - by_ns, b.rate_hz, b.channels, b.data)
            for b in blocks]


def run_monitor(reg, blocks, with_detectors: bool) -> dict:
    from telemetry_tools.udp import UdpSender

    src = open_source("udp://127.0.0.1:0", idle_timeout_s=2.0)
    host, port = src.receiver.address
    groups = {}
    for b in blocks:
        groups.setdefault(b.group, (b.rate_hz, b.channels))
    order = sorted(blocks, key=lambda b: b.end_ns)
    tx = UdpSender(host, port, registry=reg, speed=1.0)

    def sender():
        tx.announce(groups)
        for b in order:
            tx.send_block(b)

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

    events, renders, cpu = [], [], {}
    state = LiveState()
    stop = threading.Event()

    def dashboard():
        while not stop.is_set():
            t0 = time.monotonic()
            latest = state.latest_ns
            if latest is not None:
                render_fast(state, 30.0, src.registry)
                renders.append((time.monotonic(), latest))
            time.sleep(max(0.0, 0.25 - (time.monotonic() - t0)))
        cpu["dashboard"] = time.thread_time()

    th_tx = threading.Thread(target=sender, daemon=True)
    w0 = time.monotonic()
    th_tx.start()
    c0 = time.thread_time()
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
    wall = time.monotonic() - w0 - 2.0        # less the idle timeout at the end
    th_tx.join()
    tx.close()
    src.receiver.close()

    def sent(end_ns):  # the sender's own schedule for the packet ending at end_ns
        return tx._wall_ref + (end_ns - tx._t_ref) / 1e9

    ev_lat = [w - sent(end) for w, end, e in events if end is not None
              and e.kind.value not in ("data_gap", "link")]
    r = np.array(renders, dtype=float) if renders else np.zeros((0, 2))
    dash_lat = []
    if len(r):
        o = np.argsort(r[:, 1], kind="stable")
        done_by = np.minimum.accumulate(r[o][::-1, 0])[::-1]  # earliest render with >= L
        for _, end in arrivals[::10]:
            k = np.searchsorted(r[o, 1], end)
            if k < len(r):
                dash_lat.append(done_by[k] - sent(end))
    return {"wall": wall, "cpu": cpu, "events": ev_lat, "dash": dash_lat,
            "renders": len(renders), "blocks": len(arrivals), "lag": tx.stats.max_lag_s,
            "arrival": [w - sent(e) for w, e in arrivals]}


def pct(x, q):
    return float(np.percentile(x, q)) if len(x) else float("nan")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=40.0)
    args = ap.parse_args(argv)
    reg, blocks, dur = wide_stream(args.seconds, 0.05)
    first_flight = min(b.t0_ns for b in blocks if b.t0_ns > 5e9)
    blocks = compress_gap(blocks, first_flight, first_flight - int(5e9))
    ref = run_monitor(reg, blocks, with_detectors=False)
    mon = run_monitor(reg, blocks, with_detectors=True)
    print(f"32 channels at 2 kHz over UDP at 1x real time, {mon['blocks']} packets-blocks, "
          f"{mon['wall']:.0f} s")
    print(f"  arrival (receiver reorder hold + scheduling): median "
          f"{1e3 * pct(mon['arrival'], 50):.1f} ms, 95th {1e3 * pct(mon['arrival'], 95):.1f} ms")
    print(f"  packet -> event: {len(mon['events'])} events, median "
          f"{1e3 * pct(mon['events'], 50):.1f} ms, 95th {1e3 * pct(mon['events'], 95):.1f} ms, "
          f"max {1e3 * max(mon['events'], default=float('nan')):.1f} ms")
    print(f"  packet -> dashboard render showing it: median {1e3 * pct(mon['dash'], 50):.0f} ms, "
          f"95th {1e3 * pct(mon['dash'], 95):.0f} ms ({mon['renders']} renders, "
          f"{mon['renders'] / mon['wall']:.1f} per s; target >= 4)")
    share = (mon["cpu"]["monitor"] + mon["cpu"].get("dashboard", 0.0)) / mon["wall"]
    ref_share = ref["cpu"]["monitor"] / ref["wall"]
    print(f"  CPU share of one core: monitor (receive, detectors, sinks) "
          f"{100 * mon['cpu']['monitor'] / mon['wall']:.1f} % + dashboard renders "
          f"{100 * mon['cpu'].get('dashboard', 0.0) / mon['wall']:.1f} % = {100 * share:.1f} %; "
          f"reference, a bare receiver of the same stream: {100 * ref_share:.1f} % "
          f"(ratio {share / max(ref_share, 1e-9):.1f}x); sender max lag "
          f"{1e3 * mon['lag']:.1f} ms")


if __name__ == "__main__":
    main()
