"""Block sources: one protocol for live, simulated and replayed data.

A source is iterable over :class:`~telemetry_tools.blocks.Block` objects (in time order
within each group) and carries the :class:`~telemetry_tools.channels.ChannelRegistry` of
its channels. Transport (file, UDP), container (MCAP, CSV) and encoding vary underneath;
whatever consumes blocks does not know which it got.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import Callable, Iterable, Iterator, Protocol, Sequence, runtime_checkable

from .blocks import Block
from .channels import ChannelRegistry, ChannelSpec
from .events import Event
from .metadata import FlightMetadata
from .udp import DataGap, LinkStats, UdpReceiver

__all__ = ["BlockSource", "RecordingSource", "UdpSource", "SimulatorSource", "paced",
           "interleave", "ReplayControl", "ReplayStatus"]


@runtime_checkable
class BlockSource(Protocol):
    """What every source provides."""

    registry: ChannelRegistry

    def __iter__(self) -> Iterator[Block]: ...


@dataclass(frozen=True)
class ReplayStatus:
    """Where a controlled replay is: data times in ns, speed as a multiple of real time."""

    paused: bool
    speed: float
    position_ns: int | None
    start_ns: int | None
    end_ns: int | None
    n_seeks: int
    at_end: bool = False


class ReplayControl:
    """Pause, speed and seek of a paced replay, set from another thread (the dashboard's).

    The replay reads the control before each block and waits on it, so a change takes
    effect within one block; pacing restarts from the current block after any change.
    """

    SPEEDS = (0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0)

    def __init__(self, speed: float = 1.0):
        self._cv = threading.Condition()
        self._speed = self._check_speed(speed)
        self._paused = False
        self._seek: int | None = None
        self._generation = 0          # bumped on every change: the pacer re-references
        self.position_ns: int | None = None
        self.start_ns: int | None = None
        self.end_ns: int | None = None
        self.n_seeks = 0
        #: At the end of the recording, wait for a seek (or :meth:`stop`) instead of
        #: ending the replay: the dashboard's operator can go back.
        self.hold_at_end = False
        self.at_end = False
        self._stopped = False

    @staticmethod
    def _check_speed(speed) -> float:
        speed = float(speed)
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError(f"replay speed {speed!r}: give a multiple of real time > 0 "
                             f"(e.g. {ReplayControl.SPEEDS})")
        return speed

    def _change(self, **kw) -> None:
        with self._cv:
            for k, v in kw.items():
                setattr(self, k, v)
            self._generation += 1
            self._cv.notify_all()

    def stop(self) -> None:
        """End the replay (also while paused or held at the end)."""
        self._change(_stopped=True)

    def pause(self) -> None:
        self._change(_paused=True)

    def resume(self) -> None:
        self._change(_paused=False)

    def set_speed(self, speed: float) -> None:
        self._change(_speed=self._check_speed(speed))

    def seek(self, t_ns: int) -> int:
        """Go on from data time ``t_ns`` (clamped to the recording); returns that time."""
        t = int(t_ns)
        if self.start_ns is not None:
            t = max(self.start_ns, min(t, self.end_ns if self.end_ns is not None else t))
        self._change(_seek=t)
        return t

    @property
    def paused(self) -> bool:
        return self._paused

    @property
    def speed(self) -> float:
        return self._speed

    def status(self) -> ReplayStatus:
        with self._cv:
            return ReplayStatus(self._paused, self._speed, self.position_ns, self.start_ns,
                                self.end_ns, self.n_seeks, self.at_end)

    def play(self, open_blocks: Callable[[int | None], Iterable[Block]], *,
             on_seek: Callable[[int], None] | None = None,
             clock: Callable[[], float] = time.monotonic) -> Iterator[Block]:
        """Blocks of ``open_blocks(start_ns)`` paced by this control; a seek reopens at its
        time and calls ``on_seek(t_ns)`` before the first block from there."""
        it = iter(open_blocks(None))
        gen = None
        t_ref, wall_ref = 0, 0.0
        while True:
            b = next(it, None)
            while True:
                with self._cv:
                    if self._stopped:
                        return
                    if self._seek is not None:
                        target, self._seek = self._seek, None
                        self.n_seeks += 1
                        self.at_end = False
                        b = None
                    elif b is None:  # the end of the recording
                        if not self.hold_at_end:
                            return
                        self.at_end = True
                        self._cv.wait(0.1)  # until a seek or stop
                        continue
                    elif self._paused:
                        self._cv.wait(0.1)
                        gen = None
                        continue
                    elif gen != self._generation:
                        gen = self._generation
                        t_ref, wall_ref = b.t0_ns, clock()
                    if b is not None:
                        ahead = wall_ref + (b.end_ns - t_ref) / 1e9 / self._speed - clock()
                        if ahead <= 0:
                            break
                        self._cv.wait(min(ahead, 0.1))  # wakes early on a change
                        continue
                # a seek: reopen there (outside the lock: reading a file)
                it = iter(open_blocks(target))
                gen = None
                if on_seek is not None:
                    on_seek(target)
                b = next(it, None)
            self.position_ns = b.end_ns
            yield b


class RecordingSource:
    """Replay an MCAP recording as blocks.

    Parameters
    ----------
    path : path-like
        The recording (a truncated one replays up to its last complete chunk; see
        :attr:`integrity`).
    groups, channels, start_ns, end_ns
        Selection, as in :meth:`~telemetry_tools.mcap_io.Recording.iter_blocks`.
    speed : float or None
        Pace the replay at real time times ``speed``; ``None`` = as fast as possible.
    control : ReplayControl, optional
        Pause, speed and seek from another thread (the dashboard); the replay is paced by
        it (its speed replaces ``speed``). After a seek, :attr:`on_seek` is called with the
        new data time before the first block from there (the monitor restarts its
        detectors: their state does not carry across a jump).
    """

    def __init__(self, path, *, groups: Sequence[str] | None = None,
                 channels: Sequence[str] | None = None, start_ns: int | None = None,
                 end_ns: int | None = None, speed: float | None = None,
                 control: ReplayControl | None = None):
        from .mcap_io import open_recording  # adapter import kept out of the core path

        self._rec = open_recording(path)
        self._sel = dict(groups=groups, channels=channels, start_ns=start_ns, end_ns=end_ns)
        self._speed = speed
        self.control = control
        self.on_seek: Callable[[int], None] | None = None
        self.registry = self._rec.registry
        self.metadata: FlightMetadata | None = self._rec.metadata
        self.integrity = self._rec.integrity
        self.groups = self._rec.groups
        if control is not None:
            info = list(self.groups.values())
            t0 = min((g.t_start_ns for g in info), default=0)
            t1 = max((g.t_end_ns for g in info), default=0)
            control.start_ns = t0 if start_ns is None else max(t0, start_ns)
            control.end_ns = t1 if end_ns is None else min(t1, end_ns)

    @property
    def events(self) -> list[Event]:
        """Events recorded in the file."""
        return self._rec.events

    def _blocks_from(self, t_ns: int | None):
        sel = dict(self._sel)
        if t_ns is not None:
            sel["start_ns"] = t_ns if sel["start_ns"] is None else max(t_ns, sel["start_ns"])
        return self._rec.iter_blocks(**sel)

    def __iter__(self) -> Iterator[Block]:
        if self.control is not None:
            return self.control.play(self._blocks_from,
                                     on_seek=lambda t: self.on_seek and self.on_seek(t))
        blocks = self._rec.iter_blocks(**self._sel)
        return iter(paced(blocks, self._speed)) if self._speed else blocks

    def close(self) -> None:
        self._rec.close()


class UdpSource:
    """Live blocks from a :class:`~telemetry_tools.udp.UdpReceiver`.

    Iteration ends after ``duration_s`` of wall time, once ``idle_timeout_s`` passes with
    no datagram after data has started (or, with ``idle_from_start``, also from the start
    when nothing ever comes), or when ``stop`` (a ``threading.Event``) is set, whichever
    comes first (all optional); what the receiver holds is delivered first.
    Gaps and late packets are kept on the source (:attr:`gaps`, :attr:`late`) and are
    also passed to ``on_gap`` / ``on_late`` callbacks if given.
    """

    def __init__(self, receiver: UdpReceiver, *, duration_s: float | None = None,
                 idle_timeout_s: float | None = None, poll_s: float = 0.02,
                 on_gap: Callable[[DataGap], None] | None = None,
                 on_late: Callable[[Block], None] | None = None,
                 clock: Callable[[], float] = time.monotonic, stop=None,
                 idle_from_start: bool = False):
        self.receiver = receiver
        self._idle_from_start = idle_from_start
        self._duration_s = duration_s
        self._idle_s = idle_timeout_s
        self._poll_s = poll_s
        self.on_gap = on_gap    # settable: the monitor routes gaps and late packets
        self.on_late = on_late
        self._clock = clock
        self._stop = stop
        self.gaps: list[DataGap] = []
        self.late: list[Block] = []

    @property
    def registry(self) -> ChannelRegistry:
        """Channels of the groups the link trusts so far (announced before data, or whose
        data has been confirmed; see ``PacketAssembler.stream_layouts``). A channel named
        again with another unit or quantity by another group keeps its first meaning."""
        reg = ChannelRegistry()
        for _, lay in sorted(self.receiver.assembler.stream_layouts.items()):
            for spec in lay.channels:
                old = reg.get(spec.name) if spec.name in reg else None
                if old is not None and (old.unit, old.quantity) != (spec.unit, spec.quantity):
                    continue
                reg.register(ChannelSpec(spec.name, spec.unit, spec.quantity, lay.rate_hz,
                                         spec.description))
        return reg

    @property
    def stats(self) -> LinkStats:
        return self.receiver.stats

    def __iter__(self) -> Iterator[Block]:
        start = self._clock()
        last_rx = start if self._idle_from_start else None
        n_rx = 0
        while True:
            now = self._clock()
            stopped = self._stop is not None and self._stop.is_set()
            if stopped or (self._duration_s is not None and now - start >= self._duration_s):
                res = self.receiver.finish()
            else:
                res = self.receiver.poll(self._poll_s)
            yield from self._handle(res)
            rx = self.receiver.stats.received
            if rx != n_rx:
                n_rx, last_rx = rx, self._clock()
            if stopped or (self._duration_s is not None and now - start >= self._duration_s):
                return
            if (self._idle_s is not None and last_rx is not None
                    and self._clock() - last_rx >= self._idle_s):
                yield from self._handle(self.receiver.finish())
                return

    def _handle(self, res) -> Iterator[Block]:
        for g in res.gaps:
            self.gaps.append(g)
            if self.on_gap:
                self.on_gap(g)
        for b in res.late:
            self.late.append(b)
            if self.on_late:
                self.on_late(b)
        yield from res.blocks


class SimulatorSource:
    """A simulated flight as a live-like stream.

    The simulator computes a flight in one-second segments and yields the slow flight-data
    group once per segment; a ground station would see it in small packets as the samples
    are taken. Blocks longer than ``max_block_s`` are cut, and the groups are merged in the
    order their last samples are due (:func:`interleave`), then paced at ``speed`` times real
    time (None: as fast as possible).

    Parameters
    ----------
    scenario : Scenario or FlightSimulator
    speed : float, optional
    max_block_s : float
    duration_s : float, optional
        Flight time to simulate (default: the whole scenario).
    """

    def __init__(self, scenario, *, speed: float | None = None, max_block_s: float = 0.1,
                 duration_s: float | None = None):
        from simulator import FlightSimulator  # the simulator is optional for a monitor

        self.sim = scenario if isinstance(scenario, FlightSimulator) else \
            FlightSimulator(scenario, duration_s=duration_s)
        self.registry = self.sim.registry
        self.metadata = self.sim.metadata
        self._speed = speed
        self._max_ns = int(max_block_s * 1e9)
        self.groups = self._groups()

    def _groups(self) -> dict[str, tuple[float, tuple[str, ...]]]:
        """Group name -> (rate_hz, channels), from the scenario (before anything is flown)."""
        from simulator.run import FAST_GROUP, FLIGHT_CHANNELS, FLIGHT_GROUP

        s = self.sim.scenario
        return {FAST_GROUP: (float(s.output_rate_hz), tuple(self.sim.fast_channels)),
                FLIGHT_GROUP: (float(s.flight_rate_hz), tuple(FLIGHT_CHANNELS))}

    def __iter__(self) -> Iterator[Block]:
        # the horizon must exceed the longest burst (the ground run's flight data comes as
        # one 5 s block); the simulator runs far ahead of real time, so holding 10 s of
        # blocks adds no delay to a paced stream beyond its first moments
        blocks = interleave(_cut(self.sim, self._max_ns), horizon_ns=int(10e9))
        return iter(paced(blocks, self._speed)) if self._speed else blocks


def _cut(blocks: Iterable[Block], max_ns: int) -> Iterator[Block]:
    """Blocks no longer than ``max_ns`` (whole samples; sequence numbers renumbered)."""
    seq: dict[str, int] = {}
    for b in blocks:
        per = max(1, int(max_ns * b.rate_hz / 1e9 + 1e-9))
        for i in range(0, b.n_samples, per):
            piece = b.slice_samples(i, min(i + per, b.n_samples)) if b.n_samples > per else b
            k = seq.get(b.group, 0)
            seq[b.group] = k + 1
            yield Block.trusted(b.group, k, piece.t0_ns, piece.rate_hz, piece.channels,
                                piece.data)


def interleave(blocks: Iterable[Block], horizon_ns: int) -> Iterator[Block]:
    """Re-order a stream whose groups arrive in bursts into the order the blocks' last
    samples are due. A block is released once a block ending ``horizon_ns`` after it has
    been seen (every group's burst is shorter than that); order within a group is kept."""
    import heapq

    heap: list = []
    n = 0
    for b in blocks:
        heapq.heappush(heap, (b.end_ns, n, b))
        n += 1
        while heap and heap[0][0] <= b.end_ns - horizon_ns:
            yield heapq.heappop(heap)[2]
    while heap:
        yield heapq.heappop(heap)[2]


def paced(blocks: Iterable[Block], speed: float, *,
          clock: Callable[[], float] = time.monotonic,
          sleep: Callable[[float], None] = time.sleep) -> Iterator[Block]:
    """Yield each block when its last sample is due at real time times ``speed``."""
    t_ref = None
    wall_ref = 0.0
    for b in blocks:
        if t_ref is None:
            t_ref, wall_ref = b.t0_ns, clock()
        ahead = wall_ref + (b.end_ns - t_ref) / 1e9 / speed - clock()
        if ahead > 0:
            sleep(ahead)
        yield b
