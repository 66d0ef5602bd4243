"""UDP telemetry to MCAP recording: the receive side of the link as one library call."""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Callable

from .blocks import Block
from .channels import ChannelRegistry
from .errors import NonMonotonicTimeError, ValidationError
from .events import Event, EventKind, Severity
from .mcap_io import McapRecorder
from .metadata import FlightMetadata
from .sources import UdpSource
from .udp import DataGap, LinkStats, UdpReceiver

__all__ = ["ReceiveReport", "receive_to_recording", "LinkRecorder", "LATE_SUFFIX",
           "RESTART_SUFFIX"]

#: Packets that arrive after being declared lost are recorded in group ``<group>__late``
#: (they cannot join the in-order stream the detectors saw, and are never dropped).
LATE_SUFFIX = "__late"
#: A stream whose time goes back (sender restarted) continues in ``<group>__restartN``.
RESTART_SUFFIX = "__restart"
_SEGMENT_RE = re.compile(r"(__late|__restart\d+)+$")


@dataclass(frozen=True)
class ReceiveReport:
    """Outcome of :func:`receive_to_recording`."""

    output: str
    stats: LinkStats
    n_blocks: int
    n_samples: int
    n_late_blocks: int
    gaps: tuple[DataGap, ...]

    def __str__(self) -> str:
        return (f"recorded {self.n_blocks} blocks ({self.n_samples} samples) to {self.output}; "
                f"{len(self.gaps)} gap(s), {self.n_late_blocks} late block(s)\nlink: {self.stats}")


