"""The live monitor: one block source through the detector pipeline into several sinks.

The ingest loop takes each block from the source (UDP, a simulated flight or a replay: one
source protocol), records it (the recorder is called in the loop and never drops), runs the
detectors and hands the block and the new events to the other sinks (dashboard, Rerun).
Each of those runs on its own thread behind a bounded queue (:class:`QueuedSink`): a slow
sink never stalls ingest or detection; what does not fit is dropped and counted, and the
counts are shown (:attr:`Monitor.sink_drops`). A block that makes a detector fail becomes a
CAUTION event and the loop goes on: the monitor does not die on bad data.
"""

from __future__ import annotations

import queue
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Iterable, Protocol

import numpy as np

from .blocks import Block
from .events import Event, EventKind, Severity
from .errors import ConfigError
from .pipeline import Pipeline, PipelineConfig

__all__ = ["Sink", "QueuedSink", "Monitor", "MonitorReport", "LIVE_HOLD_S", "open_source",
           "link_delay_excess",
           "stream_scenario", "send_all", "RerunSink", "ConsolePulse"]

#: How long a live event waits for another telemetry group's values. Longer than the slow
#: group's packets (0.1 s from ``SimulatorSource``, up to 1 s from a real encoder), so that
#: events carry their flight condition; an LCO alarm waits only for the fast group.
LIVE_HOLD_S = 2.0


def link_delay_excess(pairs: np.ndarray, pace: float = 1.0) -> np.ndarray:
    """Link delay of each block above the smallest, from ``(arrival wall s, data end s)``
    rows: arrival minus data time at the stream's pace (``pace`` times real time: 1 for a
    live link, a replay's own speed), less its minimum. The sender and ground clocks are
    not synchronised, so only the excess is known; a delay that grows shows as it grows."""
    lag = pairs[:, 0] - pairs[:, 1] / pace
    return lag - lag.min()


class Sink(Protocol):
    """What the monitor feeds: blocks as they arrive, events as they are raised."""

    name: str

    def blocks(self, blocks: list[Block]) -> None: ...

    def events(self, events: list[Event]) -> None: ...

    def close(self) -> None: ...


class QueuedSink:
    """A sink on its own thread behind bounded queues.

    Blocks beyond ``max_blocks`` waiting are dropped (counted in :attr:`dropped_blocks`);
    events have their own, larger queue (an alarm must not be lost behind samples) and are
    dropped only beyond ``max_events`` (counted in :attr:`dropped_events`). A sink that
    raises is stopped and its error kept in :attr:`error`; the monitor goes on.
    """

    def __init__(self, sink: Sink, *, max_blocks: int = 400, max_events: int = 10000):
        self.sink = sink
        self.name = getattr(sink, "name", type(sink).__name__)
        self._blocks: queue.Queue = queue.Queue(max_blocks)
        self._events: queue.Queue = queue.Queue(max_events)
        self._wake = threading.Event()
        self._status = None          # only the latest status matters: one slot, no queue
        self._status_lock = threading.Lock()
        self._stop = False
        self.dropped_blocks = 0
        self.dropped_events = 0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name=f"sink-{self.name}", daemon=True)
        self._thread.start()

    @staticmethod
    def _offer(q: queue.Queue, items) -> int:
        """Queue what fits; returns how many did not."""
        dropped = 0
        for item in items:
            try:
                q.put_nowait(item)
            except queue.Full:
                dropped += 1
        return dropped

    def put_blocks(self, blocks: list[Block]) -> None:
        self.dropped_blocks += self._offer(self._blocks, blocks)
        self._wake.set()

    def put_events(self, events: list[Event]) -> None:
        self.dropped_events += self._offer(self._events, events)
        if events:
            self._wake.set()

    def put_status(self, status) -> None:
        """Replace the pending status (if the sink takes one)."""
        if not hasattr(self.sink, "status"):
            return
        with self._status_lock:
            self._status = status
        self._wake.set()

    def _drain(self, q: queue.Queue) -> list:
        out = []
        while True:
            try:
                out.append(q.get_nowait())
            except queue.Empty:
                return out

    def _run(self) -> None:
        while True:
            self._wake.wait(0.25)
            self._wake.clear()
            ev, bl = self._drain(self._events), self._drain(self._blocks)
            with self._status_lock:
                st, self._status = self._status, None
            if self.error is None:
                try:
                    if ev:
                        self.sink.events(ev)
                    if bl:
                        self.sink.blocks(bl)
                    if st is not None:
                        self.sink.status(st)
                except Exception as exc:  # a failing view must not take the monitor down
                    self.error = exc
            if self._stop and self._events.empty() and self._blocks.empty() \
                    and self._status is None:
                return

    def close(self, timeout_s: float = 30.0) -> None:
        """Deliver what is queued, then close the sink."""
        self._stop = True
        self._wake.set()
        self._thread.join(timeout_s)
        if self.error is None:
            try:
                self.sink.close()
            except Exception as exc:  # reported in the monitor's summary, not raised
                self.error = exc


