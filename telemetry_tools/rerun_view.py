"""Rerun log view of a flight: an adapter at the edge (the core never imports rerun).

Every channel is a scalar series on the flight's time line, sent in batches with
``send_columns`` (one call per channel per batch of blocks, never one per sample). Entity
paths follow the dashboard's panels::

    /hinge_moment/<channel>           hinge-moment gauges, and /hinge_moment/zero_band/{upper,lower}
    /acceleration/{surface,airframe}/<channel>   accelerometers
    /flight/<channel>                 Nz, Mach, CAS, altitude, dynamic pressure
    /other/<channel>                  everything else
    /events                           every event as a text log, with its level
    /modal/<mode>/{frequency_hz,damping_ratio}[/upper|/lower]   estimates and 1-sigma bounds

The time line ``flight_time`` is the recording's own time: a duration from zero when the
times are small (a simulated flight), a timestamp when they are epoch nanoseconds.

``lco rerun FLIGHT.mcap -o FLIGHT.rrd`` is :func:`write_rrd`; the live monitor uses
:class:`RerunLogger` on a recording stream that spawns or serves a viewer.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable

import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from .blocks import Block
from .channels import ChannelRegistry
from .detector_base import FLIGHT_KEYS
from .events import Event, EventKind, Severity

__all__ = ["RerunLogger", "RrdSummary", "flight_blueprint", "write_rrd", "TIMELINE",
           "band_from_events", "entity_of"]

TIMELINE = "flight_time"
#: Times above this are epoch nanoseconds (after 1973), below it a duration from zero.
_EPOCH_NS = 100_000_000_000_000_000

_LEVEL = {Severity.INFO: rr.TextLogLevel.INFO, Severity.ADVISORY: rr.TextLogLevel.INFO,
          Severity.CAUTION: rr.TextLogLevel.WARN, Severity.WARNING: rr.TextLogLevel.ERROR}


def entity_of(spec) -> str:
    """Entity path of a channel (see module docstring)."""
    if spec.quantity == "hinge_moment":
        return f"hinge_moment/{spec.name}"
    if spec.quantity == "acceleration" and spec.name not in FLIGHT_KEYS:
        # the dashboard's two panels (telemetry_tools.dashboard.app.panel_channels)
        side = "surface" if "surface" in spec.name else "airframe"
        return f"acceleration/{side}/{spec.name}"
    if spec.name in FLIGHT_KEYS:
        return f"flight/{spec.name}"
    return f"other/{spec.name}"


def _time_column(t_ns: np.ndarray) -> rr.TimeColumn:
    t_ns = np.asarray(t_ns, dtype=np.int64)
    if len(t_ns) and t_ns[0] >= _EPOCH_NS:
        return rr.TimeColumn(TIMELINE, timestamp=t_ns.astype("datetime64[ns]"))
    return rr.TimeColumn(TIMELINE, duration=t_ns.astype("timedelta64[ns]"))


def _set_time(rec: rr.RecordingStream, t_ns: int) -> None:
    if t_ns >= _EPOCH_NS:
        rec.set_time(TIMELINE, timestamp=np.datetime64(int(t_ns), "ns"))
    else:
        rec.set_time(TIMELINE, duration=np.timedelta64(int(t_ns), "ns"))


def flight_blueprint(registry: ChannelRegistry) -> rrb.Blueprint:
    """Views laid out as the dashboard's, top to bottom: hinge moment with its band, surface
    accelerations, airframe accelerations, Nz, then Mach / CAS / altitude side by side,
    other channels, modal trends; the event log on the right."""
    paths = {"/" + entity_of(s) for s in registry}

    def has(prefix):
        return any(p == prefix or p.startswith(prefix + "/") for p in paths)

    strips = [rrb.TimeSeriesView(origin=o, name=n) for o, n in (
        ("/hinge_moment", "Hinge moment (N·m) and near-zero band"),
        ("/acceleration/surface", "Surface accelerations (g)"),
        ("/acceleration/airframe", "Airframe accelerations (g)"),
        ("/flight/nz_g", "Nz (g)")) if has(o)]
    flight = [rrb.TimeSeriesView(origin=o, name=n) for o, n in (
        ("/flight/mach", "Mach"), ("/flight/cas_kt", "CAS (kt)"),
        ("/flight/altitude_ft", "Altitude (ft)")) if has(o)]
    if flight:
        strips.append(rrb.Horizontal(*flight))
    rest = sorted(p for p in paths if p.startswith("/flight/") and p not in (
        "/flight/nz_g", "/flight/mach", "/flight/cas_kt", "/flight/altitude_ft"))
    if rest:
        strips.append(rrb.TimeSeriesView(origin="/flight", contents=[f"+ {p}" for p in rest],
                                         name="Other flight data"))
    if has("/other"):
        strips.append(rrb.TimeSeriesView(origin="/other", name="Other channels"))
    strips.append(rrb.TimeSeriesView(origin="/modal", name="Modal frequency and damping"))
    return rrb.Blueprint(
        rrb.Horizontal(rrb.Vertical(*strips), rrb.TextLogView(origin="/events", name="Events"),
                       column_shares=[3, 1]),
        collapse_panels=True)


def band_from_events(events) -> dict[str, tuple[float, float]]:
    """Hinge-moment channel -> (zero offset, band half-width), N·m, from recorded events:
    the last zero-offset estimate and the band the crossing events were made with."""
    offset, band = {}, {}
    for e in events:
        for q in e.values:
            if e.kind == EventKind.ZERO_OFFSET and q.name == "offset" and e.channels:
                offset[e.channels[0]] = q.value
            elif q.name == "band" and e.channels and e.kind in (
                    EventKind.ZERO_BAND_ENTER, EventKind.ZERO_BAND_EXIT):
                band[e.channels[0]] = q.value
    return {ch: (offset.get(ch, 0.0), b) for ch, b in band.items()}


class RerunLogger:
    """Log blocks and events of one flight to a Rerun recording stream.

    Samples are kept per group and sent every ``batch_s`` of data (and at :meth:`flush`),
    one ``send_columns`` call per channel, so the cost does not depend on the block size.

    Parameters
    ----------
    rec : rerun.RecordingStream
        Where to log (a saved file, a spawned viewer, a server).
    registry : ChannelRegistry
        The channels (their quantity chooses the panel).
    batch_s : float
        Data time collected per group before it is sent.
    """

    def __init__(self, rec: rr.RecordingStream, registry: ChannelRegistry, batch_s: float = 2.0):
        self.rec = rec
        self.registry = registry
        self.batch_ns = int(batch_s * 1e9)
        self._pending: dict[tuple[str, tuple[str, ...]], list[Block]] = {}
        self.n_samples = 0  # channel samples sent
        self.n_events = 0
        self.channels: set[str] = set()
        self._t_first: int | None = None
        self._t_last: int | None = None

    def log_block(self, block: Block) -> None:
        key = (block.group, block.channels)
        pend = self._pending.setdefault(key, [])
        pend.append(block)
        self._t_first = block.t0_ns if self._t_first is None else min(self._t_first, block.t0_ns)
        self._t_last = block.end_ns if self._t_last is None else max(self._t_last, block.end_ns)
        if pend[-1].end_ns - pend[0].t0_ns >= self.batch_ns:
            self._send(key)

    def _send(self, key) -> None:
        blocks = self._pending.pop(key, [])
        if not blocks:
            return
        t = np.concatenate([b.times_ns() for b in blocks])
        data = np.concatenate([np.asarray(b.data, dtype=np.float64) for b in blocks])
        idx = [_time_column(t)]
        for j, ch in enumerate(key[1]):
            spec = self.registry.get(ch) if ch in self.registry else None
            path = entity_of(spec) if spec is not None else f"other/{ch}"
            self.rec.send_columns(path, indexes=idx, columns=rr.Scalars.columns(scalars=data[:, j]))
            self.channels.add(ch)
        self.n_samples += data.size

    def log_events(self, events: Iterable[Event]) -> None:
        for e in events:
            _set_time(self.rec, e.t_ns)
            self.rec.log("events", rr.TextLog(f"[{e.kind.value}] {e.message}",
                                              level=_LEVEL[e.severity]))
            self.n_events += 1
            if e.kind == EventKind.MODAL_ESTIMATE:
                self._log_modal(e)

    def _log_modal(self, e: Event) -> None:
        mode = e.message.split(":")[0]
        for name in ("frequency", "damping_ratio"):
            q = next((v for v in e.values if v.name == name), None)
            if q is None or not math.isfinite(q.value):
                continue
            base = f"modal/{mode}/{'frequency_hz' if name == 'frequency' else name}"
            self.rec.log(base, rr.Scalars(q.value))
            if q.sigma is not None and math.isfinite(q.sigma):
                self.rec.log(f"{base}/upper", rr.Scalars(q.value + q.sigma))
                self.rec.log(f"{base}/lower", rr.Scalars(q.value - q.sigma))

    def log_zero_band(self, offset_nm: float, band_nm: float) -> None:
        """The near-zero band of the hinge moment, in the gauge's units (offset +- band),
        over the time logged so far."""
        if self._t_first is None:
            return
        t = np.array([self._t_first, self._t_last], dtype=np.int64)
        for side, v in (("upper", offset_nm + band_nm), ("lower", offset_nm - band_nm)):
            self.rec.send_columns(f"hinge_moment/zero_band/{side}", indexes=[_time_column(t)],
                                  columns=rr.Scalars.columns(scalars=np.full(2, v)))

    def log_zero_band_at(self, t_ns: int, offset_nm: float, band_nm: float) -> None:
        """One point of the near-zero band at ``t_ns`` (the live view, as the zero
        estimate and the data move on)."""
        _set_time(self.rec, t_ns)
        self.rec.log("hinge_moment/zero_band/upper", rr.Scalars(offset_nm + band_nm))
        self.rec.log("hinge_moment/zero_band/lower", rr.Scalars(offset_nm - band_nm))

    def flush(self) -> None:
        for key in list(self._pending):
            self._send(key)


@dataclass(frozen=True)
class RrdSummary:
    """What :func:`write_rrd` wrote."""

    path: str
    channels: int
    samples: int
    events: int
    events_from: str  # "recording" or "detectors"


def write_rrd(recording_path, out_path, *, detect: bool | None = None, config=None,
              application_id: str = "lco-toolkit") -> RrdSummary:
    """Write the Rerun view of an MCAP recording.

    Parameters
    ----------
    recording_path, out_path : path-like
        The MCAP flight and the ``.rrd`` to write.
    detect : bool, optional
        Run the detector pipeline for the events (and the zero band). None: only when the
        recording holds no events of its own (one recorded by the monitor does).
    config : PipelineConfig, optional
    """
    from ._atomic import atomic_path
    from .errors import RecordingError
    from .sources import RecordingSource

    src = RecordingSource(recording_path)
    try:
        with atomic_path(out_path) as tmp:  # a failed write never replaces a good view
            stored = src.events
            if detect is None:
                detect = not stored
            rec = rr.RecordingStream(application_id, recording_id=str(out_path))
            rec.save(tmp, default_blueprint=flight_blueprint(src.registry))
            log = _log_flight(rec, src, detect, config, stored)
            try:
                rec.flush()
            except RuntimeError as exc:  # the SDK's file writer failed (a full disk)
                raise RecordingError(str(out_path), None, f"cannot write the Rerun view "
                                     f"({exc}); is the disk full?") from None
            finally:
                rec.disconnect()
    finally:
        src.close()
    return RrdSummary(str(out_path), len(log.channels), log.n_samples, log.n_events,
                      "detectors" if detect else "recording")


def _log_flight(rec, src, detect, config, stored) -> "RerunLogger":
    """Every block, the events (detected or stored) and the zero band, logged to ``rec``."""
    from .pipeline import Pipeline

    log = RerunLogger(rec, src.registry)
    pipe = Pipeline(src.registry, config) if detect else None
    for b in src:
        log.log_block(b)
        if pipe is not None:
            log.log_events(pipe.process(b))
    log.flush()
    if pipe is not None:
        log.log_events(pipe.finish())
        for z in pipe.zero_crossing:  # the band around the zero in use
            log.log_zero_band(z.offset_nm or 0.0, z.config.band)
    else:
        log.log_events(sorted(stored, key=lambda e: e.t_ns))
        for offset, band in band_from_events(stored).values():
            log.log_zero_band(offset, band)
    return log