class LinkRecorder:
    """Record a live stream to MCAP without losing a sample: blocks in order, late packets
    in ``<group>__late``, a sender restart (time going back) in ``<group>__restartN`` with
    a link event, data gaps as events. Channels are registered from the receiver's layouts
    (UDP) or from ``registry``.

    A recording that fails (a full disk, a file gone) never raises into the live loop:
    writing stops, :attr:`error` says why, and what could not be written is counted
    (:attr:`n_unrecorded_samples`, :attr:`n_unrecorded_events`), so that detection and
    alarms go on and the loss is shown. (What the recorder had buffered but not yet flushed
    when the disk filled, up to its flush interval of a second, is counted as recorded and
    is missing from the file: ``lco recover`` keeps every complete chunk.) A block the file cannot take (a channel the
    registry does not know) is counted and skipped; recording goes on.

    Parameters
    ----------
    output : path-like
        The MCAP file (written with the 1 s flush bound of :class:`McapRecorder`).
    registry : ChannelRegistry, optional
        Known channels (a simulated or replayed source); else learnt from ``receiver``.
    metadata : FlightMetadata, optional
    receiver : UdpReceiver, optional
    coalesce_s : float
        Packets are merged into messages of this length (held packets count as unflushed
        data, so the 1 s bound still holds).
    """

    def __init__(self, output, *, registry: ChannelRegistry | None = None,
                 metadata: FlightMetadata | None = None, receiver: UdpReceiver | None = None,
                 coalesce_s: float = 0.2):
        self.output = str(output)
        self.metadata = metadata
        self._rx = receiver
        self._rec = McapRecorder(output, registry=registry.copy() if registry is not None
                                 else ChannelRegistry(), metadata=metadata, coalesce_s=coalesce_s)
        self._segment: dict[str, int] = {}
        self.n_blocks = self.n_samples = self.n_late = self.n_events = 0
        #: Why the recording stopped (None while it works), and when (data time).
        self.error: str | None = None
        self.error_t_ns: int | None = None
        self.n_unrecorded_blocks = self.n_unrecorded_samples = self.n_unrecorded_events = 0
        #: Blocks skipped because the file could not take them (the recording goes on).
        self.n_rejected_blocks = 0
        self.last_rejection: str | None = None

    def _fail(self, exc: BaseException, t_ns: int | None) -> None:
        if self.error is None:
            self.error = f"{type(exc).__name__}: {exc}"
            self.error_t_ns = t_ns

    def _ensure_registered(self, block: Block) -> None:
        if all(c in self._rec.registry for c in block.channels) or self._rx is None:
            return
        reg = self._rec.registry
        for lay in self._rx.assembler.layouts.values():
            if lay.group == _SEGMENT_RE.sub("", block.group):
                for spec in lay.channels:
                    if spec.name not in reg:  # a name taken with another meaning stays so
                        reg.register(spec)

    def _unrecorded(self, block: Block) -> None:
        self.n_unrecorded_blocks += 1
        self.n_unrecorded_samples += block.n_samples

    def record(self, block: Block) -> bool:
        """Write in order; a stream whose time jumps back (a restarted sender) goes on in a
        new group ``<group>__restartN`` and is announced by a link event. Returns whether
        the block was written (see the class docstring for what happens when not)."""
        if self.error is not None:
            self._unrecorded(block)
            return False
        k = self._segment.get(block.group, 0)
        target = block if k == 0 else Block(f"{block.group}{RESTART_SUFFIX}{k}", block.seq,
                                            block.t0_ns, block.rate_hz, block.channels,
                                            block.data)
        try:
            self._ensure_registered(block)
            self._rec.write_block(target)
        except OSError as exc:  # disk full, file gone (RecordingError is an OSError)
            self._fail(exc, block.t0_ns)
            self._unrecorded(block)
            return False
        except NonMonotonicTimeError as exc:
            self._segment[block.group] = k + 1
            self.event(Event(EventKind.LINK, block.t0_ns, "recorder", Severity.CAUTION,
                             block.channels[:1], f"group {block.group}: time went back "
                             f"(a sender restart or a replay seek: {exc}); recording "
                             f"continues in "
                             f"{block.group}{RESTART_SUFFIX}{k + 1}"))
            return self.record(block)  # counted there
        except (ValidationError, KeyError) as exc:  # this block only: the file goes on
            self.n_rejected_blocks += 1
            self.last_rejection = f"group {block.group!r} seq {block.seq}: {exc}"
            self._unrecorded(block)
            return False
        self.n_blocks += 1
        self.n_samples += block.n_samples
        return True

    def late(self, block: Block) -> None:
        if self.error is not None:
            self._unrecorded(block)
            return
        late = Block(block.group + LATE_SUFFIX, block.seq, block.t0_ns, block.rate_hz,
                     block.channels, block.data)
        try:
            self._ensure_registered(late)
            self._rec.write_block(late, check_order=False)
        except OSError as exc:
            self._fail(exc, block.t0_ns)
            self._unrecorded(block)
            return
        except (ValidationError, KeyError) as exc:
            self.n_rejected_blocks += 1
            self.last_rejection = f"group {late.group!r} seq {block.seq}: {exc}"
            self._unrecorded(block)
            return
        self.n_late += 1

    def gap(self, gap: DataGap) -> None:
        self.event(gap.to_event())

    def event(self, event: Event) -> None:
        if self.error is not None:
            self.n_unrecorded_events += 1
            return
        try:
            self._rec.write_event(event)
        except OSError as exc:
            self._fail(exc, event.t_ns)
            self.n_unrecorded_events += 1
            return
        self.n_events += 1

    def set_start_utc(self, start_utc: str) -> None:
        """Record the UTC of data time 0 (learnt from the first data: see
        :attr:`Monitor.start_utc`)."""
        import dataclasses
        from pathlib import Path

        meta = self.metadata or FlightMetadata(Path(self.output).stem, source="monitor")
        self.metadata = dataclasses.replace(meta, start_utc=start_utc)
        if self.error is None:
            try:
                self._rec.update_metadata(self.metadata)
            except OSError as exc:
                self._fail(exc, None)

    def tick(self) -> None:
        """Flush what has waited a second (call when no data arrives)."""
        if self.error is None:
            try:
                self._rec.tick()
            except OSError as exc:
                self._fail(exc, None)

    def close(self) -> None:
        """Close the file (its index and footer); a failure is kept in :attr:`error`."""
        try:
            self._rec.close()
        except OSError as exc:
            self._fail(exc, None)

    def summary(self) -> str:
        """One line: what was recorded, and what was not."""
        text = f"{self.output} ({self.n_samples} samples"
        if self.n_late:
            text += f", {self.n_late} late block(s)"
        text += ")"
        if self.error is not None:
            t = "" if self.error_t_ns is None else f" at t = {self.error_t_ns / 1e9:.1f} s"
            text += (f"; RECORDING FAILED{t}: {self.error}; {self.n_unrecorded_samples} "
                     f"samples and {self.n_unrecorded_events} events not recorded")
        elif self.n_rejected_blocks:
            text += (f"; {self.n_rejected_blocks} block(s) not recorded "
                     f"({self.n_unrecorded_samples} samples; last: {self.last_rejection})")
        return text


def receive_to_recording(host: str, port: int, output: str, *, duration_s: float | None = None,
                         idle_timeout_s: float | None = None, flight_id: str | None = None,
                         announce: Callable[[tuple[str, int]], None] | None = None,
                         stop=None, **receiver_options) -> ReceiveReport:
    """Listen on ``host:port`` and record every accepted sample and every gap.

    Stops after ``duration_s``, after ``idle_timeout_s`` without datagrams (once data has
    started), when ``stop`` (a ``threading.Event``) is set, or on Ctrl-C; the recording is
    closed cleanly in every case.
    """
    rx = UdpReceiver(port, host, **receiver_options)
    meta = FlightMetadata(flight_id or "udp", source=f"udp://{host}:{rx.address[1]}")
    rec = LinkRecorder(output, metadata=meta, receiver=rx)
    src = UdpSource(rx, duration_s=duration_s, idle_timeout_s=idle_timeout_s, on_gap=rec.gap,
                    on_late=rec.late, stop=stop)
    if announce:
        announce(rx.address)
    try:
        for block in src:
            rec.record(block)
    except KeyboardInterrupt:
        pass  # the operator ended the recording; close it properly below
    finally:
        rec.close()
        rx.close()
    return ReceiveReport(output, rx.stats, rec.n_blocks, rec.n_samples, rec.n_late,
                         tuple(src.gaps))