@dataclass(frozen=True)
class MonitorReport:
    """What one monitor run did."""

    recording: str | None
    n_blocks: int
    n_samples: int
    n_recorded_samples: int
    events: tuple[Event, ...]
    sink_drops: dict = field(default_factory=dict)   # sink -> (blocks, events) dropped
    sink_errors: dict = field(default_factory=dict)  # sink -> message
    detector_errors: int = 0
    wall_s: float = 0.0
    link: object | None = None  # LinkStats of a UDP source
    #: The recorder's one line (what was recorded and, when it failed, what was not).
    recording_summary: str | None = None
    monitor_errors: int = 0     # blocks the monitor itself failed on (each an event)

    def __str__(self) -> str:
        kinds: dict[str, int] = {}
        for e in self.events:
            kinds[e.kind.value] = kinds.get(e.kind.value, 0) + 1
        lines = [f"monitored {self.n_blocks} blocks ({self.n_samples} samples) in "
                 f"{self.wall_s:.1f} s; {len(self.events)} events "
                 f"({', '.join(f'{k} {v}' for k, v in sorted(kinds.items()))})"]
        if self.recording_summary:
            lines.append(f"recording: {self.recording_summary}")
        elif self.recording:
            lines.append(f"recording: {self.recording} ({self.n_recorded_samples} samples)")
        for name, (b, e) in self.sink_drops.items():
            if b or e:
                lines.append(f"sink {name}: dropped {b} blocks, {e} events")
        for name, msg in self.sink_errors.items():
            lines.append(f"sink {name}: stopped on error: {msg}")
        if self.detector_errors:
            lines.append(f"detector errors: {self.detector_errors} (see the events)")
        if self.monitor_errors:
            lines.append(f"monitor errors: {self.monitor_errors} block(s) (see the events)")
        if self.link is not None:
            lines.append(f"link: {self.link}")
        return "\n".join(lines)


