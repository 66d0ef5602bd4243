"""Online modal frequency and damping tracking, with the flutter-margin trend.

The reference accelerometers are low-pass filtered and decimated to ``rate_hz`` as they
arrive. Two estimators run on the decimated stream:

* **ambient** - every ``update_s`` of data time, on the last ``window_s`` of clean,
  unexcited, stabilised data: covariance-driven SSI finds the poles, and a frequency-domain
  likelihood fit refines each mode of interest on the channel where it is strongest
  (:func:`~telemetry_tools.modal_id.fit_ambient_mode`); uncertainty from the fit's information
  matrix, whose wide-band limit is Au's uncertainty law;
* **decay** - after each known excitation (raps, the end of a sweep), a sum of damped sines
  fitted to the free decay (:func:`~telemetry_tools.modal_id.fit_decay_modes`); uncertainty
  from the Cramér–Rao bound.

Nothing is carried across a data gap or a masked sample: the filter restarts, the window
empties and an estimate needs ``window_s`` of new data. Estimates are grouped by test point
(the dynamic pressure stays within ``test_point_q_tolerance`` of the first estimate's). Each
estimate is compared with two baselines, unless the configuration gives one: the first
estimate of the mode at this test point (a change while the condition is held), and the
flight baseline, the most certain estimate of the first test point where the mode was
found (a trend from point to point in an envelope expansion, which a per-point baseline
would hide). Events: ``modal_estimate`` (each estimate), ``frequency_shift`` and
``damping_drop`` (the frequency beyond its limit and twice the combined uncertainty; the
damping when its confidence bound, not just the estimate, is past the limit; once per
test point, baseline and mode), and, for a configured
``flutter_pair``, ``flutter_margin`` at the end of each test point: the Zimmerman-Weissenburger
margin, and the dynamic pressure at which its quadratic trend over the test points reaches
zero.
"""

from __future__ import annotations

import itertools
import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import signal

from ._filters import sosfilt_cols
from .blocks import Block
from .detector_base import ExcitationLog, FlightContext, config_from
from .errors import ConfigError
from .events import Event, EventKind, Quantity, Severity
from .modal_id import fit_ambient_mode, fit_decay_modes, flutter_margin, ssi_cov

__all__ = ["ModeBand", "ModalTrackerConfig", "ModalEstimate", "FlutterMarginPoint",
           "ModalTracker"]


@dataclass(frozen=True)
class ModeBand:
    """A mode of interest: its name, the band it stays in, an optional fixed baseline, and
    whether ambient response may identify it (a heavily damped mode: decays only)."""

    name: str
    f_lo_hz: float
    f_hi_hz: float
    baseline_frequency_hz: float | None = None
    baseline_damping: float | None = None
    ambient: bool = True  # False: from decays only (a heavily damped mode's ambient peak
    #                       is too wide for its band)

    def __post_init__(self) -> None:
        if not 0 < self.f_lo_hz < self.f_hi_hz:
            raise ValueError(f"mode {self.name!r}: band ({self.f_lo_hz}, {self.f_hi_hz}) Hz "
                             "must have 0 < f_lo_hz < f_hi_hz")


