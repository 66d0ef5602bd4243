"""Locate: where a recording departs from the analyst's model, each finding with its size
and significance (the detection step of Kerschen et al. 2006 and Noel & Kerschen 2017).

Sources of evidence, each read on the model's joint (where a freeplay, a friction or a
cubic spring would sit):

* the static restoring-force line (:mod:`._restoring`): slow averages of the measured
  joint moment against the measured relative displacement, on the loaded sides and across
  the unloaded band;
* windowed spectral-likelihood fits (:mod:`._whittle`) of the joint's stiffness and loss
  factor in quiet flight, grouped by static load (unloaded against loaded) and by
  vibration amplitude;
* the residual spectrum: the measured auto-spectra over the fitted ones, averaged over
  the windows, whose peaks away from the model's modes are a mode the model lacks.

Pure: arrays in (a :class:`~telemetry_tools.explain.ModelDrive`), frozen results out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import Callable, Mapping

import numpy as np

from ..errors import ConfigError, ValidationError
from ._drive import ModelDrive
from ._model import Joint, LinearModel
from ._friction import SlidingFriction, rate_noise_rms, sliding_friction
from ._restoring import LoadLine, RestoringLine, load_line, restoring_line
from ._whittle import WindowFit, fit_window, joint_matrices, joint_mode, transfer

__all__ = ["LocateConfig", "Finding", "WindowEvidence", "CommandTransfer", "Evidence", "locate",
           "joint_measurements"]


@dataclass(frozen=True)
class LocateConfig:
    """Settings of :func:`locate` (``from_dict`` rejects unknown keys).

    window_s : length of a spectral window.
    segment_s : Welch segment within a window (its frequency resolution is 1/segment_s).
    band_hz : frequencies fitted; ``None``: from half the model's lowest mode to twice its
        highest, within 0.4 of the sample rate.
    average_s : length of a slow average of the static line.
    margin : loaded when the moment stands this many vibration rms from the band centre.
    settle_s : quiet flight starts this long after a command input last moved.
    z_significant : a finding's z-score to be significant.
    """

    window_s: float = 4.0
    segment_s: float = 1.0
    band_hz: tuple[float, float] | None = None
    average_s: float = 0.1
    margin: float = 3.0
    settle_s: float = 1.0
    z_significant: float = 5.0

    @classmethod
    def from_dict(cls, d: Mapping) -> "LocateConfig":
        d = config_kwargs(cls, d, "locate", optional={"band_hz"})
        band = d.get("band_hz")
        if band is not None:
            if not (isinstance(band, (list, tuple)) and len(band) == 2
                    and all(_is_number(x) for x in band) and 0 < band[0] < band[1]):
                raise ConfigError(f"[locate].band_hz = {band!r}: give [lo, hi] in Hz, "
                                  "0 < lo < hi")
            d["band_hz"] = (float(band[0]), float(band[1]))
        return cls(**d)


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def config_kwargs(cls, d: Mapping, table: str, optional: set[str] = frozenset()) -> dict:
    """The keyword arguments of a settings dataclass from a TOML table: unknown keys and
    values that are not finite numbers are refused, naming the key and the value."""
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(d) - known)
    if unknown:
        raise ConfigError(f"[{table}]: unknown key(s) {unknown}; allowed: {sorted(known)}")
    for k, v in d.items():
        if k not in optional and not _is_number(v):
            raise ConfigError(f"[{table}].{k} = {v!r}: must be a finite number")
    return dict(d)


@dataclass(frozen=True)
class Finding:
    """One departure of the recording from the model (or its absence): ``quantity`` of
    ``source`` at ``where``, measured ``value`` against the model's ``nominal``, standard
    error ``se``, ``z = (value - nominal) / se``, in ``unit``; ``text`` says it in words."""

    source: str
    quantity: str
    where: str
    value: float
    nominal: float
    se: float
    unit: str
    z: float
    significant: bool
    text: str
    frequency_hz: float | None = None  # where a spectral finding sits

    def to_dict(self) -> dict:
        return {k.name: getattr(self, k.name) for k in fields(self)}


@dataclass(frozen=True)
class WindowEvidence:
    """A quiet window's static state and its spectral fit: the mean joint moment, the
    closest its slow averages come to the band centre in vibration rms (``load_sigma``),
    ``load`` one of "unloaded" (within 2: the window touches the band), "transition",
    "loaded" (beyond the margin); the joint displacement's vibration rms
    (``amplitude``) and its rate's (``rate_amplitude``); the schedule's window means."""

    t_start_ns: int
    t_end_ns: int
    moment_mean: float
    load_sigma: float
    load: str
    amplitude: float
    schedule: Mapping[str, float]
    fit: WindowFit
    rate_amplitude: float = float("nan")  # the rate's vibration rms, less the sensor noise
    # the joint mode's frequency (Hz) and damping ratio: the model's at the window's flight
    # condition, and those its fit implies (each with a standard error from psi's and eta's)
    model_mode_hz: float = float("nan")
    model_mode_damping: float = float("nan")
    mode_hz: float = float("nan")
    mode_hz_se: float = float("nan")
    mode_damping: float = float("nan")
    mode_damping_se: float = float("nan")
    # the displacement's vibration rms less the position sensor's noise, and its slow
    # averages over the window (rad): where a law's statistical linearisation is taken
    amplitude_true: float = float("nan")
    displacement_slow: tuple[float, ...] = ()


@dataclass(frozen=True, eq=False)
class CommandTransfer:
    """The coherent bins of the command-to-output transfer over the model's: frequency,
    unwrapped phase of the ratio (rad) and weight (the coherence's information), over all
    excited stretches and the outputs that measure the joint (``n_outputs`` of them, so a
    frequency's bins are not independent); the bins' width ``df_hz``."""

    f_hz: np.ndarray
    phase_rad: np.ndarray
    weight: np.ndarray
    n_outputs: int
    df_hz: float


@dataclass(frozen=True, eq=False)
class Evidence:
    """What :func:`locate` found: the static line (None when no output measures the
    joint's displacement and moment), the windows, the findings, the residual spectrum
    (``residual_f_hz``, ``residual_ratio`` per fitted output, averaged over windows), the
    model's modal frequencies over the flight, and notes on what could not be read."""

    model: str
    joint: str
    line: RestoringLine | None
    windows: tuple[WindowEvidence, ...]
    findings: tuple[Finding, ...]
    residual_f_hz: np.ndarray
    residual_ratio: np.ndarray
    residual_outputs: tuple[str, ...]
    model_modes_hz: tuple[float, ...]
    notes: tuple[str, ...] = field(default_factory=tuple)
    gauge_line: LoadLine | None = None  # measured moment against the predicted static one
    displacement_line: LoadLine | None = None  # K x measured displacement against it
    friction: SlidingFriction | None = None  # the gauge's residual against the rate's sign
    transfer: CommandTransfer | None = None  # the coherent bins of the command transfer
    band_hz: tuple[float, float] = (float("nan"), float("nan"))  # the spectral fits' band
    segment_samples: int = 0  # their Welch segments' length

    def finding(self, source: str, quantity: str) -> Finding | None:
        return next((f for f in self.findings if f.source == source
                     and f.quantity == quantity), None)

    @property
    def residual_band(self) -> tuple[float, float]:
        """The 95 % band of the residual spectrum where the model is right: the windows'
        mean of Welch ratios is a Gamma variate of shape about 0.95 x the segments
        averaged (Hann segments overlapping by half carry 1.9 degrees of freedom each, not
        2), mean 1; (nan, nan) without windows."""
        from scipy import stats

        k = sum(w.fit.n_segments for w in self.windows if w.fit.ratio is not None)
        if k <= 0:
            return float("nan"), float("nan")
        a = 0.95 * k
        lo, hi = stats.gamma.ppf([0.025, 0.975], a, scale=1.0 / a)
        return float(lo), float(hi)

    @property
    def residual_whiteness(self) -> tuple[float, ...]:
        """Per fitted output, the share of the residual spectrum's bins inside
        :attr:`residual_band` (about 0.95 where the model is right: the spectral form of
        a white residual)."""
        lo, hi = self.residual_band
        if not self.residual_f_hz.size or not math.isfinite(lo):
            return ()
        r = self.residual_ratio
        return tuple(float(np.mean((r[:, k] >= lo) & (r[:, k] <= hi)))
                     for k in range(r.shape[1]))


def joint_measurements(model: LinearModel, drive: ModelDrive, joint: Joint
                       ) -> tuple[np.ndarray | None, np.ndarray | None, str]:
    """The joint's relative displacement and moment as measured, or None for one no
    output measures, with a note saying why.

    The displacement needs an output whose state row is a multiple of the joint's
    displacement row (a surface-position sensor); the moment an output that reads the
    joint's moment (its ``output_feedback``) and whose state row is that moment's nominal
    ``K d`` (a strain gauge in the load path)."""
    p = {k: float(np.mean(v)) for k, v in drive.schedule.items()}
    C, D = model.C.at(p), model.D.at(p)
    disp = joint.displacement
    d_in = joint.displacement_input if joint.displacement_input is not None \
        else np.zeros(len(model.inputs))
    d = m = None
    notes = []
    scale = np.linalg.norm(disp)
    for k, row in enumerate(C):
        if joint.output_feedback[k] != 0:
            continue  # a gauge reads K d too: it is the moment, not the displacement
        a = float(row @ disp) / scale**2
        if a != 0 and np.allclose(row, a * disp, rtol=0, atol=1e-9 * abs(a) * scale):
            d = (drive.measured[:, k] - drive.u @ D[k]) / a + drive.u @ d_in
            break
    if d is None:
        notes.append(f"no output measures joint {joint.name!r}'s displacement (a position "
                     "sensor whose row is a multiple of the joint's): no static line")
    k_m = int(np.argmax(np.abs(joint.output_feedback))) if joint.output_feedback.size else -1
    if k_m >= 0 and joint.output_feedback[k_m] != 0:
        g = joint.output_feedback[k_m]
        if np.allclose(C[k_m], g * joint.stiffness * disp, rtol=0,
                       atol=1e-9 * abs(g * joint.stiffness) * scale):
            m = drive.measured[:, k_m] / g
        else:
            notes.append(f"output {model.outputs[k_m].name!r} reads joint {joint.name!r}'s "
                         "moment but its state row is not that moment's K d: no static line")
    else:
        notes.append(f"no output reads joint {joint.name!r}'s moment (a strain gauge): no "
                     "static line")
    return d, m, "; ".join(notes)


def _command_inputs(model: LinearModel, joint: Joint) -> list[int]:
    """The command inputs: measured, bound to the excitation role or moving the joint
    relative to the structure."""
    return [k for k, i in enumerate(model.inputs) if i.measured and i.value is None and (
        any(c == "role:excitation" for c in i.channels)
        or (joint.displacement_input is not None and joint.displacement_input[k] != 0))]


def _quiet(model: LinearModel, drive: ModelDrive, joint: Joint, rate_hz: float,
           settle_s: float) -> np.ndarray:
    """Samples of quiet flight: no command input (one that moves the joint relative to
    the structure, or bound to the excitation role) has moved within ``settle_s``."""
    cmd = _command_inputs(model, joint)
    n = drive.t_ns.size
    moving = np.zeros(n, bool)
    for k in cmd:
        x = drive.u[:, k]
        ref = np.median(x)
        # at rest a recorded command holds its noise and quantisation: five times its
        # rest scatter (the median absolute deviation, 0 for an exact zero) is not a move
        mad = 1.4826 * float(np.median(np.abs(x - ref)))
        tol = max(5.0 * mad, 1e-9 * max(float(np.max(np.abs(x))), 1e-300))
        moving |= np.abs(x - ref) > tol
    if not moving.any():
        return ~moving
    w = max(int(round(settle_s * rate_hz)), 1)
    # dilate by settle_s on both sides (a transient rings after, a filter leads before)
    c = np.cumsum(np.concatenate([[0], moving.astype(np.int64)]))
    lo = np.clip(np.arange(n) - w, 0, n)
    hi = np.clip(np.arange(n) + w + 1, 0, n)
    return (c[hi] - c[lo]) == 0


def _predicted_static_moment(model: LinearModel, drive: ModelDrive, joint: Joint,
                             rate_hz: float, quiet: np.ndarray, average_s: float
                             ) -> tuple[np.ndarray, np.ndarray]:
    """The joint moment the model predicts at rest under each quiet slow average's
    measured inputs (the static hinge moment balanced by the joint and the aerodynamic
    stiffness), and which averages those are."""
    n_a = max(int(round(average_s * rate_hz)), 1)
    k = drive.t_ns.size // n_a
    keep = np.flatnonzero(quiet[: k * n_a].reshape(k, n_a).all(axis=1))
    U = drive.u[: k * n_a].reshape(k, n_a, -1).mean(axis=1)[keep]
    P = {name: np.asarray(v, float)[: k * n_a].reshape(k, n_a).mean(axis=1)[keep]
         for name, v in drive.schedule.items()}
    d_in = joint.displacement_input if joint.displacement_input is not None else 0.0
    out = np.empty(keep.size)
    last = None
    for i in range(keep.size):
        p = {name: float(v[i]) for name, v in P.items()}
        key = tuple(round(v, 6) for v in p.values())
        if key != last:  # the matrices change slowly: rebuilt when the schedule moves
            A, B = model.matrices(p)[:2]
            last = key
        x = np.linalg.lstsq(A, -(B @ U[i]), rcond=None)[0]
        out[i] = joint.stiffness * (joint.displacement @ x + np.dot(d_in, U[i]))
    return out, keep


def _band(model: LinearModel, p: Mapping[str, float], rate_hz: float) -> tuple[float, float]:
    w = np.linalg.eigvals(joint_matrices(model, p)[0])
    f = np.abs(w[w.imag > 1e-6].imag) / (2 * np.pi)
    if f.size == 0:
        raise ValidationError(f"model {model.name!r} has no oscillatory mode: nothing for a "
                              "spectral fit to compare")
    lo, hi = max(0.5 * float(f.min()), 0.5), min(2.0 * float(f.max()), 0.4 * rate_hz)
    if not lo < hi:
        raise ValidationError(f"model {model.name!r}: its lowest mode ({f.min():.3g} Hz) is "
                              f"above 0.4 of the recording's rate ({rate_hz:.6g} Hz): nothing "
                              "to fit; record faster or set [locate].band_hz")
    return lo, hi


def _modes_of(model: LinearModel, p: Mapping[str, float], j: Joint, fit: WindowFit
              ) -> tuple[float, ...]:
    """The joint mode's (frequency, damping) in the model and as the window's fit has it,
    with standard errors by perturbing psi and eta one standard error each."""
    f0, z0 = joint_mode(model, p, j)
    f1, z1 = joint_mode(model, p, j, fit.psi, fit.eta)
    dev = []
    for dpsi, deta in ((fit.psi_se, 0.0), (0.0, fit.eta_se)):
        if math.isfinite(dpsi) and math.isfinite(deta):
            dev.append(joint_mode(model, p, j, fit.psi + dpsi, fit.eta + deta))
    if dev and math.isfinite(f1):
        se_f = math.sqrt(sum((a - f1) ** 2 for a, _ in dev))
        se_z = math.sqrt(sum((b - z1) ** 2 for _, b in dev))
    else:
        se_f = se_z = float("nan")
    return f0, z0, f1, se_f, z1, se_z


def _mean_se(x: np.ndarray) -> tuple[float, float]:
    """Mean and its standard error from the scatter of windows (each window's own error
    bar from the likelihood is optimistic: it leaves out model error)."""
    x = np.asarray(x, float)
    if x.size == 0:
        return float("nan"), float("nan")
    if x.size == 1:
        return float(x[0]), float("inf")
    return float(x.mean()), float(x.std(ddof=1) / math.sqrt(x.size))


def locate(model: LinearModel, drive: ModelDrive, config: LocateConfig | None = None,
           joint: str | None = None,
           progress: Callable[[int, int], None] | None = None) -> Evidence:
    """Where ``drive`` (a recording on the model's terms) departs from ``model`` at its
    joint ``joint`` (the first joint by default). ``progress(done, total)`` is called after
    each spectral window."""
    cfg = config or LocateConfig()
    j = model.joint(joint)
    if j.displacement_unit != "rad":
        raise ValidationError(f"joint {j.name!r} of model {model.name!r}: displacement_unit "
                              f"{j.displacement_unit!r}; lco explain reads a joint in rad "
                              "(a rotation): write its rows in rad")
    t = drive.t_ns
    if t.size < 2:
        raise ValidationError("the recording's bound stretch has fewer than two samples")
    rate = 1e9 / float(np.mean(np.diff(t)))
    notes: list[str] = []
    quiet = _quiet(model, drive, j, rate, cfg.settle_s)
    d, m, note = joint_measurements(model, drive, j)
    if note:
        notes.append(note)
    line = None
    if d is not None and m is not None:
        line = restoring_line(d, m, j.stiffness, rate, quiet=quiet, average_s=cfg.average_s,
                              margin=cfg.margin)
    centre = line.band_centre if line is not None else 0.0
    gauge_line = disp_line = None
    if m is not None or d is not None:
        x_pred, idx_avg = _predicted_static_moment(model, drive, j, rate, quiet, cfg.average_s)
        n_a = max(int(round(cfg.average_s * rate)), 1)

        def avg(v):
            k = v.size // n_a
            return v[: k * n_a].reshape(k, n_a).mean(axis=1)[idx_avg]

        if m is not None:
            gauge_line = load_line("measured moment", x_pred, avg(m))
        if d is not None:
            disp_line = load_line("K x measured displacement", x_pred, j.stiffness * avg(d))

    # -- spectral windows ---------------------------------------------------------------
    n_w = int(round(cfg.window_s * rate))
    nperseg = int(round(cfg.segment_s * rate))
    starts = [a for a in range(0, t.size - n_w + 1, n_w) if quiet[a:a + n_w].all()]
    if not starts:
        notes.append("no quiet window (a command input moves throughout): spectral fits "
                     "on every window")
        starts = list(range(0, t.size - n_w + 1, n_w))
    outs = [k for k, o in enumerate(model.outputs)]
    windows: list[WindowEvidence] = []
    from scipy import signal

    # one band for the flight (the residual spectrum averages the windows bin by bin)
    band = cfg.band_hz or _band(model, {k: float(np.median(v)) for k, v in
                                        drive.schedule.items()}, rate)
    if not (0 < band[0] < band[1] < rate / 2) or \
            (band[1] - band[0]) * cfg.segment_s < 3:
        raise ValidationError(
            f"spectral band {band[0]:.3g}-{band[1]:.3g} Hz at a sample rate of {rate:.6g} Hz "
            f"and segments of {cfg.segment_s:g} s: the band must lie below half the rate and "
            "hold three frequency bins; set [locate].band_hz or segment_s")
    sos = signal.butter(2, band[0], "highpass", fs=rate, output="sos")
    # the rate within the fitted band (a differentiated position sensor's noise is white
    # up to half the sample rate and would swamp it)
    sos_bp = signal.butter(2, band, "bandpass", fs=rate, output="sos")
    # what the position sensor's noise leaves in that rate (subtracted in quadrature from
    # each window's: in quiet flight it can be most of the measured rate)
    rate_noise = rate_noise_rms(d, rate, band, sos_bp) if d is not None else float("nan")
    if d is not None and not math.isfinite(rate_noise):
        notes.append(f"the position sensor's noise cannot be read (no noise-only range "
                     f"between 3 x the band's top, {3 * band[1]:.3g} Hz, and 0.35 of the "
                     f"rate, {0.35 * rate:.3g} Hz): the windows' rates are not corrected "
                     "for it and no friction is read from the fast samples")
    rate_noise = rate_noise if math.isfinite(rate_noise) else 0.0
    disp_noise = rate_noise_rms(d, rate, band, sos, derivative=False) if d is not None \
        else float("nan")
    disp_noise = disp_noise if math.isfinite(disp_noise) else 0.0
    for i, a in enumerate(starts):
        sl = slice(a, a + n_w)
        p = {k: float(np.mean(v[sl])) for k, v in drive.schedule.items()}
        fit = fit_window(model, p, drive.measured[sl], rate, j.name, band, outs,
                         nperseg=nperseg, t_range_ns=(int(t[a]), int(t[a + n_w - 1])))
        if m is not None:
            mm = float(np.mean(m[sl]))
            vib = float(np.std(signal.sosfiltfilt(sos, m[sl])))
            # the closest the slow moment comes to the band's centre, in vibration rms: a
            # window that touches the band holds the unloaded surface for part of it
            n_a = max(int(round(cfg.average_s * rate)), 1)
            slow = m[sl][: n_w // n_a * n_a].reshape(-1, n_a).mean(axis=1)
            ls = float(np.min(np.abs(slow - centre))) / max(vib, 1e-300)
        else:
            mm, ls = float("nan"), float("nan")
        load = ("unloaded" if ls < 2.0 else "loaded" if ls > cfg.margin else "transition") \
            if math.isfinite(ls) else "unknown"
        if d is not None:
            hp = signal.sosfiltfilt(sos, d[sl])
            bp = signal.sosfiltfilt(sos_bp, d[sl])
            amp = float(np.std(hp))
            amp_rate = math.sqrt(max(float(np.var(np.gradient(bp) * rate)) - rate_noise**2,
                                     0.0))
            amp_true = math.sqrt(max(amp * amp - disp_noise**2, 0.0))
            n_a = max(int(round(cfg.average_s * rate)), 1)
            d_slow = tuple(float(x) for x in
                           d[sl][: n_w // n_a * n_a].reshape(-1, n_a).mean(axis=1))
        else:
            amp = amp_rate = amp_true = float("nan")
            d_slow = ()
        windows.append(WindowEvidence(int(t[a]), int(t[a + n_w - 1]), mm, ls, load, amp, p,
                                      fit, amp_rate, *_modes_of(model, p, j, fit),
                                      amp_true, d_slow))
        if progress is not None:
            progress(i + 1, len(starts))

    findings = _findings(line, windows, cfg, j)
    findings += _load_findings(gauge_line, disp_line, cfg, j)
    f_res, ratio = _residual(windows)
    modes = _modes(model, drive)
    findings += _residual_findings(f_res, ratio, windows, modes, model, outs, cfg)
    friction = None
    if d is not None and m is not None:
        d_in = j.displacement_input if j.displacement_input is not None else 0.0
        surface = d - drive.u @ d_in if np.ndim(d_in) else d
        # the rate noise read above for d; the surface's read once more only when the
        # command enters the joint (else it is the same series)
        noise = rate_noise if surface is d else max(
            rate_noise, rate_noise_rms(surface, rate, band, sos_bp))
        friction = sliding_friction(d, surface, m, j.stiffness, rate, band,
                                    noise_rms=noise if noise > 0 else None)
        if friction is None and rate_noise > 0:
            notes.append("too few samples move the joint faster than its position sensor's "
                         "noise (an excitation supplies them): a friction's level could only "
                         "be read from the equivalent damping, a lower bound")
    transfer_fit = _command_transfer(model, drive, j, quiet, rate, cfg, band)
    transfer_bins = None
    if transfer_fit is not None:
        findings += transfer_fit[0]
        notes += transfer_fit[1]
        transfer_bins = transfer_fit[2]
    return Evidence(model.name, j.name, line, tuple(windows), tuple(findings), f_res, ratio,
                    tuple(model.outputs[k].name for k in outs), modes, tuple(notes),
                    gauge_line, disp_line, friction, transfer_bins,
                    (float(band[0]), float(band[1])), nperseg)


def _finding(source, quantity, where, value, nominal, se, unit, cfg, text) -> Finding:
    z = (value - nominal) / se if se and math.isfinite(se) and se > 0 else 0.0
    ok = math.isfinite(z) and abs(z) >= cfg.z_significant
    return Finding(source, quantity, where, float(value), float(nominal), float(se), unit,
                   float(z), bool(ok), text)


def _findings(line: RestoringLine | None, windows: list[WindowEvidence], cfg: LocateConfig,
              j: Joint) -> list[Finding]:
    out: list[Finding] = []
    mu = j.moment_unit
    if line is not None and math.isfinite(line.split):
        K = line.nominal_stiffness
        out.append(_finding(
            "restoring_line", "split", f"joint {j.name}, loaded sides", line.split, 0.0,
            line.split_se, mu, cfg,
            f"the loaded lines of the moment against the displacement stand "
            f"{line.split:+.3g} {mu} apart (negative side's intercept minus positive "
            f"side's; a gap of +-{math.degrees(line.split / (2 * K)) if K else 0:.3g} deg at "
            f"the nominal stiffness)"))
        out.append(_finding(
            "restoring_line", "offset", f"joint {j.name}, loaded sides", line.offset, 0.0,
            line.offset_se, mu, cfg,
            f"the loaded lines' mean intercept is {line.offset:+.3g} {mu}"))
        out.append(_finding(
            "restoring_line", "slope", f"joint {j.name}, loaded sides", line.slope_ratio, 1.0,
            line.slope_ratio_se, "of nominal", cfg,
            f"the loaded slope is {line.slope_ratio:.4g} of the nominal stiffness"))
        out.append(_finding(
            "restoring_line", "cubic", f"joint {j.name}, loaded sides", line.cubic_ratio, 0.0,
            line.cubic_ratio_se, f"of nominal per {j.displacement_unit}^2", cfg,
            f"the loaded lines bend by a cubic term {line.cubic_ratio:+.3g} K per "
            f"{j.displacement_unit}^2"))
    if line is not None and math.isfinite(line.central_slope_ratio):
        out.append(_finding(
            "restoring_line", "central_slope", f"joint {j.name}, unloaded band",
            line.central_slope_ratio, 1.0, line.central_slope_ratio_se, "of nominal", cfg,
            f"across the unloaded band the slope is {line.central_slope_ratio:.3g} of the "
            "nominal stiffness"))
    fits = [w for w in windows]
    if fits:
        loaded = [w for w in fits if w.load == "loaded"]
        unloaded = [w for w in fits if w.load == "unloaded"]
        # without a static line every window is "unknown": the fits stand for the flight
        ref = loaded if loaded else [w for w in fits if w.load == "unknown"]
    if fits and ref:
        psi_l, psi_l_se = _mean_se([w.fit.psi for w in ref])
        eta_l, eta_l_se = _mean_se([w.fit.eta for w in ref])
        out.append(_finding(
            "joint_spectra", "stiffness_loaded", f"joint {j.name}, {len(ref)} loaded windows",
            psi_l, 1.0, psi_l_se, "of nominal", cfg,
            f"loaded, the joint's dynamic stiffness is {psi_l:.3g} of nominal"))
        out.append(_finding(
            "joint_spectra", "loss_factor_loaded", f"joint {j.name}, {len(ref)} loaded windows",
            eta_l, 0.0, eta_l_se, "loss factor", cfg,
            f"loaded, the joint's added loss factor is {eta_l:+.3g}"))
        if unloaded and loaded:
            psi_u = np.array([w.fit.psi for w in unloaded])
            eta_u = np.array([w.fit.eta for w in unloaded])
            # each unloaded window against the loaded windows' scatter: the smallest
            # stiffness is the band's (a window only partly in the band reads between)
            sd_psi = max(float(np.std([w.fit.psi for w in loaded], ddof=1))
                         if len(loaded) > 1 else 0.0,
                         float(np.median([w.fit.psi_se for w in loaded])))
            sd_eta = max(float(np.std([w.fit.eta for w in loaded], ddof=1))
                         if len(loaded) > 1 else 0.0,
                         float(np.median([w.fit.eta_se for w in loaded])))
            k = int(np.argmin(psi_u))
            out.append(_finding(
                "joint_spectra", "stiffness_unloaded",
                f"joint {j.name}, unloaded window at {unloaded[k].t_start_ns / 1e9:.1f} s",
                float(psi_u[k]) / psi_l, 1.0, sd_psi / psi_l, "of loaded", cfg,
                f"unloaded, the joint's dynamic stiffness falls to {psi_u[k] / psi_l:.3g} of "
                f"its loaded value ({len(unloaded)} unloaded windows, lowest at "
                f"{unloaded[k].t_start_ns / 1e9:.1f} s)"))
            out.append(_finding(
                "joint_spectra", "loss_factor_unloaded",
                f"joint {j.name}, unloaded window at {unloaded[k].t_start_ns / 1e9:.1f} s",
                float(eta_u[k]), eta_l, sd_eta, "loss factor", cfg,
                f"unloaded, the joint's added loss factor is {eta_u[k]:+.3g} (loaded "
                f"{eta_l:+.3g})"))
        if len(loaded) >= 4:
            amp = np.log([max(w.amplitude, 1e-300) for w in loaded])
            if np.ptp(amp) > 0.3:  # amplitudes at least 35 % apart
                X = np.column_stack([np.ones(amp.size), amp - amp.mean()])
                for q, vals in (("stiffness_vs_amplitude", [w.fit.psi for w in loaded]),
                                ("loss_factor_vs_amplitude", [w.fit.eta for w in loaded])):
                    y = np.asarray(vals)
                    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
                    res = y - X @ coef
                    s2 = float(res @ res) / max(y.size - 2, 1)
                    se = math.sqrt(s2 / float(np.sum((amp - amp.mean()) ** 2)))
                    out.append(_finding(
                        "joint_spectra", q, f"joint {j.name}, {len(loaded)} loaded windows",
                        float(coef[1]), 0.0, se, "per e-fold of amplitude", cfg,
                        f"loaded, the joint's {q.split('_vs_')[0].replace('_', ' ')} changes "
                        f"by {coef[1]:+.3g} per e-fold of vibration amplitude"))
    return out


def _load_findings(gauge: LoadLine | None, disp: LoadLine | None, cfg: LocateConfig,
                   j: Joint) -> list[Finding]:
    """The measured moment and the measured displacement (times K) against the moment
    the model predicts at rest: a gauge error bends or moves the first alone, a
    structural one (a gap, a cubic spring) the second alone, an error of the static hinge
    moment's coefficients tilts or moves both alike."""
    out = []
    mu = j.moment_unit
    for src, ln in (("gauge_vs_model", gauge), ("displacement_vs_model", disp)):
        if ln is None:
            continue
        what = ln.what
        out.append(_finding(src, "slope", f"joint {j.name}, quiet flight", ln.slope, 1.0,
                            ln.slope_se, "of predicted", cfg,
                            f"the {what} runs at {ln.slope:.4g} of the predicted static moment"))
        out.append(_finding(src, "intercept", f"joint {j.name}, quiet flight", ln.intercept,
                            0.0, ln.intercept_se, mu, cfg,
                            f"the {what} reads {ln.intercept:+.3g} {mu} where the model "
                            "predicts none"))
        out.append(_finding(src, "bend", f"joint {j.name}, quiet flight", ln.bend, 0.0,
                            ln.bend_se, "slope change at the largest load", cfg,
                            f"the {what} against the predicted moment bends: its slope "
                            f"{100 * ln.bend:+.2g} % at the largest load"))
    return out


def _command_transfer(model: LinearModel, drive: ModelDrive, j: Joint, quiet: np.ndarray,
                      rate: float, cfg: LocateConfig, band: tuple[float, float]):
    """The command-to-output transfer residual where the command moves: the measured
    frequency response (cross over auto spectrum) over the model's, for the outputs that
    measure the joint. A command-path delay tau is a phase -2 pi f tau, linear in
    frequency and through the origin; it is fitted over the frequencies where the
    command and the output are coherent (>= 0.9), each weighted by its coherence's
    information gamma^2 / (1 - gamma^2). Returns (findings, notes, the coherent bins as a
    :class:`CommandTransfer` or None), or None without a command input."""
    from scipy import signal

    cmd = _command_inputs(model, j)
    if not cmd:
        return None
    k = cmd[0]
    moving = ~quiet
    edges = np.flatnonzero(np.diff(np.concatenate([[0], moving.astype(np.int8), [0]])))
    stretches = [(a, b) for a, b in zip(edges[::2], edges[1::2]) if b - a >= 2 * rate]
    if not stretches:
        return [], ["no excited stretch of 2 s or more: no command transfer"], None
    outs = [o for o in range(len(model.outputs))
            if j.output_feedback[o] != 0 or np.any(model.C.const[o] * j.displacement)]
    nper = int(round(cfg.segment_s * rate))
    phases, weights, freqs, gains = [], [], [], []
    for a, b in stretches:
        u = drive.u[a:b, k]
        p = {name: float(np.mean(v[a:b])) for name, v in drive.schedule.items()}
        A, B, C, D = joint_matrices(model, p)
        for o in outs:
            y = drive.measured[a:b, o]
            f, Puy = signal.csd(u, y, fs=rate, nperseg=min(nper, b - a))
            _, Puu = signal.welch(u, fs=rate, nperseg=min(nper, b - a))
            _, Pyy = signal.welch(y, fs=rate, nperseg=min(nper, b - a))
            sel = (f >= band[0]) & (f <= band[1]) & (Puu > 0)
            f, Puy, Puu, Pyy = f[sel], Puy[sel], Puu[sel], Pyy[sel]
            coh = np.abs(Puy) ** 2 / (Puu * Pyy)
            H_meas = Puy / Puu  # scipy's csd(u, y) is conj(U) Y: the transfer u -> y
            H_mod = transfer(A, B[:, [k]], C[[o]], D[[o]][:, [k]], f)[:, 0, 0]
            ok = (coh >= 0.9) & (np.abs(H_mod) > 0)
            if ok.sum() < 4:
                continue
            R = H_meas[ok] / H_mod[ok]
            phases.append(np.unwrap(np.angle(R)))
            weights.append(coh[ok] / (1 - np.minimum(coh[ok], 0.999)))
            freqs.append(f[ok])
            gains.append(np.abs(R))
    if not phases:
        return [], ["the command and the outputs are nowhere coherent: no command transfer"], \
            None
    ph, w, fr = (np.concatenate(x) for x in (phases, weights, freqs))
    X = -2 * np.pi * fr
    tau = float(np.sum(w * X * ph) / np.sum(w * X * X))
    res = ph - X * tau
    # residual scatter, the bins of one stretch's outputs not independent: a share of one
    s2 = float(np.sum(w * res**2) / np.sum(w)) * len(outs)
    tau_se = math.sqrt(s2 / float(np.sum(X * X * w / np.mean(w))) + 1e-12)
    # how much of the phase the delay explains
    r2 = 1 - float(np.sum(w * res**2)) / max(float(np.sum(w * ph**2)), 1e-300)
    g = np.concatenate(gains)
    f_delay = _finding("command_transfer", "delay", f"{len(stretches)} excited stretch(es), "
                       f"{fr.min():.1f}-{fr.max():.1f} Hz", tau, 0.0, tau_se, "s", cfg,
                       f"the outputs follow the command {1e3 * tau:+.2f} ms later than the "
                       f"model says (a phase linear in frequency, {100 * max(r2, 0):.0f} % of "
                       "the phase residual)")
    f_gain = _finding("command_transfer", "gain", f"{fr.min():.1f}-{fr.max():.1f} Hz",
                      float(np.median(g)), 1.0, float(np.std(g) / math.sqrt(len(g))),
                      "of modelled", cfg,
                      f"the command-to-output gain is {np.median(g):.3g} of the model's")
    f_fit = _finding("command_transfer", "delay_r2", "phase residual", max(r2, 0.0), 0.0,
                     float("inf"), "share", cfg, "the share of the phase residual a delay "
                     "explains")
    return [f_delay, f_gain, f_fit], [], CommandTransfer(fr, ph, w, len(outs),
                                                        rate / nper)


def _residual(windows: list[WindowEvidence]) -> tuple[np.ndarray, np.ndarray]:
    fits = [w.fit for w in windows if w.fit.ratio is not None]
    if not fits:
        return np.zeros(0), np.zeros((0, 0))
    f = fits[0].f_hz
    same = [x for x in fits if x.f_hz.shape == f.shape and np.allclose(x.f_hz, f)]
    return f, np.mean([x.ratio for x in same], axis=0)


def _modes(model: LinearModel, drive: ModelDrive) -> tuple[float, ...]:
    """The model's modal frequencies (Hz) at the flight's median condition."""
    p = {k: float(np.median(v)) for k, v in drive.schedule.items()}
    w = np.linalg.eigvals(joint_matrices(model, p)[0])
    return tuple(sorted(float(x) for x in np.abs(w[w.imag > 1e-6].imag) / (2 * np.pi)))


def _residual_findings(f, ratio, windows, modes, model, outs, cfg) -> list[Finding]:
    """The largest peak of the residual spectrum seen by two outputs, as a finding: the
    measured auto-spectrum over the fitted one, averaged over windows (each ratio has mean
    1 and variance 1 / segments where the model is right)."""
    if f.size < 3 or ratio.shape[1] < 2:
        return []  # a mode is read where two sensors see it
    n_avg = sum(w.fit.n_segments for w in windows)
    se = 1.0 / math.sqrt(max(n_avg, 1))
    # a peak is a run of bins: smooth over three bins (the taper's width)
    k3 = np.ones(3) / 3
    sm = np.column_stack([np.convolve(ratio[:, i], k3, mode="same") for i in
                          range(ratio.shape[1])])
    # A mode is a structural resonance: every sensor it moves sees it. The excess counted
    # is the second sensor's at the peak (a single channel's excess is a sensor's or a
    # local effect: a surface rattling in a freeplay band, seen by its position alone).
    second = np.sort(sm, axis=1)[:, -2]
    i_f = int(np.argmax(second[1:-1])) + 1
    order = np.argsort(sm[i_f])[::-1]
    # between bins: the vertex of a parabola through the log excess at the peak and its two
    # neighbours (exact for a Gaussian-shaped peak; the bins are 1 / segment_s apart, and a
    # mode's frequency is wanted to 2 %)
    raw = np.sort(ratio, axis=1)[:, -2]  # unsmoothed: the smoothing would flatten the top
    i_r = i_f + int(np.argmax(raw[i_f - 1:i_f + 2])) - 1
    if not 1 <= i_r < f.size - 1:
        i_r = i_f
    f_pk = float(f[i_r])
    lg = np.log(np.maximum(raw[i_r - 1:i_r + 2], 1e-12))
    curv = lg[0] - 2 * lg[1] + lg[2]
    if curv < 0:
        f_pk += float(np.clip(0.5 * (lg[0] - lg[2]) / curv, -0.5, 0.5)) * float(f[1] - f[0])
    near = min((abs(f_pk - fm) / fm for fm in modes), default=float("inf"))
    names = [model.outputs[outs[k]].name for k in order[:2]]
    value = float(second[i_f])
    fd = _finding("residual_spectrum", "peak", f"{', '.join(names)}, {f_pk:.2f} Hz",
                  value, 1.0, se / math.sqrt(3), "of fitted", cfg,
                  f"the largest excess of measured over fitted spectrum seen by two "
                  f"sensors: {value:.3g}x at {f_pk:.2f} Hz in {' and '.join(names)} "
                  f"({100 * near:.0f} % from the nearest modelled mode)")
    return [replace(fd, frequency_hz=f_pk)]