class Monitor:
    """Source -> recorder + pipeline -> sinks (see module docstring).

    Parameters
    ----------
    source : block source
        ``UdpSource``, ``SimulatorSource`` or ``RecordingSource``. For a UDP source the
        channels are learnt from the sender's layouts: the pipeline is built at the first
        data block (the sender announces every group before data).
    config : PipelineConfig, optional
    recorder : LinkRecorder, optional
        Records every block and every event (and, for UDP, late packets and gaps).
    sinks : iterable of Sink
        Each is wrapped in a :class:`QueuedSink`.
    max_hold_s : float
        See :data:`LIVE_HOLD_S`; None: replay semantics (events wait for their values).
    on_event : callable, optional
        Called with each event as it is raised (the CLI prints them).
    """

    def __init__(self, source, *, config: PipelineConfig | None = None, recorder=None,
                 sinks: Iterable[Sink] = (), max_hold_s: float | None = LIVE_HOLD_S,
                 on_event=None):
        self.source = source
        self.config = config
        self.recorder = recorder
        self.sinks = [s if isinstance(s, QueuedSink) else QueuedSink(s) for s in sinks]
        self.max_hold_s = max_hold_s
        self.on_event = on_event
        self._pub_lock = threading.RLock()  # the ingest loop and inject() publish
        self._closed = False
        self._last_end: dict[str, int] = {}
        self.status_every_s = 0.05  # wall time between status snapshots to the sinks
        self.delay_window = 2000    # blocks per group behind the link-delay figures
        #: A gap in a group's data time longer than this restarts its delay floor (ns).
        self.delay_restart_gap_ns = 500_000_000
        self._last_arrival = 0.0
        self._delays: dict[str, deque] = {}
        self.pipeline: Pipeline | None = None
        self.events: list[Event] = []
        self.n_blocks = 0
        self.n_samples = 0
        self.detector_errors = 0
        self.monitor_errors = 0
        self._config_refused: tuple | None = None  # (channels, why) the config was refused
        self._recording_failure_told = False
        if recorder is not None and hasattr(source, "on_gap"):
            source.on_gap = self._on_gap
            source.on_late = recorder.late
        self.n_seeks = 0
        if hasattr(source, "on_seek"):
            source.on_seek = self._on_seek
        meta = getattr(source, "metadata", None)
        #: UTC of data time 0 (ISO 8601): from the source's metadata, else for a live link
        #: the packets' own epoch times or the ground's receipt of the first data.
        self.start_utc: str = getattr(meta, "start_utc", "") or ""
        self.start_utc_from = "recording" if self.start_utc else ""

    @property
    def sink_drops(self) -> dict[str, tuple[int, int]]:
        return {s.name: (s.dropped_blocks, s.dropped_events) for s in self.sinks}

    def _on_gap(self, gap) -> None:
        ev = gap.to_event()
        self.recorder.gap(gap)
        self._publish([ev], record=False)

    def _check_recording(self, t_ns: int) -> None:
        """Say once, loudly, that the recording failed: detection and alarms go on."""
        rec = self.recorder
        err = getattr(rec, "error", None)
        if err is None or self._recording_failure_told:
            return
        self._recording_failure_told = True
        t = getattr(rec, "error_t_ns", None)
        self._publish([Event(EventKind.LINK, int(t if t is not None else t_ns), "recorder",
                             Severity.WARNING, (), f"RECORDING FAILED ({err}): detection and "
                             f"alarms go on; samples from here are not recorded (counted)")],
                      record=False)

    def inject(self, event: Event) -> bool:
        """An event from another thread (the operator's test-point marks and alarm
        acknowledgements from the dashboard): recorded and shown at once, like a
        detector's, also while no data comes. Returns False once the monitor has closed
        its recording (the event could not be recorded)."""
        with self._pub_lock:
            if self._closed:
                return False
            self._publish_locked([event])
            return True

    def _restart_detectors(self, t_ns: int, why: str) -> None:
        # detector state (filters, crossings, modal fits) does not carry across a jump back
        # in time: the played segment is closed, the detectors restart, the log says so
        if self.pipeline is not None:
            self._publish(self.pipeline.finish())
            self.pipeline = None
        self._delays.clear()  # data time jumped: the delay floor starts again
        self._last_end.clear()
        self._publish([Event(EventKind.NOTE, int(t_ns), "monitor", Severity.INFO, (),
                             f"{why}: detectors restarted (their state does not carry "
                             f"across a jump in time)")])

    def _on_seek(self, t_ns: int) -> None:
        self.n_seeks += 1
        self._restart_detectors(t_ns, f"replay seek to t = {t_ns / 1e9:.1f} s")

    def _publish(self, events: list[Event], record: bool = True) -> None:
        if events:
            with self._pub_lock:
                self._publish_locked(events, record)

    def _publish_locked(self, events: list[Event], record: bool = True) -> None:
        self.events += events
        if record and self.recorder is not None:
            for e in events:
                self.recorder.event(e)
        for s in self.sinks:
            s.put_events(events)
        if self.on_event is not None:
            for e in events:
                self.on_event(e)

    def _detect(self, block: Block) -> list[Event]:
        if self.pipeline is None:
            reg = self.source.registry
            names = tuple(sorted(s.name for s in reg))
            if self._config_refused is not None and self._config_refused[0] == names:
                return []  # said once; tried again when the stream's channels change
            try:
                self.pipeline = Pipeline(reg, self.config, max_hold_s=self.max_hold_s)
            except ConfigError as exc:  # a configured channel the stream does not carry
                self._config_refused = (names, str(exc))
                return [Event(EventKind.LINK, block.t0_ns, "monitor", Severity.WARNING, (),
                              f"detectors not running: {exc}; every sample is still "
                              f"recorded (tried again when the stream's channels change)")]
        try:
            return self.pipeline.process(block)
        except Exception as exc:  # bad data must not stop the monitor: say it, go on
            self.detector_errors += 1
            return [Event(EventKind.LINK, block.t0_ns, "monitor", Severity.CAUTION,
                          block.channels[:1], f"detectors failed on a block of group "
                          f"{block.group!r} ({type(exc).__name__}: {exc}); block recorded, "
                          f"detection goes on")]

    def _pace(self) -> float:
        """How many times real time the source runs: a replay's or a simulation's own
        speed; 1 for a live link (a telemetry stream is real time)."""
        control = getattr(self.source, "control", None)
        if control is not None:
            return float(control.speed)
        speed = getattr(self.source, "_speed", None)
        return float(speed) if speed else 1.0

    def status(self, arrival_wall_s: float = 0.0, ended: bool = False):
        """The monitor's state now (see :class:`~telemetry_tools.live_state.MonitorStatus`)."""
        from .live_state import MonitorStatus

        p = self.pipeline
        guidance = {z.config.channel: z.guidance for z in (p.zero_crossing if p else [])
                    if z.guidance is not None}
        modal = p.modal.estimates if p is not None and p.modal is not None else {}
        t = p.context.now_ns if p is not None else None
        delay = p95 = 0.0
        for d in self._delays.values():
            excess = link_delay_excess(np.asarray(d), self._pace())
            delay = max(delay, float(excess[-1]))
            p95 = max(p95, float(np.percentile(excess, 95)))
        rec = self.recorder
        return MonitorStatus(t or 0, guidance, modal, getattr(self.source, "stats", None),
                             self.n_blocks, self.n_samples, self.sink_drops, arrival_wall_s,
                             delay, p95, getattr(rec, "error", None),
                             getattr(rec, "n_unrecorded_samples", 0), ended, self.start_utc,
                             self.start_utc_from, p is not None and p.modal is not None,
                             self.config is not None and self.config.modal is not None)

    def _learn_start_utc(self, block: Block) -> None:
        """A live link's first block gives the time of day: packets stamped in epoch ns
        (a time-code-fed encoder) are UTC already; else the ground's receipt time, less
        the data time (the link delay, a few ms, is not taken off)."""
        import datetime

        from .metadata import format_utc

        if block.t0_ns > 10**18:  # after 2001-09-09 in epoch ns: the encoder's own UTC
            self.start_utc, self.start_utc_from = "1970-01-01T00:00:00.000Z", "packets"
        else:
            now = datetime.datetime.now(datetime.timezone.utc)
            self.start_utc = format_utc(now - datetime.timedelta(microseconds=block.end_ns / 1e3))
            self.start_utc_from = "ground receipt"
        if self.recorder is not None and hasattr(self.recorder, "set_start_utc"):
            self.recorder.set_start_utc(self.start_utc)

    def _ingest(self, block: Block, arrival: float) -> None:
        """One block: recorded, detected, handed to the sinks."""
        if not self.start_utc and self.n_blocks == 0 and hasattr(self.source, "receiver"):
            self._learn_start_utc(block)
        self._last_arrival = arrival
        delays = self._delays.setdefault(block.group, deque(maxlen=self.delay_window))
        last = self._last_end.get(block.group)
        if last is not None and block.t0_ns > last + self.delay_restart_gap_ns:
            # a gap in the data (the sender paused, or skipped a stretch): arrival minus
            # data time has another offset from here; the delay is measured on data that
            # was sent, not across the pause
            delays.clear()
        delays.append((arrival, block.end_ns / 1e9))
        if self.recorder is not None:
            self.recorder.record(block)
            self._check_recording(block.t0_ns)
        self.n_blocks += 1
        self.n_samples += block.n_samples
        if last is not None and block.t0_ns < last - 1:
            self._restart_detectors(block.t0_ns, f"time went back in group "
                                    f"{block.group!r} ({last / 1e9:.3f} s -> "
                                    f"{block.t0_ns / 1e9:.3f} s: a sender restart)")
        self._last_end[block.group] = block.end_ns
        events = self._detect(block)
        for s in self.sinks:
            s.put_blocks([block])
        self._publish(events)

    def run(self, stop: threading.Event | None = None) -> MonitorReport:
        """Ingest until the source ends (or ``stop`` is set); close every sink."""
        t0 = time.perf_counter()
        last_status = 0.0
        try:
            for block in self.source:
                arrival = time.monotonic()
                try:
                    self._ingest(block, arrival)
                except Exception as exc:  # the monitor never dies on input: say it, go on
                    self.monitor_errors += 1
                    self._publish([Event(
                        EventKind.LINK, block.t0_ns, "monitor", Severity.CAUTION,
                        block.channels[:1], f"the monitor failed on a block of group "
                        f"{block.group!r} ({type(exc).__name__}: {exc}); it goes on")],
                        record=False)
                if arrival - last_status >= self.status_every_s:
                    last_status = arrival
                    st = self.status(arrival)
                    for s in self.sinks:
                        s.put_status(st)
                if stop is not None and stop.is_set():
                    break
            if self.pipeline is not None:
                self._publish(self.pipeline.finish())
            st = self.status(self._last_arrival, ended=True)
            for s in self.sinks:
                s.put_status(st)
        finally:
            with self._pub_lock:
                self._closed = True
                for s in self.sinks:
                    s.close()
                if self.recorder is not None:
                    self.recorder.close()
        rec = self.recorder
        return MonitorReport(
            rec.output if rec is not None else None, self.n_blocks,
            self.n_samples, rec.n_samples if rec is not None else 0,
            tuple(self.events), self.sink_drops,
            {s.name: f"{type(s.error).__name__}: {s.error}" for s in self.sinks if s.error},
            self.detector_errors, time.perf_counter() - t0, getattr(self.source, "stats", None),
            rec.summary() if hasattr(rec, "summary") else None, self.monitor_errors)


