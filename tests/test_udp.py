"""UDP packets and transport: format, impairments counted exactly, loopback delivery."""

from __future__ import annotations

import socket
import threading
import time

import numpy as np
import pytest

from telemetry_tools import Block, PacketError, TransportError, ValidationError, default_registry
from telemetry_tools.packets import (MAX_DATAGRAM, GroupLayout, decode_packet, encode_data,
                                     encode_layout, samples_per_packet, split_block)
from telemetry_tools.udp import PacketAssembler, UdpReceiver, UdpSender, parse_udp_url

CH32 = tuple(f"ch{i:02d}" for i in range(32))


def registry32():
    from telemetry_tools import ChannelSpec
    reg = default_registry()
    for c in CH32:
        reg.register(ChannelSpec(c, "g", "acceleration", 2000.0))
    return reg


def layout32(gid=1):
    reg = registry32()
    return GroupLayout(gid, "accel", 2000.0, tuple(reg.get(c) for c in CH32))


def test_packet_fits_one_datagram_and_round_trips():
    assert samples_per_packet(32) == 11
    rng = np.random.default_rng(0)
    x = rng.standard_normal((11, 32)).astype(np.float32)
    x[3, 4] = np.nan
    dg = encode_data(7, 123456789012, 987654321, 2000.0, x)
    assert len(dg) <= MAX_DATAGRAM == 1472
    p = decode_packet(dg)
    assert (p.group_id, p.seq, p.t0_ns, p.rate_hz) == (7, 123456789012, 987654321, 2000.0)
    assert p.samples.tobytes() == x.tobytes()
    lay = layout32()
    back = decode_packet(encode_layout(lay, 5))
    assert back.layout == lay and back.seq == 5
    with pytest.raises(ValidationError, match="do not fit one datagram"):
        encode_data(1, 0, 0, 2000.0, np.zeros((12, 32), np.float32))


def test_split_block_keeps_times():
    b = Block("accel", 0, 10**9, 2000.0, CH32, np.zeros((100, 32), np.float32))
    parts = split_block(b)
    assert [p.n_samples for p in parts] == [11] * 9 + [1]
    assert np.array_equal(np.concatenate([p.times_ns() for p in parts]), b.times_ns())


@pytest.mark.parametrize("mutate, category", [
    (lambda d: d + b"x" * (1473 - len(d)), "oversize"),
    (lambda d: b"RTP!" + d[4:], "foreign"),
    (lambda d: d[:20], "malformed"),
    (lambda d: d[:-10] + d[-4:], "corrupt"),  # truncated payload: CRC no longer matches
    (lambda d: d[:100] + bytes([d[100] ^ 0x01]) + d[101:], "corrupt"),
])
def test_bad_datagrams_are_classified(mutate, category):
    dg = encode_data(1, 0, 0, 2000.0, np.ones((11, 32), np.float32))
    with pytest.raises(PacketError) as err:
        decode_packet(mutate(dg))
    assert err.value.category == category


def packets_for(n_blocks=60, seed=1):
    """Blocks of 32 channels and the datagrams (one per 11-sample piece) they make."""
    rng = np.random.default_rng(seed)
    pieces = []
    for k in range(n_blocks):
        b = Block("accel", k, k * 50_000_000, 2000.0, CH32,
                  rng.standard_normal((100, 32)).astype(np.float32))
        pieces.extend(split_block(b))
    dgs = [encode_data(1, i, p.t0_ns, p.rate_hz, p.data) for i, p in enumerate(pieces)]
    return pieces, dgs


