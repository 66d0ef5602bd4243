"""What the ground station shows, kept up to date by the monitor (no UI code here).

:class:`LiveState` is a monitor sink: it keeps the last ``window_s`` of every channel group,
the events, the LCO alarm latch (an alarm stays until the operator acknowledges it), the
operator's test-point marks and the latest :class:`MonitorStatus` (guidance, modal
estimates, link health). The dashboard reads it through thread-safe snapshots; everything
here is testable without a browser.
"""

from __future__ import annotations

import math
import threading
import warnings
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .blocks import Block, concat_blocks
from .events import Event, EventKind, Severity

__all__ = ["LiveState", "MonitorStatus", "Alarm", "Mark"]


@dataclass(frozen=True)
class MonitorStatus:
    """The monitor's state after a block: data time, guidance per hinge-moment gauge,
    latest modal estimates, link statistics, sink drops, and the wall-clock delay from the
    block's arrival to this snapshot."""

    t_ns: int
    guidance: dict = field(default_factory=dict)   # channel -> zero_crossing.Guidance
    modal: dict = field(default_factory=dict)      # mode -> modal_tracker.ModalEstimate
    link: object | None = None                     # udp.LinkStats
    n_blocks: int = 0
    n_samples: int = 0
    sink_drops: dict = field(default_factory=dict)
    arrival_wall_s: float = 0.0                    # time.monotonic() when the block came
    #: Link delay of the latest block beyond the smallest seen (arrival wall time minus
    #: data time, per group, over the last ``Monitor.delay_window`` blocks): the sender and
    #: ground clocks are not synchronised, so the delay is known above its floor only.
    delay_s: float = 0.0
    delay_p95_s: float = 0.0
    #: Why the recording stopped (None while it works) and the samples not recorded since.
    recording_error: str | None = None
    unrecorded_samples: int = 0
    ended: bool = False  # the source has ended (the monitor's last status)
    start_utc: str = ""        # UTC of data time 0 (ISO 8601), "" when the source has none
    start_utc_from: str = ""   # "recording", "packets" or "ground receipt"
    modal_running: bool = False    # the modal tracker runs on this stream
    modal_configured: bool = False  # a [modal] configuration was given


@dataclass(frozen=True)
class Alarm:
    """An LCO (or divergent oscillation) onset not yet acknowledged."""

    event: Event
    acknowledged: bool = False


@dataclass(frozen=True)
class Mark:
    """A test-point mark set by the operator at a data time."""

    t_ns: int
    label: str


