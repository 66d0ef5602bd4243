"""UDP loopback throughput and loss: 32 channels at 2 kHz at 1x, 10x and 100x real time.

    python benchmarks/bench_udp.py [--seconds-1x 10] [--wall-s 6]

A sender process (telemetry_tools.udp.UdpSender, paced) streams vibration-like blocks to
a UdpReceiver in this process. For each speed it prints datagrams and samples per second,
packets lost/late/corrupt, and the receiver's CPU time per datagram. Reference, same
process: a bare recv_into loop on the same stream (no decoding, CRC or reordering), whose
CPU per datagram is the floor; the ratio says what the receiver's checks cost.
Target (issue 2): 100x real time of 32 channels at 2 kHz with zero loss.
"""

from __future__ import annotations

import argparse
import resource
import socket
import subprocess
import sys
import time

SENDER = r"""
import sys, numpy as np
from telemetry_tools import Block, ChannelRegistry, ChannelSpec
from telemetry_tools.udp import UdpSender
port, speed, seconds = int(sys.argv[1]), float(sys.argv[2]), float(sys.argv[3])
names = tuple(f"accel_{j:02d}_g" for j in range(32))
reg = ChannelRegistry(ChannelSpec(c, "g", "acceleration", 2000.0) for c in names)
rng = np.random.default_rng(0)
n_blocks = int(seconds / 0.05)
base = rng.standard_normal((100, 32)).astype(np.float32)
with UdpSender("127.0.0.1", port, registry=reg, speed=speed) as tx:
    for k in range(n_blocks):
        tx.send_block(Block("accel", k, k * 50_000_000, 2000.0, names, base + k))
    st = tx.stats
print(st.packets, st.layouts, st.max_lag_s, st.send_retries, flush=True)
"""


def cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def run_ours(speed: float, seconds: float):
    from telemetry_tools.udp import UdpReceiver

    with UdpReceiver(0) as rx:
        proc = subprocess.Popen([sys.executable, "-c", SENDER, str(rx.address[1]), str(speed),
                                 str(seconds)], stdout=subprocess.PIPE, text=True)
        n_samples = 0
        c0, w0 = cpu_s(), time.monotonic()
        while proc.poll() is None:
            for b in rx.poll(0.02).blocks:
                n_samples += b.n_samples
        for b in rx.finish().blocks:
            n_samples += b.n_samples
        wall, cpu = time.monotonic() - w0, cpu_s() - c0
        sent, layouts, lag, retries = proc.stdout.read().split()
        return dict(stats=rx.stats, sent=int(sent), layouts=int(layouts), lag=float(lag),
                    retries=int(retries), samples=n_samples, wall=wall, cpu=cpu,
                    rcvbuf=rx.rcvbuf_bytes)


def run_bare(speed: float, seconds: float):
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, getattr(socket, "SO_RCVBUFFORCE", socket.SO_RCVBUF),
                    8 << 20)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.02)
    buf = bytearray(65536)
    proc = subprocess.Popen([sys.executable, "-c", SENDER, str(sock.getsockname()[1]),
                             str(speed), str(seconds)], stdout=subprocess.PIPE, text=True)
    n = 0
    c0 = cpu_s()
    while True:
        try:
            sock.recv_into(buf)
            n += 1
        except socket.timeout:
            if proc.poll() is not None:
                break
    cpu = cpu_s() - c0
    sent, layouts = proc.stdout.read().split()[:2]
    sock.close()
    return dict(received=n, sent=int(sent) + int(layouts), cpu=cpu)


def assembler_under_flood(n_real: int = 20000, n_junk_per_real: int = 1):
    """The packet assembler alone (no socket): microseconds per real datagram of a clean
    32-channel stream, and of the same stream with valid-CRC junk for its own group mixed
    in (random numbers and times: held apart up to the one bound of 4096 packets)."""
    import numpy as np

    from telemetry_tools import ChannelSpec
    from telemetry_tools.blocks import Block
    from telemetry_tools.packets import GroupLayout, encode_data, split_block
    from telemetry_tools.udp import PacketAssembler

    names = tuple(f"ch{i:02d}" for i in range(32))
    lay = GroupLayout(1, "accel", 2000.0, tuple(ChannelSpec(n, "g", "acceleration", 2000.0)
                                                 for n in names))
    rng = np.random.default_rng(0)
    data = rng.standard_normal((n_real * 11, 32)).astype(np.float32)
    real = [encode_data(1, i, p.t0_ns, 2000.0, p.data) for i, p in
            enumerate(split_block(Block("accel", 0, 0, 2000.0, names, data)))]
    junk = [encode_data(1, int(rng.integers(0, 2**40)), int(rng.integers(0, 2**50)), 2000.0,
                        data[:11]) for _ in range(n_real * n_junk_per_real)]
    out = {}
    for label, feed in (("clean", real), ("flooded", [d for pair in zip(real, junk)
                                                      for d in pair])):
        asm = PacketAssembler([lay])
        t0 = time.perf_counter()
        for k, d in enumerate(feed):
            asm.feed(d, k * 1e-5)
            if k % 64 == 0:
                asm.drain()
        out[label] = ((time.perf_counter() - t0) / len(real) * 1e6, asm.stats, asm.held)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds-1x", type=float, default=10.0, help="data seconds at 1x")
    ap.add_argument("--wall-s", type=float, default=6.0, help="wall seconds at 10x and 100x")
    args = ap.parse_args()
    print("32 channels x 2000 Hz, blocks of 0.05 s, 11 samples per datagram")
    for speed in (1.0, 10.0, 100.0):
        seconds = args.seconds_1x if speed == 1.0 else args.wall_s * speed
        r = run_ours(speed, seconds)
        st = r["stats"]
        expected = int(seconds * 2000)
        rate_s = r["samples"] * 32 / r["wall"]
        print(f"{speed:5g}x: {seconds:6.0f} s of data in {r['wall']:5.2f} s wall; "
              f"{st.delivered / r['wall']:8.0f} datagrams/s, {rate_s / 1e6:6.2f} M samples/s; "
              f"sent {r['sent']} data datagrams, delivered {st.delivered}, lost {st.lost}, "
              f"late {st.late}, corrupt {st.corrupt}; samples {r['samples']}/{expected}; "
              f"receiver CPU {r['cpu'] / r['wall'] * 100:4.0f} % of a core, "
              f"{r['cpu'] / max(st.received, 1) * 1e6:5.1f} us/datagram; sender max lag "
              f"{r['lag'] * 1e3:.1f} ms")
        if speed == 100.0:
            bare = run_bare(speed, seconds)
            ours_us = r["cpu"] / max(st.received, 1) * 1e6
            bare_us = bare["cpu"] / max(bare["received"], 1) * 1e6
            print(f" reference bare recv_into loop at 100x: received {bare['received']} of "
                  f"{bare['sent']} datagrams, {bare_us:.1f} us/datagram; the receiver costs "
                  f"{ours_us / bare_us:.1f} x the bare loop per datagram")
    print(f"receive buffer granted: {r['rcvbuf'] / 1e6:.1f} MB")
    fl = assembler_under_flood()
    (us_c, st_c, _), (us_f, st_f, held) = fl["clean"], fl["flooded"]
    print(f"assembler alone, 20 000 real datagrams: clean {us_c:.1f} us each (delivered "
          f"{st_c.delivered}); with as many valid-CRC junk datagrams for the same group mixed "
          f"in {us_f:.1f} us per real one ({us_f / us_c:.1f} x clean; delivered "
          f"{st_f.delivered}, held apart {held} at the end, implausible {st_f.implausible})")


if __name__ == "__main__":
    main()
