"""Zero-hinge-moment detection and pilot guidance.

On a hinge-moment channel: the on-ground reading is taken as the zero (seed 000, section
2.4; reported as a ``zero_offset`` event, never as a crossing), the signal is smoothed by a
2nd-order Butterworth low-pass whose low-frequency delay is removed from every reported
time. Crossings come one per pass of the static moment through zero, confirmed against the
level of the dynamic part and placed at the zero of a robust trend fit with 95 % intervals
on the time and on Nz (see :mod:`._zc_pass` and docs/detectors.md). A near-zero band
(default +-2 % of the limit load) gives
``zero_band_enter`` /
``zero_band_exit`` (with the dwell). :attr:`ZeroCrossingDetector.guidance` is what the
ground station shows the pilot's controller.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from scipy import signal

from ._zc_kernels import (ENTER, F_PREV_Y, I_BAND_T0, I_HAS_PREV, I_IN_BAND, I_PREV_T,
                          I_R_HEAD, I_R_N, new_state, ring_rate, zc_block)
from ._zc_pass import PassFit, PassTracker, ci95_half_width, line_at, robust_line
from .blocks import Block
from .detector_base import FLIGHT_KEYS, FlightContext, StreamFilter, config_from, require
from .events import Event, EventKind, Quantity, Severity

__all__ = ["ZeroCrossingConfig", "ZeroCrossingDetector", "Guidance"]

#: Nz at a crossing is fitted (against the moment) over this far either side of it: the
#: gust part of Nz, correlated over a second or so, must average out.
NZ_HALF_WINDOW_NS = 10_000_000_000


@dataclass(frozen=True)
class ZeroCrossingConfig:
    """Parameters of :class:`ZeroCrossingDetector`.

    Attributes
    ----------
    channel : str
        Hinge-moment channel (N·m).
    limit_load_nm : float
        Limit hinge moment; the near-zero band is ``band_fraction`` of it.
    band_fraction, band_nm : float
        Half-width of the near-zero band as a fraction of limit load, or directly in N·m.
    smoothing_hz : float
        Cut-off of the smoothing low-pass.
    hysteresis_nm : float, optional
        Distance past the band that leaves it (default: a quarter of the band); when set,
        also the least distance past zero that confirms a pass (otherwise four times the
        dynamic level alone, see docs/detectors.md).
    offset_nm : float, optional
        Zero of the channel; ``None``: measured on the ground (dynamic pressure below
        ``ground_q_pa`` for at least ``ground_min_s``).
    surface_mode_hz, min_cycles : float
        "too fast" when the predicted dwell in the band is shorter than ``min_cycles``
        periods of the surface mode.
    rate_window_s : float
        Window of the hinge-moment rate estimate.
    fit_band : (float, float)
        The crossing of a pass is the zero of a robust line through the smoothed moment
        between these fractions of the near-zero band (the outer one raised to four times
        the dynamic level when that is larger; the inner part left out when enough remains:
        near zero the surface floats across its freeplay and the gauge reads a flat zero
        over a range of load). See :mod:`._zc_pass` and docs/detectors.md.
    fit_window_s : float
        Longest stretch of one pass fit.
    max_wait_q_s : float
        Live monitor only (``FlightContext.live``): samples wait for the dynamic pressure
        (ground or air?) at most this long in stream time; then detection starts without a
        measured zero (a CAUTION says so). Replay waits to the end of the stream.
    """

    channel: str = "hinge_moment_nm"
    limit_load_nm: float = 20000.0
    band_fraction: float = 0.02
    band_nm: float | None = None
    smoothing_hz: float = 1.5
    hysteresis_nm: float | None = None
    offset_nm: float | None = None
    ground_q_pa: float = 500.0
    ground_min_s: float = 2.0
    surface_mode_hz: float = 10.0
    min_cycles: float = 30.0
    rate_window_s: float = 0.5
    fit_band: tuple[float, float] = (0.25, 1.0)
    fit_window_s: float = 60.0
    max_wait_q_s: float = 120.0

    def __post_init__(self) -> None:
        lo, hi = self.fit_band
        require([
            (self.limit_load_nm > 0, f"limit_load_nm={self.limit_load_nm} must be > 0 N·m"),
            (0 < self.band_fraction < 1, f"band_fraction={self.band_fraction} must be in (0, 1)"),
            (self.band_nm is None or self.band_nm > 0, f"band_nm={self.band_nm} must be > 0 N·m"),
            (self.smoothing_hz > 0, f"smoothing_hz={self.smoothing_hz} must be > 0 Hz"),
            (self.hysteresis_nm is None or self.hysteresis_nm >= 0,
             f"hysteresis_nm={self.hysteresis_nm} must be >= 0 N·m"),
            (self.ground_q_pa > 0, f"ground_q_pa={self.ground_q_pa} must be > 0 Pa"),
            (self.ground_min_s >= 0, f"ground_min_s={self.ground_min_s} must be >= 0 s"),
            (self.surface_mode_hz > 0, f"surface_mode_hz={self.surface_mode_hz} must be > 0 Hz"),
            (self.min_cycles > 0, f"min_cycles={self.min_cycles} must be > 0"),
            (self.rate_window_s > 0, f"rate_window_s={self.rate_window_s} must be > 0 s"),
            (0 <= lo < hi, f"fit_band={self.fit_band} must have 0 <= low < high"),
            (self.fit_window_s > 0, f"fit_window_s={self.fit_window_s} must be > 0 s"),
            (self.max_wait_q_s > 0, f"max_wait_q_s={self.max_wait_q_s} must be > 0 s"),
        ])

    @classmethod
    def from_dict(cls, data) -> "ZeroCrossingConfig":
        return config_from(cls, data, "[zero_crossing]")

    @property
    def band(self) -> float:
        return self.band_nm if self.band_nm is not None else self.band_fraction * self.limit_load_nm

    @property
    def hysteresis(self) -> float:
        return self.hysteresis_nm if self.hysteresis_nm is not None else 0.25 * self.band


@dataclass(frozen=True)
class Guidance:
    """Hinge-moment guidance at the latest sample (all times and values delay-corrected)."""

    t_ns: int
    hinge_moment_nm: float
    rate_nm_per_s: float
    time_to_zero_s: float
    dwell_estimate_s: float
    too_fast: bool
    in_band: bool
    band_nm: float
    offset_nm: float
    offset_known: bool


class ZeroCrossingDetector:
    """See module docstring. Streaming: :meth:`process` one block, :meth:`finish` at the end."""

    @property
    def published_keys(self) -> tuple[str, str]:
        """Context series this detector fills: the smoothed hinge moment (50 Hz, N·m, zero
        at the offset) and its near-zero band (1 inside, 0 outside)."""
        return self._hm_key, self._band_key

    def __init__(self, config: ZeroCrossingConfig | None = None,
                 context: FlightContext | None = None):
        self.config = c = config or ZeroCrossingConfig()
        self.name = f"zero_crossing[{c.channel}]"
        # the default gauge publishes under the names other detectors look up
        self._hm_key = c.channel
        self._band_key = "zero_band" if c.channel == "hinge_moment_nm" else f"zero_band[{c.channel}]"
        self.context = context if context is not None else FlightContext()
        self._filter: StreamFilter | None = None
        self._delay_ns = 0
        self._offset = c.offset_nm
        self._offset_fixed = c.offset_nm is not None
        # Samples wait until the dynamic pressure says ground or air: on the ground they
        # make the zero and are not searched for crossings; detection starts, fresh, at
        # take-off. Without a dynamic-pressure channel there is no wait and no ground zero.
        self._held: deque = deque()  # (t_ns, raw, gap before) chunks
        self._ground_sum = 0.0
        self._ground_n = 0
        self._airborne = False
        self.context.watch_level("dynamic_pressure_pa", c.ground_q_pa)
        # band state and the recent smoothed samples for the rate (see _zc_kernels)
        self._st: dict | None = None
        self._n_seen = 0               # smoothed samples so far (decimation of the context)
        self._expected_ns: int | None = None
        self._last_raw: float | None = None  # last good raw sample (masked samples hold it)
        self._guidance: Guidance | None = None
        self._rate_hz = None
        self._passes = PassTracker(c.fit_window_s, c.fit_band[1] * c.band,
                                   c.fit_band[0] * c.band, c.hysteresis_nm or 0.0)
        self._max_abs_nm = 0.0   # largest airborne |moment|: does the band cover it all?
        self._t_first_air: int | None = None

    # -- properties ------------------------------------------------------------------------

    @property
    def guidance(self) -> Guidance | None:
        """Latest guidance (``None`` before the first sample)."""
        return self._guidance

    @property
    def offset_nm(self) -> float | None:
        """The zero in use (``None`` while not known)."""
        return self._offset

    # -- streaming contract -------------------------------------------------------------------

    def process(self, block: Block, mask: np.ndarray | None = None) -> list[Event]:
        c = self.config
        if c.channel not in block.channels:
            return []
        j = block.channels.index(c.channel)
        raw = np.asarray(block.data[:, j], dtype=float)
        if mask is not None:
            raw = np.where(mask[:, j], np.nan, raw)
        t = block.times_ns()
        if self._filter is None or self._rate_hz != block.rate_hz:
            self._setup(block.rate_hz)
        prev_end = self._expected_ns
        gap = prev_end is not None and block.t0_ns > prev_end + 0.5e9 / block.rate_hz
        self._expected_ns = block.end_ns
        events = []
        if self._airborne:
            events += self._detect(t, raw, gap)
        else:
            self._held.append((t, raw, gap))
            events += self._drain(final=False)
            if self.context.live and not self._airborne:
                events += self._give_up_waiting()
        return events + self.context.ready_events()

    def _detect(self, t: np.ndarray, raw: np.ndarray, gap: bool) -> list[Event]:
        """Run the detection over airborne samples (NaN where masked)."""
        c = self.config
        if gap:
            self._after_gap()
        events: list[Event] = []
        # NaN (masked) samples hold the filter at the last good value; no detection there.
        good = np.isfinite(raw)
        if not good.any() and self._last_raw is None:
            return events  # nothing yet to hold the filter at
        # (held at the last good raw sample, of this block or an earlier one, so that the
        # filter's input does not depend on where blocks begin)
        filled = raw
        if not good.all():
            idx = np.where(good, np.arange(len(raw)), -1)
            np.maximum.accumulate(idx, out=idx)
            first = self._last_raw if self._last_raw is not None else raw[good][0]
            filled = np.where(idx >= 0, raw[np.maximum(idx, 0)], first)
        if good.any():
            self._last_raw = float(raw[good][-1])
        y = self._filter(filled)[:, 0] - (self._offset or 0.0)
        tc = t - self._delay_ns  # the smoothed value at t describes the moment at t - delay
        st = self._st
        ri, rf = zc_block(tc, y, good, c.band, c.hysteresis, int(c.rate_window_s * 1e9),
                          st["si"], st["sf"], st["rt"], st["ry"])
        # (crossings come from the pass fits, see _publish)
        for (kind, t_ns, band_t0), (yv, rate) in zip(ri.tolist(), rf.tolist()):
            self._band_event(EventKind.ZERO_BAND_ENTER if kind == ENTER
                             else EventKind.ZERO_BAND_EXIT, t_ns, yv, rate, band_t0)
        self._publish(tc, y, good)
        self._update_guidance()
        return events

    def _publish(self, tc: np.ndarray, y: np.ndarray, good: np.ndarray) -> None:
        """The smoothed moment and the band flag for other detectors, at about 50 Hz (the
        moment is smoothed at 1.5 Hz: more would only cost time)."""
        step = max(1, int(round(self._rate_hz / 50.0)))
        k = (-self._n_seen) % step
        self._n_seen += len(y)
        sel = np.arange(k, len(y), step)
        sel = sel[good[sel]]
        if not len(sel):
            return
        ys = y[sel]
        self.context.update(self._hm_key, tc[sel], ys)
        self.context.update(self._band_key, tc[sel], (np.abs(ys) < self.config.band).astype(float))
        self._max_abs_nm = max(self._max_abs_nm, float(np.max(np.abs(ys))))
        if self._t_first_air is None:
            self._t_first_air = int(tc[sel][0])
        for f in self._passes.update(tc[sel], ys):
            self._pass_crossing(f)

    def _update_guidance(self) -> None:
        c = self.config
        si, sf = self._st["si"], self._st["sf"]
        if not si[I_HAS_PREV]:
            return
        ti, yi = int(si[I_PREV_T]), float(sf[F_PREV_Y])
        rate = self._rate()
        approaching = math.isfinite(rate) and rate != 0 and (yi > 0) != (rate > 0)
        ttz = -yi / rate if approaching else math.inf
        dwell = 2 * c.band / abs(rate) if math.isfinite(rate) and rate else math.inf
        self._guidance = Guidance(ti, yi, rate, ttz, dwell,
                                  dwell < c.min_cycles / c.surface_mode_hz, bool(si[I_IN_BAND]),
                                  c.band, self._offset or 0.0, self._offset is not None)

    def finish(self) -> list[Event]:
        events = self._drain(final=True)
        for f in self._passes.flush():
            self._pass_crossing(f)
        events += self._band_covers_all()
        if self._st is not None:
            si, sf = self._st["si"], self._st["sf"]
            if si[I_IN_BAND] and si[I_HAS_PREV]:
                self._band_event(EventKind.ZERO_BAND_EXIT, int(si[I_PREV_T]), float(sf[F_PREV_Y]),
                                 self._rate(), int(si[I_BAND_T0]), final=True)
        return events + self.context.ready_events(final=True)

    # -- internals -----------------------------------------------------------------------------

    def _rate(self) -> float:
        st = self._st
        return float(ring_rate(st["rt"], st["ry"], st["si"][I_R_HEAD], st["si"][I_R_N]))

    def _after_gap(self) -> None:
        """A data gap: the smoothed signal, rate and sides start again (an open band closes
        at the last sample before the gap, a confirmed crossing is reported)."""
        si, sf = self._st["si"], self._st["sf"]
        for f in self._passes.flush():
            self._pass_crossing(f)
        if si[I_IN_BAND] and si[I_HAS_PREV]:
            self._band_event(EventKind.ZERO_BAND_EXIT, int(si[I_PREV_T]), float(sf[F_PREV_Y]),
                             self._rate(), int(si[I_BAND_T0]), why="data gap")
        self._filter.reset()
        self._last_raw = None
        for k in (I_IN_BAND, I_HAS_PREV, I_R_N):
            si[k] = 0

    def _setup(self, rate_hz: float) -> None:
        c = self.config
        sos = signal.butter(2, c.smoothing_hz, fs=rate_hz, output="sos")
        self._filter = StreamFilter(sos, 1)
        self._delay_ns = int(round(math.sqrt(2) / (2 * math.pi * c.smoothing_hz) * 1e9))
        self._rate_hz = rate_hz
        self._st = new_state(int(math.ceil(c.rate_window_s * rate_hz)))

    def _waits_for_q(self) -> bool:
        exp = self.context.expected
        return exp is None or "dynamic_pressure_pa" in exp

    def _drain(self, final: bool) -> list[Event]:
        """Held samples whose ground / air state is now known: ground samples make the zero,
        airborne ones go to detection. ``final``: the stream has ended; what the dynamic
        pressure never covered is taken as still on the ground, or, when there was no
        dynamic pressure at all, as airborne with no measured zero."""
        c = self.config
        events: list[Event] = []
        q = self.context.series.get("dynamic_pressure_pa")
        q_seen = q is not None and q.latest_ns is not None
        while self._held:
            t, raw, gap = self._held[0]
            if self._airborne:
                self._held.popleft()
                events += self._detect(t, raw, gap)
                continue
            t_off = self.context.first_above("dynamic_pressure_pa", c.ground_q_pa)
            if t_off is None and not self._waits_for_q():
                t_off = int(t[0])  # no dynamic pressure in the stream: airborne throughout
            if t_off is None and final and not q_seen:
                t_off = int(t[0])
            if t_off is not None:
                n_ground = int(np.searchsorted(t, t_off))
            elif final:
                n_ground = len(t)
            elif q_seen:
                n_ground = int(np.searchsorted(t, q.latest_ns, side="right"))
            else:
                break
            g = raw[:n_ground]
            g = g[np.isfinite(g)]
            self._ground_sum += float(g.sum())
            self._ground_n += len(g)
            if n_ground == len(t):
                self._held.popleft()  # all on the ground
                continue
            self._held[0] = (t[n_ground:], raw[n_ground:], gap and n_ground == 0)
            if t_off is None:
                break  # the rest waits for the dynamic pressure
            events += self._take_off(t_off)
        return events

    def _take_off(self, t_off: int) -> list[Event]:
        """The ground reading becomes the zero; detection starts (fresh) from here."""
        c = self.config
        self._airborne = True
        dur = self._ground_n / self._rate_hz
        if self._offset_fixed:
            return []
        if self._ground_n and dur >= c.ground_min_s:
            self._offset = self._ground_sum / self._ground_n
            return [Event(
                EventKind.ZERO_OFFSET, t_off, self.name, Severity.INFO, (c.channel,),
                f"on-ground reading {self._offset:+.1f} N·m over "
                f"{dur:.1f} s taken as the zero (a calibration offset)",
                values=(Quantity("offset", self._offset, "N·m"),
                        Quantity("ground_time", dur, "s")))]
        why = (f"only {dur:.1f} s on the ground (< {c.ground_min_s:g} s)"
               if self.context.expected is None or "dynamic_pressure_pa" in self.context.expected
               else
               "no dynamic-pressure channel (ground and air cannot be told apart)")
        return [Event(
            EventKind.ZERO_OFFSET, t_off, self.name, Severity.CAUTION, (c.channel,),
            f"{why}: zero not measured, the gauge's own zero is used; set offset_nm to "
            f"correct it",
            values=(Quantity("offset", 0.0, "N·m"), Quantity("ground_time", dur, "s")))]

    def _give_up_waiting(self) -> list[Event]:
        """Live safety: if the dynamic pressure has told nothing about the held samples (it
        covers none of them) for ``max_wait_q_s`` of stream time, detection starts without
        a measured zero (the samples are detected, not dropped). Never in replay, where
        the result must not depend on how the groups' blocks interleave."""
        now_ns = self.context.now_ns
        if not self._held or now_ns is None:
            return []
        t_first = int(self._held[0][0][0])
        if now_ns - t_first <= self.config.max_wait_q_s * 1e9:
            return []
        events = self._take_off(t_first)
        events[-1:] = [Event(
            EventKind.ZERO_OFFSET, t_first, self.name, Severity.CAUTION, (self.config.channel,),
            f"no dynamic pressure for {self.config.max_wait_q_s:g} s: "
            f"ground or air unknown, the gauge's own zero is used",
            values=(Quantity("offset", 0.0, "N·m"),))] if events else []
        return events + self._drain(final=False)

    def _flight_values(self, ctx: FlightContext, t_ns: int) -> tuple[Quantity, ...]:
        vals = []
        for ch, (name, unit) in FLIGHT_KEYS.items():
            v = ctx.value(ch, t_ns)
            if math.isfinite(v):
                vals.append(Quantity(name, v, unit))
        return tuple(vals)

    def _pass_crossing(self, f: PassFit) -> None:
        """Schedule the crossing event of one pass; it is built once the flight values cover
        the fitted stretch (Nz is fitted over the same stretch)."""
        c = self.config
        direction = "decreasing" if f.rate_nm_s < 0 else "increasing"
        t_ns = f.t_ns

        def build(ctx):
            if self._on_ground(ctx, t_ns):
                return None
            flight = list(self._flight_values(ctx, t_ns))
            nz = self._nz_over_pass(ctx, f)
            flight = [q for q in flight if q.name != "nz"]  # Nz is the fitted one or none
            if nz is not None:
                flight[:0] = [Quantity("nz", nz[0], "g"), Quantity("nz_ci95", nz[1], "g")]
            tci = ci95_half_width(f.t_sd_s, f.n_eff)
            nz_txt = (f" at Nz {nz[0]:.2f}±{nz[1]:.2f} g" if nz is not None else
                      " [Nz not fitted: flight data late or missing]")
            fit_txt = f", t ±{tci:.2f} s" if f.fitted else " (sign change: too few samples)"
            return Event(EventKind.ZERO_CROSSING, t_ns, self.name, Severity.ADVISORY, (c.channel,),
                         f"crosses zero ({direction}, {f.rate_nm_s:+.1f} N·m/s){nz_txt}{fit_txt}"
                         + ("" if self._offset is not None else " [zero not measured on ground]")
                         + ("" if flight else " [no flight data at this time]"),
                         values=(Quantity("rate", f.rate_nm_s, "N·m/s"),
                                 Quantity("offset", self._offset or 0.0, "N·m"),
                                 Quantity("t_ci95", tci, "s"),
                                 Quantity("dynamic_level", f.level_nm, "N·m"),
                                 Quantity("hysteresis", f.hysteresis_nm, "N·m"))
                         + tuple(flight))

        # Built once the flight values and the smoothed moment (the Nz fit needs both over
        # the same stretch, whatever the order in which the groups' blocks arrive) reach
        # the stretch's end; a live hold counts from there.
        wait = max(f.window_ns[1], t_ns + NZ_HALF_WINDOW_NS)
        self.context.when_available(wait, (*FLIGHT_KEYS, self._hm_key), build,
                                    known_ns=max(wait, self._expected_ns or wait))

    def _nz_over_pass(self, ctx: FlightContext, f: PassFit) -> tuple[float, float] | None:
        """Nz at zero moment from a robust line of Nz against the smoothed moment over
        +-NZ_HALF_WINDOW_NS around the crossing, and its standard error. Against the moment,
        not time: the static moment follows Nz whatever the manoeuvre's shape in time, so
        the stretch can be long enough for the gust part of Nz (correlated over a second or
        so) to average out."""
        nzb, hmb = ctx.series.get("nz_g"), ctx.series.get(self._hm_key)
        if nzb is None or hmb is None or len(nzb.t) < 10 or len(hmb.t) < 10:
            return None
        th = np.fromiter(hmb.t, dtype=np.int64, count=len(hmb.t))
        m = np.fromiter(hmb.v, dtype=float, count=len(hmb.v))
        tn = np.fromiter(nzb.t, dtype=np.int64, count=len(nzb.t))
        vn = np.fromiter(nzb.v, dtype=float, count=len(nzb.v))
        if not ctx.finalising and not (ctx.covers("nz_g", f.t_ns + NZ_HALF_WINDOW_NS)
                                       and ctx.covers(self._hm_key, f.t_ns + NZ_HALF_WINDOW_NS)):
            return None  # held too long (live): no fit on part of the stretch
        lo = max(f.t_ns - NZ_HALF_WINDOW_NS, tn[0])
        hi = min(f.t_ns + NZ_HALF_WINDOW_NS, tn[-1])
        sel = (th >= lo) & (th <= hi)
        if np.count_nonzero(sel & (m > 0)) < 10 or np.count_nonzero(sel & (m < 0)) < 10:
            return None
        nz = np.interp(th[sel], tn, vn)
        ok = np.isfinite(nz) & np.isfinite(m[sel])
        if ok.sum() < 20:
            return None
        fit = robust_line(m[sel][ok], nz[ok])
        v, sd = line_at(fit, 0.0)
        return (v, ci95_half_width(sd, fit.n / fit.tau_int)) if math.isfinite(v) else None

    def _band_covers_all(self) -> list[Event]:
        """Said once, at the end: every airborne sample was inside the near-zero band."""
        c = self.config
        if self._t_first_air is None or self._max_abs_nm >= c.band:
            return []
        setting = ("band_nm" if c.band_nm is not None else
                   f"limit_load_nm = {c.limit_load_nm:g} N·m x band_fraction = "
                   f"{c.band_fraction:g}")
        return [Event(EventKind.NOTE, self._t_first_air or 0, self.name, Severity.CAUTION,
                      (c.channel,),
                      f"the near-zero band (+-{c.band:.0f} N·m, {setting}) covers the whole "
                      f"recording (largest airborne |moment| {self._max_abs_nm:.0f} N·m): "
                      "every sample counts as near zero; set limit_load_nm (or band_nm) for "
                      "this gauge",
                      values=(Quantity("band", c.band, "N·m"),
                              Quantity("max_abs_moment", self._max_abs_nm, "N·m")))]

    def _on_ground(self, ctx: FlightContext, t_ns: int) -> bool:
        q = ctx.value("dynamic_pressure_pa", t_ns)
        return math.isfinite(q) and q < self.config.ground_q_pa

    def _band_event(self, kind: EventKind, t_ns: int, y: float, rate: float, band_t0: int,
                    final: bool = False, why: str = "") -> None:
        c = self.config
        dwell = (t_ns - band_t0) / 1e9 if kind == EventKind.ZERO_BAND_EXIT else None
        guidance_fast = math.isfinite(rate) and rate != 0 and \
            2 * c.band / abs(rate) < c.min_cycles / c.surface_mode_hz

        def build(ctx):
            if self._on_ground(ctx, t_ns):
                return None  # on the ground the surface is not loaded by the air
            vals = (Quantity("hinge_moment", y, "N·m"), Quantity("rate", rate, "N·m/s"),
                    Quantity("band", c.band, "N·m"))
            if dwell is not None:
                vals += (Quantity("dwell", dwell, "s"),)
            msg = (f"inside the near-zero band (+-{c.band:.0f} N·m): ZERO LOAD"
                   + (" (too fast)" if guidance_fast else "")
                   if kind == EventKind.ZERO_BAND_ENTER
                   else f"leaves the near-zero band after {dwell:.1f} s"
                   + (" (end of data)" if final else (f" ({why})" if why else "")))
            return Event(kind, t_ns, self.name, Severity.INFO, (c.channel,), msg,
                         values=vals + self._flight_values(ctx, t_ns))

        self.context.when_available(t_ns, tuple(FLIGHT_KEYS), build, known_ns=self._expected_ns)