@dataclass(frozen=True)
class ModalTrackerConfig:
    """Parameters of :class:`ModalTracker` (see module docstring).

    Attributes
    ----------
    modes : tuple of ModeBand
        Modes of interest (``[[modal.modes]]`` tables in TOML); at least one.
    channels : tuple of str or None
        Reference accelerometers (one channel group); None: every acceleration channel.
    rate_hz : float
        Analysis rate after decimation (the input rate must be an integer multiple of it).
    window_s, update_s : float
        Ambient window length and the data-time step between ambient estimates.
    settle_s : float
        Data discarded after a restart, while the decimation filter settles.
    test_point_q_tolerance : float
        Relative spread of dynamic pressure allowed over an ambient window, and between the
        estimates of one test point.
    frequency_shift_limit, damping_drop_limit : float
        Relative change from the baseline that raises an event.
    min_damping : float
        Damping ratio below which a ``damping_drop`` warning is raised whatever the baseline,
        when the estimate's upper confidence bound (``confidence_z`` sigma) is below it.
    confidence_z : float
        One-sided bound used by the damping alarms (1.645: 95 %): the minimum-damping
        WARNING needs damping + z sigma below ``min_damping``, a ``damping_drop`` CAUTION
        below (1 - ``damping_drop_limit``) times the baseline.
    flutter_pair : tuple of two mode names, optional
        The coupled modes whose Zimmerman-Weissenburger margin is trended.
    decay_noise_s : float
        Ambient data before an excitation (up to this long, clear of earlier excitations
        and their ring-down, at least ``decay_s``) whose spectral level near
        each mode is the noise level of the decay's Cramér-Rao bound, when larger than the
        residual's (see :func:`~telemetry_tools.modal_id.fit_decay_modes`).
    """

    modes: tuple = ()
    channels: tuple[str, ...] | None = None
    rate_hz: float = 100.0
    window_s: float = 30.0
    update_s: float = 2.0
    settle_s: float = 1.0
    ssi_block_rows: int = 20
    ssi_orders: tuple[int, ...] = (8, 10, 12, 14, 16)
    band_kappa: float = 20.0
    coloured_forcing: bool = True
    excitation_channel: str | None = None
    excitation_ringdown_s: float = 3.0
    decay_delay_s: float = 0.05
    decay_s: float = 3.0
    decay_noise_s: float = 15.0
    test_point_q_tolerance: float = 0.05
    frequency_shift_limit: float = 0.05
    damping_drop_limit: float = 0.4
    min_damping: float = 0.01
    confidence_z: float = 1.645
    flutter_pair: tuple[str, str] | None = None

    def __post_init__(self) -> None:
        modes = tuple(m if isinstance(m, ModeBand) else config_from(ModeBand, m, "[[modal.modes]]")
                      for m in self.modes)
        if not modes:
            raise ValueError("give at least one [[modal.modes]] table (name, f_lo_hz, f_hi_hz)")
        names = [m.name for m in modes]
        if len(set(names)) != len(names):
            raise ValueError(f"mode names {names} must be unique")
        object.__setattr__(self, "modes", modes)
        if self.channels is not None:
            object.__setattr__(self, "channels", tuple(self.channels))
        object.__setattr__(self, "ssi_orders", tuple(int(o) for o in self.ssi_orders))
        if self.flutter_pair is not None:
            pair = tuple(self.flutter_pair)
            if len(pair) != 2 or not set(pair) <= set(names):
                raise ValueError(f"flutter_pair {list(pair)} must name two of the modes {names}")
            object.__setattr__(self, "flutter_pair", pair)
        if self.update_s <= 0 or self.window_s <= 0 or self.decay_s <= 0:
            raise ValueError("window_s, update_s and decay_s must be > 0")
        top = max(m.f_hi_hz for m in modes)
        if top >= 0.4 * self.rate_hz:
            raise ValueError(f"rate_hz={self.rate_hz} is too low for a mode band up to {top} Hz: "
                             f"use rate_hz >= {2.5 * top:g}")

    @classmethod
    def from_dict(cls, data) -> "ModalTrackerConfig":
        return config_from(cls, data, "[modal]")


@dataclass(frozen=True)
class ModalEstimate:
    """One frequency and damping estimate of a mode, with its standard uncertainties.

    ``method`` is ``"ambient"`` (window ending at ``t_ns``) or ``"decay"`` (free decay
    starting at ``t_ns``); ``dynamic_pressure_pa`` and ``mach`` are the flight condition at
    ``t_ns`` (NaN when the stream does not carry them). ``sigma_*`` are the fit's own
    standard uncertainties (the inverse Fisher information of the likelihood fit for ambient
    windows, the Cramér-Rao bound for decays); ``sigma_*_au`` are Au's uncertainty law for
    the same window (ambient only, NaN for decays), for comparison and test planning.
    ``mode`` names the track: the configured mode's name, or ``<name>#2`` for a second
    mode found in its band at once; ``band`` is always the configured mode's name.
    """

    mode: str
    t_ns: int
    method: str
    frequency_hz: float
    damping_ratio: float
    sigma_frequency_hz: float
    sigma_damping_ratio: float
    channel: str
    duration_s: float
    dynamic_pressure_pa: float = math.nan
    mach: float = math.nan
    test_point: int = -1
    sigma_frequency_au_hz: float = math.nan
    sigma_damping_au: float = math.nan
    band: str = ""

    def __post_init__(self) -> None:
        if not self.band:
            object.__setattr__(self, "band", self.mode)

    @property
    def second_track(self) -> bool:
        """A second mode found in the configured mode's band (no configured baseline)."""
        return self.mode != self.band


@dataclass(frozen=True)
class FlutterMarginPoint:
    """The Zimmerman-Weissenburger margin at one test point and its trend."""

    t_ns: int
    test_point: int
    dynamic_pressure_pa: float
    margin: float
    sigma_margin: float
    predicted_flutter_q_pa: float  # NaN until three test points give a trend that reaches 0


@dataclass
class _TestPoint:
    index: int
    q_pa: float
    t0_ns: int
    best: dict = field(default_factory=dict)        # mode -> ModalEstimate (smallest sigma)
    margins: list = field(default_factory=list)     # (F, sigma_F, channels) per decay fit
    ambient_margin: tuple | None = None             # the latest ambient window's
    baseline: dict = field(default_factory=dict)    # mode -> ModalEstimate
    latched: set = field(default_factory=set)       # (event kind, mode) raised here
    low_since_ns: dict = field(default_factory=dict)   # mode -> first t_ns its bound was low
    baseline_since_ns: dict = field(default_factory=dict)  # mode -> t_ns of its first estimate


