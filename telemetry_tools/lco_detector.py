"""Sustained-oscillation (LCO) detection on accelerometers.

Per channel and frequency band: a band-pass filter, upward zero crossings (interpolated)
that cut the signal into cycles, the peak of each cycle, and the background level: the rms
of the quietest 1 s segment of the last ``background_s`` (a minimum tracker, so that an
oscillation that has been building up does not raise its own bar). An oscillation is
declared when, over the last ``min_cycles`` cycles,

* the frequency is steady: that of the first half of the run within +-``freq_tolerance`` of
  that of the second half, and every period within +-``freq_tolerance`` of their median;
  or, over ``relaxed_cycles`` cycles, every period within +-``period_tolerance`` (a freeplay
  LCO's cycles jitter by a few per cent under turbulence and impacts; narrow-band
  turbulence response rarely stays that steady for twice as long),
* the envelope is steady (coefficient of variation of the cycle peaks below
  ``envelope_cv``): an LCO; or it grows at every cycle, by ``growth_factor`` in all: a
  divergent oscillation (flutter, or an LCO building up), which is reported at once,
* and the amplitude exceeds ``k_sigma`` times the background at the start of the run or
  the absolute limit ``abs_limit_g`` (with the evidence test on, only a divergent run may
  qualify on that limit, and it must still have grown out of the random response),
* and (the evidence test, on by default; docs/detectors.md) the oscillation is shown to be
  self-sustained rather than the random response of a damped mode: steady for
  ``coherence_times`` coherence times of its narrow band's random response, or, after
  ``relaxed_cycles`` steady cycles, a line standing alone above the other bands or carrying
  a phase-locked harmonic; a divergent one must have grown out of the random response,

and no known excitation (the FCS command channel) was active during the run or its
ring-down. One oscillation is one event: the tracks (channel x band) in LCO at the same
frequency (within 5 %) form one *episode*; its first declaration raises the ``lco_onset``
(the alarm does not wait for the other channels), later channels join it silently, and the
episode's one ``lco_end`` comes when its last channel ends, naming every channel in it,
the largest first. A hole in the data (a gap between blocks, or masked samples) of up to
``gap_bridge_s`` keeps the run of cycles: a lost telemetry packet does not end an LCO or
delay its declaration. Across a gap between blocks the filters are carried on a linear
prediction of the missing samples (``gap_fill_order``; only the cycle around the hole is
lost); where that cannot be had, and at masked samples, the filter restarts from rest at
the first good sample, and the cycles of its settling, until its slowest pole has decayed
to 1 %, are not used. Amplitudes are in g at the
LCO frequency (divided by the band-pass gain there). Saturated samples are used (the
pipeline passes only NaN, spikes and stuck samples as holes): a clipped oscillation still
crosses zero, and its amplitude is then a lower bound. Longer
holes break the run. Random turbulence response stays coherent for about 1/(2 pi zeta) cycles; its
envelope is Rayleigh-like (coefficient of variation about 0.5), so the envelope test rejects
it long before persistence alone would. Events: ``lco_onset`` (time of the first cycle of the
qualifying run), ``lco_growth``, ``lco_end``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import signal

from ._gap_fill import predict
from ._lco_kernels import END_OF_DATA, GAP, GROWTH, INVALID, ONSET, STATE_KEYS, STOPPED, \
    lco_block, new_state
from .blocks import Block
from .detector_base import ExcitationLog, FlightContext, config_from, require
from .events import Event, EventKind, Quantity, Severity

__all__ = ["LcoConfig", "LcoDetector", "LcoState", "octave_bank"]


@dataclass(frozen=True)
class LcoConfig:
    """Parameters of :class:`LcoDetector` (see module docstring).

    Attributes
    ----------
    channels : tuple of str, optional
        Accelerometers watched; None: every channel of quantity ``acceleration``.
    bands_hz : tuple of (float, float)
        Wide band-pass bands (Hz), one track per channel and band; the first also watches
        for a divergent oscillation.
    bank_hz, bank_per_octave, bank_width_octaves : (float, float), int, float or None
        A bank of narrow bands covering ``bank_hz``, ``bank_per_octave`` to the octave
        (0: none), each ``bank_width_octaves`` wide (narrower than the spacing leaves
        gaps; None: 1.5 times the spacing, so that neighbours overlap: a quarter
        octave at the default 6 to the octave, half an octave at the 3 of issue 11's
        first bank). A line well
        above the random response beside it stands out in a narrow band long before it
        does in the wide one.
    k_sigma : float
        Amplitude threshold in multiples of the background rms.
    abs_limit_g : float
        With the evidence test off, an oscillation above this amplitude (g) qualifies
        whatever the background. With it on (the default) no amplitude alone declares an
        LCO: a divergent run above it qualifies only if it has also grown out of the random
        response (``divergent_excess``).
    min_amplitude_g : float
        Never declared below this amplitude (g).
    min_cycles : int
        Cycles of a divergent run (every period within ``freq_tolerance``, the peak growing
        at every cycle, by ``growth_factor`` in all), watched in the first wide band.
    freq_tolerance : float
        Divergent run: each period; any run: the first half's mean period against the
        second's.
    period_tolerance, relaxed_cycles : float, int
        An LCO run: every period within ``period_tolerance`` of the median, over at least
        ``relaxed_cycles`` cycles and at least ``coherence_times`` coherence times.
    coherence_times : float
        How many coherence times of the band's own random response an LCO must stay
        steady (frequency and envelope) for: narrow-band random response does so for
        about one (docs/detectors.md: the evidence test). Default 6, with the bank
        (``bank_per_octave``) that measures it. 0: off, the amplitude rules of issue 4
        (an oscillation above ``abs_limit_g`` qualifies whatever the background), which
        raise false alarms on the random response of a lightly damped mode (about 17 an
        hour on the independent family).
    coherence_lag_max, coherence_memory_cycles, coherence_delay_cycles : int, float, int
        The coherence time is the lag (cycles, up to ``coherence_lag_max``) at which the
        magnitude of the autocorrelation of the band's complex envelope (one sample a cycle)
        falls to 1/e, exponentially weighted over ``coherence_memory_cycles``, each cycle
        entering ``coherence_delay_cycles`` late (the run being judged is not its own
        background) and none during an LCO.
    coherence_ready_cycles, coherence_default_cycles : float
        Until the background weighs this many cycles, and in wide bands (where several
        modes share the zero crossings), the coherence time is the default (16 cycles: a
        mode of 1 % damping).
    max_run_cycles : int
        Longest run examined (the cycle memory of a track).
    coherence_max_ratio : float
        An oscillation more than this many times the background's level is judged with
        the default coherence time: a background of another regime (the ground run, calm
        air before a patch) says nothing of the random response now.
    line_excess, line_regime_max, line_memory_s : float, float, float
        A line standing alone needs no run of coherence times (only ``relaxed_cycles``
        steady cycles): its narrow band above ``line_excess`` times its background level
        (the rms envelope of its own random response), relative to the rise of the
        channel's other bands (power over ``line_memory_s`` against their background,
        the median of the bands two or more steps away), while that common rise is at most
        ``line_regime_max``. One turbulence drives every band: for one band to rise that
        far alone its mode's damping must have fallen ``line_excess`` squared times.
        0: off.
    line_delay_s, line_background_s, line_ready_s : float
        The background power of each band: a mean over ``line_background_s`` of the samples
        older than the run judged and a second of build-up before it (a ring holds the last
        ``line_delay_s``, the longest such stretch), none from an LCO or an excitation; not
        used before ``line_ready_s`` of it.
    line_floor_ratio : float
        The line's band, or at least two of the other bands it is judged against, must
        have held random response, not only sensor noise, before it: a background rms at
        least this many times the channel's noise floor (white noise: power in proportion
        to a band's width; the floor from the band with the least power per Hz). After a
        ground run or calm air, where every band sat at the floor, a mode rising with the
        turbulence would otherwise look like a line alone. 0: off.
    harmonic_lock_tolerance, harmonic_phase_r, harmonic_excess : float, float, float
        Nor does an LCO that carries a phase-locked harmonic: a bank band passing 2f or 3f
        ran through the same stretch at h x f to within ``harmonic_lock_tolerance`` (mean
        frequency), steadily (cycle peaks within twice ``envelope_cv``), each of its cycles
        starting at the same phase of the fundamental (mean resultant length of h x the
        fundamental's phase at their starts at least ``harmonic_phase_r``), and both it and
        the fundamental stand more than ``harmonic_excess`` times above their bands'
        background levels times the common rise of the channel's other bands (those
        passing none of the first seven harmonics). A linear mode's random response has no harmonics; a freeplay
        LCO's fill the bank, so that it never stands alone. ``harmonic_lock_tolerance = 0``:
        off (``harmonic_phase_r = 0`` only drops the phase test).
    divergent_excess : float
        With the evidence test on, a divergent oscillation alarms at once only when it has
        grown out of the random response: in the bank band passing its frequency best it
        stands this many times above the band's background level relative to the other
        bands' common rise (as ``line_excess``), or, where they cannot say, this times
        ``line_regime_max`` above it. The envelope of a lightly damped mode's random
        response rises at every cycle out of each fade, by 1.5 times within a coherence
        time. 0: off.
    envelope_cv : float
        Largest coefficient of variation of the cycle peaks of an LCO.
    background_s : float
        Memory of the background minimum tracker (1 s segments).
    excitation_channel, excitation_ringdown_s : str or None, float
        The FCS command (None: the stream's channel of role ``excitation``, see
        :func:`~telemetry_tools.channels.resolve_roles`); nothing is declared while it is
        active or this long after it.
    gap_bridge_s : float
        Longest hole (gap or masked samples) that keeps the run of cycles.
    gap_fill_order, gap_fill_history_s : int, float
        A gap between blocks of up to ``gap_bridge_s`` (a lost packet) is carried across
        on a linear prediction of the missing samples (an AR model of this order fitted
        to the last ``gap_fill_history_s`` of each channel), so that the band-pass filters
        need not restart and settle; nothing but the filters' state is taken from the
        prediction. The history must hold at least 4 x the order of samples (and a
        quarter of ``gap_fill_history_s``): at the defaults no gap is filled below 128 Hz.
        0: restart after every hole (as for masked samples).
    end_cycles, end_fraction : int, float
        An LCO ends after this many cycles below this fraction of its amplitude (or off
        its frequency).
    growth_factor : float
        ``lco_growth`` each time the peak grows by this factor; a strict run growing
        every cycle by this much overall is a divergent oscillation.
    filter_order : int
        Order of the Butterworth band-pass (even).
    """

    channels: tuple[str, ...] | None = None
    bands_hz: tuple[tuple[float, float], ...] = ((4.0, 40.0),)
    bank_hz: tuple[float, float] = (4.0, 40.0)
    bank_per_octave: int = 6
    bank_width_octaves: float | None = None
    k_sigma: float = 6.0
    abs_limit_g: float = 0.5
    min_amplitude_g: float = 0.02
    min_cycles: int = 8
    freq_tolerance: float = 0.02
    period_tolerance: float = 0.08
    relaxed_cycles: int = 10
    envelope_cv: float = 0.12
    background_s: float = 20.0
    excitation_channel: str | None = None
    excitation_ringdown_s: float = 3.0
    gap_bridge_s: float = 0.25
    gap_fill_order: int = 64
    gap_fill_history_s: float = 2.0
    end_cycles: int = 4
    end_fraction: float = 0.5
    growth_factor: float = 1.5
    filter_order: int = 4
    coherence_times: float = 6.0
    coherence_lag_max: int = 60
    coherence_memory_cycles: float = 300.0
    coherence_delay_cycles: int = 40
    coherence_ready_cycles: float = 20.0
    coherence_default_cycles: float = 16.0
    max_run_cycles: int = 240
    coherence_max_ratio: float = 30.0
    line_excess: float = 10.0
    line_regime_max: float = 3.0
    line_memory_s: float = 1.0
    line_delay_s: float = 4.0
    line_background_s: float = 30.0
    line_ready_s: float = 2.0
    line_floor_ratio: float = 2.0
    harmonic_lock_tolerance: float = 0.005
    harmonic_excess: float = 4.0
    harmonic_phase_r: float = 0.9
    divergent_excess: float = 4.0

    def __post_init__(self) -> None:
        bands = tuple(tuple(float(x) for x in b) for b in self.bands_hz)
        for lo, hi in bands:
            if not 0 < lo < hi:
                raise ValueError(f"LCO band ({lo}, {hi}) Hz must have 0 < low < high")
        object.__setattr__(self, "bands_hz", bands)
        object.__setattr__(self, "bank_hz", tuple(float(x) for x in self.bank_hz))
        if self.channels is not None:
            object.__setattr__(self, "channels", tuple(self.channels))
        require([
            (self.min_cycles >= 3, f"min_cycles={self.min_cycles} must be >= 3"),
            (self.relaxed_cycles >= self.min_cycles,
             f"relaxed_cycles={self.relaxed_cycles} must be >= min_cycles={self.min_cycles}"),
            (self.k_sigma > 0, f"k_sigma={self.k_sigma} must be > 0"),
            (self.abs_limit_g > 0, f"abs_limit_g={self.abs_limit_g} must be > 0 g"),
            (self.min_amplitude_g >= 0, f"min_amplitude_g={self.min_amplitude_g} must be >= 0 g"),
            (0 < self.freq_tolerance < 0.5, f"freq_tolerance={self.freq_tolerance} must be in (0, 0.5)"),
            (0 < self.period_tolerance < 0.5,
             f"period_tolerance={self.period_tolerance} must be in (0, 0.5)"),
            (self.envelope_cv > 0, f"envelope_cv={self.envelope_cv} must be > 0"),
            (self.background_s >= 1, f"background_s={self.background_s} must be >= 1 s"),
            (self.excitation_ringdown_s >= 0,
             f"excitation_ringdown_s={self.excitation_ringdown_s} must be >= 0 s"),
            (self.gap_bridge_s >= 0, f"gap_bridge_s={self.gap_bridge_s} must be >= 0 s"),
            (self.gap_fill_order >= 0, f"gap_fill_order={self.gap_fill_order} must be >= 0"),
            (self.gap_fill_history_s > 0,
             f"gap_fill_history_s={self.gap_fill_history_s} must be > 0 s"),
            (self.end_cycles >= 1, f"end_cycles={self.end_cycles} must be >= 1"),
            (0 < self.end_fraction < 1, f"end_fraction={self.end_fraction} must be in (0, 1)"),
            (self.growth_factor > 1, f"growth_factor={self.growth_factor} must be > 1"),
            (self.filter_order >= 2 and self.filter_order % 2 == 0,
             f"filter_order={self.filter_order} must be even and >= 2 (a band-pass)"),
            (len(self.bands_hz) >= 1, "bands_hz must hold at least one band (the wide band "
                                      "that also watches for divergence)"),
            (0 < self.bank_hz[0] < self.bank_hz[1],
             f"bank_hz={self.bank_hz} must have 0 < low < high"),
            (self.bank_per_octave >= 0, f"bank_per_octave={self.bank_per_octave} must be >= 0"),
            (self.bank_width_octaves is None or 0 < self.bank_width_octaves <= 2,
             f"bank_width_octaves={self.bank_width_octaves} must be None or in (0, 2] octaves"),
            (self.coherence_times >= 0, f"coherence_times={self.coherence_times} must be >= 0"),
            (1 <= self.coherence_lag_max <= 1000,
             f"coherence_lag_max={self.coherence_lag_max} must be in [1, 1000] cycles"),
            (self.coherence_memory_cycles > 1,
             f"coherence_memory_cycles={self.coherence_memory_cycles} must be > 1"),
            (self.coherence_delay_cycles >= 0,
             f"coherence_delay_cycles={self.coherence_delay_cycles} must be >= 0"),
            (self.coherence_default_cycles > 0,
             f"coherence_default_cycles={self.coherence_default_cycles} must be > 0"),
            (self.coherence_max_ratio > 1,
             f"coherence_max_ratio={self.coherence_max_ratio} must be > 1"),
            (self.line_excess == 0 or self.line_excess > 1,
             f"line_excess={self.line_excess} must be 0 (off) or > 1"),
            (self.line_regime_max >= 1,
             f"line_regime_max={self.line_regime_max} must be >= 1"),
            (self.line_memory_s > 0, f"line_memory_s={self.line_memory_s} must be > 0 s"),
            (self.line_delay_s >= 0, f"line_delay_s={self.line_delay_s} must be >= 0 s"),
            (self.line_background_s > self.line_memory_s,
             f"line_background_s={self.line_background_s} must be > line_memory_s="
             f"{self.line_memory_s} s"),
            (self.line_floor_ratio == 0 or self.line_floor_ratio >= 1,
             f"line_floor_ratio={self.line_floor_ratio} must be 0 (off) or >= 1"),
            (0 <= self.harmonic_lock_tolerance < 0.05,
             f"harmonic_lock_tolerance={self.harmonic_lock_tolerance} must be in [0, 0.05)"),
            (self.harmonic_excess >= 1, f"harmonic_excess={self.harmonic_excess} must be >= 1"),
            (0 <= self.harmonic_phase_r <= 1,
             f"harmonic_phase_r={self.harmonic_phase_r} must be in [0, 1]"),
            (self.divergent_excess == 0 or self.divergent_excess >= 1,
             f"divergent_excess={self.divergent_excess} must be 0 (off) or >= 1"),
            (0 < self.line_ready_s <= 3 * self.line_background_s,
             f"line_ready_s={self.line_ready_s} must be in (0, 3 x line_background_s] s"),
            (self.harmonic_lock_tolerance == 0
             or self.max_run_cycles >= 3 * self.relaxed_cycles - 2,
             f"max_run_cycles={self.max_run_cycles} must be >= 3 x relaxed_cycles - 2 = "
             f"{3 * self.relaxed_cycles - 2} (a 3rd harmonic's cycles over the run) while "
             f"harmonic_lock_tolerance={self.harmonic_lock_tolerance} is on"),
            (self.max_run_cycles >= max(self.min_cycles, self.relaxed_cycles),
             f"max_run_cycles={self.max_run_cycles} must be >= relaxed_cycles and min_cycles"),
        ])

    @property
    def track_bands(self) -> tuple[tuple[float, float], ...]:
        """Every band watched: ``bands_hz``, then the bank."""
        width = self.bank_width_octaves
        if width is None:
            width = 1.5 / max(self.bank_per_octave, 1)
        return self.bands_hz + octave_bank(*self.bank_hz, self.bank_per_octave, width)

    @classmethod
    def from_dict(cls, data) -> "LcoConfig":
        return config_from(cls, data, "[lco]")


def octave_bank(lo_hz: float, hi_hz: float, per_octave: int,
                width_octaves: float = 0.5) -> tuple[tuple[float, float], ...]:
    """Bands centred ``per_octave`` to the octave from ``lo_hz`` (the first centre a half step
    above it) up to ``hi_hz``, each from fc / 2^(w/2) to fc x 2^(w/2) (``width_octaves`` w)."""
    if per_octave <= 0:
        return ()
    r = 2.0 ** (1.0 / per_octave)
    half = 2.0 ** (width_octaves / 2.0)
    fc, out = lo_hz * math.sqrt(r), []
    while fc < hi_hz:
        out.append((fc / half, min(fc * half, 1.125 * hi_hz)))
        fc *= r
    return tuple(out)


@dataclass(eq=False)  # by identity: several tracks share one
class _Episode:
    """One oscillation seen on one or more channels (see module docstring)."""

    frequency_hz: float
    t_onset_ns: int
    primary: str                                 # the channel that declared it first
    tracks: dict = field(default_factory=dict)   # (group key, track) in LCO now -> channel
    peaks: dict = field(default_factory=dict)    # channel -> peak amplitude (g)
    freqs: dict = field(default_factory=dict)    # (group key, track) in LCO now -> its Hz


@dataclass
class LcoState:
    """An LCO in progress on one channel and band."""

    channel: str
    band: tuple[float, float]
    t_onset_ns: int
    frequency_hz: float
    amplitude_g: float
    background_g: float
    peak_amplitude_g: float = 0.0
    growth_level: float = 1.0
    quiet_cycles: int = 0
    declared_ns: int = 0
    end_ns: int | None = None


def _settle_s(sos: np.ndarray, rate_hz: float) -> float:
    """Time (s) for the slowest pole of a cascade of biquads to decay to 1 %."""
    r = max(abs(p) for sec in sos for p in np.roots(sec[3:]))
    return math.log(100.0) / (-math.log(r) * rate_hz) if 0 < r < 1 else 0.0


class _GroupTracks:
    """Compiled-kernel state of the tracks (channel x band) of one channel group."""

    def __init__(self, config: LcoConfig, channels: tuple[str, ...], block_channels, rate_hz):
        bands = config.track_bands
        self.tracks = [(ch, b) for ch in channels for b in range(len(bands))]
        self.col = np.array([block_channels.index(ch) for ch, _ in self.tracks], dtype=np.int64)
        sos = [signal.butter(config.filter_order // 2, bands[b], btype="bandpass",
                             fs=rate_hz, output="sos") for _, b in self.tracks]
        self.sos = np.ascontiguousarray(np.array(sos, dtype=float))
        self.zi0 = np.ascontiguousarray(np.array([signal.sosfilt_zi(s) for s in sos]))
        self.band_lo = np.array([bands[b][0] for _, b in self.tracks])
        self.band_hi = np.array([bands[b][1] for _, b in self.tracks])
        # the first band (the widest) also watches for a divergent oscillation
        self.div_track = np.array([b == 0 for _, b in self.tracks])
        # bank bands measure the coherence of their own random response; wide ones cannot
        self.own_coh = np.array([b >= len(config.bands_hz) for _, b in self.tracks])
        self.state = new_state(len(self.tracks), self.sos.shape[1],
                               max(config.min_cycles, config.relaxed_cycles,
                                   config.max_run_cycles),
                               max(1, int(round(config.background_s))),
                               config.coherence_lag_max, config.coherence_delay_cycles,
                               int(math.ceil(max(self.band_hi, default=1.0)
                                             * config.line_delay_s)) + 2)
        self.par = np.array([max(1, int(round(rate_hz))), config.k_sigma,
                             config.abs_limit_g, config.min_amplitude_g, config.freq_tolerance,
                             config.envelope_cv, config.end_cycles, config.end_fraction,
                             config.growth_factor, config.period_tolerance,
                             config.min_cycles, config.gap_bridge_s * 1e9,
                             config.relaxed_cycles, float(rate_hz),
                             config.coherence_times, 1.0 - 1.0 / config.coherence_memory_cycles,
                             config.coherence_delay_cycles, config.coherence_ready_cycles,
                             config.coherence_default_cycles, config.max_run_cycles,
                             config.coherence_max_ratio, config.line_excess,
                             config.line_regime_max, config.line_memory_s,
                             config.line_delay_s, config.line_background_s,
                             config.line_ready_s, config.line_floor_ratio,
                             config.harmonic_lock_tolerance, config.harmonic_excess,
                             config.divergent_excess, config.harmonic_phase_r])
        self.band_idx = np.array([b for _, b in self.tracks], dtype=np.int64)
        # after a hole the filter restarts from rest: its cycles are not used until its
        # slowest pole has decayed to 1 % (a half-octave band rings for several periods,
        # far longer than the 1 / band-low that serves the wide band)
        self.settle_ns = np.array([int(1e9 * max(1.0 / lo, _settle_s(s, rate_hz)))
                                   for s, lo in zip(sos, self.band_lo)], dtype=np.int64)
        self.rate_hz = rate_hz
        self.active: dict[int, LcoState] = {}
        # the last samples of the tracked channels (all valid), for a gap's prediction
        self.history_rows = int(round(config.gap_fill_history_s * rate_hz))
        self.used = np.unique(self.col)
        self.history = np.empty((0, len(self.used)))


def _keep_history(history: np.ndarray, x: np.ndarray, bad: np.ndarray, rows: int) -> np.ndarray:
    """The last ``rows`` samples of the stream, emptied at an invalid sample: a hole's
    prediction is fitted to valid, contiguous samples (an earlier hole's prediction among
    them: the best continuation there is)."""
    k = np.flatnonzero(bad.any(axis=1))
    if len(k):
        return np.array(x[k[-1] + 1:][-rows:])
    if len(x) >= rows:
        return np.array(x[-rows:])
    return np.concatenate([history, x])[-rows:]


_END_WHY = {STOPPED: "oscillation stopped", GAP: "data gap", INVALID: "invalid samples",
            END_OF_DATA: "end of data"}


class LcoDetector:
    """See module docstring."""

    name = "lco"

    def __init__(self, config: LcoConfig | None = None, context: FlightContext | None = None,
                 acceleration_channels: tuple[str, ...] = (),
                 hinge_keys: tuple[str, str] | None = None,
                 excitation_channel: str | None = "excitation_cmd_deg"):
        """
        Parameters
        ----------
        config : LcoConfig, optional
        context : FlightContext, optional
            Shared with the other detectors (excitation, hinge moment).
        acceleration_channels : tuple of str
            Channels watched when ``config.channels`` is None.
        hinge_keys : (str, str), optional
            The context series of the smoothed hinge moment and of its near-zero band, as
            a :class:`ZeroCrossingDetector` publishes them (``published_keys``); an onset
            then says whether the surface was unloaded. None: onsets carry no hinge moment.
        excitation_channel : str, optional
            The excitation command found by role (used when ``config.excitation_channel``
            is None).
        """
        self.config = config or LcoConfig()
        self.context = context if context is not None else FlightContext()
        self._accel = tuple(acceleration_channels)
        self._hinge = hinge_keys
        self._exc_channel = self.config.excitation_channel or excitation_channel
        self._groups: dict[tuple[str, tuple[str, ...]], _GroupTracks] = {}
        self._expected: dict[str, int] = {}
        self._excitation = ExcitationLog()
        self._episodes: dict[tuple, _Episode] = {}  # (group key, track) -> its episode
        self._last_t: dict[tuple, int] = {}
        self._filled = [0, 0]  # holes carried on a prediction, and their samples

    @property
    def filled_gaps(self) -> tuple[int, int]:
        """(holes, samples): gaps between blocks carried across on a prediction (no
        received sample is replaced; these samples were never received)."""
        return self._filled[0], self._filled[1]

    @property
    def active(self) -> list[LcoState]:
        """LCOs in progress."""
        return [s for g in self._groups.values() for s in g.active.values()]

    # -- streaming contract ---------------------------------------------------------------

    def process(self, block: Block, mask: np.ndarray | None = None) -> list[Event]:
        c = self.config
        t = block.times_ns()
        self.context.note_time(block.end_ns)
        self._note_excitation(block, t)
        chans = tuple(ch for ch in block.channels
                      if (ch in c.channels if c.channels is not None else ch in self._accel))
        if not chans:
            return self.context.ready_events()
        key = (block.group, tuple(block.channels))
        g = self._groups.get(key)
        if g is None:
            g = self._groups[key] = _GroupTracks(c, chans, block.channels, block.rate_hz)
        # a time gap: short ones are bridged, longer ones break every run in this group
        gap_ns, t_gap = 0, int(block.t0_ns)
        if block.group in self._expected and \
                block.t0_ns > self._expected[block.group] + 0.5e9 / block.rate_hz:
            t_gap = int(self._expected[block.group])  # where the data stopped
            gap_ns = int(block.t0_ns - t_gap)
        self._expected[block.group] = block.end_ns
        x = np.ascontiguousarray(block.data, dtype=float)
        bad = ~np.isfinite(x) if mask is None else (mask | ~np.isfinite(x))
        n_fill = 0
        if 0 < gap_ns <= c.gap_bridge_s * 1e9 and c.gap_fill_order > 0:
            x, bad, t, n_fill = self._fill(g, x, bad, t, gap_ns, t_gap, block.rate_hz)
            if n_fill:
                gap_ns = 0
        if gap_ns > 0:
            g.history = g.history[:0]  # the data is not contiguous across the hole
        if c.gap_fill_order > 0:
            g.history = _keep_history(g.history, x[:, g.used], bad[:, g.used], g.history_rows)
        exc = np.array(self._excitation.intervals, dtype=np.int64).reshape(-1, 2)
        st = g.state
        ri, rf = lco_block(x, bad, t, gap_ns, t_gap, n_fill, g.col, g.sos, g.zi0, g.band_lo,
                           g.band_hi, g.par, exc, int(c.excitation_ringdown_s * 1e9),
                           *(st[k] for k in STATE_KEYS), g.div_track, g.own_coh, g.band_idx,
                           g.settle_ns)
        if len(t):
            self._last_t[key] = int(t[-1])
        # the kernel reports track by track; episodes are formed in data-time order (an
        # onset counts from its declaration), so that they do not depend on the blocking
        when = [int(ri[k, 3]) if int(ri[k, 0]) == ONSET else int(ri[k, 2]) for k in range(len(ri))]
        events = [e for e in (self._record(g, key, ri[k], rf[k])
                              for k in sorted(range(len(ri)), key=lambda k: (when[k], k)))
                  if e is not None]
        return events + self.context.ready_events()

    def _fill(self, g: _GroupTracks, x, bad, t, gap_ns: int, t_gap: int, rate_hz: float):
        """The block with a prediction of the hole before it prepended (rows, mask, times
        and their number), or unchanged with 0 when the history cannot carry it (less
        than a quarter of ``gap_fill_history_s`` of valid, contiguous samples, or a
        prediction that runs away)."""
        n = int(round(gap_ns * rate_hz / 1e9))
        h = g.history
        # a quarter of the history will do (after another hole or an invalid sample)
        if n <= 0 or len(h) < max(4 * self.config.gap_fill_order, g.history_rows // 4):
            return x, bad, t, 0
        pred = predict(h, n, self.config.gap_fill_order)
        span = np.ptp(h, axis=0)
        if pred is None or not np.all(np.abs(pred - h.mean(axis=0)) <= 2.0 * span + 1e-12):
            return x, bad, t, 0
        self._filled[0] += 1
        self._filled[1] += n
        t_fill = t_gap + np.round(np.arange(n) * (1e9 / rate_hz)).astype(np.int64)
        rows = np.zeros((n, x.shape[1]))  # the kernel reads the tracked channels only
        rows[:, g.used] = pred
        return (np.ascontiguousarray(np.vstack([rows, x])),
                np.vstack([np.zeros((n, x.shape[1]), bool), bad]),
                np.concatenate([t_fill, t]), n)

    def _episode_for(self, state: LcoState) -> _Episode | None:
        """The oscillation in progress at this frequency (within 5 % of its own or of one
        of its tracks' frequencies), if any. The kernel lets a track join an oscillation
        on the evidence of any track in LCO within 5 % of it; judged against the episode's
        first frequency alone, a track that joined through another (independent seed
        753001: 11.38 Hz, through a track between it and an LCO declared at 10.76 Hz) was
        a new KNOCK IT OFF that no evidence test had passed."""
        best = None
        for ep in dict.fromkeys(self._episodes.values()):  # each once, in a fixed order
            r = min(abs(state.frequency_hz / f - 1)
                    for f in (ep.frequency_hz, *ep.freqs.values()))
            if ep.tracks and r < 0.05 and (best is None or r < best[0]):
                best = (r, ep)
        return None if best is None else best[1]

    def _record(self, g: _GroupTracks, key: tuple, ri, rf) -> Event | None:
        kind, tr, t_ns = int(ri[0]), int(ri[1]), int(ri[2])
        ch, b = g.tracks[tr]
        band = self.config.track_bands[b]
        if kind == ONSET:
            f, amp, bgv, f_sigma, a_sigma, divergent = (float(v) for v in rf[:6])
            state = LcoState(ch, band, t_ns, f, amp, bgv, amp, declared_ns=int(ri[3]))
            g.active[tr] = state
            ep = self._episode_for(state)
            if ep is None:  # a new oscillation: the alarm, at once
                ep = _Episode(f, t_ns, ch)
                build = self._onset_builder(state, f_sigma, a_sigma, divergent > 0.5)
                self.context.when_available(state.t_onset_ns, self._hinge or (), build,
                                            known_ns=state.declared_ns)
            ep.tracks[(key, tr)] = ch
            ep.freqs[(key, tr)] = f
            ep.peaks[ch] = max(ep.peaks.get(ch, 0.0), amp)
            self._episodes[(key, tr)] = ep
            return None
        s = g.active.get(tr)
        ep = self._episodes.get((key, tr))
        if kind == GROWTH:
            peak, f = float(rf[0]), float(rf[1])
            if s is not None:
                s.peak_amplitude_g = max(s.peak_amplitude_g, peak)
            if ep is not None:
                ep.peaks[ch] = max(ep.peaks.get(ch, 0.0), peak)
                if ch != ep.primary:
                    return None  # the oscillation grows: said once, on its first channel
            return Event(EventKind.LCO_GROWTH, t_ns, self.name, Severity.WARNING, (ch,),
                         f"LCO grows to {peak:.2f} g",
                         values=(Quantity("amplitude", peak, "g"), Quantity("frequency", f, "Hz")))
        # END
        g.active.pop(tr, None)
        f, peak = float(rf[0]), float(rf[1])
        if s is not None:
            s.end_ns = t_ns
            s.peak_amplitude_g = peak
        return self._end_track(key, tr, ch, t_ns, f, peak, _END_WHY[int(ri[3])], int(ri[4]))

    def _end_track(self, key, tr, ch, t_ns, f, peak, why, onset_ns) -> Event | None:
        """A track's LCO ended; the episode's ``lco_end`` when it was its last track."""
        ep = self._episodes.pop((key, tr), None)
        if ep is None:
            ep = _Episode(f, onset_ns, ch, {}, {ch: peak})
        ep.tracks.pop((key, tr), None)
        ep.freqs.pop((key, tr), None)
        if ep.tracks and ch == ep.primary and ch not in ep.tracks.values():
            # the first channel has ended while the oscillation goes on: its largest
            # remaining channel now speaks for it (growth is reported there)
            ep.primary = max(set(ep.tracks.values()), key=lambda c: (ep.peaks.get(c, 0.0), c))
        ep.peaks[ch] = max(ep.peaks.get(ch, 0.0), peak)
        if ep.tracks:
            return None
        chans = tuple(sorted(ep.peaks, key=lambda c: (-ep.peaks[c], c)))
        top = ep.peaks[chans[0]]
        dur = (t_ns - ep.t_onset_ns) / 1e9
        where = "" if len(chans) == 1 else f"; {len(chans)} channels"
        return Event(EventKind.LCO_END, t_ns, self.name, Severity.ADVISORY, chans,
                     f"LCO at {ep.frequency_hz:.2f} Hz ended ({why}) after {dur:.1f} s"
                     f"{where}, peak {top:.2f} g",
                     values=(Quantity("duration", dur, "s"), Quantity("frequency", f, "Hz"),
                             Quantity("peak_amplitude", top, "g")))

    def _onset_builder(self, state: LcoState, f_sigma: float, a_sigma: float, divergent: bool):
        ch, f, amp, onset, t1, bgv = (state.channel, state.frequency_hz, state.amplitude_g,
                                      state.t_onset_ns, state.declared_ns, state.background_g)

        def build(ctx):
            chans = (ch,)
            hm = ctx.value(self._hinge[0], onset) if self._hinge else math.nan
            zb = ctx.value(self._hinge[1], onset) if self._hinge else math.nan
            vals = [Quantity("frequency", f, "Hz", f_sigma),
                    Quantity("amplitude", amp, "g", a_sigma),
                    Quantity("background", bgv, "g"),
                    Quantity("declared_after", (t1 - onset) / 1e9, "s")]
            where = ""
            if math.isfinite(hm):
                vals.append(Quantity("hinge_moment", hm, "N·m"))
                inside = bool(zb > 0.5)
                vals.append(Quantity("in_zero_band", 1.0 if inside else 0.0, "1"))
                where = (", hinge moment in the near-zero band" if inside
                         else f", hinge moment {hm:+.0f} N·m, outside the near-zero band")
            what = "DIVERGENT OSCILLATION" if divergent else "LCO"
            vals.append(Quantity("divergent", 1.0 if divergent else 0.0, "1"))
            return Event(EventKind.LCO_ONSET, onset, self.name, Severity.WARNING, chans,
                         f"KNOCK IT OFF: {what} {f:.2f} Hz, {amp:.2f} g{where}",
                         values=tuple(vals))

        return build

    def finish(self) -> list[Event]:
        events = []
        for key, g in self._groups.items():
            for tr, st in sorted(g.active.items()):
                t_end = self._last_t.get(key, st.declared_ns)
                st.end_ns = t_end
                e = self._end_track(key, tr, st.channel, t_end, st.frequency_hz,
                                    float(g.state["lco_peak"][tr]), _END_WHY[END_OF_DATA],
                                    st.t_onset_ns)
                if e is not None:
                    events.append(e)
            g.active.clear()
        return events + self.context.ready_events(final=True)

    def _note_excitation(self, block: Block, t: np.ndarray) -> None:
        ch = self._exc_channel
        if ch is not None and ch in block.channels:
            self._excitation.note(t, block.data[:, block.channels.index(ch)])
