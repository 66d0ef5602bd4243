"""Flight condition, manoeuvres, excitation, trim hinge moment and turbulence.

Everything here is a pure function of time (and, for turbulence, of a seeded generator):
a test point is flown at a Mach number and altitude; its manoeuvres set the load factor Nz
against time; the trim hinge-moment model turns Nz and dynamic pressure into the static
hinge moment that the wind-up turn sweeps through zero; the flight-control system adds
excitation (logarithmic sweeps, raps) to the surface command.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

from .atmosphere import (FT_TO_M, G0_MPS2, cas_from_mach, dynamic_pressure_pa, isa,
                         speed_of_sound_mps)

__all__ = [
    "Manoeuvre", "Excitation", "TestPoint", "FlightTrack", "HingeMomentModel", "Aircraft",
    "DrydenGust", "fly", "load_factor", "excitation_command",
]

MANOEUVRES = ("level", "steady_turn", "wind_up_turn", "nz_hold", "pull_up", "push_over")
EXCITATIONS = ("log_sweep", "rap")


@dataclass(frozen=True)
class Manoeuvre:
    """One manoeuvre of a test point.

    ``level``: Nz = 1. ``steady_turn`` / ``nz_hold``: Nz = ``nz``. ``wind_up_turn``: Nz ramps
    linearly from ``nz_start`` to ``nz_end``. ``pull_up`` / ``push_over``: Nz = 1 +- ``dnz``
    sin^2(pi t / duration).
    """

    kind: str
    duration_s: float
    nz: float = 1.0
    nz_start: float = 1.0
    nz_end: float = 1.0
    dnz: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in MANOEUVRES:
            raise ValueError(f"manoeuvre kind {self.kind!r} is not one of {MANOEUVRES}")
        if not self.duration_s > 0:
            raise ValueError(f"manoeuvre duration_s={self.duration_s!r} must be > 0")

    def nz_at(self, t: np.ndarray) -> np.ndarray:
        """Load factor at times ``t`` (s from the start of the manoeuvre)."""
        t = np.asarray(t, dtype=float)
        if self.kind == "level":
            return np.ones_like(t)
        if self.kind in ("steady_turn", "nz_hold"):
            return np.full_like(t, self.nz)
        if self.kind == "wind_up_turn":
            return self.nz_start + (self.nz_end - self.nz_start) * np.clip(t / self.duration_s, 0, 1)
        sign = 1.0 if self.kind == "pull_up" else -1.0
        return 1.0 + sign * self.dnz * np.sin(np.pi * np.clip(t / self.duration_s, 0, 1)) ** 2


@dataclass(frozen=True)
class Excitation:
    """Flight-control excitation added to the surface command.

    ``log_sweep``: sine whose frequency rises exponentially from ``f0_hz`` to ``f1_hz``.
    ``rap``: a smoothed (half-cosine edges) pulse of ``width_s``.
    """

    kind: str
    start_s: float
    duration_s: float
    amplitude_deg: float
    f0_hz: float = 2.0
    f1_hz: float = 30.0
    width_s: float = 0.05

    def __post_init__(self) -> None:
        if self.kind not in EXCITATIONS:
            raise ValueError(f"excitation kind {self.kind!r} is not one of {EXCITATIONS}")

    def command_rad(self, t: np.ndarray) -> np.ndarray:
        """Command and its rate at times ``t`` (s from the test-point start)."""
        return self._cmd(np.asarray(t, dtype=float))[0]

    def _cmd(self, t: np.ndarray):
        tau = t - self.start_s
        on = (tau >= 0) & (tau <= self.duration_s)
        A = math.radians(self.amplitude_deg)
        if self.kind == "log_sweep":
            T, f0, f1 = self.duration_s, self.f0_hz, self.f1_hz
            L = math.log(f1 / f0)
            phase = 2 * np.pi * f0 * T / L * (np.exp(tau * L / T) - 1)
            freq = f0 * np.exp(tau * L / T)
            # Taper 0.2 s at both ends so the command has no step.
            taper = np.clip(np.minimum(tau, T - tau) / 0.2, 0, 1)
            cmd = np.where(on, A * taper * np.sin(phase), 0.0)
            rate = np.where(on, A * taper * 2 * np.pi * freq * np.cos(phase), 0.0)
            return cmd, rate
        w = self.width_s
        edge = min(0.25 * w, 0.01)
        x = np.clip(np.minimum(tau, w - tau) / edge, 0, 1)
        shape = 0.5 - 0.5 * np.cos(np.pi * x)
        dshape = np.where((x > 0) & (x < 1), 0.5 * np.pi * np.sin(np.pi * x) / edge
                          * np.where(tau < w / 2, 1, -1), 0.0)
        rap_on = (tau >= 0) & (tau <= w)
        return np.where(rap_on, A * shape, 0.0), np.where(rap_on, A * dshape, 0.0)


@dataclass(frozen=True)
class Aircraft:
    """Just enough to turn Nz into lift coefficient and angle of attack."""

    mass_kg: float
    wing_area_m2: float
    cl_alpha_per_rad: float
    cl0: float = 0.0


@dataclass(frozen=True)
class HingeMomentModel:
    """Static (trim) hinge moment of the surface, total over the span:

    ``HM = q S_t c_t (ch0 + ch_per_cl * CL)``, ``CL = Nz m g / (q S)``.

    For an all-movable tail both the tail angle of attack and its trim deflection are
    linear in the aircraft lift coefficient, so one slope ``ch_per_cl`` carries the Nz
    dependence; ``ch0`` (rigging, camber) sets where the moment crosses zero. The crossing
    load factor grows with dynamic pressure: ``Nz0 = -ch0 q S / (ch_per_cl m g)``.
    """

    tail_area_m2: float
    tail_chord_m: float
    ch0: float
    ch_per_cl: float

    def hinge_moment_nm(self, q_pa, nz, aircraft: Aircraft):
        q = np.asarray(q_pa, dtype=float)
        cl = np.asarray(nz) * aircraft.mass_kg * G0_MPS2 / np.maximum(q * aircraft.wing_area_m2,
                                                                       1e-9)
        return q * self.tail_area_m2 * self.tail_chord_m * (self.ch0 + self.ch_per_cl * cl)

    def zero_crossing_nz(self, q_pa: float, aircraft: Aircraft) -> float:
        return -self.ch0 * q_pa * aircraft.wing_area_m2 / (self.ch_per_cl * aircraft.mass_kg
                                                           * G0_MPS2)

    @classmethod
    def crossing_at(cls, nz0: float, q_pa: float, aircraft: Aircraft, tail_area_m2: float,
                    tail_chord_m: float, ch_per_cl: float) -> "HingeMomentModel":
        """The model whose hinge moment crosses zero at ``nz0`` and dynamic pressure ``q_pa``."""
        ch0 = -ch_per_cl * nz0 * aircraft.mass_kg * G0_MPS2 / (q_pa * aircraft.wing_area_m2)
        return cls(tail_area_m2, tail_chord_m, ch0, ch_per_cl)


@dataclass(frozen=True)
class TestPoint:
    """Flight at ``mach`` and ``altitude_ft`` (descending at ``descent_fpm`` to hold Mach in
    the turn), a sequence of manoeuvres and excitations (times from the test-point start)."""

    mach: float
    altitude_ft: float
    manoeuvres: tuple[Manoeuvre, ...]
    excitations: tuple[Excitation, ...] = ()
    descent_fpm: float = 0.0
    name: str = ""
    tas_mps: float | None = None  # wind tunnel: fixed airspeed instead of Mach
    preload_nm: float = 0.0       # extra constant hinge moment (tunnel rigs)
    kick_deg: float = 0.0         # initial surface rotation at the start of the point

    @property
    def duration_s(self) -> float:
        return float(sum(m.duration_s for m in self.manoeuvres))


def load_factor(tp: TestPoint, t: np.ndarray) -> np.ndarray:
    """Nz of test point ``tp`` at ``t`` (s from its start)."""
    t = np.asarray(t, dtype=float)
    nz = np.ones_like(t)
    t0 = 0.0
    for m in tp.manoeuvres:
        sel = (t >= t0) & (t < t0 + m.duration_s)
        nz[sel] = m.nz_at(t[sel] - t0)
        t0 += m.duration_s
    nz[t >= t0] = tp.manoeuvres[-1].nz_at(np.array([tp.manoeuvres[-1].duration_s]))[0]
    return nz


_TURNS = ("steady_turn", "wind_up_turn", "nz_hold")


def _turning(tp: TestPoint, t: np.ndarray) -> np.ndarray:
    """True where the manoeuvre flown at ``t`` is a turn (Nz from bank)."""
    out = np.zeros(np.shape(t), dtype=bool)
    t0 = 0.0
    for m in tp.manoeuvres:
        sel = (t >= t0) & (t < t0 + m.duration_s)
        out[sel] = m.kind in _TURNS
        t0 += m.duration_s
    out[t >= t0] = tp.manoeuvres[-1].kind in _TURNS
    return out


def excitation_command(tp: TestPoint, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Surface command (rad) and its rate (rad/s) from all excitations of ``tp``."""
    t = np.asarray(t, dtype=float)
    cmd = np.zeros_like(t)
    rate = np.zeros_like(t)
    for e in tp.excitations:
        c, r = e._cmd(t)
        cmd += c
        rate += r
    return cmd, rate


