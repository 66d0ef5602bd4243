"""Labelled test recordings from the independent generator.

:func:`generate` turns a :class:`RecordingSpec` into a channel registry, the blocks of a
recording and its :class:`Truth`; :func:`draw_spec` draws a spec at random from the ranges
of issue 11 (the *independent family*). The data are what another team's simulator or a
flight might give: one to three lightly damped modes driven by patchy Dryden turbulence,
log sweeps and raps on an FCS command channel (with the forced response they cause),
wind-up turns taking the hinge moment slowly through zero, hinge-moment ranges from
+-200 N·m to +-20 kN·m, an optional ground run, flight parameters at their own rate or held
(sample-and-hold) inside the fast table, channel names of its own, and LCOs of chosen
amplitude and frequency added on top of the random response.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from dataclasses import replace as _replace

import numpy as np
from scipy import signal

from telemetry_tools.blocks import Block
from telemetry_tools.channels import ChannelRegistry, ChannelSpec

from . import _response as R

__all__ = ["Mode", "Turbulence", "Sweep", "Rap", "WindUp", "LcoInsert", "RecordingSpec",
           "Truth", "Recording", "generate", "draw_spec", "DEFAULT_NAMES", "DETECTOR_BAND_HZ"]

#: The band in which "band rms" is stated (the LCO detector's default band).
DETECTOR_BAND_HZ = (4.0, 40.0)

#: Channel role -> (name, unit, quantity): not the toolkit's names.
DEFAULT_NAMES = {
    "hinge": ("HM_ELEV_L", "N·m", "hinge_moment"),
    "surface": ("AZ_ELEV_TIP", "g", "acceleration"),
    "airframe": ("AZ_FUS_AFT", "g", "acceleration"),
    "position": ("ELEV_POS", "deg", "angle"),
    "command": ("FCS_EXC_CMD", "deg", "angle"),
    "nz": ("NZ_CG", "g", "load_factor"),
    "q": ("qbar_Pa", "Pa", "pressure"),
    "mach": ("MACH_NO", "1", "mach"),
    "cas": ("KCAS", "kt", "airspeed"),
    "altitude": ("ALT_PRESS", "ft", "altitude"),
}
_FAST = ("hinge", "surface", "airframe", "position", "command")
_SLOW = ("nz", "q", "mach", "cas", "altitude")


@dataclass(frozen=True)
class Mode:
    """A structural mode: its frequency, damping, and the rms it adds to each channel at unit
    turbulence intensity (g, g, N·m, deg), plus its response to the FCS command (g per deg
    on the surface accelerometer, above resonance; x 1 / (2 zeta) at it)."""

    frequency_hz: float
    damping_ratio: float
    surface_g: float
    airframe_g: float
    hinge_nm: float = 0.0
    position_deg: float = 0.0
    command_g_per_deg: float = 0.05


@dataclass(frozen=True)
class Turbulence:
    """Patchy Dryden turbulence: the log-intensity's standard deviation and correlation
    time, the gust time scale L / V, and the rigid-body load factor it causes (g rms)."""

    sigma_log: float = 0.6
    patch_time_s: float = 8.0
    dryden_time_s: float = 2.5
    nz_rms_g: float = 0.03


@dataclass(frozen=True)
class Sweep:
    t_start_s: float
    duration_s: float
    f0_hz: float
    f1_hz: float
    amplitude_deg: float


@dataclass(frozen=True)
class Rap:
    t_s: float
    amplitude_deg: float
    width_s: float = 0.03


@dataclass(frozen=True)
class WindUp:
    """A wind-up turn: Nz from ``nz_start_g`` to ``nz_end_g`` over ``duration_s``, a hold, and
    back at the same rate."""

    t_start_s: float
    duration_s: float
    nz_start_g: float
    nz_end_g: float
    hold_s: float = 2.0


@dataclass(frozen=True)
class LcoInsert:
    """An LCO added on top of the random response: amplitude on the surface accelerometer (g),
    the fraction of it the airframe accelerometer sees, and the amplitudes of its hinge
    moment (N·m) and surface rotation (deg)."""

    t_start_s: float
    t_end_s: float
    frequency_hz: float
    surface_g: float
    airframe_ratio: float = 0.2
    hinge_nm: float = 0.0
    position_deg: float = 0.0
    rise_s: float = 0.6
    jitter: float = 0.01
    harmonic3: float = 0.08


@dataclass(frozen=True)
class RecordingSpec:
    """Everything one recording is made from (see module docstring). Hinge moment: static
    ``hinge_nm_per_g * (nz_trend - nz_zero_g)`` plus the modes' dynamic part, plus
    ``hinge_offset_nm`` (the gauge's zero error, seen on the ground run)."""

    seed: int
    duration_s: float = 108.0
    rate_hz: float = 1000.0
    flight_rate_hz: float = 50.0
    flight_held: bool = False           # flight parameters held (sample-and-hold) in the fast table
    ground_s: float = 0.0
    modes: tuple[Mode, ...] = ()
    turbulence: Turbulence = field(default_factory=Turbulence)
    sweeps: tuple[Sweep, ...] = ()
    raps: tuple[Rap, ...] = ()
    windups: tuple[WindUp, ...] = ()
    lcos: tuple[LcoInsert, ...] = ()
    nz_trim_g: float = 1.0
    hinge_nm_per_g: float = 100.0
    nz_zero_g: float = 2.5
    hinge_offset_nm: float = 0.0
    accel_noise_g: float = 0.005
    hinge_noise_nm: float = 0.5
    q_pa: float = 20000.0
    mach: float = 0.6
    cas_kt: float = 330.0
    altitude_ft: float = 15000.0
    names: dict = field(default_factory=lambda: dict(DEFAULT_NAMES))
    block_s: float = 0.25


@dataclass(frozen=True)
class Truth:
    """What the recording holds, never written into it.

    ``lco_intervals``: dicts with t_start_ns, t_ref_ns (the envelope at 80 %), t_end_ns,
    frequency_hz, amplitude_g (per channel name), background_rms_g (the random response's
    rms in :data:`DETECTOR_BAND_HZ` over the LCO and the 5 s before it, per channel) and
    ratio (amplitude / background on the channel where it is largest).
    ``crossings``: dicts with t_ns, nz_g, direction (+1: the moment increases), rate_nm_s:
    the zeros of the static (trend) hinge moment. ``modes``: (frequency_hz, damping_ratio).
    ``excitation``: (t_start_ns, t_end_ns) of every sweep and rap. ``band_rms_g``: the
    random response's rms per accelerometer over the record (airborne part)."""

    lco_intervals: tuple[dict, ...]
    crossings: tuple[dict, ...]
    modes: tuple[tuple[float, float], ...]
    excitation: tuple[tuple[int, int], ...]
    band_rms_g: dict
    ground_end_ns: int


@dataclass(frozen=True)
class Recording:
    registry: ChannelRegistry
    blocks: list
    truth: Truth
    spec: RecordingSpec


def generate(spec: RecordingSpec) -> Recording:
    """The recording a spec describes (deterministic in ``spec.seed``)."""
    rng = np.random.default_rng(spec.seed)
    fs = spec.rate_hz
    n = int(round(spec.duration_s * fs))
    t = np.arange(n) / fs
    air = t >= spec.ground_s
    # take-off: dynamic pressure, the trim moment and the turbulence build up over 5 s
    lift = np.clip((t - spec.ground_s) / 5.0, 0, 1) if spec.ground_s > 0 else np.ones(n)
    turb = spec.turbulence
    inten = R.intensity(rng, n, fs, turb.sigma_log, turb.patch_time_s) * lift
    cmd = np.zeros(n)
    for s in spec.sweeps:
        cmd += R.log_sweep(t, s.t_start_s, s.duration_s, s.f0_hz, s.f1_hz, s.amplitude_deg)
    for r in spec.raps:
        cmd += R.rap(t, r.t_s, r.width_s, r.amplitude_deg)
    rand = {k: np.zeros(n) for k in ("surface", "airframe", "hinge", "position")}
    for m in spec.modes:
        sos = R.mode_sos(m.frequency_hz, m.damping_ratio, fs, turb.dryden_time_s)
        # unit rms at unit intensity: the mode's share of the stated rms
        w = rng.standard_normal(n) * inten
        q = signal.sosfilt(sos, w) / R.unit_rms(sos, fs, 20.0 / (m.damping_ratio * m.frequency_hz))
        # the forced response to the FCS command: s^2 / (s^2 + 2 zeta w s + w^2)
        forced = signal.sosfilt(R.mode_sos(m.frequency_hz, m.damping_ratio, fs, None), cmd)
        for k, a in (("surface", m.surface_g), ("airframe", m.airframe_g),
                     ("hinge", m.hinge_nm), ("position", m.position_deg)):
            rand[k] += a * q
        # the command drives the surface; the rest sees it in proportion to the gust response
        for k, a in (("surface", 1.0), ("airframe", m.airframe_g / max(m.surface_g, 1e-12)),
                     ("hinge", m.hinge_nm / max(m.surface_g, 1e-12)),
                     ("position", m.position_deg / max(m.surface_g, 1e-12))):
            rand[k] += a * m.command_g_per_deg * forced
    # rigid-body load factor from the gusts (first order, 1 s) and the manoeuvres
    nz_trend = np.full(n, spec.nz_trim_g) * air + (~air) * 1.0
    for w in spec.windups:
        nz_trend += R.windup_nz(t, w.t_start_s, w.duration_s, w.nz_start_g, w.nz_end_g, w.hold_s)
    a1 = math.exp(-1.0 / fs)
    g = signal.lfilter([1 - a1], [1, -a1], rng.standard_normal(n) * inten)
    g *= turb.nz_rms_g / max(float(np.std(g[air])) if air.any() else 1.0, 1e-12)
    nz = nz_trend + g
    static = lift * spec.hinge_nm_per_g * (nz_trend - spec.nz_zero_g)
    lco_sig = {k: np.zeros(n) for k in rand}
    intervals = []
    for li in spec.lcos:
        wave, env = R.lco_wave(rng, t, li.t_start_s, li.t_end_s, li.frequency_hz, li.rise_s,
                               li.jitter, li.harmonic3)
        amps = {"surface": li.surface_g, "airframe": li.surface_g * li.airframe_ratio,
                "hinge": li.hinge_nm, "position": li.position_deg}
        for k, a in amps.items():
            lco_sig[k] += a * wave
        intervals.append((li, env, amps))
    noise = {"surface": spec.accel_noise_g, "airframe": spec.accel_noise_g,
             "hinge": spec.hinge_noise_nm, "position": 0.002}
    fast = {k: rand[k] + lco_sig[k] + noise[k] * rng.standard_normal(n) for k in rand}
    fast["hinge"] = fast["hinge"] + static + spec.hinge_offset_nm
    fast["command"] = cmd
    # flight parameters, sampled at their own rate
    nf = int(spec.duration_s * spec.flight_rate_hz)
    tf = np.arange(nf) / spec.flight_rate_hz
    idx = np.minimum((tf * fs).astype(int), n - 1)
    drift = 1 + 0.01 * np.sin(2 * math.pi * tf / 97.0)
    lf = lift[idx]
    slow = {"nz": nz[idx] + 0.002 * rng.standard_normal(nf),
            "q": spec.q_pa * drift * lf,
            "mach": spec.mach * np.sqrt(drift * lf),
            "cas": spec.cas_kt * np.sqrt(drift * lf),
            "altitude": np.full(nf, spec.altitude_ft) + 30 * np.sin(2 * math.pi * tf / 61.0)}
    names = spec.names
    reg = ChannelRegistry()
    for role in _FAST + _SLOW:
        nm, unit, qty = names[role]
        rate = fs if (role in _FAST or spec.flight_held) else spec.flight_rate_hz
        reg.register(ChannelSpec(nm, unit, qty, rate, f"testgen {role}"))
    blocks = []
    step = int(round(spec.block_s * fs))
    if spec.flight_held:
        # the 50 Hz values held between updates inside the fast table (a single-table export)
        held = {k: v[np.minimum((t * spec.flight_rate_hz).astype(int), nf - 1)]
                for k, v in slow.items()}
        cols = _FAST + _SLOW
        data = np.column_stack([fast[k] for k in _FAST] + [held[k] for k in _SLOW])
        blocks += _cut("table", fs, tuple(names[k][0] for k in cols), data, step)
    else:
        data = np.column_stack([fast[k] for k in _FAST])
        blocks += _cut("fast", fs, tuple(names[k][0] for k in _FAST), data, step)
        sstep = max(1, int(round(spec.block_s * spec.flight_rate_hz)))
        blocks += _cut("flight", spec.flight_rate_hz, tuple(names[k][0] for k in _SLOW),
                       np.column_stack([slow[k] for k in _SLOW]), sstep)
        blocks.sort(key=lambda b: (b.end_ns, b.group))
    truth = _truth(spec, t, lift >= 1, rand, intervals, nz_trend, static, cmd)
    return Recording(reg, blocks, truth, spec)


def _cut(group, rate_hz, channels, data, step):
    return [Block(group, k, int(round(i * 1e9 / rate_hz)), rate_hz, channels,
                  np.ascontiguousarray(data[i:i + step]))
            for k, i in enumerate(range(0, len(data), step))]


def _truth(spec, t, air, rand, intervals, nz_trend, static, cmd) -> Truth:
    fs = spec.rate_hz
    names = spec.names
    sos = signal.butter(2, DETECTOR_BAND_HZ, btype="bandpass", fs=fs, output="sos")
    band = {k: signal.sosfiltfilt(sos, rand[k]) for k in ("surface", "airframe")}
    lcos = []
    for li, env, amps in intervals:
        k80 = int(np.argmax(env >= 0.8))
        w = (t >= li.t_start_s - 5.0) & (t <= li.t_end_s)
        bg = {names[k][0]: float(np.sqrt(np.mean(band[k][w] ** 2))) for k in band}
        amp = {names[k][0]: amps[k] for k in ("surface", "airframe")}
        ratio = max(amp[c] / max(bg[c], 1e-12) for c in amp)
        lcos.append({"t_start_ns": int(li.t_start_s * 1e9), "t_ref_ns": int(t[k80] * 1e9),
                     "t_end_ns": int(li.t_end_s * 1e9), "frequency_hz": li.frequency_hz,
                     "amplitude_g": amp, "background_rms_g": bg, "ratio": ratio})
    crossings = []
    s = np.where(air, static, np.nan)
    sign = np.sign(s)
    for i in np.flatnonzero((sign[:-1] * sign[1:] < 0) | ((sign[1:] == 0) & (sign[:-1] != 0))):
        f = s[i] / (s[i] - s[i + 1]) if s[i] != s[i + 1] else 0.0
        tc = (i + f) / fs
        rate = (s[i + 1] - s[i]) * fs
        crossings.append({"t_ns": int(round(tc * 1e9)),
                          "nz_g": float(nz_trend[i] + f * (nz_trend[i + 1] - nz_trend[i])),
                          "direction": 1 if rate > 0 else -1, "rate_nm_s": float(rate)})
    exc = [(int(s_.t_start_s * 1e9), int((s_.t_start_s + s_.duration_s) * 1e9)) for s_ in spec.sweeps]
    exc += [(int(r.t_s * 1e9), int((r.t_s + r.width_s) * 1e9)) for r in spec.raps]
    return Truth(tuple(lcos), tuple(crossings),
                 tuple((m.frequency_hz, m.damping_ratio) for m in spec.modes), tuple(sorted(exc)),
                 {names[k][0]: float(np.sqrt(np.mean(band[k][air] ** 2))) if air.any() else 0.0
                  for k in band}, int(spec.ground_s * 1e9))


def draw_spec(seed: int, *, lco: bool = False, lco_ratio: float | None = None,
              band_rms_g: float | None = None, min_damping: float = 0.01,
              rate_hz: float | None = None, flight_held: bool | None = None,
              duration_s: float = 108.0) -> RecordingSpec:
    """A random recording from the ranges of issue 11 (the independent family).

    Parameters
    ----------
    seed : int
        Seeds the draw and the recording.
    lco : bool
        Insert one LCO (5-15 Hz, on the surface), of amplitude ``lco_ratio`` times the band
        rms of the random response (drawn from 1-6 when None).
    band_rms_g : float, optional
        rms of the random response on the surface accelerometer at unit intensity; drawn
        from 0.05-0.3 g when None (patches reach about 3x that).
    """
    rng = np.random.default_rng([seed, 11])
    n_modes = int(rng.integers(1, 4))
    f = np.sort(rng.uniform(2.0, 30.0, n_modes))
    # at least one mode in the LCO band, lightly damped: the case that fooled the detector
    f[int(rng.integers(n_modes))] = rng.uniform(6.0, 14.0)
    f = np.sort(f)
    z = rng.uniform(min_damping, 0.05, n_modes)
    z[int(rng.integers(n_modes))] = rng.uniform(min_damping, 0.025)
    rms = band_rms_g if band_rms_g is not None else float(rng.uniform(0.05, 0.3))
    share = rng.dirichlet(np.ones(n_modes))
    hm_range = float(10 ** rng.uniform(math.log10(200), math.log10(20000)))
    modes = tuple(Mode(float(f[i]), float(z[i]), surface_g=rms * math.sqrt(share[i]),
                       airframe_g=rms * math.sqrt(share[i]) * float(rng.uniform(0.3, 1.0)),
                       hinge_nm=float(rng.uniform(5, 25)) * math.sqrt(share[i]),
                       position_deg=0.02 * math.sqrt(share[i]),
                       command_g_per_deg=float(rng.uniform(0.005, 0.03)))
                  for i in range(n_modes))
    ground = float(rng.choice([0.0, 10.0]))
    T = duration_s
    slow = bool(rng.random() < 0.6)
    ramp = float(rng.uniform(40, 70) if slow else rng.uniform(6, 15))
    nz1 = float(rng.uniform(3.0, 5.0))
    nz_zero = float(rng.uniform(1.6, nz1 - 0.5))
    # the moment's range over the turn is the drawn hinge-moment range
    per_g = hm_range / max(nz1 - 1.0, 1.0)
    sign = float(rng.choice([-1.0, 1.0]))
    t_turn = ground + float(rng.uniform(5, 10))
    # a slow turn may not come back before the record ends (the 60 s wind-up)
    windups = (WindUp(t_turn, ramp, 1.0, nz1, hold_s=float(rng.uniform(1, 4))),)
    sweeps, raps = [], []
    t_exc = T - float(rng.uniform(25, 30))
    if rng.random() < 0.7:
        sweeps.append(Sweep(t_exc, float(rng.uniform(10, 15)), 2.0, float(rng.uniform(25, 40)),
                            float(rng.uniform(0.5, 2.0))))
    if rng.random() < 0.7:
        raps.append(Rap(T - float(rng.uniform(6, 10)), float(rng.uniform(1.0, 3.0))))
    lcos = ()
    if lco:
        ratio = lco_ratio if lco_ratio is not None else float(rng.uniform(1.0, 6.0))
        f_lco = float(rng.uniform(5.0, 15.0))
        t0 = ground + float(rng.uniform(5, max(6.0, T - ground - 40)))
        dur = float(rng.uniform(8, 25))
        # amplitude against the random response around it: patch intensities are not known
        # before generation, so the truth states the measured ratio (``Truth.lco_intervals``)
        amp = max(ratio * rms, 0.05)
        lcos = (LcoInsert(t0, min(t0 + dur, T - 1), f_lco, amp,
                          airframe_ratio=float(rng.uniform(0.1, 0.5)),
                          hinge_nm=float(rng.uniform(2, 20)), position_deg=0.1,
                          rise_s=float(rng.uniform(0.3, 1.0)), jitter=float(rng.uniform(0.002, 0.02)),
                          harmonic3=float(rng.uniform(0.0, 0.15))),)
    held = bool(rng.random() < 0.5) if flight_held is None else flight_held
    return RecordingSpec(
        seed=seed, duration_s=T, rate_hz=rate_hz or float(rng.choice([1000.0, 2000.0])),
        flight_held=held, ground_s=ground, modes=modes,
        turbulence=Turbulence(sigma_log=float(rng.uniform(0.3, 0.7)),
                              patch_time_s=float(rng.uniform(4, 15)),
                              nz_rms_g=float(rng.uniform(0.01, 0.05))),
        sweeps=tuple(sweeps), raps=tuple(raps), windups=windups, lcos=lcos,
        hinge_nm_per_g=sign * per_g, nz_zero_g=nz_zero,
        hinge_offset_nm=float(rng.normal(0, 0.01 * hm_range)) if ground else 0.0,
        hinge_noise_nm=max(0.1, 0.001 * hm_range))


def slow_windup_spec(seed: int, *, rate_nm_s: tuple[float, float] = (5.0, 15.0),
                     dynamic_nm: tuple[float, float] = (5.0, 25.0),
                     low_mode_hz: float | None = None) -> RecordingSpec:
    """An LCO-free :func:`draw_spec` whose wind-up takes the static hinge moment through
    zero slowly (a rate drawn in ``rate_nm_s``), under a dynamic moment of ``dynamic_nm``
    rms shared by the modes (the slow-crossing case of issue 11). ``low_mode_hz`` moves
    the first mode there and gives it the whole dynamic moment, little of which a 1.5 Hz
    smoothing then removes. The gauge has no zero error."""
    spec = draw_spec(seed, lco=False)
    rng = np.random.default_rng(seed + 777)
    w = spec.windups[0]
    rate = float(rng.uniform(*rate_nm_s))
    per_g = math.copysign(rate * w.duration_s / (w.nz_end_g - w.nz_start_g),
                          spec.hinge_nm_per_g)
    dyn = float(rng.uniform(*dynamic_nm))
    norm = math.sqrt(sum(m.hinge_nm ** 2 for m in spec.modes))
    modes = tuple(_replace(m, hinge_nm=dyn * m.hinge_nm / norm) for m in spec.modes)
    if low_mode_hz is not None:  # the whole dynamic moment in that mode
        modes = (_replace(modes[0], frequency_hz=low_mode_hz, hinge_nm=dyn),
                 *(_replace(m, hinge_nm=0.0) for m in modes[1:]))
    return _replace(spec, hinge_nm_per_g=per_g, modes=modes, hinge_offset_nm=0.0)


def modal_bands(truth: Truth, width: float = 0.15) -> list[dict]:
    """``[[modal.modes]]`` tables for a recording's modes, as an analyst would write them
    from a ground vibration test: +-``width`` around each true frequency, split at the
    geometric mean where two neighbours' bands would overlap; named ``m0``, ``m1``, ...
    in frequency order."""
    modes = sorted(truth.modes)
    bands = []
    for i, (f, _) in enumerate(modes):
        lo, hi = (1 - width) * f, (1 + width) * f
        if i and lo < (1 + width) * modes[i - 1][0]:
            lo = math.sqrt(f * modes[i - 1][0])
        if i + 1 < len(modes) and hi > (1 - width) * modes[i + 1][0]:
            hi = math.sqrt(f * modes[i + 1][0])
        bands.append({"name": f"m{i}", "f_lo_hz": float(lo), "f_hi_hz": float(hi)})
    return bands
