"""The detector pipeline: data quality first, then the configured detectors, over any
block source; one code path for live data, replay and post-flight screening.

Configuration (TOML or dict; unknown keys rejected)::

    [data_quality]            # DataQualityConfig
    [[zero_crossing]]         # one table per hinge-moment channel (ZeroCrossingConfig)
    channel = "hinge_moment_nm"
    [lco]                     # LcoConfig
    [modal]                   # ModalTrackerConfig (optional)
"""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from typing import Iterable

import numpy as np

from .blocks import Block
from .channels import ROLES, ChannelRegistry, resolve_roles
from .data_quality import DataQuality, DataQualityConfig
from .detector_base import FLIGHT_KEYS, FlightContext
from .errors import ConfigError
from .events import Event, EventKind, Severity
from .lco_detector import LcoConfig, LcoDetector
from .units import UnitError, factor_to_canonical
from .zero_crossing import ZeroCrossingConfig, ZeroCrossingDetector

__all__ = ["PipelineConfig", "Pipeline", "run_pipeline", "load_pipeline_config"]


@dataclass(frozen=True)
class PipelineConfig:
    """Which detectors run, with their parameters."""

    data_quality: DataQualityConfig = field(default_factory=DataQualityConfig)
    zero_crossing: tuple[ZeroCrossingConfig, ...] | None = None  # None: every hinge-moment channel
    lco: LcoConfig | None = field(default_factory=LcoConfig)
    modal: object | None = None

    @classmethod
    def from_dict(cls, doc: dict, where: str = "pipeline config") -> "PipelineConfig":
        allowed = {"data_quality", "zero_crossing", "lco", "modal"}
        extra = sorted(set(doc) - allowed)
        if extra:
            raise ConfigError(f"{where}: unknown section(s) {extra}; allowed: {sorted(allowed)}")
        zc = doc.get("zero_crossing")
        if zc is not None and not isinstance(zc, list):
            raise ConfigError(f"{where}: [[zero_crossing]] must be an array of tables")
        modal = None
        if "modal" in doc:
            from .modal_tracker import ModalTrackerConfig

            modal = ModalTrackerConfig.from_dict(doc["modal"])
        return cls(
            data_quality=DataQualityConfig.from_dict(doc.get("data_quality", {})),
            zero_crossing=None if zc is None else tuple(ZeroCrossingConfig.from_dict(z) for z in zc),
            lco=LcoConfig.from_dict(doc["lco"]) if "lco" in doc else LcoConfig(),
            modal=modal,
        )


def load_pipeline_config(path) -> PipelineConfig:
    """Read a pipeline configuration file (TOML)."""
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the detector configuration: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    return PipelineConfig.from_dict(doc, str(path))


