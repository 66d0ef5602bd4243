"""The streaming contract every detector follows, and the state they share.

A detector takes one block at a time (``process(block, mask) -> list[Event]``), keeps
bounded state, never looks ahead, and exposes its current estimates as properties;
``finish()`` ends the stream (closes open intervals). Results must not depend on how the
stream is cut into blocks: filters carry their state, decisions are taken on the sample
grid, and values from other channel groups are looked up by time in the shared
:class:`FlightContext` (an event that needs a value not yet received waits for it).
"""

from __future__ import annotations

import math
from bisect import bisect_left
from collections import deque
from dataclasses import dataclass, fields
from typing import Mapping, Protocol

import numpy as np
from scipy import signal

from ._filters import sosfilt_cols
from .blocks import Block
from .errors import ConfigError
from .events import Event

__all__ = ["Detector", "FlightContext", "StreamFilter", "TimeSeriesBuffer", "ExcitationLog",
           "config_from", "FLIGHT_KEYS"]

#: Flight-data channels the context keeps (channel name -> event value name, unit).
FLIGHT_KEYS = {"nz_g": ("nz", "g"), "mach": ("mach", "1"), "cas_kt": ("cas", "kt"),
               "altitude_ft": ("altitude", "ft"), "dynamic_pressure_pa": ("q", "Pa")}


class Detector(Protocol):
    """What the pipeline calls."""

    name: str

    def process(self, block: Block, mask: np.ndarray | None) -> list[Event]: ...

    def finish(self) -> list[Event]: ...


def config_from(cls, data: Mapping | None, where: str):
    """Build the frozen config dataclass ``cls`` from a mapping, rejecting unknown keys."""
    data = dict(data or {})
    allowed = {f.name for f in fields(cls)}
    extra = sorted(set(data) - allowed)
    if extra:
        raise ConfigError(f"{where}: unknown key(s) {extra}; allowed: {sorted(allowed)}")
    try:
        return cls(**data)
    except (TypeError, ValueError) as exc:
        raise ConfigError(f"{where}: {exc}") from None


def require(checks) -> None:
    """Raise one :class:`ConfigError` listing every ``(ok, message)`` that is not ok; the
    messages carry the offending values (``config_from`` adds where they came from)."""
    bad = [msg for ok, msg in checks if not ok]
    if bad:
        raise ConfigError("; ".join(bad))


class StreamFilter:
    """An SOS filter over the columns of successive blocks, state carried between calls
    (started in steady state at the first sample, restarted by :meth:`reset`). Equal to
    ``scipy.signal.sosfilt`` with that state, compiled (see ``_filters``)."""

    def __init__(self, sos: np.ndarray, n_channels: int):
        self.sos = np.ascontiguousarray(sos, dtype=float)
        # sosfilt normalises a0; the compiled loop assumes it
        self.sos = self.sos / self.sos[:, 3:4]
        self.n = n_channels
        self._zi = None
        self._zi_unit = signal.sosfilt_zi(self.sos)

    def reset(self) -> None:
        self._zi = None

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(np.asarray(x, dtype=float).reshape(len(x), self.n))
        if not len(x):
            return x.copy()
        if self._zi is None:
            first = np.nan_to_num(x[0])
            self._zi = np.ascontiguousarray(self._zi_unit[:, :, None] * first[None, None, :])
        return sosfilt_cols(self.sos, x, self._zi)