class LiveState:
    """Monitor sink holding the recent flight for the dashboard.

    Parameters
    ----------
    window_s : float
        Data kept per group (the longest strip-chart window).
    max_events : int
        Events kept (the event log); older ones stay in the recording.
    """

    name = "dashboard"

    def __init__(self, window_s: float = 120.0, max_events: int = 5000):
        self.window_ns = int(window_s * 1e9)
        self._lock = threading.Lock()
        self._groups: dict[str, deque] = {}
        self._pending: dict[str, list[Block]] = {}
        self._events: deque = deque(maxlen=max_events)
        self._alarms: list[Alarm] = []
        self._marks: list[Mark] = []
        self._status: MonitorStatus | None = None
        self._latest_ns: int | None = None
        self.n_events = 0
        self.version = 0  # bumped on every change: a view redraws only when it moved
        self.epoch = 0    # bumped when time goes back (a replay seek, a sender restart)
        #: Called with an Event for each operator action (a test-point mark, an alarm
        #: acknowledged), e.g. ``Monitor.inject``, so that the recording holds them.
        self.on_operator = None
        self._group_end: dict[str, int] = {}
        self._extents: dict[int, tuple] = {}  # id(stored chunk) -> (column minima, maxima)

    # -- sink ---------------------------------------------------------------------------

    #: Contiguous packets are joined into chunks of this length: the dashboard then reads a
    #: few hundred chunks per window, not thousands of datagram-sized blocks.
    CHUNK_NS = 250_000_000

    def blocks(self, blocks: list[Block]) -> None:
        with self._lock:
            for b in blocks:
                if b.t0_ns < self._group_end.get(b.group, b.t0_ns) - 1:
                    # time went back: the window starts again. Events and marks stay (the
                    # log says what was played); an alarm raised later than the new time
                    # is withdrawn, as it would be raised again when its data comes
                    self._groups.clear()
                    self._extents.clear()
                    self._pending.clear()
                    self._group_end.clear()
                    self._latest_ns = None
                    self._alarms = [a for a in self._alarms if a.event.t_ns <= b.t0_ns]
                    self.epoch += 1
                self._group_end[b.group] = b.end_ns
                pend = self._pending.setdefault(b.group, [])
                if pend and not (abs(b.t0_ns - pend[-1].end_ns) <= 1
                                 and b.channels == pend[-1].channels
                                 and b.rate_hz == pend[-1].rate_hz
                                 and b.data.dtype == pend[-1].data.dtype):
                    self._store(b.group)
                    pend = self._pending.setdefault(b.group, [])
                pend.append(b)
                if pend[-1].end_ns - pend[0].t0_ns >= self.CHUNK_NS:
                    self._store(b.group)
                if self._latest_ns is None or b.end_ns > self._latest_ns:
                    self._latest_ns = b.end_ns
            self.version += 1

    def _store(self, group: str) -> None:
        pend = self._pending.pop(group, [])
        if not pend:
            return
        dq = self._groups.setdefault(group, deque())
        chunk = concat_blocks(pend)
        dq.append(chunk)
        with np.errstate(invalid="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # an all-NaN column
            self._extents[id(chunk)] = (np.nanmin(chunk.data, axis=0),
                                        np.nanmax(chunk.data, axis=0))
        while dq and dq[0].end_ns < dq[-1].end_ns - self.window_ns:
            self._extents.pop(id(dq.popleft()), None)

    def _held(self, group: str) -> list[Block]:
        return list(self._groups.get(group, ())) + list(self._pending.get(group, ()))

    def events(self, events: list[Event]) -> None:
        with self._lock:
            for e in events:
                self._events.append(e)
                self.n_events += 1
                if e.kind == EventKind.LCO_ONSET:
                    self._alarms.append(Alarm(e))
            self.version += 1

    def status(self, status: MonitorStatus) -> None:
        with self._lock:
            self._status = status
            self.version += 1

    def close(self) -> None:
        pass

    # -- operator -----------------------------------------------------------------------

    def acknowledge(self) -> int:
        """Acknowledge every standing alarm; returns how many were standing."""
        with self._lock:
            n = sum(not a.acknowledged for a in self._alarms)
            self._alarms = [Alarm(a.event, True) for a in self._alarms]
            self.version += 1
            t = self._latest_ns
        if n and t is not None:
            self._tell(Event(EventKind.NOTE, t, "operator", Severity.INFO, (),
                             f"LCO alarm acknowledged by the operator ({n} standing)"))
        return n

    def mark(self, label: str) -> Mark | None:
        """A test-point mark at the latest data time (None before any data)."""
        with self._lock:
            if self._latest_ns is None:
                return None
            m = Mark(self._latest_ns, label)
            self._marks.append(m)
            self.version += 1
        self._tell(Event(EventKind.TEST_POINT, m.t_ns, "operator", Severity.INFO, (),
                         f"test-point mark: {label}"))
        return m

    def _tell(self, event: Event) -> None:
        if self.on_operator is not None:
            self.on_operator(event)

    # -- reading ------------------------------------------------------------------------

    @property
    def latest_ns(self) -> int | None:
        return self._latest_ns

    @property
    def alarm(self) -> Alarm | None:
        """The latest standing (unacknowledged) alarm."""
        with self._lock:
            standing = [a for a in self._alarms if not a.acknowledged]
            return standing[-1] if standing else None

    @property
    def marks(self) -> list[Mark]:
        with self._lock:
            return list(self._marks)

    @property
    def latest_status(self) -> MonitorStatus | None:
        return self._status

    def event_list(self) -> list[Event]:
        with self._lock:
            return list(self._events)

    def channels(self) -> dict[str, str]:
        """Channel -> group of the data held."""
        with self._lock:
            out = {}
            for g in set(self._groups) | set(self._pending):
                held = self._held(g)
                if held:
                    out.update({ch: g for ch in held[-1].channels})
            return out

    def series(self, channel: str, since_ns: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(t_ns, values) of ``channel`` held, from ``since_ns`` on; gaps between blocks
        are kept as a NaN sample so that a chart breaks its line there."""
        with self._lock:
            held = next((h for h in (self._held(g) for g in set(self._groups) | set(self._pending))
                         if h and channel in h[-1].channels), None)
            if held is None:
                return np.zeros(0, np.int64), np.zeros(0)
            blocks = [b for b in held if since_ns is None or b.end_ns > since_ns]
        blocks = [b for b in blocks if channel in b.channels]
        if not blocks:
            return np.zeros(0, np.int64), np.zeros(0)
        # times of all blocks at once (a per-block times_ns() costs more than the data)
        ns = np.array([b.n_samples for b in blocks])
        t0 = np.array([b.t0_ns for b in blocks], dtype=np.int64)
        step = np.array([1e9 / b.rate_hz for b in blocks])
        first = np.concatenate([[0], np.cumsum(ns)[:-1]])
        k = np.arange(int(ns.sum())) - np.repeat(first, ns)
        t = np.repeat(t0, ns) + np.round(k * np.repeat(step, ns)).astype(np.int64)
        y = np.concatenate([np.asarray(b.data[:, b.channels.index(channel)], dtype=float)
                            for b in blocks])
        # a gap between blocks: one NaN sample so that a chart breaks its line there
        ends = t0 + np.round(ns * step).astype(np.int64)
        gap = np.flatnonzero(t0[1:] > ends[:-1] + 0.5 * step[1:])
        if len(gap):
            at = first[gap + 1]
            t = np.insert(t, at, ends[gap])
            y = np.insert(y, at, np.nan)
        if since_ns is not None:
            keep = t >= since_ns
            t, y = t[keep], y[keep]
        return t, y

    def extent(self, channel: str, since_ns: int | None = None) -> tuple[float, float] | None:
        """(min, max) of ``channel`` over the data held from about ``since_ns`` on (whole
        0.25 s chunks: cheap enough for every dashboard update; a chart's y range, not a
        measurement), or None when there is none."""
        with self._lock:
            group = next((g for g in set(self._groups) | set(self._pending)
                          if any(channel in b.channels for b in self._held(g)[-1:])), None)
            if group is None:
                return None
            lo, hi = math.inf, -math.inf
            for b in self._groups.get(group, ()):
                if since_ns is not None and b.end_ns <= since_ns or channel not in b.channels:
                    continue
                mn, mx = self._extents[id(b)]
                j = b.channels.index(channel)
                lo, hi = min(lo, mn[j]), max(hi, mx[j])
            for b in self._pending.get(group, ()):
                if channel in b.channels and (since_ns is None or b.end_ns > since_ns):
                    col = np.asarray(b.data[:, b.channels.index(channel)], dtype=float)
                    if np.isfinite(col).any():
                        lo, hi = min(lo, np.nanmin(col)), max(hi, np.nanmax(col))
        return (float(lo), float(hi)) if math.isfinite(lo) and math.isfinite(hi) else None

    def gaps(self) -> list[tuple[int, int]]:
        """Data gaps between blocks (start, end ns) among the events held."""
        with self._lock:
            return [(e.t_ns, e.t_end_ns) for e in self._events
                    if e.kind == EventKind.DATA_GAP and e.t_end_ns is not None]
