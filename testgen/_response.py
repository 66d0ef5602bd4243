"""Pure signal models of the independent generator (private).

Nothing here comes from ``simulator/``: the structure is a set of uncoupled modes given by
frequency and damping (no aerodynamics, no freeplay), the turbulence a Dryden vertical gust
filter whose intensity wanders log-normally, the manoeuvres plain load-factor profiles, and an
LCO a sinusoid added on top of everything else. Every function takes a seeded
``numpy.random.Generator`` or none at all.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal

__all__ = []


def intensity(rng: np.random.Generator, n: int, rate_hz: float, sigma_log: float,
              time_s: float) -> np.ndarray:
    """Patchy turbulence intensity: exp of an Ornstein-Uhlenbeck process with standard
    deviation ``sigma_log`` and correlation time ``time_s``, normalised to unit mean square
    (the record's rms is the stated one; patches reach exp(2 sigma_log) times it)."""
    if sigma_log <= 0:
        return np.ones(n)
    a = math.exp(-1.0 / (rate_hz * time_s))
    w = rng.standard_normal(n) * sigma_log * math.sqrt(1 - a * a)
    u = signal.lfilter([1.0], [1.0, -a], w, zi=[rng.standard_normal() * sigma_log])[0]
    g = np.exp(u)
    return g / math.sqrt(np.mean(g * g))


def mode_sos(frequency_hz: float, damping_ratio: float, rate_hz: float,
             dryden_time_s: float | None) -> np.ndarray:
    """Discrete filter (second-order sections) from a unit white input to a mode's
    acceleration: Dryden vertical-gust shaping (1 + sqrt(3) T s) / (1 + T s)^2 when
    ``dryden_time_s`` = T (= L / V) is given, then s^2 / (s^2 + 2 zeta w s + w^2). The poles
    are mapped exactly (zero-order hold), so the mode's frequency and damping in the sampled
    data are those stated."""
    w = 2 * math.pi * frequency_hz
    parts = [([1.0, 0.0, 0.0], [1.0, 2 * damping_ratio * w, w * w])]
    if dryden_time_s:
        T = dryden_time_s
        parts.append(([math.sqrt(3) * T, 1.0], np.polymul([T, 1.0], [T, 1.0])))
    # each part discretised on its own: one polynomial of both is badly conditioned
    sos = []
    for num, den in parts:
        bd, ad, _ = signal.cont2discrete((num, den), 1.0 / rate_hz, method="zoh")
        sos.append(signal.tf2sos(np.trim_zeros(np.ravel(bd), "f"), ad))
    return np.vstack(sos)


def unit_rms(sos: np.ndarray, rate_hz: float, settle_s: float) -> float:
    """Stationary rms of the filter's output for a unit-variance white input."""
    h = signal.sosfilt(sos, np.r_[1.0, np.zeros(int(settle_s * rate_hz))])
    return float(math.sqrt(np.sum(h * h)))


def log_sweep(t_s: np.ndarray, t0_s: float, duration_s: float, f0_hz: float, f1_hz: float,
              amplitude: float, taper_s: float = 0.5) -> np.ndarray:
    """Exponential (log) sine sweep from f0 to f1 over the duration, cosine-tapered ends."""
    tau = t_s - t0_s
    inside = (tau >= 0) & (tau <= duration_s)
    k = math.log(f1_hz / f0_hz) / duration_s
    phase = 2 * math.pi * f0_hz * (np.expm1(k * np.clip(tau, 0, duration_s)) / k)
    taper = np.clip(np.minimum(tau, duration_s - tau) / taper_s, 0, 1)
    return np.where(inside, amplitude * np.sin(phase) * (0.5 - 0.5 * np.cos(math.pi * taper)), 0)


def rap(t_s: np.ndarray, t_s0: float, width_s: float, amplitude: float) -> np.ndarray:
    """A half-sine pulse (a stick rap)."""
    tau = t_s - t_s0
    return np.where((tau >= 0) & (tau <= width_s), amplitude * np.sin(math.pi * tau / width_s), 0)


def windup_nz(t_s: np.ndarray, t0_s: float, duration_s: float, nz0_g: float, nz1_g: float,
              hold_s: float) -> np.ndarray:
    """Load-factor increment of a wind-up turn: a smooth (half-cosine-ended) ramp from nz0 to
    nz1 over the duration, a hold, and a ramp back as fast as it went; 0 outside (the caller
    adds 1 g)."""
    ramp = np.clip((t_s - t0_s) / duration_s, 0, 1)
    back = np.clip((t_s - t0_s - duration_s - hold_s) / duration_s, 0, 1)
    up = _smooth_ramp(ramp) - _smooth_ramp(back)
    inside = (t_s >= t0_s) & (t_s <= t0_s + 2 * duration_s + hold_s)
    return np.where(inside, (nz0_g - 1.0) + (nz1_g - nz0_g) * up, 0.0)


def _smooth_ramp(u: np.ndarray) -> np.ndarray:
    """Linear in the middle, eased over the first and last 10 %: the rate is constant where
    the crossings are placed, and a pilot does not start a turn with a step in rate."""
    e = 0.1
    v = u - (1 - e)  # into the last 10 %
    out = np.where(u < e, u * u / (2 * e),
                   np.where(u > 1 - e, (1 - 1.5 * e) + v - v * v / (2 * e), u - e / 2))
    return out / (1 - e)  # rises from 0 to exactly 1, slope 1 / (1 - e) in the middle


def lco_wave(rng: np.random.Generator, t_s: np.ndarray, t0_s: float, t1_s: float,
             frequency_hz: float, rise_s: float, jitter: float,
             harmonic3: float) -> tuple[np.ndarray, np.ndarray]:
    """A self-sustained oscillation of unit amplitude from t0 to t1 and its envelope: the
    envelope rises as 1 - exp(-t / (rise / 3)) (80 % at 0.54 rise) and falls over the same
    time; the frequency wanders by ``jitter`` (relative, a 1 s Ornstein-Uhlenbeck process);
    the amplitude by 3 % (2 s); a third harmonic of relative size ``harmonic3`` (a freeplay
    oscillation is not a pure sine)."""
    rate_hz = 1.0 / (t_s[1] - t_s[0])
    n = len(t_s)
    out, env = np.zeros(n), np.zeros(n)
    sel = (t_s >= t0_s) & (t_s <= t1_s + rise_s)
    if not sel.any():
        return out, env
    tau = t_s[sel] - t0_s
    m = int(sel.sum())
    fj = _ou(rng, m, rate_hz, 1.0) * jitter
    am = 1.0 + 0.03 * _ou(rng, m, rate_hz, 2.0)
    phase = rng.uniform(0, 2 * math.pi) + 2 * math.pi * frequency_hz * np.cumsum(1 + fj) / rate_hz
    rise = 1 - np.exp(-tau / (rise_s / 3))
    fall = np.where(tau > t1_s - t0_s, np.exp(-(tau - (t1_s - t0_s)) / (rise_s / 3)), 1.0)
    e = rise * fall * am
    env[sel] = e
    out[sel] = e * (np.sin(phase) + harmonic3 * np.sin(3 * phase)) / (1 + harmonic3)
    return out, env


def _ou(rng: np.random.Generator, n: int, rate_hz: float, time_s: float) -> np.ndarray:
    """Unit-variance Ornstein-Uhlenbeck samples with correlation time ``time_s``."""
    a = math.exp(-1.0 / (rate_hz * time_s))
    w = rng.standard_normal(n) * math.sqrt(1 - a * a)
    return signal.lfilter([1.0], [1.0, -a], w, zi=[rng.standard_normal()])[0]


def band_rms(x: np.ndarray, rate_hz: float, band_hz: tuple[float, float]) -> float:
    """rms of x in a band (zero-phase 4th-order Butterworth)."""
    sos = signal.butter(2, band_hz, btype="bandpass", fs=rate_hz, output="sos")
    return float(np.sqrt(np.mean(signal.sosfiltfilt(sos, x) ** 2)))