def impair(dgs, rng, n_drop=15, n_corrupt=12, n_dup=10, n_swap=20, n_late=6, late_by=50):
    """Apply disjoint impairments; return the datagram stream and the truth."""
    n = len(dgs)
    idx = rng.permutation(np.arange(5, n - late_by - 5))
    drop = set(idx[:n_drop].tolist())
    corrupt = set(idx[n_drop:n_drop + n_corrupt].tolist())
    dup = set(idx[n_drop + n_corrupt:n_drop + n_corrupt + n_dup].tolist())
    late = set(idx[n_drop + n_corrupt + n_dup:n_drop + n_corrupt + n_dup + n_late].tolist())
    used = drop | corrupt | dup | late
    swap_cands = [i for i in idx[n_drop + n_corrupt + n_dup + n_late:].tolist()
                  if i + 1 not in used and i - 1 not in used]
    swaps = []
    for i in swap_cands:
        if len(swaps) == n_swap:
            break
        if all(abs(i - j) > 2 for j in swaps) and i + 1 not in used:
            swaps.append(i)
            used |= {i, i + 1}
    order = list(range(n))
    for i in swaps:
        order[i], order[i + 1] = order[i + 1], order[i]
    stream = []
    delayed = {}
    for pos, i in enumerate(order):
        if i in drop:
            pass
        elif i in corrupt:
            d = bytearray(dgs[i])
            bit = int(rng.integers(4 * 8, len(d) * 8))  # anywhere after the magic
            d[bit // 8] ^= 1 << (bit % 8)
            stream.append(bytes(d))
        elif i in late:
            delayed.setdefault(pos + late_by, []).append(dgs[i])
        else:
            stream.append(dgs[i])
            if i in dup:
                stream.append(dgs[i])
        stream.extend(delayed.pop(pos, []))
    for rest in delayed.values():
        stream.extend(rest)
    return stream, dict(drop=drop, corrupt=corrupt, dup=dup, late=late, swaps=swaps)


def check_result(pieces, blocks, late_blocks, stats, truth, foreign=0):
    missing = truth["drop"] | truth["corrupt"] | truth["late"]
    want = [p for i, p in enumerate(pieces) if i not in missing]
    assert stats.lost == len(truth["drop"]) + len(truth["corrupt"])
    assert stats.late == len(truth["late"])
    assert stats.duplicated == len(truth["dup"])
    assert stats.corrupt == len(truth["corrupt"])
    assert stats.foreign == foreign
    assert stats.delivered == len(want)
    # every intact packet delivered exactly once, in order, bit for bit
    assert len(blocks) == len(want)
    for a, b in zip(blocks, want):
        assert (a.t0_ns, a.channels) == (b.t0_ns, b.channels)
        assert a.data.tobytes() == b.data.tobytes()
    assert sorted(b.t0_ns for b in late_blocks) == sorted(pieces[i].t0_ns for i in truth["late"])


def test_assembler_counts_each_impairment_exactly():
    pieces, dgs = packets_for()
    stream, truth = impair(dgs, np.random.default_rng(42))
    asm = PacketAssembler([layout32()], window_packets=16, window_s=1e9)
    for k, d in enumerate(stream):
        asm.feed(d, now=k * 1e-4)
    asm.flush()
    res = asm.drain()
    check_result(pieces, res.blocks, res.late, asm.stats, truth)
    assert sum(g.n_packets for g in res.gaps) == len(truth["drop"]) + len(truth["corrupt"]) + \
        len(truth["late"])


def test_assembler_declares_loss_after_window_time_and_learns_layouts_late():
    pieces, dgs = packets_for(n_blocks=3)
    asm = PacketAssembler(window_packets=1000, window_s=0.1, hold_s=1.0)
    # data before its layout is held, then released once the layout arrives
    asm.feed(dgs[0], 0.0)
    asm.feed(dgs[1], 0.0)
    assert asm.drain().blocks == ()
    asm.feed(encode_layout(layout32()), 0.01)
    asm.feed(dgs[3], 0.02)  # dgs[2] lost
    asm.expire(0.05)
    res = asm.drain()
    assert len(res.blocks) == 0  # still inside the first-packet window
    asm.expire(0.2)
    res = asm.drain()
    # the hole is declared after window_s; the packet after it waits for the next one to
    # confirm it (contiguous in time): one stray packet cannot end a hole
    assert [b.t0_ns for b in res.blocks] == [pieces[i].t0_ns for i in (0, 1)]
    asm.feed(dgs[4], 0.25)
    res = asm.drain()
    assert [b.t0_ns for b in res.blocks] == [pieces[i].t0_ns for i in (3, 4)]
    assert asm.stats.lost == 1 and res.gaps[0].first_seq == 2
    assert res.gaps[0].t_start_ns == pieces[1].end_ns and res.gaps[0].t_end_ns == pieces[3].t0_ns
    # a lone packet after a hole (the sender paused) goes on once it has waited hold_s
    asm.feed(dgs[6], 0.3)
    asm.expire(1.2)
    assert asm.drain().blocks == ()
    asm.expire(1.31)
    assert [b.t0_ns for b in asm.drain().blocks] == [pieces[6].t0_ns]
    assert asm.stats.lost == 2


def test_sender_restart_starts_a_new_stream():
    """A sender restarting its counter (new data, later times) is a restart, not duplicates;
    block seq keeps increasing so the recording stays in order."""
    pieces, dgs = packets_for(n_blocks=3)  # 30 packets
    asm = PacketAssembler([layout32()], window_packets=4, window_s=1e9)
    for d in dgs:
        asm.feed(d, 0.0)
    t_after = pieces[-1].end_ns
    again = [encode_data(1, i, t_after + p.t0_ns, p.rate_hz, p.data) for i, p in
             enumerate(pieces[:20])]
    for d in again:
        asm.feed(d, 0.0)
    asm.flush()
    res = asm.drain()
    st = asm.stats
    assert (st.restarts, st.duplicated, st.lost, st.delivered) == (1, 0, 0, 50)
    seqs = [b.seq for b in res.blocks]
    assert seqs == sorted(seqs) and len(set(seqs)) == 50
    assert [b.t0_ns for b in res.blocks[30:]] == [t_after + p.t0_ns for p in pieces[:20]]


def test_replayed_copies_and_stray_old_copies_are_duplicates():
    pieces, dgs = packets_for(n_blocks=60)  # 600 packets
    asm = PacketAssembler([layout32()], window_packets=8, window_s=1e9, history_packets=64)
    for i, d in enumerate(dgs):
        asm.feed(d, 0.0)
        if i == 400:
            asm.feed(dgs[150], 0.0)  # a stray copy far older than the history
        if i == 420:
            asm.feed(dgs[410], 0.0)  # a copy of a recent packet
    asm.flush()
    res = asm.drain()
    st = asm.stats
    assert (st.restarts, st.duplicated, st.lost, st.delivered) == (0, 2, 0, 600)
    assert [b.t0_ns for b in res.blocks] == [p.t0_ns for p in pieces]


def test_huge_sequence_jump_costs_no_memory():
    import tracemalloc

    pieces, dgs = packets_for(n_blocks=1)
    asm = PacketAssembler([layout32()], window_packets=2, window_s=1e9)
    asm.feed(dgs[0], 0.0)  # a stream starts on two packets that confirm each other
    asm.feed(dgs[1], 0.0)
    tracemalloc.start()
    t0 = time.perf_counter()
    for k in range(1, 5):
        asm.feed(encode_data(1, 2**62 + k, 10**12 + k * 5_500_000, 2000.0, pieces[k].data), 0.0)
    asm.flush()
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert time.perf_counter() - t0 < 1.0 and peak < 5_000_000
    assert asm.stats.lost == 2**62 - 1  # seqs 2 .. 2**62 never arrived
    # ... and a packet of that range arriving now is late, not a crash
    asm.feed(dgs[3], 1.0)
    assert asm.stats.late == 1 and asm.stats.lost == 2**62 - 2


def test_extreme_rates_are_malformed_not_crashes():
    asm = PacketAssembler([layout32()])
    for rate in (1e-300, 1e300, float("nan"), -5.0):
        asm.feed(encode_data(1, 0, 0, 2000.0, np.zeros((1, 32), np.float32))[:24]
                 + np.float64(rate).tobytes()
                 + encode_data(1, 0, 0, 2000.0, np.zeros((1, 32), np.float32))[32:-4]
                 + b"\0\0\0\0", 0.0)
    # CRC no longer matches after the edit: corrupt; with a valid CRC the rate is checked:
    import struct
    import zlib
    for rate in (1e-300, 1e300):
        d = bytearray(encode_data(1, 0, 0, 2000.0, np.zeros((1, 32), np.float32)))
        d[24:32] = struct.pack("<d", rate)
        d[-4:] = struct.pack("<I", zlib.crc32(bytes(d[:-4])))
        asm.feed(bytes(d), 0.0)
    assert asm.stats.corrupt == 4 and asm.stats.malformed == 2 and asm.stats.delivered == 0


def test_loopback_with_injected_impairments():
    """Real sockets: an impairing relay between the stream and the receiver."""
    pieces, dgs = packets_for(n_blocks=80, seed=3)
    stream, truth = impair(dgs, np.random.default_rng(7))
    foreign = [b"\x00" * 64, b"GET / HTTP/1.1\r\n\r\n"]
    with UdpReceiver(0, layouts=[layout32()], window_packets=16, window_s=30.0) as rx:
        tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        blocks, late = [], []
        for k, d in enumerate(stream + foreign):
            tx.sendto(d, rx.address)
            if k % 64 == 63:  # do not outrun the receive buffer
                res = rx.poll(0.0)
                blocks += res.blocks
                late += res.late
        tx.close()
        deadline = time.monotonic() + 5
        while rx.stats.received < len(stream) + 2 and time.monotonic() < deadline:
            res = rx.poll(0.05)
            blocks += res.blocks
            late += res.late
        res = rx.finish()
        blocks += res.blocks
        late += res.late
        assert rx.stats.received == len(stream) + 2
        check_result(pieces, blocks, late, rx.stats, truth, foreign=2)
        assert rx.stats.malformed == 0 and rx.stats.oversize == 0


def test_sender_to_receiver_paced():
    reg = registry32()
    rng = np.random.default_rng(11)
    blocks = [Block("accel", k, k * 100_000_000, 2000.0, CH32,
                    rng.standard_normal((200, 32)).astype(np.float32)) for k in range(10)]
    with UdpReceiver(0) as rx:
        got = []

        def run_sender():
            with UdpSender(*rx.address, registry=reg, speed=10.0) as tx:
                tx.send(blocks)

        th = threading.Thread(target=run_sender)
        t0 = time.monotonic()
        th.start()
        while th.is_alive() or rx.stats.received == 0:
            got += rx.poll(0.02).blocks
        th.join()
        wall = time.monotonic() - t0
        got += rx.finish().blocks
    assert 0.08 <= wall < 5  # 1 s of data at 10x is paced to about 0.1 s
    assert rx.stats.lost == 0 and rx.stats.rejected == 0
    data = np.concatenate([b.data for b in got])
    assert data.tobytes() == np.concatenate([b.data for b in blocks]).tobytes()
    assert np.array_equal(np.concatenate([b.times_ns() for b in got]),
                          np.concatenate([b.times_ns() for b in blocks]))


def test_port_in_use_is_a_clear_error():
    with UdpReceiver(0) as rx:
        with pytest.raises(TransportError, match=r"cannot listen on udp://127.0.0.1:\d+: "
                           "another process is using it"):
            UdpReceiver(rx.address[1])


def test_parse_udp_url():
    assert parse_udp_url("udp://127.0.0.1:9000") == ("127.0.0.1", 9000)
    assert parse_udp_url(":9000") == ("127.0.0.1", 9000)
    with pytest.raises(ValidationError, match="no valid port"):
        parse_udp_url("udp://localhost")
    with pytest.raises(ValidationError, match="scheme must be udp"):
        parse_udp_url("tcp://x:1")


def test_receive_to_recording_survives_late_packets_and_a_restart(tmp_path):
    """The recorder keeps going through late packets (reverse order) and a sender restart
    whose time goes back; every accepted sample is in the file."""
    from telemetry_tools.mcap_io import open_recording
    from telemetry_tools.transfer import receive_to_recording

    pieces, dgs = packets_for(n_blocks=10, seed=5)  # 100 packets
    # packets 40 and 41 arrive late, in reverse order, after the window declared them lost
    stream = dgs[:40] + dgs[42:80] + [dgs[41], dgs[40]] + dgs[80:]
    # then the sender restarts from seq 0 and from time 0 with another flight; the very
    # same datagrams again would be duplicates (nothing new to record)
    stream += [encode_data(1, i, p.t0_ns, p.rate_hz, p.data + 1.0)
               for i, p in enumerate(pieces[:30])]
    out = tmp_path / "rx.mcap"
    ready = threading.Event()
    addr = []
    result = {}

    def rx():
        result["report"] = receive_to_recording(
            "127.0.0.1", 0, str(out), idle_timeout_s=0.5, layouts=[layout32()],
            window_packets=8, window_s=30.0,
            announce=lambda a: (addr.append(a), ready.set()))

    th = threading.Thread(target=rx)
    th.start()
    assert ready.wait(5)
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for k, d in enumerate(stream):
        tx.sendto(d, addr[0])
        if k % 32 == 31:
            time.sleep(0.002)
    tx.close()
    th.join(20)
    assert not th.is_alive()
    rep = result["report"]
    assert rep.stats.late == 2 and rep.stats.restarts == 1 and rep.stats.lost == 0
    with open_recording(out) as rec:
        groups = rec.groups
        assert set(groups) == {"accel", "accel__late", "accel__restart1"}
        assert groups["accel"].n_samples == sum(p.n_samples for p in pieces) - \
            pieces[40].n_samples - pieces[41].n_samples
        assert groups["accel__late"].n_samples == pieces[40].n_samples + pieces[41].n_samples
        assert groups["accel__restart1"].n_samples == sum(p.n_samples for p in pieces[:30])
        late = rec.to_dataframe("accel__late")
        assert late.index.tolist() == list(np.concatenate([pieces[40].times_ns(),
                                                           pieces[41].times_ns()]))
        kinds = [e.kind.value for e in rec.events]
        assert kinds.count("data_gap") == 1 and kinds.count("link") == 1


def test_paced_sender_waits_at_most_max_gap_wait_through_a_data_gap():
    """A fake clock: 2 s of data, a 20 s gap, 2 s of data at real time take 2 + 20 + 2 s;
    with max_gap_wait_s=1.5 they take 2 + 1.5 + 2 s, and the data times are unchanged."""
    import socket

    from telemetry_tools import ChannelRegistry, ChannelSpec

    reg = ChannelRegistry([ChannelSpec("a_g", "g", "acceleration", 100.0)])
    blocks = [Block("g", k, k * 100_000_000 + (20_000_000_000 if k >= 20 else 0), 100.0,
                    ("a_g",), np.zeros((10, 1), np.float32)) for k in range(40)]
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    try:
        for cap, want in ((None, 24.0), (1.5, 5.5)):
            now = [1000.0]
            tx = UdpSender(*sink.getsockname(), registry=reg, speed=1.0, max_gap_wait_s=cap,
                           clock=lambda: now[0], sleep=lambda d: now.__setitem__(0, now[0] + d))
            for b in blocks:
                tx.send_block(b)
            tx.close()
            # the last block goes when its last sample is due: 24 s (5.5 s) after the first
            # sample's time, at which the sender's clock starts
            assert now[0] - 1000.0 == pytest.approx(want, abs=1e-9)
        got = []
        sink.settimeout(0.5)
        while True:
            try:
                pkt = decode_packet(sink.recv(2048))
            except socket.timeout:
                break
            if getattr(pkt, "t0_ns", None) is not None:
                got.append(pkt.t0_ns)
        assert sorted(set(got)) == sorted(b.t0_ns for b in blocks)  # times as they were
    finally:
        sink.close()
    with pytest.raises(ValueError, match="max_gap_wait_s"):
        UdpSender("127.0.0.1", 9, max_gap_wait_s=-1)
