"""UDP telemetry transport (stdlib sockets): a paced sender and a reordering receiver.

The receiver never fails on what arrives: each datagram is delivered once, in sequence
order per group, or counted as foreign, malformed, oversize, corrupt, duplicated or late;
sequence numbers that never arrive are counted as lost and reported as data gaps. The
packet logic lives in :class:`PacketAssembler` (pure, clock injected) so it is tested
without sockets; :class:`UdpReceiver` only adds the socket.
"""

from __future__ import annotations

import errno
import socket
import time
from collections import deque
from dataclasses import dataclass, field, replace
from typing import Callable, Iterable, Sequence
from urllib.parse import urlparse

import numpy as np

from .blocks import Block
from .channels import ChannelRegistry, default_registry
from .errors import PacketError, TransportError, ValidationError
from .events import Event, EventKind, Quantity, Severity
from .packets import (
    MAX_VALUES,
    DataPacket,
    GroupLayout,
    LayoutPacket,
    decode_packet,
    encode_data,
    encode_layout,
    split_block,
)

__all__ = [
    "LinkStats",
    "DataGap",
    "ReceiveResult",
    "PacketAssembler",
    "UdpReceiver",
    "UdpSender",
    "SendStats",
    "parse_udp_url",
]

_REJECT_CATEGORIES = ("foreign", "malformed", "corrupt", "oversize")


def parse_udp_url(url: str, default_host: str = "127.0.0.1") -> tuple[str, int]:
    """``"udp://HOST:PORT"`` (or ``"HOST:PORT"``, ``":PORT"``) to ``(host, port)``."""
    text = url if "://" in url else "udp://" + url
    parsed = urlparse(text)
    if parsed.scheme != "udp":
        raise ValidationError(f"address {url!r}: scheme must be udp://")
    try:
        port = parsed.port
    except ValueError:
        port = None
    if port is None:
        raise ValidationError(f"address {url!r} has no valid port; write udp://127.0.0.1:PORT")
    return parsed.hostname or default_host, port


@dataclass(frozen=True)
class LinkStats:
    """Counts of what the link delivered and rejected (all in datagrams).

    ``lost`` counts sequence numbers declared missing that have not arrived since; a
    missing packet that arrives after being declared lost moves from ``lost`` to ``late``.
    ``implausible`` counts data packets whose sequence number or time fits no stream (a
    jump that no following packet confirmed): they are held apart and never delivered.
    ``layout_conflicts`` counts layout packets that contradict a group's layout and were
    not adopted; ``layout_changes`` those adopted (the group goes on under a new name).
    """

    received: int = 0
    bytes_received: int = 0
    delivered: int = 0
    layouts: int = 0
    lost: int = 0
    late: int = 0
    duplicated: int = 0
    corrupt: int = 0
    malformed: int = 0
    foreign: int = 0
    oversize: int = 0
    unknown_group: int = 0
    restarts: int = 0
    implausible: int = 0
    layout_conflicts: int = 0
    layout_changes: int = 0

    @property
    def rejected(self) -> int:
        """Datagrams that could not be decoded."""
        return self.corrupt + self.malformed + self.foreign + self.oversize

    @property
    def held_apart(self) -> int:
        """Data packets decoded but never delivered: implausible, or of an unknown group."""
        return self.implausible + self.unknown_group

    def __str__(self) -> str:
        return (f"received {self.received} datagrams, delivered {self.delivered}, "
                f"lost {self.lost}, late {self.late}, duplicated {self.duplicated}, "
                f"corrupt {self.corrupt}, malformed {self.malformed}, foreign {self.foreign}, "
                f"oversize {self.oversize}, unknown group {self.unknown_group}, "
                f"implausible {self.implausible}, restarts {self.restarts}, layout conflicts "
                f"{self.layout_conflicts}, layout changes {self.layout_changes}")


@dataclass(frozen=True)
class DataGap:
    """Packets of one group that never arrived (within the reorder window).

    ``t_start_ns`` is the end of the last delivered packet (``None`` if none yet) and
    ``t_end_ns`` the start of the next delivered one.
    """

    group: str
    first_seq: int
    n_packets: int
    t_start_ns: int | None
    t_end_ns: int

    def to_event(self) -> Event:
        """The gap as a ``data_gap`` event."""
        t0 = self.t_end_ns if self.t_start_ns is None else min(self.t_start_ns, self.t_end_ns)
        dur = (self.t_end_ns - t0) / 1e9
        return Event(EventKind.DATA_GAP, t0, "udp", Severity.CAUTION, (),
                     f"group {self.group}: {self.n_packets} packet(s) lost from seq "
                     f"{self.first_seq}", t_end_ns=self.t_end_ns,
                     values=(Quantity("packets_lost", self.n_packets, "1"),
                             Quantity("duration", dur, "s")))


@dataclass(frozen=True)
class ReceiveResult:
    """What one :meth:`PacketAssembler.drain` or :meth:`UdpReceiver.poll` produced.

    ``blocks`` are in sequence order per group; ``late`` holds packets that arrived after
    they had been declared lost (never passed to the in-order stream, but not dropped).
    """

    blocks: tuple[Block, ...] = ()
    late: tuple[Block, ...] = ()
    gaps: tuple[DataGap, ...] = ()


class _LostRanges:
    """Sequence numbers declared lost, with the data times they must lie in, kept as at
    most ``max_ranges`` half-open ranges so a huge jump costs no memory."""

    def __init__(self, max_ranges: int = 1024):
        self._ranges: list[list[int]] = []  # [first, end, t_lo_ns, t_hi_ns]
        self._max = max_ranges

    def add(self, start: int, end: int, t_lo_ns: int, t_hi_ns: int) -> None:
        if end > start:
            self._ranges.append([start, end, t_lo_ns, t_hi_ns])
            if len(self._ranges) > self._max:
                self._ranges.pop(0)

    def take(self, seq: int, t0_ns: int, end_ns: int, tol_ns: int) -> bool:
        """Remove ``seq`` if it was declared lost and its samples lie in the hole's time
        span; True if it was."""
        for i, (a, b, lo, hi) in enumerate(self._ranges):
            if a <= seq < b:
                if t0_ns < lo - tol_ns or end_ns > hi + tol_ns:
                    return False  # the right number at the wrong time: not that packet
                if b - a == 1:
                    self._ranges.pop(i)
                elif seq == a:
                    self._ranges[i][0] = a + 1
                elif seq == b - 1:
                    self._ranges[i][1] = b - 1
                else:
                    self._ranges[i] = [a, seq, lo, hi]
                    self._ranges.insert(i + 1, [seq + 1, b, lo, hi])
                return True
        return False

    def clear(self) -> None:
        self._ranges.clear()


