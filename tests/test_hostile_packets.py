"""A packet is evidence, not authority: well-formed datagrams (valid CRC) with implausible
sequence numbers, times or layouts, and floods to unknown groups, never move the stream the
detectors see, never stop the monitor, and never grow its memory without bound (issue 10,
rows 12, 13 and 15)."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from telemetry_tools import ChannelSpec
from telemetry_tools.blocks import Block
from telemetry_tools.packets import GroupLayout, encode_data, encode_layout, split_block
from telemetry_tools.udp import PacketAssembler, UdpSender

FLIGHT_B = Path(__file__).resolve().parents[1] / "sample_flights" / "sim_b_lco.mcap"


def _layout(gid=1, names=("a", "b", "c"), group="accel", rate=1000.0):
    return GroupLayout(gid, group, rate, tuple(ChannelSpec(n, "g", "acceleration", rate)
                                               for n in names))


def _stream(n_packets=400, gid=1, rate=1000.0, n_ch=3, per=20, seed=0, t0_ns=0):
    """Contiguous packets of one group: (pieces, datagrams)."""
    rng = np.random.default_rng(seed)
    data = rng.standard_normal((n_packets * per, n_ch)).astype(np.float32)
    blk = Block("accel", 0, t0_ns, rate, tuple("abcd"[:n_ch]), data)
    pieces = split_block(blk, per)
    return pieces, [encode_data(gid, i, p.t0_ns, p.rate_hz, p.data) for i, p in
                    enumerate(pieces)]


def _feed_all(asm, datagrams, dt=1e-3):
    for k, d in enumerate(datagrams):
        asm.feed(d, k * dt)
    asm.flush()
    return asm.drain()


def _same_blocks(blocks, pieces):
    assert [b.t0_ns for b in blocks] == [p.t0_ns for p in pieces]
    assert all(a.data.tobytes() == b.data.tobytes() for a, b in zip(blocks, pieces))


@pytest.mark.parametrize("later", [False, True])
def test_one_far_ahead_packet_does_not_move_the_stream(later):
    """Issue 10 row 12: a far-ahead sequence number with an earlier time ended the monitor;
    with a later time every later real packet went to ``__late``."""
    pieces, dgs = _stream()
    t = 10**15 if later else 1000
    bad = encode_data(1, 2**62, t, 1000.0, np.zeros((20, 3), np.float32))
    res = _feed_all(PacketAssembler([_layout()]), dgs[:100] + [bad] + dgs[100:])
    _same_blocks(res.blocks, pieces)
    assert res.late == () and res.gaps == ()


def test_random_valid_packets_mixed_in_leave_every_real_packet_in_order():
    """1 000 valid-CRC packets of random numbers and times (some near the stream's own)
    among 2 000 real ones: the real stream is delivered whole, the others held apart."""
    pieces, dgs = _stream(n_packets=2000)
    rng = np.random.default_rng(12)
    bad = []
    for k in range(1000):
        if k % 2:  # anywhere
            seq, t = int(rng.integers(0, 2**63)), int(rng.integers(0, 2**62))
        else:      # near the stream: numbers within a few hundred, times within the flight
            seq, t = int(rng.integers(0, 2300)), int(rng.integers(0, 45 * 10**9))
        bad.append(encode_data(1, seq, t, 1000.0, rng.standard_normal((20, 3)).astype(
            np.float32)))
    mixed = list(dgs)
    for k, d in zip(sorted(rng.choice(len(dgs), 1000, replace=False).tolist(), reverse=True),
                    bad):
        mixed.insert(k, d)
    asm = PacketAssembler([_layout()])
    res = _feed_all(asm, mixed)
    _same_blocks(res.blocks, pieces)
    st = asm.stats
    assert st.delivered == 2000 and st.lost == 0 and st.restarts == 0
    assert st.implausible + st.duplicated == 1000
    assert asm.held == 0


def test_a_restarted_sender_is_recognised_among_hostile_packets():
    pieces, dgs = _stream(n_packets=300)
    again = [encode_data(1, i, p.t0_ns, p.rate_hz, p.data + 1) for i, p in
             enumerate(pieces[:100])]  # the sender restarts at 0, time going back
    rng = np.random.default_rng(3)
    noise = [encode_data(1, int(rng.integers(0, 400)), int(rng.integers(0, 10**10)), 1000.0,
                         np.ones((20, 3), np.float32)) for _ in range(100)]
    mixed = dgs + again
    for k, d in zip(sorted(rng.choice(len(mixed), 100, replace=False).tolist(), reverse=True),
                    noise):
        mixed.insert(k, d)
    asm = PacketAssembler([_layout()])
    res = _feed_all(asm, mixed)
    assert asm.stats.restarts == 1 and asm.stats.delivered == 400 and asm.stats.lost == 0
    assert [b.t0_ns for b in res.blocks] == [p.t0_ns for p in pieces] + \
        [p.t0_ns for p in pieces[:100]]
    seqs = [b.seq for b in res.blocks]
    assert seqs == sorted(seqs)  # the recording stays in order across the restart


def test_a_sender_pause_and_a_burst_of_loss_are_still_taken():
    """What the confirmation must still let through: a pause of the sender (consecutive
    numbers, a jump in time) and a long dropout (a jump in numbers and time together)."""
    pieces, dgs = _stream(n_packets=3000)
    paused = [encode_data(1, 1000 + i, p.t0_ns + 20 * 10**9, p.rate_hz, p.data)
              for i, p in enumerate(pieces[1000:])]
    stream = dgs[:500] + dgs[900:1000] + paused  # 400 packets lost at 500, then a pause
    asm = PacketAssembler([_layout()])
    res = _feed_all(asm, stream)
    assert asm.stats.lost == 400 and asm.stats.implausible == 0
    assert len(res.blocks) == 500 + 100 + 2000
    assert [g.n_packets for g in res.gaps] == [400]
    assert res.blocks[600].t0_ns == pieces[1000].t0_ns + 20 * 10**9


def test_a_hostile_layout_is_a_conflict_and_a_real_layout_change_a_new_group():
    """A layout datagram renaming a group's channels ended the monitor (row 12). Once it is
    only a claim; a sender that really changed its channels (announced twice, the old
    layout silent) goes on as a new group."""
    pieces, dgs = _stream(n_packets=200)
    asm = PacketAssembler()
    real, fake = _layout(), _layout(names=("x", "y", "z"))
    stream = [encode_layout(real)] + dgs[:100] + [encode_layout(fake)] + dgs[100:150] + \
        [encode_layout(real)] + dgs[150:]
    res = _feed_all(asm, stream)
    _same_blocks(res.blocks, pieces)
    assert {b.group for b in res.blocks} == {"accel"}
    assert asm.stats.layout_conflicts == 1 and asm.stats.layout_changes == 0
    # the sender restarts with four channels: announced, data, announced again a second
    # later (as a sender does), the old layout silent since
    asm = PacketAssembler()
    four = _layout(names=("a", "b", "c", "d"))
    _, dgs4 = _stream(n_packets=50, n_ch=4, seed=2, t0_ns=10**10)
    timed = [(encode_layout(real), 0.0)] + [(d, 0.001 * (k + 1)) for k, d in
                                            enumerate(dgs[:100])]
    timed += [(encode_layout(four), 0.5)] + [(d, 0.5 + 0.02 * (k + 1)) for k, d in
                                             enumerate(dgs4[:10])]
    timed += [(encode_layout(four), 1.5)] + [(d, 1.5 + 0.02 * (k + 1)) for k, d in
                                             enumerate(dgs4[10:])]
    for d, t in timed:
        asm.feed(d, t)
    asm.flush()
    res = asm.drain()
    groups = [b.group for b in res.blocks]
    assert groups == ["accel"] * 100 + ["accel__layout2"] * 50
    assert asm.stats.layout_changes == 1 and asm.stats.malformed == 0
    assert asm.layouts[1].channel_names == ("a", "b", "c", "d")


def test_forged_runs_do_not_move_a_live_stream():
    """Review of row 12: two contiguous forged packets far ahead, or three going back,
    confirmed a switch by their arrival order alone. A run moves the stream only once the
    old trajectory has been silent for window_s of wall time."""
    pieces, dgs = _stream(n_packets=300)
    ahead = [encode_data(1, 10**6 + k, 10**12 + k * 20_000_000, 1000.0,
                         np.zeros((20, 3), np.float32)) for k in range(2)]
    back = [encode_data(1, k, k * 20_000_000, 1000.0, np.ones((20, 3), np.float32))
            for k in range(3)]
    stream = dgs[:100] + ahead + dgs[100:200] + back + dgs[200:]
    asm = PacketAssembler([_layout()])
    res = _feed_all(asm, stream, dt=2e-3)  # a live stream: a packet every 2 ms
    _same_blocks(res.blocks, pieces)
    st = asm.stats
    assert (st.lost, st.late, st.restarts, st.implausible + st.duplicated) == (0, 0, 0, 5)


def test_one_forged_packet_at_a_sender_pause_stays_apart():
    """Review of row 12: a forged packet placed where the old trajectory puts it, during a
    pause of the sender, was delivered and made a bogus restart."""
    pieces, dgs = _stream(n_packets=200)
    after = [encode_data(1, 100 + i, p.t0_ns + 20 * 10**9, p.rate_hz, p.data)
             for i, p in enumerate(pieces[100:])]
    forged = encode_data(1, 103, pieces[103].t0_ns, 1000.0, np.full((20, 3), 7, np.float32))
    asm = PacketAssembler([_layout()])
    timed = [(d, k * 0.002) for k, d in enumerate(dgs[:100])] + [(forged, 0.3)] + \
        [(d, 2.0 + k * 0.002) for k, d in enumerate(after)]
    for d, t in timed:
        asm.feed(d, t)
    asm.flush()
    res = asm.drain()
    assert [b.t0_ns for b in res.blocks] == [p.t0_ns for p in pieces[:100]] + \
        [p.t0_ns + 20 * 10**9 for p in pieces[100:]]
    assert asm.stats.restarts == 0 and asm.stats.lost == 0
    assert not any(np.all(b.data == 7) for b in res.blocks)


def test_forged_layouts_back_to_back_and_a_borrowed_group_name():
    """Review of row 12: two identical forged layouts in a row were adopted (the group lost
    its channels), and a new group id naming an existing group was delivered as it."""
    pieces, dgs = _stream(n_packets=200)
    real, fake = _layout(), _layout(names=("x", "y", "z"))
    other = _layout(gid=9, group="accel")  # another id claims the group's name
    asm = PacketAssembler()
    stream = [encode_layout(real)] + dgs[:100] + [encode_layout(fake)] * 2 + \
        [encode_layout(other), encode_data(9, 0, 0, 1000.0, np.zeros((20, 3), np.float32)),
         encode_data(9, 1, 20_000_000, 1000.0, np.zeros((20, 3), np.float32))] + dgs[100:]
    res = _feed_all(asm, stream)
    real_blocks = [b for b in res.blocks if b.group == "accel"]
    _same_blocks(real_blocks, pieces)
    assert asm.stats.layout_changes == 0 and asm.stats.layout_conflicts == 2
    assert {b.group for b in res.blocks} <= {"accel", "accel__id9"}
    assert asm.layouts[1].channel_names == ("a", "b", "c")


def test_one_bound_on_packets_of_unknown_groups():
    """Row 13: 300 000 datagrams to unknown group ids grew the monitor by 600 MB (4 096
    held per id, no bound across ids). Now one bound for all, which drops the packets of
    unknown groups first; the excess is counted."""
    import tracemalloc

    pieces, dgs = _stream(n_packets=100)
    asm = PacketAssembler([_layout()], max_held_packets=2000)
    junk = np.zeros((20, 3), np.float32)
    tracemalloc.start()
    for k in range(100_000):
        asm.feed(encode_data(2 + k % 60000, k, k * 10**6, 1000.0, junk), k * 1e-6)
        if k % 1000 == 0:
            asm.feed(dgs[k // 1000], k * 1e-6)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert asm.held <= 2000
    assert peak < 25e6, peak   # 2 000 held datagrams, not 100 000 (130 MB)
    asm.flush()
    res = asm.drain()
    _same_blocks(res.blocks, pieces)
    assert asm.stats.unknown_group == 100_000


@pytest.mark.parametrize("dt_s", [0.01, 0.02])
def test_reordering_at_the_start_of_a_stream_is_delivered_like_any_other(dt_s):
    """Row 15: packets reordered at the start (the layout among them) were dropped as
    "duplicated". Now they are what they would be in mid-stream: delivered in order when
    the reordering fits the window (8 datagrams 10 ms apart), else late (kept apart)."""
    pieces, dgs = _stream(n_packets=400)
    rng = np.random.default_rng(8)
    shuffled = []
    dgs = [encode_layout(_layout())] + dgs
    for i in range(0, len(dgs), 8):
        w = dgs[i:i + 8]
        shuffled += [w[j] for j in rng.permutation(len(w))]
    asm = PacketAssembler()
    blocks, late = [], []
    for k, d in enumerate(shuffled):
        asm.feed(d, k * dt_s)
        res = asm.drain()
        blocks += res.blocks
        late += res.late
    asm.flush()
    res = asm.drain()
    blocks += res.blocks
    late += res.late
    st = asm.stats
    assert st.duplicated == 0 and st.lost == 0 and st.implausible == 0
    assert st.delivered + st.late == 400
    assert sorted(b.t0_ns for b in blocks + late) == [p.t0_ns for p in pieces]
    if dt_s == 0.01:
        _same_blocks(blocks, pieces)
    else:
        assert [b.t0_ns for b in blocks] == sorted(b.t0_ns for b in blocks) and late


# -- the monitor on a real flight with hostile datagrams mixed in (acceptance) ------------


def _flight_datagrams():
    """The datagrams ``lco send`` makes of sample flight (b), in sending order."""
    from telemetry_tools.sources import RecordingSource

    src = RecordingSource(FLIGHT_B)
    out = []
    tx = UdpSender("127.0.0.1", 9, registry=src.registry, speed=None, layout_interval_s=1e9)
    tx._transmit = out.append  # capture instead of sending
    tx.announce({g: (i.rate_hz, i.channel_names) for g, i in src.groups.items()})
    tx.send(src)
    tx.close()
    return src, out


def _hostile(rng, n):
    """Valid-CRC datagrams: random numbers and times for the real groups (ids 1, 2),
    layouts renaming them or with another shape, unknown groups."""
    out = []
    for k in range(n):
        r = k % 6
        if r in (0, 1):
            gid = 1 + k % 2
            n_ch = 7
            seq = int(rng.integers(0, 2**63)) if r == 0 else int(rng.integers(0, 6000))
            t = int(rng.integers(0, 2**62)) if r == 0 else int(rng.integers(0, 144 * 10**9))
            out.append(encode_data(gid, seq, t, 2000.0 if gid == 1 else 50.0,
                                   (rng.standard_normal((5, n_ch)) * 50).astype(np.float32)))
        elif r == 2:  # far ahead, earlier and later (the two cases of row 12)
            out.append(encode_data(1, 2**40 + k, 1000 if k % 4 else 10**15, 2000.0,
                                   np.zeros((5, 7), np.float32)))
        elif r == 3:  # a layout renaming a real group, or another shape
            gid = 1 + k % 2
            m = 7 if k % 4 < 2 else 3
            out.append(encode_layout(GroupLayout(gid, "fast" if gid == 1 else "flight",
                                                 2000.0, tuple(ChannelSpec(
                                                     f"evil{k}_{j}", "psi", "pressure", 2000.0)
                                                     for j in range(m)))))
        elif r == 4:  # unknown groups
            out.append(encode_data(int(rng.integers(3, 65536)), k, k, 100.0,
                                   np.ones((4, 2), np.float32)))
        else:  # a layout for a new group id naming a real channel with another unit
            out.append(encode_layout(GroupLayout(int(rng.integers(3, 65536)), f"g{k}", 10.0,
                                                 (ChannelSpec("hinge_moment_nm", "psi",
                                                              "pressure", 10.0),))))
    return out


def _signature(events):
    return sorted((e.kind.value, e.t_ns, e.t_end_ns, e.channels,
                   tuple((v.name, round(v.value, 6)) for v in e.values)) for e in events)


DETECTOR_KINDS = {"zero_band_enter", "zero_crossing", "zero_band_exit", "zero_offset",
                  "lco_onset", "lco_growth", "lco_end", "saturation", "stuck_sensor", "spike"}


def test_monitor_stays_up_records_every_real_sample_and_detects_as_clean(tmp_path):
    """Acceptance (issue 10): a real flight over UDP with hostile datagrams mixed in. The
    monitor stays up, every real sample is recorded, and the detectors give the clean
    run's events."""
    from telemetry_tools.mcap_io import open_recording
    from telemetry_tools.monitor import Monitor, open_source
    from telemetry_tools.pipeline import Pipeline
    from telemetry_tools.transfer import LinkRecorder

    src_file, dgs = _flight_datagrams()
    rng = np.random.default_rng(2026)
    bad = _hostile(rng, 1500)
    mixed = dgs[:len(src_file.groups)]  # the announcements come first, as a sender's do
    body = dgs[len(src_file.groups):]
    at = set(rng.choice(len(body), len(bad), replace=False).tolist())
    it = iter(bad)
    for k, d in enumerate(body):
        if k in at:
            mixed.append(next(it))
        mixed.append(d)

    src = open_source("udp://127.0.0.1:0", idle_timeout_s=2.0)
    addr = src.receiver.address
    out = tmp_path / "hostile.mcap"
    rec = LinkRecorder(out, receiver=src.receiver)

    def send():
        # flow control: never more than 300 datagrams ahead of what the receiver took, so
        # a busy machine loses nothing in the kernel's buffer (the test is about hostile
        # datagrams, not about an overrun)
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for k, d in enumerate(mixed):
            s.sendto(d, addr)
            deadline = time.monotonic() + 10
            while k - src.receiver.stats.received > 300 and time.monotonic() < deadline:
                time.sleep(0.001)
        s.close()

    th = threading.Thread(target=send, daemon=True)
    th.start()
    mon = Monitor(src, recorder=rec, max_hold_s=None)
    report = mon.run()
    th.join(30)
    src.receiver.close()
    st = report.link
    assert st.received == len(mixed)
    assert st.lost == 0 and st.late == 0 and st.restarts == 0 and st.layout_changes == 0
    assert st.held_apart + st.duplicated + st.layout_conflicts + st.malformed >= 1000

    # every real sample recorded, bit for bit (as float32, the wire format)
    with open_recording(out) as got:
        assert got.integrity.complete
        assert {"fast", "flight"} <= set(got.groups)
        for g in src_file.groups:
            a = src_file._rec.to_dataframe(g)
            b = got.to_dataframe(g)
            assert np.array_equal(a.index, b.index)
            assert a.to_numpy(np.float32).tobytes() == b.to_numpy(np.float32).tobytes()

    # the detectors give the clean run's events
    clean_blocks = [Block(b.group, b.seq, b.t0_ns, b.rate_hz, b.channels,
                          b.data.astype(np.float32)) for b in src_file]
    clean = Pipeline(src_file.registry).run(clean_blocks)
    live = [e for e in mon.events if e.kind.value in DETECTOR_KINDS]
    assert _signature(live) == _signature([e for e in clean if e.kind.value in DETECTOR_KINDS])
    assert sum(e.kind.value == "lco_onset" for e in live) >= 1