class TimeSeriesBuffer:
    """Recent (t_ns, value) pairs of one quantity, bounded in time, with interpolation."""

    def __init__(self, keep_ns: int = 120_000_000_000):
        self.t: deque[int] = deque()
        self.v: deque[float] = deque()
        self.keep_ns = keep_ns

    @property
    def latest_ns(self) -> int | None:
        return self.t[-1] if self.t else None

    def extend(self, t_ns: np.ndarray, values: np.ndarray) -> None:
        """Append samples (later than those held). What was older than ``keep_ns`` before
        this call is dropped: a block is kept whole until the next one, so events looked up
        in it do not depend on how long the blocks are (a whole flight in one block)."""
        t_ns = np.asarray(t_ns)
        if not len(t_ns):
            return
        horizon = (self.t[-1] - self.keep_ns) if self.t else None
        if (not self.t or t_ns[0] > self.t[-1]) and (len(t_ns) < 2 or np.all(np.diff(t_ns) > 0)):
            self.t.extend(t_ns.tolist())
            self.v.extend(np.asarray(values, dtype=float).tolist())
        else:
            for t, v in zip(t_ns.tolist(), values.tolist()):
                if self.t and t <= self.t[-1]:
                    continue  # out of order or repeated: keep the first
                self.t.append(t)
                self.v.append(v)
        while horizon is not None and self.t and self.t[0] < horizon:
            self.t.popleft()
            self.v.popleft()

    #: Outside the stored range, the nearest end is used this far (a sample period or two
    #: of a slow series); further out the value is not known.
    REACH_NS = 100_000_000

    def at(self, t_ns: int) -> float:
        """Linear interpolation; the nearest end within :attr:`REACH_NS` outside the stored
        range; NaN further out or if empty."""
        if not self.t:
            return math.nan
        t, v = self.t, self.v
        if t_ns <= t[0]:
            return v[0] if t[0] - t_ns <= self.REACH_NS else math.nan
        if t_ns >= t[-1]:
            return v[-1] if t_ns - t[-1] <= self.REACH_NS else math.nan
        i = bisect_left(t, t_ns)
        t0, t1 = t[i - 1], t[i]
        w = (t_ns - t0) / (t1 - t0)
        return v[i - 1] + w * (v[i] - v[i - 1])


class ExcitationLog:
    """Intervals where a known excitation (the FCS command channel) was active.

    Activity runs closer than ``merge_s`` are one excitation, whether they arrive in one
    block or several, so the intervals do not depend on how the stream is cut. Bounded in
    time: intervals that ended more than ``keep_s`` before the previous call's latest are
    dropped (longer than any detector looks back); the intervals of one block are all kept
    until the next, so a whole flight in one block sees every excitation.
    """

    def __init__(self, merge_s: float = 0.2, keep_s: float = 600.0):
        self.merge_ns = int(merge_s * 1e9)
        self.keep_ns = int(keep_s * 1e9)
        self.intervals: list[list[int]] = []  # [start, end] (ns), time order

    def note(self, t_ns: np.ndarray, command: np.ndarray) -> None:
        """Record the samples where ``command`` is non-zero."""
        if self.intervals:
            horizon = self.intervals[-1][1] - self.keep_ns
            while self.intervals and self.intervals[0][1] < horizon:
                self.intervals.pop(0)
        on = np.abs(np.nan_to_num(np.asarray(command, dtype=float))) > 1e-6
        if not on.any():
            return
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            t_on, t_off = int(t_ns[a]), int(t_ns[b - 1])
            if self.intervals and t_on <= self.intervals[-1][1] + self.merge_ns:
                self.intervals[-1][1] = max(self.intervals[-1][1], t_off)
            else:
                self.intervals.append([t_on, t_off])

    def overlaps(self, t0_ns: int, t1_ns: int, ringdown_s: float) -> bool:
        """Whether an excitation, or its ``ringdown_s`` after it, touches [t0, t1]."""
        ring = int(ringdown_s * 1e9)
        return any(a <= t1_ns and t0_ns <= b + ring for a, b in self.intervals)


@dataclass
class _Wait:
    t_ns: int
    build: object  # callable(context) -> Event
    needs: tuple[str, ...]
    known_ns: int  # when the event was known (a hold is measured from here)