def _end_ns(pkt: DataPacket) -> int:
    return pkt.t0_ns + int(round(pkt.samples.shape[0] * 1e9 / pkt.rate_hz))


@dataclass
class _GroupState:
    layout: GroupLayout          # as delivered (the name may carry a __layoutN suffix)
    wire: GroupLayout            # as announced on the wire
    trusted: bool                # given in advance or announced before any delivery
    next_seq: int | None = None  # None: the stream has not started
    last_end_ns: int = 0         # end of the last delivered packet (the trajectory)
    pending: dict = field(default_factory=dict)  # seq -> (DataPacket, wall, arrival no)
    lost: _LostRanges = field(default_factory=_LostRanges)
    recent: dict = field(default_factory=dict)   # seq -> CRC of recently delivered datagrams
    cands: dict = field(default_factory=dict)    # seq -> [(DataPacket, wall, no)]: fit no stream
    n_cands: int = 0
    mismatched: deque = field(default_factory=deque)  # (pkt, wall, no) of another layout's shape
    layout_cands: dict = field(default_factory=dict)  # GroupLayout -> [announcements, first no]
    seq_offset: int = 0          # keeps block seq increasing across restarts
    last_fit_no: int = -1        # arrival number of the last packet that fit the stream
    last_fit_wall: float = -float("inf")  # ... and its arrival wall time
    runs: dict = field(default_factory=dict)   # id(held pkt) -> its run (see _add_candidate)
    confirmed: list = field(default_factory=list)  # runs of two or more held packets
    cand_fifo: deque = field(default_factory=deque)  # held entries in arrival order
    first_wall: float | None = None  # arrival of the first candidate of a stream not started
    prestart: tuple | None = None  # (first seq, start seq, start t0): numbers before a start
    announced_no: int = -1       # arrival number of the last announcement of ``wire``
    data_no: int = -1            # ... of the last data packet of ``wire``'s shape
    data_wall: float = -float("inf")  # ... and its arrival wall time
    renames: int = 1
    started: bool = False        # has delivered a packet
    dmax_ns: int | None = None   # longest packet delivered (its duration)
    names: tuple = ()            # the layout's channel names

    def __post_init__(self) -> None:
        self.names = self.layout.channel_names

    @property
    def period_ns(self) -> float:
        return 1e9 / self.layout.rate_hz

    @property
    def tol_ns(self) -> int:
        return int(0.5e9 / self.layout.rate_hz) + 1

    @property
    def max_dur_ns(self) -> float:
        return (MAX_VALUES // len(self.layout.channels)) * 1e9 / self.layout.rate_hz


class PacketAssembler:
    """Datagrams in, ordered blocks and counted anomalies out.

    A packet is evidence, not authority: a valid CRC says the datagram is intact, not that
    its sequence number and time belong to the stream. Each group follows one trajectory
    (the next sequence number and the end time of the last delivered packet); a packet
    that fits it (its number within ``ahead_packets``, its time where that number puts it)
    is delivered in sequence order. A packet that does not fit is held apart, and becomes
    the stream only when it is confirmed: by ``confirm_run`` packets consecutive in number
    and contiguous in time going forward (a burst of loss, or a pause of the sender), or
    ``restart_run`` going back (a restarted sender), and only if the old trajectory has
    fallen silent since. A stream starts the same way. What is never confirmed is counted
    as ``implausible`` (or as a duplicate when it repeats old data) and never delivered, so
    a stray or hostile datagram cannot move the stream the detectors see.

    Parameters
    ----------
    layouts : sequence of GroupLayout
        Layouts known in advance (others are learnt from layout packets).
    window_packets : int
        A missing sequence number is declared lost when more than this many later packets
        of its group are waiting.
    window_s : float
        ... or when the oldest waiting packet has waited this long; a new stream waits
        this long for reordered first packets.
    history_packets : int
        Delivered packets remembered (sequence number and CRC) to tell a duplicate (the
        same datagram again) from new data under an old number.
    restart_run : int
        Packets consecutive in number and time that confirm a stream going back (a sender
        restart).
    confirm_run : int
        ... that confirm a stream start or a jump forward.
    ahead_packets : int, optional
        Largest jump forward in sequence number taken without confirmation (default
        ``max(4 * window_packets, 256)``).
    hold_s : float, optional
        How long a packet that fits no stream is held waiting for confirmation (wall
        seconds; default ``max(4 * window_s, 2)``: longer than a slow group's interval).
    max_held_packets : int
        One bound on every packet held apart (of unknown groups, unconfirmed, of another
        layout) across all groups; the oldest beyond it is dropped and counted.
    max_groups : int
        Group ids learnt from layout packets at most; further layouts are conflicts.

    Notes
    -----
    A layout packet that contradicts a known group's layout is adopted only when it has
    been announced twice and the old layout has not been announced since (a sender that
    restarted with other channels), or when data of its shape arrives while the old
    layout's data has stopped. The group then goes on as a new group
    (``<group>__layout2``...), so a recorder never sees one group change its channels.
    """

    def __init__(self, layouts: Sequence[GroupLayout] = (), *, window_packets: int = 64,
                 window_s: float = 0.1, history_packets: int = 4096, restart_run: int = 3,
                 confirm_run: int = 2, ahead_packets: int | None = None,
                 hold_s: float | None = None, max_held_packets: int = 4096,
                 max_groups: int = 256):
        if window_packets < 1 or not window_s > 0:
            raise ValidationError(f"window_packets={window_packets} must be >= 1 and "
                                  f"window_s={window_s} > 0")
        if restart_run < 2 or confirm_run < 2 or history_packets < window_packets:
            raise ValidationError(f"restart_run={restart_run} and confirm_run={confirm_run} "
                                  f"must be >= 2 and history_packets={history_packets} >= "
                                  f"window_packets")
        if max_held_packets < 1 or max_groups < 1:
            raise ValidationError(f"max_held_packets={max_held_packets} and max_groups="
                                  f"{max_groups} must be >= 1")
        self._window_packets = int(window_packets)
        self._window_s = float(window_s)
        self._history = int(history_packets)
        self._restart_run = int(restart_run)
        self._confirm_run = int(confirm_run)
        self._ahead = int(ahead_packets if ahead_packets is not None
                          else max(4 * window_packets, 256))
        self._hold_s = float(hold_s if hold_s is not None else max(4 * window_s, 2.0))
        self._max_held = int(max_held_packets)
        self._max_groups = int(max_groups)
        self._groups: dict[int, _GroupState] = {}
        self._orphans: dict[int, deque] = {}
        self._held = 0               # packets held apart (orphans, candidates, mismatched)
        # (arrival no, group id, kind, seq), oldest first: packets of unknown groups are
        # dropped first at the bound, then the other packets held apart
        self._orphan_fifo: deque = deque()
        self._held_fifo: deque = deque()
        self._n = 0                  # arrival number of the latest datagram
        self._delivered_any = False
        self._counts = {f: 0 for f in LinkStats.__dataclass_fields__}
        self._out_blocks: list[Block] = []
        self._out_late: list[Block] = []
        self._out_gaps: list[DataGap] = []
        for lay in layouts:
            self._groups[lay.group_id] = _GroupState(lay, lay, trusted=True)

    @property
    def stats(self) -> LinkStats:
        """Counts so far."""
        return LinkStats(**self._counts)

    @property
    def held(self) -> int:
        """Packets held apart now (bounded by ``max_held_packets``)."""
        return self._held

    @property
    def layouts(self) -> dict[int, GroupLayout]:
        """Known layouts by group id (as delivered)."""
        return {gid: st.layout for gid, st in self._groups.items()}

    @property
    def stream_layouts(self) -> dict[int, GroupLayout]:
        """Layouts of the groups that can be trusted: given in advance, announced before
        the first delivery, or whose stream has started (a layout that arrives alone in
        mid-stream is not a channel until its data is confirmed)."""
        return {gid: st.layout for gid, st in self._groups.items() if st.trusted or st.started}

    def feed(self, datagram: bytes, now: float) -> None:
        """Process one datagram that arrived at wall time ``now`` (seconds)."""
        c = self._counts
        c["received"] += 1
        c["bytes_received"] += len(datagram)
        self._n += 1
        try:
            pkt = decode_packet(datagram)
        except PacketError as exc:
            c[exc.category] += 1
            return
        if isinstance(pkt, LayoutPacket):
            c["layouts"] += 1
            self._on_layout(pkt.layout, now)
            return
        st = self._groups.get(pkt.group_id)
        if st is None:
            self._orphans.setdefault(pkt.group_id, deque()).append((pkt, now, self._n))
            self._hold(pkt.group_id, "o", 0)
            return
        self._push(st, pkt, now, self._n)
        self._release(st, now)

    def expire(self, now: float) -> None:
        """Declare overdue packets lost; call regularly even when nothing arrives."""
        for st in list(self._groups.values()):
            self._release(st, now)

    def flush(self) -> None:
        """End of stream: release everything waiting, declaring holes lost, and count
        what was held apart."""
        c = self._counts
        for st in list(self._groups.values()):
            if st.next_seq is None and st.cands:
                # the end came before a confirmation: start at the lowest confirmed run,
                # else (a stream of one packet) at the lowest packet held
                runs = [r for r in self._live_runs(st) if r[1] >= self._confirm_run]
                p = min(runs, key=lambda r: r[0][0].seq)[0][0] if runs else \
                    st.cands[min(st.cands)][0][0]
                self._anchor(st, p.seq, p.t0_ns)
            elif st.confirmed:
                self._maybe_switch(st, float("inf"))
            self._release(st, float("inf"), expire=False, final=True)
            for seq, lst in st.cands.items():
                for p, _, _ in lst:
                    self._count_unconfirmed(st, p)
            self._held -= st.n_cands
            st.cands.clear()
            st.runs.clear()
            st.confirmed.clear()
            st.cand_fifo.clear()
            st.n_cands = 0
            c["malformed"] += len(st.mismatched)
            self._held -= len(st.mismatched)
            st.mismatched.clear()
            c["layout_conflicts"] += sum(n for n, _ in st.layout_cands.values())
            st.layout_cands.clear()
        for held in self._orphans.values():
            c["unknown_group"] += len(held)
            self._held -= len(held)
        self._orphans.clear()
        self._held_fifo.clear()
        self._orphan_fifo.clear()

    def drain(self) -> ReceiveResult:
        """Everything produced since the last drain."""
        res = ReceiveResult(tuple(self._out_blocks), tuple(self._out_late), tuple(self._out_gaps))
        self._out_blocks, self._out_late, self._out_gaps = [], [], []
        return res

    # -- layouts ------------------------------------------------------------------------

    def _on_layout(self, layout: GroupLayout, now: float) -> None:
        c = self._counts
        try:  # a group name and channel names a block can carry (checked once, here)
            Block(layout.group, 0, 0, layout.rate_hz, layout.channel_names,
                  np.zeros((1, len(layout.channels)), np.float32))
        except ValidationError:
            c["malformed"] += 1
            c["layouts"] -= 1
            return
        st = self._groups.get(layout.group_id)
        if st is None:
            if len(self._groups) >= self._max_groups:
                c["layout_conflicts"] += 1
                return
            names = {g.layout.group for g in self._groups.values()}
            shown = layout
            if layout.group in names:  # another id claims a group's name: not that group
                shown = GroupLayout(layout.group_id, f"{layout.group}__id{layout.group_id}",
                                    layout.rate_hz, layout.channels)
            st = self._groups[layout.group_id] = _GroupState(
                shown, layout, trusted=not self._delivered_any, announced_no=self._n)
            held = self._orphans.pop(layout.group_id, ())
            self._held -= len(held)
            for p, wall, no in held:
                self._push(st, p, wall, no)
            if held:
                st.first_wall = now  # reordered first packets get their window from here
            self._release(st, now)
            return
        if layout == st.wire:
            st.announced_no = self._n
            for n, _ in st.layout_cands.values():
                c["layout_conflicts"] += n  # the old layout still speaks: not a change
            st.layout_cands.clear()
            return
        cand = st.layout_cands.setdefault(layout, [0, self._n])
        cand[0] += 1
        if cand[0] >= 2 and self._stale(st, cand[1], now):
            self._adopt(st, layout, now)

    def _stale(self, st: _GroupState, since_no: int, now: float) -> bool:
        """The group's current layout has not spoken since arrival ``since_no``, and its
        data has been silent for ``window_s`` of wall time (two forged layouts sent back
        to back among a live stream are not a change)."""
        if now - st.data_wall < self._window_s or st.data_no >= since_no:
            return False
        return st.announced_no < since_no

    def _adopt(self, st: _GroupState, layout: GroupLayout, now: float) -> None:
        c = self._counts
        c["layout_changes"] += 1
        n_used, _ = st.layout_cands.pop(layout)
        c["layout_conflicts"] += sum(n for n, _ in st.layout_cands.values())
        st.layout_cands.clear()
        self._release(st, float("inf"), expire=False)  # the old stream ends here
        for lst in st.cands.values():
            for p, _, _ in lst:
                self._count_unconfirmed(st, p)
        self._held -= st.n_cands + len(st.mismatched)
        held = list(st.mismatched)
        st.renames += 1
        names = {s.layout.group for s in self._groups.values()}
        name = layout.group if layout.group not in names else \
            f"{layout.group}__layout{st.renames}"
        new = _GroupState(GroupLayout(layout.group_id, name, layout.rate_hz, layout.channels),
                          layout, trusted=st.trusted or st.started, announced_no=self._n,
                          renames=st.renames)
        self._groups[layout.group_id] = new
        for p, wall, no in held:
            self._push(new, p, wall, no)
        self._release(new, now)

    # -- data ---------------------------------------------------------------------------

    def _push(self, st: _GroupState, pkt: DataPacket, now: float, no: int) -> None:
        c = self._counts
        lay = st.layout
        if pkt.samples.shape[1] != len(lay.channels) or \
                abs(pkt.rate_hz - lay.rate_hz) > 1e-9 * lay.rate_hz:
            # another layout's data: evidence for a layout change, else malformed
            for cand, (_, first) in st.layout_cands.items():
                if len(cand.channels) == pkt.samples.shape[1] and \
                        abs(cand.rate_hz - pkt.rate_hz) <= 1e-9 * cand.rate_hz:
                    st.mismatched.append((pkt, now, no))
                    self._hold(lay.group_id, "m", 0)
                    if self._stale(st, first, now):
                        self._adopt(st, cand, now)
                    return
            c["malformed"] += 1
            return
        st.data_no = no
        st.data_wall = now
        seq = pkt.seq
        if st.next_seq is None:
            self._add_candidate(st, pkt, now, no)
            return
        if seq < st.next_seq:
            pre = st.prestart
            if st.lost.take(seq, pkt.t0_ns, _end_ns(pkt), st.tol_ns):
                c["lost"] -= 1
                c["late"] += 1
                st.last_fit_no = max(st.last_fit_no, no)
                st.last_fit_wall = max(st.last_fit_wall, now)
                self._emit(st, pkt, late=True)
            elif pre is not None and pre[0] <= seq < pre[1] and seq not in st.recent and \
                    _end_ns(pkt) <= pre[2] - (pre[1] - seq - 1) * st.period_ns + st.tol_ns:
                # reordered beyond the window before the stream started: late, as it would
                # be in mid-stream (kept apart, not taken for a copy)
                st.recent[seq] = pkt.crc32
                c["late"] += 1
                self._emit(st, pkt, late=True)
            elif st.recent.get(seq) == pkt.crc32:
                c["duplicated"] += 1  # the same datagram again
            else:
                self._add_candidate(st, pkt, now, no)
            return
        k = seq - st.next_seq
        if k > self._ahead or not self._fits(st, pkt, k):
            self._add_candidate(st, pkt, now, no)
            return
        lst = st.pending.setdefault(seq, [])
        if any(p.crc32 == pkt.crc32 for p, _, _ in lst):
            c["duplicated"] += 1
            return
        if len(lst) >= 4:  # a crowd under one number: held apart, within the one bound
            self._add_candidate(st, pkt, now, no)
            return
        # another packet under a number already waiting is kept beside it: the one that
        # is contiguous in time with the stream is delivered, the other held apart
        lst.append((pkt, now, no))

    def _fits(self, st: _GroupState, pkt: DataPacket, k: int) -> bool:
        """Packet ``k`` numbers after the next expected one lies where the ``k`` packets
        between put it: each at least one sample long and at most as long as the longest
        delivered so far (before any, a full datagram)."""
        dmax = st.max_dur_ns if st.dmax_ns is None else st.dmax_ns
        return st.last_end_ns + k * st.period_ns - st.tol_ns <= pkt.t0_ns <= \
            st.last_end_ns + k * dmax + st.tol_ns

    def _add_candidate(self, st: _GroupState, pkt: DataPacket, now: float, no: int,
                       check: bool = True) -> None:
        """Hold ``pkt`` apart. Held packets consecutive in number and contiguous in time
        form *runs*, kept incrementally (a run is ``[first entry, length, lowest arrival
        number, highest arrival number, last entry]``), so that confirming one costs the
        same whatever a flood has put beside it."""
        lst = st.cands.setdefault(pkt.seq, [])
        if any(p.crc32 == pkt.crc32 for p, _, _ in lst):
            self._counts["duplicated"] += 1
            return
        entry = (pkt, now, no)
        lst.append(entry)
        st.n_cands += 1
        st.cand_fifo.append(entry)
        if st.first_wall is None:
            st.first_wall = now
        self._hold(st.layout.group_id, "c", pkt.seq, no)
        tol = st.tol_ns
        pred = next((e for e in st.cands.get(pkt.seq - 1, ())
                     if abs(_end_ns(e[0]) - pkt.t0_ns) <= tol), None)
        run = st.runs.get(id(pred[0])) if pred is not None else None
        if run is not None and run[4] is pred:  # the run goes on
            run[1] += 1
            run[2], run[3], run[4] = min(run[2], no), max(run[3], no), entry
        else:
            run = [entry, 1, no, no, entry]
        succ = next((e for e in st.cands.get(pkt.seq + 1, ())
                     if abs(e[0].t0_ns - _end_ns(pkt)) <= tol), None)
        later = st.runs.get(id(succ[0])) if succ is not None else None
        if later is not None and later[0] is succ:  # an earlier number arrived late: join
            later[0], later[1] = run[0], later[1] + run[1]
            later[2], later[3] = min(later[2], run[2]), max(later[3], run[3])
            st.confirmed = [r for r in st.confirmed if r is not run]
            run = later
        st.runs[id(pkt)] = run
        if run[1] >= 2 and not any(r is run for r in st.confirmed):
            st.confirmed.append(run)
        if check and st.next_seq is not None:
            self._maybe_switch(st, now)

    def _unhold(self, st: _GroupState, entry) -> None:
        """Take one entry out of the held-apart packets (its FIFO entries go stale)."""
        lst = st.cands[entry[0].seq]
        lst.remove(entry)
        if not lst:
            del st.cands[entry[0].seq]
        st.runs.pop(id(entry[0]), None)
        st.n_cands -= 1
        self._held -= 1

    def _is_held(self, st: _GroupState, entry) -> bool:
        return any(e is entry for e in st.cands.get(entry[0].seq, ()))

    def _live_runs(self, st: _GroupState) -> list:
        """The confirmed runs whose first and last packets are still held."""
        st.confirmed = [r for r in st.confirmed
                        if self._is_held(st, r[0]) and self._is_held(st, r[4])]
        return st.confirmed

    def _maybe_switch(self, st: _GroupState, now: float) -> None:
        """Move the stream to a run held apart, when it is confirmed: long enough (a jump
        forward, or going back: a restart), begun after the old trajectory last spoke, and
        the old trajectory silent for ``window_s`` of wall time since (a pair of forged
        packets among a live stream never is)."""
        if not st.confirmed or now - st.last_fit_wall < self._window_s:
            return
        tol = st.tol_ns
        best = None
        for run in self._live_runs(st):
            first = run[0][0]
            forward = first.seq >= st.next_seq and first.t0_ns >= st.last_end_ns - tol
            need = self._confirm_run if forward else self._restart_run
            if run[1] >= need and run[2] > st.last_fit_no and (best is None or
                                                               run[1] > best[1]):
                best = run
        if best is None:
            return
        # the old trajectory ends: what it has in order goes out; a packet after a hole
        # that nothing confirmed stays apart (it may be a stray, as the run may not be)
        self._release(st, float("inf"), expire=False, final=True)
        for seq in list(st.pending):
            for e in st.pending.pop(seq):
                self._add_candidate(st, *e, check=False)
        first = best[0][0]
        c = self._counts
        forward = first.seq >= st.next_seq and first.t0_ns >= st.last_end_ns - tol
        if forward:
            n_lost = first.seq - st.next_seq
            if n_lost > 0:
                self._out_gaps.append(DataGap(st.layout.group, st.next_seq + st.seq_offset,
                                              n_lost, st.last_end_ns, first.t0_ns))
                c["lost"] += n_lost
                st.lost.add(st.next_seq, first.seq, st.last_end_ns, first.t0_ns)
        else:
            # a restarted sender: finish the old stream, start the new one; block
            # sequence numbers keep increasing
            c["restarts"] += 1
            base = max(st.recent) if st.recent else st.next_seq - 1
            st.seq_offset += base + 1 - first.seq
            st.lost.clear()
            st.recent.clear()
        st.last_fit_no = max(st.last_fit_no, best[3])
        self._anchor(st, first.seq, first.t0_ns)

    def _anchor(self, st: _GroupState, seq: int, t0_ns: int) -> None:
        """Set the trajectory to expect ``seq`` at ``t0_ns`` and take every held packet
        again (those that now fit join the stream)."""
        st.next_seq = seq
        st.last_end_ns = int(t0_ns)
        held = sorted((e for lst in st.cands.values() for e in lst), key=lambda e: e[2])
        self._held -= st.n_cands
        st.cands, st.runs, st.confirmed, st.cand_fifo = {}, {}, [], deque()
        st.n_cands = 0
        st.first_wall = None
        for p, wall, no in held:
            self._push(st, p, wall, no)

    def _start(self, st: _GroupState, now: float) -> None:
        """A stream that has not started begins at the lowest-numbered confirmed run held,
        once reordered first packets have had ``window_s`` to arrive."""
        if not st.confirmed or st.first_wall is None:
            return
        if now - st.first_wall < self._window_s and st.n_cands <= self._window_packets:
            return
        runs = [r for r in self._live_runs(st) if r[1] >= self._confirm_run]
        if runs:
            best = min(runs, key=lambda r: r[0][0].seq)
            st.last_fit_no = max(st.last_fit_no, best[3])
            first = best[0][0]
            st.prestart = (max(0, first.seq - self._ahead), first.seq, first.t0_ns)
            self._anchor(st, first.seq, first.t0_ns)

    def _release(self, st: _GroupState, now: float, expire: bool = True,
                 final: bool = False) -> None:
        """Deliver what is in order, declaring holes lost once overdue; with ``expire``,
        also give up on held packets that waited ``hold_s`` for confirmation; ``final``:
        the end of the stream (a packet after a hole that nothing confirms stays apart)."""
        if st.next_seq is None:
            self._start(st, now)
        elif st.confirmed and not final:
            self._maybe_switch(st, now)  # time passing can confirm a run (the old is silent)
        pend = st.pending
        tol = st.tol_ns
        while (pend or st.next_seq in st.cands) and st.next_seq is not None:
            lst = pend.pop(st.next_seq, None)
            held = st.cands.get(st.next_seq)
            if held:  # one held apart may be the right one after all (an odd size)
                fit = [e for e in held if abs(e[0].t0_ns - st.last_end_ns) <= tol]
                if fit:
                    self._unhold(st, fit[0])
                    lst = (lst or []) + fit[:1]
            if lst is not None:
                tight = [e for e in lst if abs(e[0].t0_ns - st.last_end_ns) <= tol]
                for e in lst:
                    if not (tight and e is tight[0]):
                        self._add_candidate(st, *e, check=False)
                if tight:
                    st.next_seq += 1
                    self._emit(st, tight[0][0], late=False, no=tight[0][2], wall=tight[0][1])
                continue  # else the number is now missing: overdue or not, below
            if not pend:
                break
            if len(pend) <= self._window_packets and \
                    now - min(e[1] for l in pend.values() for e in l) < self._window_s:
                break  # not overdue, whatever is confirmed (the cheap test first)
            # only packets that a neighbour confirms (contiguous in time) make a hole
            # overdue: stray packets ahead of the stream must not end it early
            conf: dict = {}  # seq -> its entry that the next packet confirms
            walls = []
            for seq, lst in pend.items():
                nxt, prv = pend.get(seq + 1, ()), pend.get(seq - 1, ())
                for e in lst:
                    end = _end_ns(e[0])
                    if any(abs(f[0].t0_ns - end) <= tol for f in nxt):
                        conf.setdefault(seq, e)
                        walls.append(e[1])
                    elif any(abs(_end_ns(f[0]) - e[0].t0_ns) <= tol for f in prv):
                        walls.append(e[1])  # the last of a confirmed run
            first = entry = None
            if conf and (len(walls) > self._window_packets or now - min(walls) >= self._window_s):
                first = min(conf)
                entry = conf[first]
                # a packet between two holes is taken when it lies where the numbers put it
                # between the stream and the confirmed packet after it
                dmax = st.max_dur_ns if st.dmax_ns is None else st.dmax_ns
                for seq in sorted(q for q in pend if q < first):
                    k = first - seq - 1
                    e = next((e for e in pend[seq] if k * st.period_ns - tol <= entry[0].t0_ns
                              - _end_ns(e[0]) <= k * dmax + tol), None)
                    if e is not None:
                        first, entry = seq, e
                        break
            elif not final:
                # a lone packet after a hole (the sender paused) goes on once it has waited
                # hold_s with nothing delivered since it came
                lone = [(seq, e) for seq, lst in pend.items() for e in lst
                        if now - e[1] >= self._hold_s and e[2] > st.last_fit_no]
                if lone:
                    first, entry = min(lone, key=lambda x: x[0])
            if first is None:
                break
            for seq in [q for q in pend if q < first]:
                for e in pend.pop(seq):
                    self._add_candidate(st, *e, check=False)
            n_lost = first - st.next_seq
            t_next = entry[0].t0_ns
            self._out_gaps.append(DataGap(st.layout.group, st.next_seq + st.seq_offset,
                                          n_lost, st.last_end_ns if st.started else None,
                                          t_next))
            self._counts["lost"] += n_lost
            st.lost.add(st.next_seq, first, st.last_end_ns, t_next)
            st.next_seq = first
            st.last_end_ns = t_next  # the packet after the hole starts the trajectory anew
        if expire:
            self._expire_candidates(st, now)

    def _expire_candidates(self, st: _GroupState, now: float) -> None:
        """Give up on held packets that waited ``hold_s`` (oldest first: the cost is what
        expires, not what is held)."""
        if st.next_seq is None:
            return
        cutoff = now - self._hold_s
        fifo = st.cand_fifo
        while fifo and fifo[0][1] <= cutoff:
            e = fifo.popleft()
            if self._is_held(st, e):
                self._unhold(st, e)
                self._count_unconfirmed(st, e[0])

    def _count_unconfirmed(self, st: _GroupState, pkt: DataPacket) -> None:
        # under an old number with old times: a stray copy of what was delivered
        old = (st.next_seq is not None and pkt.seq < st.next_seq
               and _end_ns(pkt) <= st.last_end_ns + st.tol_ns)
        self._counts["duplicated" if old else "implausible"] += 1

    # -- the one bound on packets held apart --------------------------------------------

    def _hold(self, gid: int, kind: str, seq: int, no: int | None = None) -> None:
        self._held += 1
        (self._orphan_fifo if kind == "o" else self._held_fifo).append(
            (self._n if no is None else no, gid, kind, seq))
        while self._held > self._max_held and (self._orphan_fifo or self._held_fifo):
            self._evict(*(self._orphan_fifo or self._held_fifo).popleft())
        if len(self._orphan_fifo) + len(self._held_fifo) > 4 * self._max_held + 1024:
            self._rebuild_fifo()

    def _evict(self, no: int, gid: int, kind: str, seq: int) -> None:
        c = self._counts
        if kind == "o":
            dq = self._orphans.get(gid)
            if dq and dq[0][2] == no:
                dq.popleft()
                self._held -= 1
                c["unknown_group"] += 1
                if not dq:
                    del self._orphans[gid]
            return
        st = self._groups.get(gid)
        if st is None:
            return
        if kind == "m":
            if st.mismatched and st.mismatched[0][2] == no:
                st.mismatched.popleft()
                self._held -= 1
                c["malformed"] += 1
            return
        lst = st.cands.get(seq)
        if not lst:
            return
        for e in lst:
            if e[2] == no:
                self._unhold(st, e)
                self._count_unconfirmed(st, e[0])
                return

    def _rebuild_fifo(self) -> None:
        self._orphan_fifo = deque(sorted((no, gid, "o", 0) for gid, dq in self._orphans.items()
                                         for _, _, no in dq))
        entries = []
        for gid, st in self._groups.items():
            entries += [(no, gid, "m", 0) for _, _, no in st.mismatched]
            entries += [(no, gid, "c", seq) for seq, lst in st.cands.items()
                        for _, _, no in lst]
        self._held_fifo = deque(sorted(entries))

    def _emit(self, st: _GroupState, pkt: DataPacket, late: bool, no: int = -1,
              wall: float = -float("inf")) -> None:
        # decode_packet checked the shape, rate and time, and _push the channel count: the
        # block is built without validating it again (the hot path of the receiver)
        block = Block.trusted(st.layout.group, pkt.seq + st.seq_offset, pkt.t0_ns, pkt.rate_hz,
                              st.names, pkt.samples)
        if late:
            self._out_late.append(block)
            return
        self._counts["delivered"] += 1
        self._out_blocks.append(block)
        self._delivered_any = True
        st.started = True
        d = block.end_ns - block.t0_ns
        st.dmax_ns = d if st.dmax_ns is None else max(st.dmax_ns, d)
        st.last_fit_no = max(st.last_fit_no, no)
        st.last_fit_wall = max(st.last_fit_wall, wall)
        st.last_end_ns = block.end_ns
        st.recent[pkt.seq] = pkt.crc32
        if len(st.recent) > self._history:
            del st.recent[next(iter(st.recent))]


class UdpReceiver:
    """Receive telemetry datagrams on a UDP port.

    Parameters
    ----------
    port : int
        Port to bind; 0 picks a free one (see :attr:`address`).
    host : str
        Address to bind; loopback by default.
    layouts : sequence of GroupLayout
        Layouts known in advance.
    rcvbuf_bytes : int
        Socket receive buffer requested (the kernel may cap it).
    clock : callable
        Monotonic clock in seconds.
    **assembler_options
        ``window_packets``, ``window_s``... of :class:`PacketAssembler`.

    Raises
    ------
    TransportError
        If the address cannot be bound (in use, not local, not permitted).
    """

    def __init__(self, port: int = 0, host: str = "127.0.0.1", *,
                 layouts: Sequence[GroupLayout] = (), rcvbuf_bytes: int = 8 << 20,
                 clock: Callable[[], float] = time.monotonic, **assembler_options):
        self.assembler = PacketAssembler(layouts, **assembler_options)
        self._clock = clock
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for opt in (getattr(socket, "SO_RCVBUFFORCE", None), socket.SO_RCVBUF):
            if opt is None:
                continue
            try:
                self._sock.setsockopt(socket.SOL_SOCKET, opt, int(rcvbuf_bytes))
                break
            except OSError:
                continue
        try:
            self._sock.bind((host, int(port)))
        except OSError as exc:
            self._sock.close()
            hint = ("another process is using it: pick another port or stop that process"
                    if exc.errno == errno.EADDRINUSE else exc.strerror)
            raise TransportError(f"cannot listen on udp://{host}:{port}: {hint}") from exc
        self._sock.setblocking(False)
        self._buf = bytearray(65536)
        self._closed = False

    @property
    def address(self) -> tuple[str, int]:
        """``(host, port)`` actually bound."""
        return self._sock.getsockname()[:2]

    @property
    def stats(self) -> LinkStats:
        """Link counts so far."""
        return self.assembler.stats

    @property
    def rcvbuf_bytes(self) -> int:
        """Receive buffer granted by the kernel."""
        return self._sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF)

    def poll(self, timeout_s: float = 0.05, max_datagrams: int = 100_000) -> ReceiveResult:
        """Wait up to ``timeout_s`` for datagrams, take all that are queued, return results."""
        import select

        ready, _, _ = select.select([self._sock], [], [], max(0.0, timeout_s))
        if ready:
            recv_into = self._sock.recv_into
            feed = self.assembler.feed
            buf = self._buf
            for _ in range(max_datagrams):
                try:
                    n = recv_into(buf)
                except BlockingIOError:
                    break
                except ConnectionRefusedError:
                    continue  # ICMP from an earlier send on this socket; not data
                feed(bytes(buf[:n]), self._clock())
        self.assembler.expire(self._clock())
        return self.assembler.drain()

    def finish(self) -> ReceiveResult:
        """End of stream: take what is queued, release everything waiting."""
        res = self.poll(0.0)
        self.assembler.flush()
        rest = self.assembler.drain()
        return ReceiveResult(res.blocks + rest.blocks, res.late + rest.late, res.gaps + rest.gaps)

    def close(self) -> None:
        if not self._closed:
            self._sock.close()
            self._closed = True

    def __enter__(self) -> "UdpReceiver":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