@dataclass(frozen=True, eq=False)
class FlightTrack:
    """Flight state sampled at times ``t_s`` (s from the test-point start)."""

    t_s: np.ndarray
    altitude_m: np.ndarray
    mach: np.ndarray
    tas_mps: np.ndarray
    cas_mps: np.ndarray
    rho_kgm3: np.ndarray
    q_pa: np.ndarray
    nz: np.ndarray
    aoa_rad: np.ndarray
    bank_rad: np.ndarray
    hinge_moment_static_nm: np.ndarray
    command_rad: np.ndarray
    command_rate_rps: np.ndarray


def fly(tp: TestPoint, t_s: np.ndarray, aircraft: Aircraft | None,
        hinge: HingeMomentModel | None) -> FlightTrack:
    """Flight state of ``tp`` at times ``t_s`` (no hinge model: only the preload acts)."""
    t = np.asarray(t_s, dtype=float)
    alt_m = tp.altitude_ft * FT_TO_M - tp.descent_fpm * FT_TO_M / 60.0 * t
    T, _, rho = isa(alt_m)
    a = speed_of_sound_mps(T)
    if tp.tas_mps is not None:
        tas = np.full_like(t, tp.tas_mps)
        mach = tas / a
    else:
        mach = np.full_like(t, tp.mach)
        tas = mach * a
    q = dynamic_pressure_pa(rho, tas)
    nz = load_factor(tp, t)
    if aircraft is not None:
        cl = nz * aircraft.mass_kg * G0_MPS2 / (q * aircraft.wing_area_m2)
        aoa = (cl - aircraft.cl0) / aircraft.cl_alpha_per_rad
    else:
        aoa = np.zeros_like(t)
    bank = np.where(_turning(tp, t), np.arccos(np.clip(1.0 / np.maximum(nz, 1.0), -1, 1)),
                    0.0)  # a pull-up or push-over is flown wings level
    cmd, rate = excitation_command(tp, t)
    hm = tp.preload_nm + (hinge.hinge_moment_nm(q, nz, aircraft) if hinge is not None
                          else np.zeros_like(t))
    return FlightTrack(t, alt_m, mach, tas, np.asarray(cas_from_mach(mach, alt_m)), rho, q, nz,
                       aoa, bank, hm, cmd, rate)