#: A second pole in a band is a second mode when it has this share of the strongest's
#: spectral power and lies this many half-power half-widths away from it.
SECOND_MODE_POWER = 0.1
SECOND_MODE_SEPARATION = 4.0


def _distinct_peaks(cand, spec: np.ndarray, f: np.ndarray, j: int) -> list[tuple[float, float]]:
    """Up to two (frequency, damping) starting points of distinct modes among the band's
    stable poles, strongest first: a weaker pole is kept when it is a real peak
    (``SECOND_MODE_POWER`` of the strongest) and separate (``SECOND_MODE_SEPARATION``
    half-widths from it, so the two can be fitted apart)."""
    power = [float(spec[np.argmin(np.abs(f - p.frequency_hz)), j]) for p in cand]
    order = sorted(range(len(cand)), key=lambda i: -power[i])
    top = cand[order[0]]
    kept = [top]
    for i in order[1:]:
        p = cand[i]
        width = max(p.damping_ratio * p.frequency_hz, top.damping_ratio * top.frequency_hz,
                    0.01 * top.frequency_hz)
        if (power[i] >= SECOND_MODE_POWER * power[order[0]]
                and abs(p.frequency_hz - top.frequency_hz) > SECOND_MODE_SEPARATION * width):
            kept.append(p)
            break
    return [(p.frequency_hz, p.damping_ratio) for p in kept]