def open_source(spec: str, *, speed: float | None = 1.0, duration_s: float | None = None,
                idle_timeout_s: float | None = None, stop=None, idle_from_start: bool = False):
    """A block source from ``udp://HOST:PORT``, ``sim:SCENARIO`` or ``replay:FLIGHT.mcap``.

    ``speed`` paces simulated and replayed data (multiple of real time; None or 0: as fast
    as possible); UDP data comes at the sender's pace. A paced replay carries a
    :class:`~telemetry_tools.sources.ReplayControl` (``source.control``: pause, speed,
    seek). ``duration_s``: wall time for UDP, flight time for a simulation. Errors name
    the source and what to do.
    """
    from .errors import ConfigError, TransportError

    pace = speed if speed else None
    if spec.startswith("udp://"):
        from .sources import UdpSource
        from .udp import UdpReceiver, parse_udp_url

        host, port = parse_udp_url(spec)
        try:
            rx = UdpReceiver(port, host)
        except TransportError as exc:  # its message names the address and what to do
            raise TransportError(f"--source {spec}: {exc}") from None
        return UdpSource(rx, duration_s=duration_s, idle_timeout_s=idle_timeout_s, stop=stop,
                         idle_from_start=idle_from_start)
    if spec.startswith("sim:"):
        from simulator import load_scenario

        from .sources import SimulatorSource

        return SimulatorSource(load_scenario(spec[4:]), speed=pace, duration_s=duration_s)
    if spec.startswith("replay:"):
        from .sources import RecordingSource, ReplayControl

        # a paced replay can be paused, sped up and sought (the dashboard's replay controls)
        return RecordingSource(spec[7:], speed=pace,  # errors name the file and the fault
                               control=ReplayControl(pace) if pace else None)
    raise ConfigError(f"--source {spec!r}: write udp://HOST:PORT, sim:SCENARIO (see `lco "
                      f"scenarios`) or replay:FLIGHT.mcap")