class Pipeline:
    """Runs data quality and the detectors over blocks, sharing one :class:`FlightContext`.

    Parameters
    ----------
    registry : ChannelRegistry
        Channels of the stream (detectors pick their inputs by quantity).
    config : PipelineConfig, optional
    max_hold_s : float, optional
        Longest an event waits for another telemetry group's value (see
        :class:`FlightContext`). None (replay, screening): results independent of how the
        groups interleave; a live monitor passes 0.5.
    """

    def __init__(self, registry: ChannelRegistry, config: PipelineConfig | None = None,
                 max_hold_s: float | None = None):
        self.config = cfg = config or PipelineConfig()
        self.registry = registry
        zcs = cfg.zero_crossing
        if zcs is None:
            zcs = tuple(ZeroCrossingConfig(channel=s.name) for s in registry.by_quantity("hinge_moment"))
        for z in zcs:
            if z.channel not in registry:
                raise ConfigError(f"[[zero_crossing]] channel {z.channel!r} is not in the "
                                  f"stream; its hinge-moment channels: "
                                  f"{[s.name for s in registry.by_quantity('hinge_moment')]}")
        # The flight condition and the excitation command are found by role, whatever
        # their names (a channel given a role, the standard name, or quantity and name).
        self.roles = resolve_roles(registry)
        role_notes = list(self.roles.notes)
        #: channel -> (context key, factor to the context's unit)
        self._flight = {}
        for role, ch in self.roles.channels.items():
            if ch is None or role == "excitation":
                continue
            spec = registry.get(ch)
            try:
                # the role's quantity, not the channel's: a channel given role "q" in deg is
                # refused, not read as pascals
                factor = factor_to_canonical(ROLES[role][0], spec.unit, f"channel {ch!r}")
            except UnitError as exc:
                role_notes.append(f"{exc}: not used as {role}")
                continue
            self._flight[ch] = (ROLES[role][1], factor)
        # Events wait only for series the stream carries or a configured detector fills.
        self.context = FlightContext(set(), max_hold_s)
        self.zero_crossing = [ZeroCrossingDetector(z, self.context) for z in zcs]
        self.context.expected = {s.name for s in registry if s.name not in FLIGHT_KEYS} | {
            k for k, _ in self._flight.values()} | {
            k for z in self.zero_crossing for k in z.published_keys}
        exc = self.roles.get("excitation")
        for what, c in (("[lco]", cfg.lco), ("[modal]", cfg.modal)):
            name = getattr(c, "excitation_channel", None)
            if name is not None and name not in registry:
                raise ConfigError(f"{what} excitation_channel {name!r} is not in the stream; "
                                  f"its channels: {[s.name for s in registry]}")
        air = tuple(self.roles.get(r) for r in ("q", "mach", "cas") if self.roles.get(r))
        self.data_quality = DataQuality(cfg.data_quality, commands=(exc,) if exc else (),
                                        air_data=air)
        accel = tuple(s.name for s in registry.by_quantity("acceleration"))
        # onsets say whether the first (primary) hinge-moment gauge was in its band
        hinge = self.zero_crossing[0].published_keys if self.zero_crossing else None
        self.lco = LcoDetector(cfg.lco, self.context, accel, hinge, excitation_channel=exc) \
            if cfg.lco is not None else None
        self.modal = None
        if cfg.modal is not None:
            from .modal_tracker import ModalTracker

            self.modal = ModalTracker(cfg.modal, self.context, accel, excitation_channel=exc)
        self.n_blocks = 0
        self._t_first: int | None = None
        #: Why a detector does not run on this stream (said once, at the first block).
        self.notes = role_notes + self._notes(registry, accel)

    def _notes(self, registry: ChannelRegistry, accel: tuple) -> list[str]:
        cfg = self.config
        # (config key, detector, its config or None)
        watchers = [(k, w, c) for k, w, c in (("[lco] channels", "the LCO detector", cfg.lco),
                                              ("[modal] channels", "the modal tracker",
                                               cfg.modal)) if c is not None]
        for what, _, c in watchers:
            missing = [ch for ch in (c.channels or ()) if ch not in registry]
            if missing:
                raise ConfigError(f"{what} {missing} are not in the stream; its accelerometers: "
                                  f"{list(accel)}")
        notes = []
        if not self.zero_crossing:
            notes.append("no hinge-moment channel (quantity hinge_moment): no zero-crossing "
                         "detection and no near-zero band; LCO onsets cannot say whether the "
                         "surface was unloaded")
        named = {ch for _, _, c in watchers for ch in (c.channels or ())}
        idle = [w for _, w, c in watchers if not c.channels]
        if not accel and idle:
            notes.append("no accelerometer (quantity acceleration): " + " and ".join(idle)
                         + (" do" if len(idle) > 1 else " does") + " not run (name channels "
                         "of another quantity in its 'channels' key to watch them)")
        other = [s.name for s in registry if s.quantity == "other" and s.name not in named]
        if other:
            notes.append(f"{len(other)} channel(s) of quantity 'other' are recorded but not "
                         f"watched ({', '.join(other[:4])}{', ...' if len(other) > 4 else ''}):"
                         f" give them a quantity (docs/csv_import.md)")
        return notes

    @property
    def detectors(self) -> list:
        return [*self.zero_crossing, *([self.lco] if self.lco else []),
                *([self.modal] if self.modal else [])]

    def process(self, block: Block) -> list[Event]:
        """Events produced by one block (and by earlier blocks whose values just arrived).
        No event is stamped before the stream's first sample (a delay-corrected time can
        fall there: it is moved to the first sample)."""
        self.n_blocks += 1
        notes = []
        if self._t_first is None:
            self._t_first = block.t0_ns
            notes = [Event(EventKind.NOTE, block.t0_ns, "pipeline", Severity.ADVISORY, (), n)
                     for n in self.notes]
        self.context.note_time(block.end_ns)
        return notes + self._not_before_data(self._process(block))

    def _not_before_data(self, events: list[Event]) -> list[Event]:
        t0 = self._t_first
        return [e if t0 is None or e.t_ns >= t0 else dataclasses.replace(
            e, t_ns=t0, t_end_ns=None if e.t_end_ns is None else max(e.t_end_ns, t0))
            for e in events]

    def _process(self, block: Block) -> list[Event]:
        events = self.data_quality.process(block)
        mask = self.data_quality.last_mask
        t = block.times_ns()
        held = self.data_quality.last_unmeasured_mask  # a clamped q on the ground is a reading
        for j, ch in enumerate(block.channels):
            if ch in self._flight:
                key, factor = self._flight[ch]
                ok = ~held[:, j]
                v = np.asarray(block.data[ok, j], dtype=float)
                self.context.update(key, t[ok], v * factor if factor != 1.0 else v)
        for det in self.detectors:
            # a clipped oscillation still crosses zero: the LCO detector uses saturated
            # samples (its amplitude is then a lower bound); the others do not
            m = self.data_quality.last_invalid_mask if det is self.lco else mask
            events += det.process(block, m)
        events += self.context.ready_events()
        return events

    def finish(self) -> list[Event]:
        """End of stream: close every open interval, emit every waiting event."""
        events = self.data_quality.finish()
        for det in self.detectors:
            events += det.finish()
        return self._not_before_data(events + self.context.ready_events(final=True))

    def run(self, blocks: Iterable[Block]) -> list[Event]:
        """All events of a stream, in time order."""
        out = []
        for b in blocks:
            out += self.process(b)
        out += self.finish()
        return sorted(out, key=lambda e: (e.t_ns, e.kind.value, e.channels))


def run_pipeline(source, config: PipelineConfig | None = None) -> list[Event]:
    """Convenience: a block source with a ``registry`` through a new pipeline."""
    return Pipeline(source.registry, config).run(source)