class ModalTracker:
    """See module docstring. Estimates are read through :attr:`estimates`,
    :attr:`history` and :attr:`flutter_margins`."""

    name = "modal_tracker"
    #: Longest stretch of decimated data kept (an excitation command stuck on).
    MAX_KEEP_S = 600.0

    def __init__(self, config: ModalTrackerConfig, context: FlightContext | None = None,
                 acceleration_channels: tuple[str, ...] = (),
                 excitation_channel: str | None = "excitation_cmd_deg"):
        self.config = config
        # the configured command, else the one found by role
        self._exc_channel = config.excitation_channel or excitation_channel
        self.context = context if context is not None else FlightContext()
        self._accel = tuple(acceleration_channels)
        self._group: str | None = None
        self._chans: tuple[str, ...] = ()
        self._factor = 0
        self._sos = None
        self._zi = None
        self._n_in = 0          # input samples of the group since the start (decimation phase)
        self._expected_ns: int | None = None
        self._buf_t: deque = deque()   # decimated chunks since the last restart
        self._buf_x: deque = deque()
        self._n_buf = 0
        self._since_ns: int | None = None  # first usable decimated sample after a restart
        self._next_update_ns: int | None = None
        self._decays_done: set = set()
        self._excitation = ExcitationLog()
        self._tp: _TestPoint | None = None
        self._n_tp = 0
        self._latest: dict[str, ModalEstimate] = {}
        self._tracks: dict[str, dict[str, float]] = {}  # band -> track name -> latest Hz
        self._flight_base: dict[str, ModalEstimate] = {}  # best of the first test point
        self._history: deque = deque(maxlen=2000)
        self._margins: deque = deque(maxlen=50)
        self.n_restarts = 0

    # -- results --------------------------------------------------------------------------

    @property
    def estimates(self) -> dict[str, ModalEstimate]:
        """The latest estimate of each mode."""
        return dict(self._latest)

    @property
    def history(self) -> list[ModalEstimate]:
        """Recent estimates, in time order (bounded)."""
        return list(self._history)

    @property
    def flutter_margins(self) -> list[FlutterMarginPoint]:
        """One point per completed test point (bounded)."""
        return list(self._margins)

    # -- streaming contract ---------------------------------------------------------------

    def process(self, block: Block, mask: np.ndarray | None = None) -> list[Event]:
        c = self.config
        if self._exc_channel is not None and self._exc_channel in block.channels:
            self._excitation.note(block.times_ns(),
                                  block.data[:, block.channels.index(self._exc_channel)])
        chans = [ch for ch in block.channels
                 if (ch in c.channels if c.channels is not None else ch in self._accel)]
        if not chans:
            return self.context.ready_events()
        if self._group is None:
            self._start(block, tuple(chans))
        elif block.group != self._group:
            raise ConfigError(f"[modal]: reference channels {list(chans)} of group "
                              f"{block.group!r} and {list(self._chans)} of group "
                              f"{self._group!r}: give channels of one group")
        idx = [block.channels.index(ch) for ch in self._chans]
        x = np.asarray(block.data[:, idx], dtype=float)
        t = block.times_ns()
        bad = ~np.isfinite(x).all(axis=1)
        if mask is not None:
            bad |= mask[:, idx].any(axis=1)
        if self._expected_ns is not None and block.t0_ns > self._expected_ns + 0.5e9 / block.rate_hz:
            self._restart(block.t0_ns)
            # a gap: the decimation phase follows the sample count of the missing time
            self._n_in += int(round((block.t0_ns - self._expected_ns) * block.rate_hz / 1e9))
        self._expected_ns = block.end_ns
        # good stretches of the block; a bad sample restarts everything
        edges = np.flatnonzero(np.diff(np.concatenate([[1], bad.astype(np.int8), [1]])))
        pos = 0
        for a, b in zip(edges[::2], edges[1::2]):
            if a > pos:  # bad samples [pos, a)
                self._n_in += a - pos
                self._restart(int(t[a]))
            self._ingest(t[a:b], x[a:b])
            pos = b
        if pos < len(t):
            self._n_in += len(t) - pos
            self._restart(int(t[-1]) + 1)
        return self.context.ready_events()

    def finish(self) -> list[Event]:
        events = self.context.ready_events(final=True)  # files every waiting estimate
        ev = self._close_test_point()
        return events + ([ev] if ev is not None else [])

    # -- decimation and buffer ------------------------------------------------------------

    def _start(self, block: Block, chans: tuple[str, ...]) -> None:
        c = self.config
        ratio = block.rate_hz / c.rate_hz
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(f"[modal]: rate_hz={c.rate_hz} must divide the rate of "
                              f"{list(chans)} ({block.rate_hz} Hz) by an integer")
        self._group, self._chans, self._factor = block.group, chans, int(round(ratio))
        self._rate_in = block.rate_hz
        if self._factor > 1:
            self._sos = signal.butter(8, 0.4 * c.rate_hz, fs=block.rate_hz, output="sos")

    def _restart(self, t_ns: int) -> None:
        self._zi = None
        self._buf_t.clear()
        self._buf_x.clear()
        self._n_buf = 0
        self._since_ns = None
        self.n_restarts += 1

    def _ingest(self, t: np.ndarray, x: np.ndarray) -> None:
        if not len(t):
            return
        if self._sos is not None:
            if self._zi is None:
                self._zi = np.ascontiguousarray(
                    signal.sosfilt_zi(self._sos)[:, :, None] * x[0][None, None, :])
            y = sosfilt_cols(self._sos, np.ascontiguousarray(x, dtype=float), self._zi)
        else:
            y = x
        k = (-self._n_in) % self._factor  # first sample on the decimation grid
        self._n_in += len(t)
        td, yd = t[k::self._factor], y[k::self._factor]
        if not len(td):
            return
        if self._since_ns is None:
            self._since_ns = int(td[0]) + int(self.config.settle_s * 1e9)
        self._buf_t.append(td)
        self._buf_x.append(yd)
        self._n_buf += len(td)
        # decisions on the decimated grid: ambient updates and decays due within this chunk
        due = self._next_due()
        if td[-1] >= due:
            for tk in td[np.searchsorted(td, due):].tolist():
                if tk >= due:
                    self._due(tk)
                    due = self._next_due()
        # keep the ambient window, and for an excitation whose decay is still to come the
        # ambient data before it (its noise level; a sweep can last longer than the
        # window), bounded by MAX_KEEP_S whatever the command does
        c = self.config
        now = int(td[-1])
        horizon = now - int((c.window_s + 1.0 / c.rate_hz) * 1e9)
        for a, b in self._excitation.intervals:
            if (a, b) not in self._decays_done:
                horizon = min(horizon, a - int(c.decay_noise_s * 1e9))
        horizon = max(horizon, now - int(self.MAX_KEEP_S * 1e9))
        while len(self._buf_t) > 1 and self._buf_t[0][-1] < horizon:
            self._n_buf -= len(self._buf_t.popleft())
            self._buf_x.popleft()

    def _decay_times(self, b: int) -> tuple[int, int]:
        t0 = b + int(self.config.decay_delay_s * 1e9)
        return t0, t0 + int(self.config.decay_s * 1e9)

    def _next_due(self) -> int:
        """Data time of the next ambient update or decay fit."""
        nxt = self._next_update_ns if self._next_update_ns is not None else -(1 << 62)
        for a, b in self._excitation.intervals:
            if (a, b) not in self._decays_done:
                nxt = min(nxt, self._decay_times(b)[1])
        return nxt

    def _due(self, tk: int) -> None:
        """Run what is due at decimated sample time ``tk`` (the buffer holds it)."""
        upd = int(self.config.update_s * 1e9)
        if self._next_update_ns is None:
            self._next_update_ns = (tk // upd + 1) * upd
        elif tk >= self._next_update_ns:
            self._next_update_ns = (tk // upd + 1) * upd
            self._ambient(tk)
        for a, b in self._excitation.intervals:
            t_dec0, t_dec1 = self._decay_times(b)
            if t_dec1 <= tk and (a, b) not in self._decays_done:
                self._decays_done.add((a, b))
                if tk - t_dec1 < 1e9:  # not one that ended long ago (before a restart)
                    self._decay(a, b, t_dec0, t_dec1)
        if len(self._decays_done) > 200:
            self._decays_done &= {tuple(iv) for iv in self._excitation.intervals}

    def _window(self, t0_ns: int, t1_ns: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Decimated samples with t0 <= t <= t1, or None if the buffer does not cover it."""
        if self._since_ns is None or t0_ns < self._since_ns or not self._buf_t:
            return None
        t = np.concatenate(self._buf_t)
        if t[0] > t0_ns:
            return None
        sel = (t >= t0_ns) & (t <= t1_ns)
        return t[sel], np.concatenate(self._buf_x)[sel]

    # -- estimators -----------------------------------------------------------------------

    def _ambient(self, t1: int) -> None:
        c = self.config
        t0 = t1 - int(c.window_s * 1e9)
        if self._excitation.overlaps(t0, t1, c.excitation_ringdown_s):
            return
        w = self._window(t0, t1)
        if w is None:
            return
        _, y = w
        y = y - y.mean(axis=0)
        poles = ssi_cov(y, c.rate_hz, block_rows=c.ssi_block_rows, orders=c.ssi_orders,
                        f_range=(min(m.f_lo_hz for m in c.modes), max(m.f_hi_hz for m in c.modes)))
        spec = np.abs(np.fft.rfft(y, axis=0)) ** 2
        f = np.fft.rfftfreq(len(y), 1 / c.rate_hz)
        found = []
        for m in c.modes:
            if not m.ambient:
                continue
            inband = (f >= m.f_lo_hz) & (f <= m.f_hi_hz)
            j_band = int(np.argmax(spec[inband].sum(axis=0)))  # where the band is strongest
            cand = [p for p in poles if m.f_lo_hz <= p.frequency_hz <= m.f_hi_hz]
            peaks = _distinct_peaks(cand, spec, f, j_band) if cand else \
                [(float(f[inband][np.argmax(spec[inband, j_band])]), 0.05)]
            # each peak is fitted in its share of the band (split at the geometric mean of
            # neighbours in frequency; the peaks stay strongest first for the tracks)
            by_f = sorted(pk[0] for pk in peaks)
            edges = [m.f_lo_hz] + [math.sqrt(a * b) for a, b in zip(by_f, by_f[1:])] \
                + [m.f_hi_hz]
            fits = []
            for fg, zg in peaks:
                lo, hi = edges[by_f.index(fg)], edges[by_f.index(fg) + 1]
                k = np.argmin(np.abs(f - fg))
                j = int(np.argmax(spec[k])) if len(peaks) > 1 else j_band
                fit = fit_ambient_mode(y[:, j], c.rate_hz, fg, zg, band_hz=(lo, hi),
                                       kappa=c.band_kappa, coloured=c.coloured_forcing)
                edge = 0.02 * (hi - lo)
                if fit is None or not lo + edge <= fit.frequency_hz <= hi - edge:
                    continue  # on its band's edge: a neighbour's skirt, not a mode
                if not fit.sigma_damping_ratio < fit.damping_ratio:
                    continue  # damping unknown to within itself: no mode was resolved
                fits.append((fit, j))
            for name, fit in self._associate(m.name, [ft for ft, _ in fits]).items():
                j = next(jj for ft, jj in fits if ft is fit)
                found.append(ModalEstimate(name, t1, "ambient", fit.frequency_hz,
                                           fit.damping_ratio, fit.sigma_frequency_hz,
                                           fit.sigma_damping_ratio, self._chans[j], c.window_s,
                                           sigma_frequency_au_hz=fit.sigma_frequency_au_hz,
                                           sigma_damping_au=fit.sigma_damping_au,
                                           band=m.name))
        if found:
            self._book(found, t0, t1)

    def _associate(self, mode: str, fits: list) -> dict:
        """Track names for this window's fits of one band: ``mode`` and, once two distinct
        modes have been seen in the band at once, ``mode#2``. Each track follows its own
        mode by frequency continuity (the assignment nearest in relative frequency to the
        tracks' latest values), so the named track never jumps to a neighbour because the
        neighbour happened to be the stronger in this window."""
        tracks = self._tracks.setdefault(mode, {})
        if not fits:
            return {}
        names = [mode, f"{mode}#2"][: max(len(tracks), len(fits))]
        if not tracks:
            # the first sight: the strongest (first listed) is the named mode
            out = dict(zip(names, fits))
        else:
            best, out = math.inf, {}
            for perm in itertools.permutations(names, len(fits)):
                if len(fits) == 1 and perm[0] not in tracks:
                    continue  # a lone mode goes to a known track
                cost = sum(abs(math.log(ft.frequency_hz / tracks[n])) if n in tracks else 0.5
                           for n, ft in zip(perm, fits))
                if cost < best:
                    best, out = cost, dict(zip(perm, fits))
        for n, ft in out.items():
            tracks[n] = ft.frequency_hz
        return out

    def _decay(self, a: int, b: int, t0: int, t1: int) -> None:
        c = self.config
        if any(a2 > b and a2 <= t1 for a2, _ in self._excitation.intervals):
            return  # the next excitation came before the decay was over
        w = self._window(t0, t1)
        if w is None:
            return
        _, y = w
        j = int(np.argmax(np.sum((y - y.mean(axis=0)) ** 2, axis=0)))  # named channel
        guesses = []
        for m in c.modes:
            prev = self._latest.get(m.name)
            guesses.append((prev.frequency_hz, prev.damping_ratio) if prev is not None
                           else (0.5 * (m.f_lo_hz + m.f_hi_hz), 0.05))
        # the ambient response just before the excitation: the noise level under the decay
        noise = None
        ring = int(c.excitation_ringdown_s * 1e9)
        n0 = max([a - int(c.decay_noise_s * 1e9)]
                 + [b2 + ring + 1 for a2, b2 in self._excitation.intervals if a2 < a])
        if a - n0 >= c.decay_s * 1e9:  # at least one decay's length of clean data
            wn = self._window(n0, a - 1)
            if wn is not None:
                noise = wn[1]
        fits = fit_decay_modes(y, c.rate_hz, guesses,
                               bands_hz=[(m.f_lo_hz, m.f_hi_hz) for m in c.modes], noise=noise)
        found = [ModalEstimate(m.name, t0, "decay", d.frequency_hz, d.damping_ratio,
                               d.sigma_frequency_hz, d.sigma_damping_ratio, self._chans[j],
                               c.decay_s)
                 for m, d in zip(c.modes, fits) if d is not None]
        if found:
            self._book(found, t0, t1)

    # -- test points, baselines, events ---------------------------------------------------

    def _book(self, found: list[ModalEstimate], t0: int, t1: int) -> None:
        """File estimates once the flight condition over [t0, t1] is known."""
        needs = ("dynamic_pressure_pa", "mach")
        self.context.when_available(t1, needs, lambda ctx: self._file(ctx, found, t0, t1))

    def _file(self, ctx: FlightContext, found: list[ModalEstimate], t0: int, t1: int):
        c = self.config
        qs = [ctx.value("dynamic_pressure_pa", int(t)) for t in np.linspace(t0, t1, 5)]
        q = float(np.mean(qs))
        mach = ctx.value("mach", t1)
        if math.isfinite(q) and q > 0 and (max(qs) - min(qs)) / q > c.test_point_q_tolerance:
            return None  # not a stabilised condition
        events = []
        tp = self._tp
        new_tp = tp is None or (math.isfinite(q) and math.isfinite(tp.q_pa) and
                                abs(q / tp.q_pa - 1) > c.test_point_q_tolerance)
        if new_tp:
            if tp is not None:
                ev = self._close_test_point()
                if ev is not None:
                    events.append(ev)
            self._n_tp += 1
            self._tp = tp = _TestPoint(self._n_tp, q, t0)
        pair = {}
        for e in found:
            e = replace(e, dynamic_pressure_pa=q, mach=mach, test_point=tp.index)
            pair[e.mode] = e
            self._latest[e.mode] = e
            self._history.append(e)
            best = tp.best.get(e.mode)
            if best is None or e.sigma_damping_ratio < best.sigma_damping_ratio:
                tp.best[e.mode] = e
            events.append(self._estimate_event(e))
            events += self._check(tp, e)
        if c.flutter_pair is not None and all(n in pair for n in c.flutter_pair):
            fm = _margin(*(pair[n] for n in c.flutter_pair))
            if found[0].method == "decay":
                tp.margins.append(fm)
            else:  # overlapping windows are not independent: keep the one with most data
                tp.ambient_margin = fm
        return events

    def _estimate_event(self, e: ModalEstimate) -> Event:
        vals = (Quantity("frequency", e.frequency_hz, "Hz", e.sigma_frequency_hz),
                Quantity("damping_ratio", e.damping_ratio, "1", e.sigma_damping_ratio),
                Quantity("q", e.dynamic_pressure_pa, "Pa"), Quantity("mach", e.mach, "1"),
                Quantity("duration", e.duration_s, "s"))
        if e.method == "ambient":
            vals += (Quantity("frequency_sigma_au", e.sigma_frequency_au_hz, "Hz"),
                     Quantity("damping_ratio_sigma_au", e.sigma_damping_au, "1"))
        return Event(EventKind.MODAL_ESTIMATE, e.t_ns, self.name, Severity.INFO, (e.channel,),
                     f"{e.mode}: {e.frequency_hz:.2f} ± {e.sigma_frequency_hz:.2f} Hz, "
                     f"damping {100 * e.damping_ratio:.1f} ± {100 * e.sigma_damping_ratio:.1f} % "
                     f"({e.method}, test point {e.test_point})", values=vals)

    def _check(self, tp: _TestPoint, e: ModalEstimate) -> list[Event]:
        m = None if e.second_track else next(mm for mm in self.config.modes
                                              if mm.name == e.band)
        if m is not None and (m.baseline_frequency_hz is not None
                              or m.baseline_damping is not None):
            base_f = m.baseline_frequency_hz if m.baseline_frequency_hz is not None else math.nan
            base_z = m.baseline_damping if m.baseline_damping is not None else math.nan
            return self._compare(tp, e, base_f, base_z, 0.0, 0.0, "the configured baseline",
                                 "config")
        # the point's baseline: its most certain estimate before this one (the first may
        # be a poor one; a later, sharper one replaces it once compared)
        base = tp.baseline.get(e.mode)
        if base is None:
            tp.baseline[e.mode] = base = e
        events = self._compare(tp, e, base.frequency_hz, base.damping_ratio,
                               base.sigma_frequency_hz, base.sigma_damping_ratio,
                               "the test point's baseline", "point")
        # (only while the baseline is being established, the point's first window of
        # estimates: sigma falls with the damping, so a sharper estimate later on could be
        # a gradual drop, which must be measured against the baseline, not become it)
        since = tp.baseline_since_ns.setdefault(e.mode, base.t_ns)
        if (e.sigma_damping_ratio < base.sigma_damping_ratio
                and e.t_ns - since <= self.config.window_s * 1e9):
            tp.baseline[e.mode] = e
        fb = self._flight_base.get(e.mode)
        if fb is not None and fb.test_point != tp.index:
            events += self._compare(tp, e, fb.frequency_hz, fb.damping_ratio,
                                    fb.sigma_frequency_hz, fb.sigma_damping_ratio,
                                    f"the flight baseline (test point {fb.test_point})", "flight")
        return events

    def _compare(self, tp: _TestPoint, e: ModalEstimate, base_f: float, base_z: float,
                 s_bf: float, s_bz: float, what: str, key: str) -> list[Event]:
        c = self.config
        events = []
        vals = (Quantity("frequency", e.frequency_hz, "Hz", e.sigma_frequency_hz),
                Quantity("damping_ratio", e.damping_ratio, "1", e.sigma_damping_ratio),
                Quantity("baseline_frequency", base_f, "Hz", s_bf),
                Quantity("baseline_damping_ratio", base_z, "1", s_bz),
                Quantity("q", e.dynamic_pressure_pa, "Pa"))
        df = e.frequency_hz - base_f
        if (math.isfinite(df) and abs(df) > c.frequency_shift_limit * base_f
                and abs(df) > 2 * math.hypot(e.sigma_frequency_hz, s_bf)
                and ("shift", key, e.mode) not in tp.latched):
            tp.latched.add(("shift", key, e.mode))
            events.append(Event(EventKind.FREQUENCY_SHIFT, e.t_ns, self.name, Severity.CAUTION,
                                (e.channel,), f"{e.mode}: frequency {e.frequency_hz:.2f} Hz, "
                                f"{100 * df / base_f:+.1f} % from {what} {base_f:.2f} Hz",
                                values=vals))
        # alarms on evidence: the estimate's confidence bound, not its value, past the limit
        dz = base_z - e.damping_ratio
        sig = e.sigma_damping_ratio if math.isfinite(e.sigma_damping_ratio) else math.inf
        upper = e.damping_ratio + c.confidence_z * sig
        low = self._low_on_two_windows(tp, e, upper < c.min_damping)
        # the baseline is an estimate too: the drop past the limit must stand out of both
        # errors (for a configured baseline, of the estimate's alone)
        k = 1 - c.damping_drop_limit
        s_b = s_bz if math.isfinite(s_bz) else math.inf
        # (and a baseline too uncertain to measure such a drop is none: its sigma must be
        # under half the drop limit)
        drop = (math.isfinite(dz) and s_b <= 0.5 * c.damping_drop_limit * base_z
                and k * base_z - e.damping_ratio > c.confidence_z * math.hypot(k * s_b, sig))
        if low and ("minimum", e.mode) not in tp.latched:
            tp.latched.add(("minimum", e.mode))
            events.append(Event(EventKind.DAMPING_DROP, e.t_ns, self.name, Severity.WARNING,
                                (e.channel,), f"{e.mode}: damping {100 * e.damping_ratio:.1f} % "
                                f"(upper bound {100 * upper:.1f} %) below the minimum "
                                f"{100 * c.min_damping:.1f} %", values=vals))
        elif drop and not low and ("damping", key, e.mode) not in tp.latched:
            tp.latched.add(("damping", key, e.mode))
            events.append(Event(EventKind.DAMPING_DROP, e.t_ns, self.name, Severity.CAUTION,
                                (e.channel,), f"{e.mode}: damping {100 * e.damping_ratio:.1f} %, "
                                f"{100 * dz / base_z:.0f} % below {what} {100 * base_z:.1f} %",
                                values=vals))
        return events

    def _low_on_two_windows(self, tp: _TestPoint, e: ModalEstimate, low: bool) -> bool:
        """The minimum-damping WARNING needs the bound below the minimum on every ambient
        estimate for a whole window (so on two windows that share no data): estimates come every ``update_s`` from overlapping windows, so at a true
        damping just above the limit a single 95 % bound below it is expected every few
        minutes. A decay is one independent estimate and counts at once."""
        if not low:
            if e.method == "ambient":
                tp.low_since_ns.pop(e.mode, None)  # the run of low windows is broken
            return False
        if e.method != "ambient":
            return True
        t0 = tp.low_since_ns.setdefault(e.mode, e.t_ns)
        return e.t_ns - t0 >= self.config.window_s * 1e9

    def _close_test_point(self) -> Event | None:
        """The flutter margin of the test point just completed, and its trend."""
        tp, c = self._tp, self.config
        self._tp = None
        if tp is None:
            return None
        for mode, best in tp.best.items():
            self._flight_base.setdefault(mode, best)
        if c.flutter_pair is None:
            return None
        fms = tp.margins + ([tp.ambient_margin] if tp.ambient_margin is not None else [])
        fms = [m for m in fms if math.isfinite(m[0]) and m[1] > 0]
        if not fms:
            return None
        # inverse-variance mean of the independent margins of this test point
        w = np.array([1 / m[1] ** 2 for m in fms])
        F = float(np.sum(w * np.array([m[0] for m in fms])) / np.sum(w))
        sF = float(1 / math.sqrt(np.sum(w)))
        if len(fms) > 1:  # their scatter, if larger than they claim
            chi2 = float(np.sum(w * (np.array([m[0] for m in fms]) - F) ** 2)) / (len(fms) - 1)
            sF *= math.sqrt(max(chi2, 1.0))
        chans = tuple(sorted({ch for m in fms for ch in m[2]}))
        t_ns = max(e.t_ns for e in tp.best.values())
        q = tp.q_pa
        pts = [m for m in self._margins if math.isfinite(m.dynamic_pressure_pa)][-5:]
        qf = math.nan
        if math.isfinite(q) and len(pts) >= 2:
            qq = np.array([m.dynamic_pressure_pa for m in pts] + [q])
            FF = np.array([m.margin for m in pts] + [F])
            ww = 1 / np.maximum(np.array([m.sigma_margin for m in pts] + [sF]),
                                1e-9 * np.max(np.abs(FF)))
            roots = np.roots(np.polyfit(qq, FF, 2, w=ww))
            roots = roots[np.isreal(roots)].real
            roots = roots[roots > q]
            if len(roots) and F > 0:
                qf = float(roots.min())
        point = FlutterMarginPoint(t_ns, tp.index, q, F, sF, qf)
        self._margins.append(point)
        close = math.isfinite(qf) and qf < 1.2 * q
        msg = (f"flutter margin {F:.3g} ± {sF:.2g} (rad/s)^4 at q = {q:.0f} Pa"
               + (f"; trend reaches zero at q = {qf:.0f} Pa ({qf / q:.2f} x)" if math.isfinite(qf)
                  else ""))
        return Event(EventKind.FLUTTER_MARGIN, t_ns, self.name,
                     Severity.WARNING if (F <= 0 or close) else Severity.INFO, chans,
                     f"test point {tp.index}: {msg}",
                     values=(Quantity("margin", F, "rad^4/s^4", sF), Quantity("q", q, "Pa"),
                             Quantity("predicted_flutter_q", qf, "Pa"),
                             Quantity("estimates", len(fms), "1")))


def _margin(e1: ModalEstimate, e2: ModalEstimate) -> tuple[float, float, tuple[str, ...]]:
    """Zimmerman-Weissenburger margin of two estimates and its first-order uncertainty."""
    p = np.array([e1.frequency_hz, e1.damping_ratio, e2.frequency_hz, e2.damping_ratio])
    s = np.array([e1.sigma_frequency_hz, e1.sigma_damping_ratio, e2.sigma_frequency_hz,
                  e2.sigma_damping_ratio])
    F = flutter_margin(*p)
    grad = np.empty(4)
    for i in range(4):
        h = 1e-6 * max(abs(p[i]), 1e-4)
        d = np.zeros(4)
        d[i] = h
        grad[i] = (flutter_margin(*(p + d)) - flutter_margin(*(p - d))) / (2 * h)
    return F, float(math.sqrt(np.sum((grad * s) ** 2))), tuple({e1.channel, e2.channel})