def stream_scenario(scenario, host: str, port: int, *, speed: float | None = 1.0,
                    duration_s: float | None = None, stop: threading.Event | None = None,
                    max_gap_wait_s: float | None = None, progress=None,
                    progress_every_s: float = 10.0):
    """Fly ``scenario`` (a name or a Scenario) and send it as UDP telemetry, paced at
    ``speed`` times real time (None: as fast as possible). Every group's layout is
    announced before data; ``max_gap_wait_s`` caps the wall wait through a gap in the data
    (see :class:`~telemetry_tools.udp.UdpSender`). ``progress(stats, t_ns)`` is called
    every ``progress_every_s`` of wall time. Returns the sender's statistics."""
    from simulator import load_scenario

    from .sources import SimulatorSource
    from .udp import UdpSender

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    src = SimulatorSource(sc, duration_s=duration_s)
    with UdpSender(host, port, registry=src.registry, speed=speed,
                   max_gap_wait_s=max_gap_wait_s) as tx:
        tx.announce(src.groups)
        send_all(tx, src, stop=stop, progress=progress, progress_every_s=progress_every_s)
        return tx.stats


def send_all(tx, blocks, *, stop: threading.Event | None = None, progress=None,
             progress_every_s: float = 10.0) -> None:
    """Send ``blocks`` with the sender ``tx`` until they end or ``stop`` is set, calling
    ``progress(tx.stats, t_ns)`` every ``progress_every_s`` of wall time."""
    last = time.monotonic()
    for b in blocks:
        if stop is not None and stop.is_set():
            break
        tx.send_block(b)
        if progress is not None and time.monotonic() - last >= progress_every_s:
            last = time.monotonic()
            progress(tx.stats, b.end_ns)