class FlightContext:
    """Flight data, hinge-moment state and excitation, looked up by time.

    Detectors that need another group's value at time t queue the event with
    :meth:`when_available`; it is emitted once every needed series has data past t (or at
    the end of the stream), so the result does not depend on the order in which the
    groups' blocks arrive.
    """

    def __init__(self, expected: set[str] | None = None, max_hold_s: float | None = None) -> None:
        """
        Parameters
        ----------
        expected : set of str, optional
            Series the stream carries or a detector publishes: an event waits only for
            those (None: for all it names).
        max_hold_s : float, optional
            Longest an event is held (in stream time after it was known) for a value of
            another group. None: until the value arrives or the stream ends; the result
            then does not depend on how the groups' blocks interleave (replay, screening).
            A live monitor sets a short hold (0.5 s) so that an alarm never waits for a
            lagging or lost telemetry group; the event then carries what had arrived.
        """
        self.series: dict[str, TimeSeriesBuffer] = {}
        self._waiting: list[_Wait] = []
        self.expected = expected
        self._hold_ns = None if max_hold_s is None else int(max_hold_s * 1e9)
        self._now_ns: int | None = None  # latest stream time seen in any group
        self._first_above: dict[tuple[str, float], int | None] = {}
        #: True while the events of the stream's end are built (everything has arrived);
        #: a builder can tell a held-too-long event (data still to come) from the end.
        self.finalising = False

    def watch_level(self, name: str, level: float) -> None:
        """Remember the first time series ``name`` reaches ``level`` (the take-off, when
        dynamic pressure passes the ground threshold), however far back it lies."""
        self._first_above.setdefault((name, float(level)), None)

    def first_above(self, name: str, level: float) -> int | None:
        """First time ``name`` reached ``level`` (see :meth:`watch_level`), or None."""
        return self._first_above.get((name, float(level)))

    @property
    def live(self) -> bool:
        """Whether events are held only briefly (``max_hold_s`` given): a live monitor."""
        return self._hold_ns is not None

    @property
    def now_ns(self) -> int | None:
        """Latest stream time noted (see :meth:`note_time`)."""
        return self._now_ns

    def note_time(self, t_ns: int) -> None:
        """The stream has reached ``t_ns`` (in any group, whether or not its channels are
        kept here): holds are measured against it."""
        if self._now_ns is None or t_ns > self._now_ns:
            self._now_ns = int(t_ns)

    def buffer(self, name: str) -> TimeSeriesBuffer:
        if name not in self.series:
            self.series[name] = TimeSeriesBuffer()
        return self.series[name]

    def update(self, name: str, t_ns: np.ndarray, values: np.ndarray) -> None:
        for (n, level), t_first in self._first_above.items():
            if n == name and t_first is None and len(values):
                above = np.asarray(values, dtype=float) >= level
                if above.any():
                    self._first_above[(n, level)] = int(np.asarray(t_ns)[np.argmax(above)])
        self.buffer(name).extend(t_ns, values)

    def value(self, name: str, t_ns: int) -> float:
        """``name`` at ``t_ns`` (interpolated); NaN where it has no data near that time
        (never a stale value carried forward)."""
        return self.series[name].at(t_ns) if name in self.series else math.nan

    def covers(self, name: str, t_ns: int) -> bool:
        b = self.series.get(name)
        return b is not None and b.latest_ns is not None and b.latest_ns >= t_ns

    def when_available(self, t_ns: int, needs: tuple[str, ...], build,
                       known_ns: int | None = None) -> None:
        """Run ``build(context)`` once ``needs`` reach ``t_ns`` (see class doc); it returns
        an :class:`Event`, a list of them or None. ``known_ns``: when the event was known
        (its declaration; default ``t_ns``), from which the hold is measured."""
        if self.expected is not None:
            needs = tuple(n for n in needs if n in self.expected)
        self._waiting.append(_Wait(t_ns, build, needs, t_ns if known_ns is None else known_ns))

    def ready_events(self, final: bool = False) -> list[Event]:
        """Events whose needed values have arrived (all of them when ``final``). An event
        is not held longer than the hold (see ``max_hold_s``) in stream time: a telemetry
        group that stopped must not hold the alarms back."""
        if not self._waiting:
            return []
        latest = max((b.latest_ns for b in self.series.values() if b.latest_ns is not None),
                     default=self._now_ns)
        if self._now_ns is not None:
            latest = max(latest, self._now_ns)
        out, keep = [], []
        for w in self._waiting:
            ready = all(self.covers(n, w.t_ns) for n in w.needs)
            stale = (self._hold_ns is not None and latest is not None
                     and latest - w.known_ns > self._hold_ns)
            (out if final or ready or stale else keep).append(w)
        self._waiting = keep
        events = []
        self.finalising = final
        for w in out:  # a builder returns an event, several, or None (no event after all)
            built = w.build(self)
            if isinstance(built, list):
                events += built
            elif built is not None:
                events.append(built)
        return events
