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
from dataclasses import dataclass, field, replace
from typing import Callable, Iterable, Sequence
from urllib.parse import urlparse

import numpy as np

from .blocks import Block
from .channels import ChannelRegistry, default_registry
from .errors import PacketError, TransportError, ValidationError
from .events import Event, EventKind, Quantity, Severity
from .packets import (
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

    @property
    def rejected(self) -> int:
        """Datagrams that could not be decoded."""
        return self.corrupt + self.malformed + self.foreign + self.oversize

    def __str__(self) -> str:
        return (f"received {self.received} datagrams, delivered {self.delivered}, "
                f"lost {self.lost}, late {self.late}, duplicated {self.duplicated}, "
                f"corrupt {self.corrupt}, malformed {self.malformed}, foreign {self.foreign}, "
                f"oversize {self.oversize}, unknown group {self.unknown_group}")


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
        t0 = self.t_end_ns if self.t_start_ns is None else self.t_start_ns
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
    """Sequence numbers declared lost, kept as at most ``max_ranges`` half-open ranges so a
    huge jump costs no memory."""

    def __init__(self, max_ranges: int = 1024):
        self._ranges: list[list[int]] = []
        self._max = max_ranges

    def add(self, start: int, end: int) -> None:
        if end > start:
            self._ranges.append([start, end])
            if len(self._ranges) > self._max:
                self._ranges.pop(0)

    def take(self, seq: int) -> bool:
        """Remove ``seq`` if it was declared lost; True if it was."""
        for i, (a, b) in enumerate(self._ranges):
            if a <= seq < b:
                if b - a == 1:
                    self._ranges.pop(i)
                elif seq == a:
                    self._ranges[i][0] = a + 1
                elif seq == b - 1:
                    self._ranges[i][1] = b - 1
                else:
                    self._ranges[i] = [a, seq]
                    self._ranges.insert(i + 1, [seq + 1, b])
                return True
        return False

    def clear(self) -> None:
        self._ranges.clear()


@dataclass
class _GroupState:
    layout: GroupLayout
    next_seq: int | None = None
    pending: dict = field(default_factory=dict)  # seq -> (DataPacket, arrival time)
    lost: _LostRanges = field(default_factory=_LostRanges)
    recent: dict = field(default_factory=dict)  # seq -> CRC of recently delivered datagrams
    candidates: list = field(default_factory=list)  # (DataPacket, arrival) below next_seq
    seq_offset: int = 0  # keeps block seq increasing across sender restarts
    last_end_ns: int | None = None


class PacketAssembler:
    """Datagrams in, ordered blocks and counted anomalies out.

    Parameters
    ----------
    layouts : sequence of GroupLayout
        Layouts known in advance (others are learnt from layout packets).
    window_packets : int
        A missing sequence number is declared lost when more than this many later packets
        of its group are waiting.
    window_s : float
        ... or when the oldest waiting packet has waited this long.
    history_packets : int
        Delivered packets remembered (sequence number and CRC) to tell a duplicate (the
        same datagram again) from a restarted sender (new data under old numbers).
    restart_run : int
        Consecutive sequence numbers below the expected one, not copies of delivered
        packets, that confirm a sender restart.
    max_orphans : int
        Data packets held per unknown group id while its layout has not arrived.

    Notes
    -----
    A packet below the expected sequence number is *late* if its number was declared
    lost, a *duplicate* if it repeats a remembered datagram exactly or if it
    is a stray old copy, and starts a new stream once ``restart_run`` consecutive such
    packets arrive (a sender restart).
    """

    def __init__(self, layouts: Sequence[GroupLayout] = (), *, window_packets: int = 64,
                 window_s: float = 0.1, history_packets: int = 4096, restart_run: int = 3,
                 max_orphans: int = 4096):
        if window_packets < 1 or not window_s > 0:
            raise ValidationError(f"window_packets={window_packets} must be >= 1 and "
                                  f"window_s={window_s} > 0")
        if restart_run < 2 or history_packets < window_packets:
            raise ValidationError(f"restart_run={restart_run} must be >= 2 and "
                                  f"history_packets={history_packets} >= window_packets")
        self._window_packets = int(window_packets)
        self._window_s = float(window_s)
        self._history = int(history_packets)
        self._restart_run = int(restart_run)
        self._max_orphans = int(max_orphans)
        self._groups: dict[int, _GroupState] = {}
        self._orphans: dict[int, list] = {}
        self._counts = {f: 0 for f in LinkStats.__dataclass_fields__}
        self._out_blocks: list[Block] = []
        self._out_late: list[Block] = []
        self._out_gaps: list[DataGap] = []
        for lay in layouts:
            self._set_layout(lay)

    @property
    def stats(self) -> LinkStats:
        """Counts so far."""
        return LinkStats(**self._counts)

    @property
    def layouts(self) -> dict[int, GroupLayout]:
        """Known layouts by group id."""
        return {gid: st.layout for gid, st in self._groups.items()}

    def feed(self, datagram: bytes, now: float) -> None:
        """Process one datagram that arrived at wall time ``now`` (seconds)."""
        c = self._counts
        c["received"] += 1
        c["bytes_received"] += len(datagram)
        try:
            pkt = decode_packet(datagram)
        except PacketError as exc:
            c[exc.category] += 1
            return
        if isinstance(pkt, LayoutPacket):
            c["layouts"] += 1
            self._set_layout(pkt.layout)
            for orphan, t_arr in self._orphans.pop(pkt.layout.group_id, []):
                self._push(self._groups[pkt.layout.group_id], orphan, t_arr)
            self._release_all(now)
            return
        st = self._groups.get(pkt.group_id)
        if st is None:
            held = self._orphans.setdefault(pkt.group_id, [])
            held.append((pkt, now))
            if len(held) > self._max_orphans:
                held.pop(0)
                c["unknown_group"] += 1
            return
        self._push(st, pkt, now)
        self._release(st, now)

    def expire(self, now: float) -> None:
        """Declare overdue packets lost; call regularly even when nothing arrives."""
        self._release_all(now)

    def flush(self) -> None:
        """End of stream: release everything waiting, declaring holes lost, and count
        packets of groups whose layout never came."""
        for st in self._groups.values():
            self._release(st, float("inf"))
            self._counts["duplicated"] += len(st.candidates)
            st.candidates.clear()
        for held in self._orphans.values():
            self._counts["unknown_group"] += len(held)
        self._orphans.clear()

    def drain(self) -> ReceiveResult:
        """Everything produced since the last drain."""
        res = ReceiveResult(tuple(self._out_blocks), tuple(self._out_late), tuple(self._out_gaps))
        self._out_blocks, self._out_late, self._out_gaps = [], [], []
        return res

    # -- internals ----------------------------------------------------------------------

    def _set_layout(self, layout: GroupLayout) -> None:
        st = self._groups.get(layout.group_id)
        if st is None:
            self._groups[layout.group_id] = _GroupState(layout)
        elif st.layout != layout:
            st.layout = layout

    def _push(self, st: _GroupState, pkt: DataPacket, now: float) -> None:
        c = self._counts
        seq = pkt.seq
        if st.next_seq is not None and seq < st.next_seq:
            if st.lost.take(seq):
                c["lost"] -= 1
                c["late"] += 1
                self._emit(st, pkt, late=True)
            elif st.recent.get(seq) == pkt.crc32:
                c["duplicated"] += 1  # the same datagram again
            else:
                self._restart_candidate(st, pkt, now)
            return
        held = st.pending.get(seq)
        if held is not None:
            c["duplicated"] += 1
            return
        st.pending[seq] = (pkt, now)

    def _restart_candidate(self, st: _GroupState, pkt: DataPacket, now: float) -> None:
        st.candidates.append((pkt, now))
        seqs = {p.seq for p, _ in st.candidates}
        if all(pkt.seq - i in seqs for i in range(self._restart_run)):
            # A restarted sender: finish the old stream, start the new one.
            cands, st.candidates = st.candidates, []
            self._release(st, float("inf"))
            self._counts["restarts"] += 1
            first = pkt.seq - self._restart_run + 1
            base = max(st.recent) if st.recent else 0
            st.seq_offset += base + 1 - first
            st.next_seq = None
            st.lost.clear()
            st.recent.clear()
            keep = [(p, t) for p, t in cands if p.seq >= first]
            self._counts["duplicated"] += len(cands) - len(keep)
            for p, t in keep:
                st.pending[p.seq] = (p, t)
            self._release(st, now)
        elif len(st.candidates) > 4 * self._restart_run:
            st.candidates.pop(0)
            self._counts["duplicated"] += 1  # a stray old copy

    def _release_all(self, now: float) -> None:
        for st in self._groups.values():
            self._release(st, now)

    def _release(self, st: _GroupState, now: float) -> None:
        pend = st.pending
        while pend:
            if st.next_seq is not None and st.next_seq in pend:
                pkt, _ = pend.pop(st.next_seq)
                st.next_seq += 1
                self._emit(st, pkt, late=False)
                continue
            overdue = (len(pend) > self._window_packets
                       or now - min(t for _, t in pend.values()) >= self._window_s)
            if not overdue:
                break
            first = min(pend)
            if st.next_seq is not None:
                n_lost = first - st.next_seq
                self._out_gaps.append(DataGap(st.layout.group, st.next_seq + st.seq_offset,
                                              n_lost, st.last_end_ns, pend[first][0].t0_ns))
                self._counts["lost"] += n_lost
                st.lost.add(st.next_seq, first)
            st.next_seq = first
        if st.candidates and now - st.candidates[0][1] >= 4 * self._window_s:
            self._counts["duplicated"] += len(st.candidates)  # never became a new stream
            st.candidates.clear()

    def _emit(self, st: _GroupState, pkt: DataPacket, late: bool) -> None:
        try:
            block = pkt.to_block(st.layout, seq=pkt.seq + st.seq_offset)
        except (PacketError, ValidationError):
            self._counts["malformed"] += 1
            return
        if late:
            self._out_late.append(block)
            return
        self._counts["delivered"] += 1
        self._out_blocks.append(block)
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