class ConsolePulse:
    """A sink that prints one status line every ``every_s`` of wall time (a headless
    monitor otherwise prints only events: a quiet flight must still show it is alive)."""

    name = "console"

    def __init__(self, every_s: float = 30.0, out=None):
        import sys

        self.every_s = float(every_s)
        self._out = out or sys.stdout
        self._last = time.monotonic()

    def blocks(self, blocks) -> None:
        pass

    def events(self, events) -> None:
        pass

    def status(self, status) -> None:
        now = time.monotonic()
        if now - self._last < self.every_s:
            return
        self._last = now
        link = status.link
        text = (f"  ... t = {status.t_ns / 1e9:.1f} s of data, {status.n_blocks} blocks, "
                f"{status.n_samples} samples")
        if link is not None:
            text += f"; link: {link.delivered} delivered, {link.lost} lost, " \
                    f"{link.held_apart} held apart"
        if status.recording_error:
            text += f"; RECORDING FAILED ({status.recording_error})"
        print(text, file=self._out, flush=True)

    def close(self) -> None:
        pass


class RerunSink:
    """The Rerun view as a monitor sink (``--rerun save:FILE.rrd | spawn | serve[:PORT]``).

    ``serve`` starts Rerun's own gRPC proxy (``rerun --serve-grpc``) bound to 127.0.0.1
    (the SDK's ``serve_grpc`` listens on every interface and has no bind option) and
    streams to it; a viewer connects with ``rerun rerun+http://127.0.0.1:PORT/proxy``.
    """

    name = "rerun"

    def __init__(self, mode: str, registry_of, application_id: str = "lco-monitor",
                 host: str = "127.0.0.1"):
        import os

        os.environ.setdefault("RERUN_ANALYTICS", "0")
        import rerun as rr

        from .rerun_view import RerunLogger, flight_blueprint

        self._registry_of = registry_of  # callable: the registry once the stream is known
        self.rec = rr.RecordingStream(application_id)
        self._mode = mode
        self._logger = None
        self._make = lambda reg: RerunLogger(self.rec, reg, batch_s=0.5)
        self._blueprint = flight_blueprint
        self.path = self.url = None
        self._server = None
        self._band = None  # (t_ns, (offset, band)) last logged
        if mode.startswith("save:"):
            self.path = mode[5:]
        elif mode == "spawn":
            pass
        elif mode == "serve" or mode.startswith("serve:"):
            port = mode[6:] or "9876"
            if not port.isdigit() or not 0 < int(port) < 65536:
                from .errors import ConfigError

                raise ConfigError(f"--rerun {mode!r}: the port must be a number 1-65535")
            self._server = self._start_server(host, int(port))
            self.url = f"rerun+http://{host}:{port}/proxy"
        else:
            from .errors import ConfigError

            raise ConfigError(f"--rerun {mode!r}: write save:FILE.rrd, spawn or serve[:PORT]")

    @staticmethod
    def _start_server(host: str, port: int):
        import os
        import signal
        import socket
        import subprocess
        import sys
        import tempfile
        from pathlib import Path

        from .errors import TransportError

        try:  # the viewer binary itself (the `rerun` entry point is a wrapper around it)
            import rerun_cli

            exe = Path(rerun_cli.__file__).parent / ("rerun.exe" if os.name == "nt" else "rerun")
        except ImportError:
            exe = Path(sys.executable).parent / "rerun"
        if not exe.exists():
            raise TransportError("--rerun serve: the rerun viewer binary of rerun-sdk is "
                                 "missing; pip install 'lco-toolkit[rerun]'")
        with socket.socket() as s:  # in use (another monitor's proxy)? say so, start nothing
            try:
                s.bind((host, port))
            except OSError as exc:
                raise TransportError(f"--rerun serve: {host}:{port} is not free ({exc}); "
                                     f"give another port with serve:PORT") from None

        # Linux: the proxy ends when the thread that started it does (the monitor's main
        # thread in `lco monitor`), even when the process is killed
        def die_with_parent():
            try:
                import ctypes

                ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # SET_PDEATHSIG
            except OSError:
                pass  # elsewhere the atexit stop is all there is

        log = tempfile.TemporaryFile()
        proc = subprocess.Popen([str(exe), "--serve-grpc", "--bind", host, "--port", str(port)],
                                stdout=subprocess.DEVNULL, stderr=log, start_new_session=True,
                                preexec_fn=die_with_parent if sys.platform == "linux" else None)
        deadline = time.monotonic() + 20.0
        while time.monotonic() < deadline:
            if proc.poll() is not None:
                log.seek(0)
                err = log.read().decode(errors="replace").strip().splitlines()
                raise TransportError(f"--rerun serve: rerun could not serve on {host}:{port} "
                                     f"({err[-1] if err else 'exit ' + str(proc.returncode)})")
            with socket.socket() as s:
                if s.connect_ex((host, port)) == 0:
                    return proc
            time.sleep(0.1)
        os.killpg(proc.pid, signal.SIGKILL)
        raise TransportError(f"--rerun serve: rerun did not listen on {host}:{port} in 20 s")

    def _ensure(self) -> None:
        if self._logger is not None:
            return
        reg = self._registry_of()
        bp = self._blueprint(reg)
        if self.path is not None:
            self.rec.save(self.path, default_blueprint=bp)
        elif self._mode == "spawn":
            self.rec.spawn(default_blueprint=bp)
        else:
            self.rec.connect_grpc(self.url, default_blueprint=bp)
        self._logger = self._make(reg)

    def blocks(self, blocks: list[Block]) -> None:
        self._ensure()
        for b in blocks:
            self._logger.log_block(b)

    def events(self, events: list[Event]) -> None:
        self._ensure()
        self._logger.log_events(events)

    #: Data time between two points of the live near-zero band (and at every change).
    BAND_EVERY_NS = 1_000_000_000

    def status(self, status) -> None:
        """The hinge-moment band as the zero estimate and the flight move on."""
        if not status.guidance or not status.t_ns:
            return
        self._ensure()
        ch = sorted(status.guidance)[0]  # the dashboard's band: its first gauge
        g = status.guidance[ch]
        now = (g.offset_nm, g.band_nm)
        last = self._band
        if last is None or now != last[1] or status.t_ns - last[0] >= self.BAND_EVERY_NS:
            self._logger.log_zero_band_at(status.t_ns, *now)
            self._band = (status.t_ns, now)

    def close(self) -> None:
        if self._logger is not None:
            self._logger.flush()
            self.rec.flush()
        self.rec.disconnect()
        # a served view stays up for the viewers until the monitor process ends
        if self._server is not None:
            import atexit

            atexit.register(self.stop_server)

    def stop_server(self) -> None:
        """Stop the ``serve`` proxy (and the viewer binary it runs)."""
        import os
        import signal

        if self._server is not None and self._server.poll() is None:
            try:
                os.killpg(self._server.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            self._server.wait(10)