class DrydenGust:
    """Vertical Dryden turbulence (MIL-F-8785C): the shaping filter
    ``(1 + sqrt(3) L s / V) / (1 + L s / V)^2``, discretised exactly (ZOH), driven by white
    noise and scaled so that the gust has standard deviation ``sigma_mps``.

    Patchy turbulence (``patch_sigma_log`` > 0): the driving noise is multiplied by a
    log-normal intensity ``exp(s u - s^2)``, ``u`` a unit first-order process of time
    constant ``patch_time_s`` (from its own generator ``rng_patch``), so the gust's
    intensity drifts along the flight with a mean square of ``sigma_mps^2``. Off by
    default (and then bit for bit the plain gust).

    Stateful across calls (filter state kept), deterministic for a given generator.
    """

    def __init__(self, sigma_mps: float, length_m: float, h: float, rng: np.random.Generator,
                 patch_sigma_log: float = 0.0, patch_time_s: float = 10.0,
                 rng_patch: np.random.Generator | None = None):
        if sigma_mps < 0 or not length_m > 0:
            raise ValueError(f"turbulence sigma_mps={sigma_mps} must be >= 0 and length_m="
                             f"{length_m} > 0")
        if patch_sigma_log < 0 or not patch_time_s > 0:
            raise ValueError(f"turbulence patch_sigma_log={patch_sigma_log} must be >= 0 and "
                             f"patch_time_s={patch_time_s} > 0")
        if patch_sigma_log > 0 and rng_patch is None:
            raise ValueError("patchy turbulence needs its own generator (rng_patch)")
        self.patch_sigma_log = float(patch_sigma_log)
        self.patch_time_s = float(patch_time_s)
        self.rng_patch = rng_patch
        self._u = None  # filter state of the intensity process
        self.sigma = sigma_mps
        self.L = length_m
        self.decimate = max(1, int(round(2e-3 / h)))  # filter at about 500 Hz
        self.h = h
        self.rng = rng
        self._V = None
        self._zi = None
        self._pos = 0
        self._n_coarse = 0
        self._tail = np.zeros(0)

    def _design(self, V: float):
        L, s = self.L, self.sigma
        # MIL-F-8785C writes the gain sigma sqrt(L / (pi V)) for white noise of one-sided
        # unit PSD in rad/s; for the unit two-sided PSD per Hz sampled here (variance 1/h)
        # the gain that gives an output variance sigma^2 is sigma sqrt(L / V).
        k = s * math.sqrt(L / V)
        num = [k * math.sqrt(3) * L / V, k]
        den = [(L / V) ** 2, 2 * L / V, 1.0]
        # White noise of unit two-sided PSD sampled at h has variance 1/h.
        bd, ad, _ = signal.cont2discrete((num, den), self.h * self.decimate, method="zoh")
        return np.ravel(bd), np.ravel(ad)

    def sample(self, n: int, V_mps: float) -> np.ndarray:
        """Next ``n`` gust velocities (m/s) at airspeed ``V_mps``.

        The filter runs every ``decimate`` steps (the gust holds little above a few Hz; the
        internal step resolves kHz) and is interpolated linearly in between. The result
        does not depend on how the samples are requested.
        """
        if self.sigma == 0:
            return np.zeros(n)
        if self._V is None or abs(V_mps - self._V) > 0.01 * self._V:
            self._b, self._a = self._design(V_mps)
            if self._zi is None:
                self._zi = np.zeros(max(len(self._a), len(self._b)) - 1)
            self._V = V_mps
        k = self.decimate
        p = self._pos
        # coarse sample j sits at fine index j*k; fine indices p .. p+n-1 need coarse
        # samples up to ceil((p+n-1)/k)
        need = -(-(p + n - 1) // k) + 1  # coarse samples that must exist (count)
        if need > self._n_coarse:
            m = need - self._n_coarse
            w = self.rng.standard_normal(m) / math.sqrt(self.h * k)
            if self.patch_sigma_log > 0:
                w = w * self._intensity(m)
            yc, self._zi = signal.lfilter(self._b, self._a, w, zi=self._zi)
            self._tail = np.concatenate([self._tail, yc])
            self._n_coarse = need
        j0 = self._n_coarse - len(self._tail)  # coarse index of the first kept sample
        grid = (j0 + np.arange(len(self._tail))) * k
        out = np.interp(p + np.arange(n), grid, self._tail)
        self._pos = p + n
        keep_from = (self._pos // k) - j0
        self._tail = self._tail[max(0, keep_from):]
        return out

    def _intensity(self, m: int) -> np.ndarray:
        """Next ``m`` values of the log-normal intensity (one per coarse step): amplitude
        ``exp(s u - s^2)`` has mean square 1, so the gust keeps ``sigma_mps`` on average."""
        a = math.exp(-self.h * self.decimate / self.patch_time_s)
        if self._u is None:  # drawn first, so the draws do not depend on the call sizes
            self._u = a * np.array([self.rng_patch.standard_normal()])  # filter state
        e = self.rng_patch.standard_normal(m) * math.sqrt(1 - a * a)
        u, self._u = signal.lfilter([1.0], [1.0, -a], e, zi=self._u)
        s = self.patch_sigma_log
        return np.exp(s * u - s * s)