@dataclass(frozen=True)
class SendStats:
    """What a sender did."""

    blocks: int = 0
    packets: int = 0
    layouts: int = 0
    bytes_sent: int = 0
    max_lag_s: float = 0.0
    send_retries: int = 0
    narrowed_blocks: int = 0  # float64 blocks sent as float32 (the wire format)


class UdpSender:
    """Send blocks as datagrams, paced at real time times ``speed``.

    Parameters
    ----------
    host, port : str, int
        Destination.
    registry : ChannelRegistry, optional
        Channel specs for the layout packets (default: :func:`default_registry`).
    speed : float or None
        1.0 = real time, 10.0 = ten times faster; ``None`` = as fast as possible.
    layout_interval_s : float
        Layouts are re-sent this often (wall time) so a late-joining receiver learns them.
    max_samples_per_packet : int, optional
        Cap on samples per datagram (default: as many as fit).
    max_gap_wait_s : float, optional
        Longest wall wait through a gap in the data (a paced sender otherwise idles
        through it at ``speed``); data times are sent unchanged. None: the whole gap.
    clock, sleep : callables
        Injectable wall clock and sleep.

    Notes
    -----
    A packet is sent when the time of its last sample has come (scaled by ``speed``), as a
    real telemetry encoder would. Samples are sent as float32.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0, *,
                 registry: ChannelRegistry | None = None, speed: float | None = 1.0,
                 layout_interval_s: float = 1.0, max_samples_per_packet: int | None = None,
                 max_gap_wait_s: float | None = None,
                 clock: Callable[[], float] = time.monotonic,
                 sleep: Callable[[float], None] = time.sleep):
        if speed is not None and not speed > 0:
            raise ValidationError(f"speed={speed!r} must be > 0 (or None for unpaced)")
        if max_gap_wait_s is not None and not max_gap_wait_s >= 0:
            raise ValidationError(f"max_gap_wait_s={max_gap_wait_s!r} must be >= 0 (or None)")
        self._max_gap_wait_s = max_gap_wait_s
        self._last_end_ns: int | None = None
        self.registry = registry if registry is not None else default_registry()
        self._dest = (host, int(port))
        self._speed = speed
        self._layout_interval_s = float(layout_interval_s)
        self._max_spp = max_samples_per_packet
        self._clock = clock
        self._sleep = sleep
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4 << 20)
        except OSError:
            pass  # a smaller send buffer only means more retries, counted in SendStats
        self._layouts: dict[str, GroupLayout] = {}
        self._seq: dict[str, int] = {}
        self._layout_seq = 0
        self._last_layout_wall = -float("inf")
        self._t_ref: int | None = None
        self._wall_ref = 0.0
        self._stats = SendStats()

    @property
    def stats(self) -> SendStats:
        return self._stats

    def layout_for(self, block: Block) -> GroupLayout:
        """The layout (and group id) this sender uses for ``block``'s group."""
        lay = self._layouts.get(block.group)
        if lay is None:
            specs = tuple(replace(self.registry.get(c), rate_hz=block.rate_hz)
                          for c in block.channels)
            lay = GroupLayout(len(self._layouts) + 1, block.group, block.rate_hz, specs)
            encode_layout(lay)  # fails early, naming the group, if it does not fit
            self._layouts[block.group] = lay
            self._seq[block.group] = 0
            self._send_layouts()
        elif lay.channel_names != block.channels or lay.rate_hz != block.rate_hz:
            raise ValidationError(f"group {block.group!r} changed layout (channels or rate) "
                                  "mid-stream; a group keeps one layout")
        return lay

    def announce(self, groups) -> None:
        """Send the layouts of ``groups`` before any data, so that a receiver knows every
        group (and a monitor every channel) from the first data packet on.

        ``groups``: mapping of group name to ``(rate_hz, channel names)``; the blocks sent
        later must match.
        """
        for name, (rate_hz, channels) in groups.items():
            if name in self._layouts:
                continue
            specs = tuple(replace(self.registry.get(c), rate_hz=float(rate_hz)) for c in channels)
            lay = GroupLayout(len(self._layouts) + 1, name, float(rate_hz), specs)
            encode_layout(lay)
            self._layouts[name] = lay
            self._seq[name] = 0
        self._send_layouts()

    def send_block(self, block: Block) -> int:
        """Send one block (split into datagrams, paced). Returns the number of datagrams."""
        lay = self.layout_for(block)
        now = self._clock()
        if self._t_ref is None:
            self._t_ref, self._wall_ref = block.t0_ns, now
        if (self._max_gap_wait_s is not None and self._speed is not None
                and self._last_end_ns is not None):
            # a gap in the data (a recorder off between ground run and flight): wait at
            # most max_gap_wait_s through it; the data times themselves are unchanged
            wait_s = (block.t0_ns - self._last_end_ns) / 1e9 / self._speed
            if wait_s > self._max_gap_wait_s:
                self._wall_ref -= wait_s - self._max_gap_wait_s
        self._last_end_ns = max(self._last_end_ns or block.end_ns, block.end_ns)
        if now - self._last_layout_wall >= self._layout_interval_s:
            self._send_layouts()
        n = 0
        lag = self._stats.max_lag_s
        for piece in split_block(block, self._max_spp):
            if self._speed is not None:
                due = self._wall_ref + (piece.end_ns - self._t_ref) / 1e9 / self._speed
                ahead = due - self._clock()
                if ahead > 0.001:
                    self._sleep(ahead)
                else:
                    lag = max(lag, -ahead)
            seq = self._seq[block.group]
            self._seq[block.group] = seq + 1
            self._transmit(encode_data(lay.group_id, seq, piece.t0_ns, piece.rate_hz, piece.data))
            n += 1
        self._stats = replace(self._stats, blocks=self._stats.blocks + 1,
                              packets=self._stats.packets + n, max_lag_s=lag,
                              narrowed_blocks=self._stats.narrowed_blocks
                              + (block.data.dtype != np.float32))
        return n

    def send(self, blocks: Iterable[Block]) -> SendStats:
        """Send every block; returns the totals."""
        for b in blocks:
            self.send_block(b)
        return self._stats

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> "UdpSender":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _send_layouts(self) -> None:
        for lay in self._layouts.values():
            self._transmit(encode_layout(lay, self._layout_seq))
            self._layout_seq += 1
            self._stats = replace(self._stats, layouts=self._stats.layouts + 1)
        self._last_layout_wall = self._clock()

    def _transmit(self, datagram: bytes) -> None:
        retries = 0
        while True:
            try:
                self._sock.sendto(datagram, self._dest)
                break
            except (BlockingIOError, InterruptedError):
                retries += 1
                self._sleep(0.0002)
            except OSError as exc:
                if exc.errno in (errno.ENOBUFS, errno.EAGAIN):
                    retries += 1
                    self._sleep(0.0002)
                    continue
                if exc.errno == errno.ECONNREFUSED:
                    break  # nobody listening yet: UDP is fire-and-forget
                raise TransportError(f"cannot send to udp://{self._dest[0]}:{self._dest[1]}: "
                                     f"{exc.strerror}") from exc
        self._stats = replace(self._stats, bytes_sent=self._stats.bytes_sent + len(datagram),
                              send_retries=self._stats.send_retries + retries)
