"""Data quality: gaps, NaN, saturation, stuck sensors and spikes, as events and masks.

Three masks per block (samples x channels, True = do not use), read through properties
after :meth:`DataQuality.process`: ``last_mask`` (every anomaly), ``last_invalid_mask``
(NaN, spikes, stuck; saturated samples are real, clipped measurements, whose zero crossings
an oscillation detector still uses) and ``last_unmeasured_mask`` (NaN and spikes only: a
flight-data value held constant, such as a dynamic pressure clamped at 0 Pa on the ground,
is still a reading). Every anomaly is reported once as an interval event (start, end, samples);
nothing is dropped silently.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ._dq_kernels import dq_block, new_state
from .blocks import Block
from .detector_base import config_from, require
from .events import Event, EventKind, Quantity, Severity

__all__ = ["DataQualityConfig", "DataQuality"]


@dataclass(frozen=True)
class DataQualityConfig:
    """Parameters of :class:`DataQuality`.

    Attributes
    ----------
    stuck_s : float
        A channel that repeats one value this long is stuck (from that moment on: a check
        that does not look ahead cannot mark the first samples of the run).
    spike_factor : float
        A sample further from the median of the 4 before it than this many times the range
        of the 64 samples before it is a spike (an oscillation that grows, a ramp or noise
        never jumps several times its own recent range in one sample; a bit error does).
    saturation_run : int
        This many consecutive samples at the largest (or smallest) value seen so far are a
        saturated sensor (at least 2; a signal that has spanned fewer than 64 quanta, a
        quantised sensor at rest, is never flat-topped).
    full_scale : dict
        Known rails per channel (+-value); a sample at the rail is saturated.
    gap_periods : float
        A time step above this many sample periods between blocks of a group is a gap.
    nan_only : tuple of str
        Channels checked for invalid samples only: commands that are constant by design
        (the FCS excitation command rests at zero) are not stuck sensors.
    """

    stuck_s: float = 0.5
    spike_factor: float = 4.0
    saturation_run: int = 5
    full_scale: dict = field(default_factory=dict)
    gap_periods: float = 1.5
    nan_only: tuple = ("excitation_cmd_deg",)

    def __post_init__(self) -> None:
        require([
            (self.stuck_s > 0, f"stuck_s={self.stuck_s} must be > 0 s"),
            (self.spike_factor > 0, f"spike_factor={self.spike_factor} must be > 0"),
            (int(self.saturation_run) == self.saturation_run and self.saturation_run >= 2,
             f"saturation_run={self.saturation_run} must be an integer >= 2"),
            (self.gap_periods > 1, f"gap_periods={self.gap_periods} must be > 1 sample period"),
        ] + [(isinstance(v, (int, float)) and v > 0,
              f"full_scale[{ch!r}]={v!r} must be a positive number")
             for ch, v in dict(self.full_scale).items()])
        object.__setattr__(self, "nan_only", tuple(self.nan_only))

    @classmethod
    def from_dict(cls, data) -> "DataQualityConfig":
        return config_from(cls, data, "[data_quality]")


@dataclass
class _Interval:
    kind: EventKind
    t0: int
    t1: int
    n: int


_KINDS = (EventKind.DATA_GAP, EventKind.SPIKE, EventKind.STUCK_SENSOR, EventKind.SATURATION)


class _GroupState:
    """Per-channel state of one channel group (arrays for the compiled checks)."""

    def __init__(self, channels: tuple[str, ...], config: DataQualityConfig,
                 nan_only: tuple[str, ...], zero_ok: tuple[str, ...]):
        self.channels = channels
        self.arrays = new_state(len(channels))
        self.checked = np.array([ch not in nan_only for ch in channels])
        self.zero_ok = np.array([ch in zero_ok for ch in channels])
        self.full_scale = np.array([float(config.full_scale.get(ch, np.nan)) for ch in channels])
        self.open: list[dict[EventKind, _Interval]] = [{} for _ in channels]

    def restart(self) -> None:
        """Across a gap the signal may have moved anywhere: spike and stuck checks restart."""
        a = self.arrays
        a["ring"][:] = np.nan
        a["finite_run"][:] = 0
        a["run_len"][:] = 0


class DataQuality:
    """Per-channel data-quality monitor (see module docstring)."""

    name = "data_quality"

    def __init__(self, config: DataQualityConfig | None = None, commands: tuple[str, ...] = (),
                 air_data: tuple[str, ...] = ("dynamic_pressure_pa", "mach", "cas_kt")):
        """
        Parameters
        ----------
        config : DataQualityConfig, optional
        commands : tuple of str
            Command channels found by role (the excitation command), checked like
            ``config.nan_only``: a command that rests at zero is not a stuck sensor.
        air_data : tuple of str
            Dynamic pressure, Mach and CAS (by role): read exactly 0 on the ground (clamped
            below the air-data computer's range), which is not a stuck sensor.
        """
        self.config = config or DataQualityConfig()
        self._nan_only = tuple(self.config.nan_only) + tuple(c for c in commands if c)
        self._zero_ok = tuple(air_data)
        self._groups: dict[tuple[str, tuple[str, ...]], _GroupState] = {}
        self._last_end: dict[str, tuple[int, float]] = {}
        self.counts: dict[str, int] = {k.value: 0 for k in (
            EventKind.DATA_GAP, EventKind.SATURATION, EventKind.STUCK_SENSOR, EventKind.SPIKE)}
        #: Channels recognised as held (sample-and-hold): name -> samples per update.
        self.held: dict[str, int] = {}
        self._mask = np.zeros((0, 0), bool)
        self._invalid = self._unmeasured = self._mask

    @property
    def last_mask(self) -> np.ndarray:
        """Mask of the last block processed (samples x channels): every anomaly."""
        return self._mask

    @property
    def last_unmeasured_mask(self) -> np.ndarray:
        """Mask of the last block: NaN and spikes only (values that are not readings)."""
        return self._unmeasured

    @property
    def last_invalid_mask(self) -> np.ndarray:
        """Mask of the last block without saturation: NaN, spikes and stuck samples."""
        return self._invalid

    # -- streaming contract -----------------------------------------------------------------

    def process(self, block: Block, mask: np.ndarray | None = None) -> list[Event]:
        """Events for ``block``; its masks are then :attr:`last_mask` and
        :attr:`last_invalid_mask`. ``mask`` (samples already known bad) is added to both."""
        events = self._gap(block)
        key = (block.group, tuple(block.channels))
        st = self._groups.get(key)
        if st is None:
            st = self._groups[key] = _GroupState(key[1], self.config, self._nan_only,
                                                          self._zero_ok)
        x = np.ascontiguousarray(block.data, dtype=float)
        n_stuck = max(2, int(round(self.config.stuck_s * block.rate_hz)))
        a = st.arrays
        m_nan, m_spike, m_stuck, m_sat, held_at = dq_block(
            x, st.checked, st.zero_ok, st.full_scale, n_stuck, float(self.config.spike_factor),
            int(self.config.saturation_run - 1), a["ring"], a["head"], a["finite_run"],
            a["cur_max"], a["cur_min"], a["run_value"], a["run_len"], a["vmax"], a["vmin"],
            a["last"], a["rail_run"], a["quantum"], a["hist"], a["n_runs"], a["mode"],
            a["hold"], a["upd_spike"])
        for j in np.flatnonzero(held_at >= 0):
            ch, h = st.channels[j], int(a["hold"][j])
            self.held[ch] = h
            events.append(Event(
                EventKind.NOTE, int(block.t0_ns + round(int(held_at[j]) * 1e9 / block.rate_hz)),
                self.name, Severity.ADVISORY, (ch,),
                f"{ch} is held: a new value every {h} samples ({block.rate_hz / h:.4g} Hz in a "
                f"{block.rate_hz:.4g} Hz table); checked per update, not per sample",
                values=(Quantity("samples_per_update", h, "1"),
                        Quantity("update_rate", block.rate_hz / h, "Hz"))))
        unmeasured = m_nan | m_spike
        if mask is not None:
            unmeasured |= mask
        invalid = unmeasured | m_stuck
        out_mask = invalid | m_sat
        self._mask, self._invalid, self._unmeasured = out_mask, invalid, unmeasured
        flagged = out_mask.any(axis=0)
        t = None
        for j in range(len(st.channels)):
            if not flagged[j] and not st.open[j]:
                continue  # nothing to open, extend or close
            if t is None:
                t = block.times_ns()
            for kind, m in zip(_KINDS, (m_nan, m_spike, m_stuck, m_sat)):
                events += self._intervals(st.open[j], kind, m[:, j], t, st.channels[j])
        return events

    def finish(self) -> list[Event]:
        out = []
        for st in self._groups.values():
            for j, ch in enumerate(st.channels):
                for kind in list(st.open[j]):
                    out.append(self._close(st.open[j], kind, ch))
        return out

    # -- checks --------------------------------------------------------------------------

    def _gap(self, block: Block) -> list[Event]:
        last = self._last_end.get(block.group)
        self._last_end[block.group] = (block.end_ns, block.rate_hz)
        if last is None:
            return []
        end, rate = last
        gap_ns = block.t0_ns - end
        if gap_ns <= self.config.gap_periods * 1e9 / rate - 1e9 / rate:
            return []
        missing = int(round(gap_ns * rate / 1e9))
        self.counts[EventKind.DATA_GAP.value] += 1
        for (g, _chs), st in self._groups.items():
            if g == block.group:
                st.restart()
        return [Event(EventKind.DATA_GAP, end, self.name, Severity.CAUTION, block.channels,
                      f"group {block.group}: no data for {gap_ns / 1e9:.3f} s "
                      f"({missing} samples)", t_end_ns=block.t0_ns,
                      values=(Quantity("duration", gap_ns / 1e9, "s"),
                              Quantity("samples_missing", missing, "1")))]

    # -- intervals --------------------------------------------------------------------------

    def _intervals(self, open_: dict, kind, m, t, ch) -> list[Event]:
        out = []
        if not m.any() and kind not in open_:
            return out
        edges = np.flatnonzero(np.diff(np.concatenate([[0], m.astype(np.int8), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            iv = open_.get(kind)
            if iv is not None and a == 0:
                iv.t1, iv.n = int(t[b - 1]), iv.n + (b - a)
            else:
                if iv is not None:
                    out.append(self._close(open_, kind, ch))
                open_[kind] = _Interval(kind, int(t[a]), int(t[b - 1]), b - a)
            if b < len(m):
                out.append(self._close(open_, kind, ch))
        if kind in open_ and not m.any():
            out.append(self._close(open_, kind, ch))
        return out

    def _close(self, open_: dict, kind, ch) -> Event:
        iv = open_.pop(kind)
        self.counts[kind.value] += 1
        what = {EventKind.DATA_GAP: "invalid (NaN) samples", EventKind.SPIKE: "spike",
                EventKind.STUCK_SENSOR: "stuck sensor", EventKind.SATURATION: "saturated"}[kind]
        return Event(kind, iv.t0, self.name, Severity.CAUTION, (ch,),
                     f"{what}, {iv.n} sample(s)", t_end_ns=iv.t1,
                     values=(Quantity("samples", iv.n, "1"),))
