"""The response path of ``lco explain``: a model driven by its measured inputs alone.

A model with no ``[[noise]]`` input (a laboratory rig, a ground-vibration test on a shaker,
an iron bird) says what every output should read, sample by sample, so the recording is
compared with it by output error rather than through spectra. The joint's moment law is
then fitted by simulating the augmented model (:mod:`._kernels`):

* locate: the linear model's misfit per output, per vibration-amplitude level (a
  nonlinearity's misfit grows or shrinks with amplitude; a wrong linear parameter's share
  does not), and per frequency;
* name and model: each candidate law (cubic spring, freeplay, Coulomb friction) fitted
  together with the null, a change of the joint's own stiffness and damping; the one that
  lowers the held-out misfit most, and by more than the null, with an Akaike criterion
  that counts correlated residuals as the fewer independent samples they are.

Pure: a :class:`~telemetry_tools.explain.ModelDrive` in, frozen results out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Callable, Mapping

import numpy as np
from scipy.optimize import least_squares
from scipy.signal import butter, sosfiltfilt, welch

from ..errors import ConfigError, ValidationError
from ._drive import ModelDrive
from ._kernels import (LAW_CUBIC, LAW_FREEPLAY, LAW_FRICTION, LAW_JENKINS, LAW_NONE,
                       joint_response)
from ._linsim import foh, steady_state, zoh
from ._model import Joint, JointLaw, LinearModel, ScheduledMatrix

__all__ = ["ResponseConfig", "CandidateFit", "ResponseEvidence", "JointSystem",
           "joint_system", "fly_joint", "explain_response", "is_deterministic",
           "response_findings", "name_response", "augmented_model", "fly_model", "law_code"]


#: The candidate laws of the response path (friction: Coulomb beside the spring, and the
#: stick-slip of a Jenkins element).
LAWS = ("cubic", "friction", "freeplay")


@dataclass(frozen=True)
class ResponseConfig:
    """Settings of the response path (``[response]``; ``from_dict`` rejects unknown keys).

    fit_s, test_s : stretches of recording time, s (``t_ns / 1e9``), ``[[t0, t1], ...]``,
        fitted and held out; empty: the bound stretch in ``blocks`` equal blocks, even ones
        fitted, odd ones held out.
    settle_s : left out of every score after the start (the model starts at rest).
    level_window_s : the window of the misfit-against-amplitude finding.
    min_gain : a mechanism is named when it removes at least this share of the held-out
        misfit that the null (the joint's stiffness and damping refitted) leaves.
    min_delta_aic : and when the Akaike criterion prefers it to the null by this much.
    ambiguity : the runner-up's gain over the null, as a share of the leader's, from which
        the verdict is "ambiguous".
    friction_smoothing : Coulomb friction's sign function is tanh(v / v_s), v_s this share
        of the rate's rms.
    iterations : fixed-point iterations for the moment at the next sample.
    band_hz : compare the outputs in this band only, ``[lo, hi]`` (both the measured and
        the model's band-passed alike, zero phase: :func:`_band_pass`): a shaker test
        excites a band, and what the sensor reads outside it (harmonics, noise, modes
        above it) is not the model's to predict. None: the whole band.
    laws : the candidate laws tried (:data:`LAWS`; all by default).
    """

    fit_s: tuple[tuple[float, float], ...] = ()
    test_s: tuple[tuple[float, float], ...] = ()
    blocks: int = 8
    settle_s: float = 0.5
    level_window_s: float = 0.5
    min_gain: float = 0.25
    min_delta_aic: float = 10.0
    ambiguity: float = 0.8
    friction_smoothing: float = 0.02
    iterations: int = 2
    band_hz: tuple[float, float] | None = None
    laws: tuple[str, ...] = LAWS

    @classmethod
    def from_dict(cls, d: Mapping) -> "ResponseConfig":
        from ._locate import config_kwargs

        d = dict(d)
        spans = {k: d.pop(k) for k in ("fit_s", "test_s") if k in d}
        band = d.pop("band_hz", None)
        laws = d.pop("laws", None)
        kw = config_kwargs(cls, d, "response")
        if band is not None:
            if not (isinstance(band, (list, tuple)) and len(band) == 2
                    and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                            and math.isfinite(x) for x in band) and 0 <= band[0] < band[1]):
                raise ConfigError(f"[response].band_hz = {band!r}: give [lo, hi] in Hz, "
                                  "0 <= lo < hi")
            kw["band_hz"] = (float(band[0]), float(band[1]))
        if laws is not None:
            if not (isinstance(laws, (list, tuple)) and laws
                    and all(x in LAWS for x in laws)):
                raise ConfigError(f"[response].laws = {laws!r}: give a list of {list(LAWS)}")
            kw["laws"] = tuple(laws)
        for k, v in spans.items():
            ok = isinstance(v, (list, tuple)) and all(
                isinstance(s, (list, tuple)) and len(s) == 2
                and all(isinstance(x, (int, float)) and not isinstance(x, bool)
                        and math.isfinite(x) for x in s) and s[0] < s[1] for s in v)
            if not ok:
                raise ConfigError(f"[response].{k} = {v!r}: give [[t0, t1], ...] in seconds "
                                  "of recording time, t0 < t1")
            kw[k] = tuple((float(a), float(b)) for a, b in v)
        for k in ("friction_smoothing", "min_gain", "level_window_s"):
            if k in kw and not kw[k] > 0:
                raise ConfigError(f"[response].{k} = {kw[k]!r}: must be positive")
        for k in ("blocks", "iterations"):
            if k in kw:
                if kw[k] != int(kw[k]) or kw[k] < (2 if k == "blocks" else 1):
                    raise ConfigError(f"[response].{k} = {kw[k]!r}: a whole number, at "
                                      f"least {2 if k == 'blocks' else 1}")
                kw[k] = int(kw[k])
        return cls(**kw)


@dataclass(frozen=True)
class CandidateFit:
    """A moment law fitted by output error: its parameters (``stiffness_change`` and
    ``damping_change`` of the joint always among them), standard errors allowing for the
    residuals' correlation, 95 % intervals, the misfit (NRMSE) on the fitted and the
    held-out samples, and the effective Akaike criterion."""

    mechanism: str
    parameters: Mapping[str, float]
    se: Mapping[str, float]
    intervals: Mapping[str, tuple[float, float]]
    fit_nrmse: float
    test_nrmse: float
    aic: float
    n_params: int
    law: str = ""  # the law fitted: linear, cubic, freeplay, coulomb, stick_slip

    def to_dict(self) -> dict:
        return {"mechanism": self.mechanism, "law": self.law or self.mechanism,
                "parameters": dict(self.parameters),
                "se": dict(self.se), "intervals": {k: list(v) for k, v in
                                                   self.intervals.items()},
                "fit_nrmse": self.fit_nrmse, "test_nrmse": self.test_nrmse,
                "aic": self.aic, "n_params": self.n_params}


@dataclass(frozen=True, eq=False)
class ResponseEvidence:
    """What the response path measured: the linear model's misfit (NRMSE) on the fitted and
    held-out samples, every candidate's fit (the null first), the misfit by amplitude level
    before and after the best fit, the residual spectra, and a held-out excerpt of the
    first output (measured, the linear model, the fitted model) for the report."""

    joint: str
    outputs: tuple[str, ...]
    linear_fit_nrmse: float
    linear_test_nrmse: float
    candidates: tuple[CandidateFit, ...]
    correlation_samples: float
    level_amplitude: np.ndarray
    level_nrmse_before: np.ndarray
    level_nrmse_after: np.ndarray
    level_log_se: np.ndarray  # standard error of each level's log misfit (window scatter)
    f_hz: np.ndarray
    residual_before: np.ndarray
    residual_after: np.ndarray
    excerpt_t_s: np.ndarray
    excerpt: np.ndarray  # samples x 3: measured, linear, fitted (first output)
    linear_aic: float = float("nan")
    displacement_rms: float = float("nan")  # the joint's, in the analyst's model
    rate_rms: float = float("nan")
    friction_smoothing_rate: float = float("nan")  # v_s of the friction law fitted
    best: str = ""
    fit_span_s: tuple[tuple[float, float], ...] = ()
    test_span_s: tuple[tuple[float, float], ...] = ()
    # the held-out residual's autocorrelation (first output) at lags 1..n, before and
    # after, and the share of those lags inside the white band +-1.96 / sqrt(N) (0.95 for
    # a white residual; NaN when the comparison is band-passed, which colours it)
    acf_before: np.ndarray = field(default_factory=lambda: np.zeros(0))
    acf_after: np.ndarray = field(default_factory=lambda: np.zeros(0))
    acf_band: float = float("nan")
    whiteness_before: float = float("nan")
    whiteness_after: float = float("nan")

    def candidate_with(self, mechanism: str, parameters) -> CandidateFit | None:
        """The candidate of ``mechanism`` with these fitted ``parameters`` (a hypothesis's)."""
        return next((c for c in self.candidates if c.mechanism == mechanism
                     and dict(c.parameters) == dict(parameters)), None)

    def candidate(self, mechanism: str) -> CandidateFit | None:
        """The best-fitting candidate (held out) of ``mechanism``, or of that law."""
        same = [c for c in self.candidates if c.mechanism == mechanism or c.law == mechanism]
        return min(same, key=lambda c: c.test_nrmse) if same else None

    def to_dict(self) -> dict:
        return {"joint": self.joint, "outputs": list(self.outputs),
                "linear_fit_nrmse": self.linear_fit_nrmse,
                "linear_test_nrmse": self.linear_test_nrmse, "linear_aic": self.linear_aic,
                "correlation_samples": self.correlation_samples, "best": self.best,
                "displacement_rms": self.displacement_rms, "rate_rms": self.rate_rms,
                "friction_smoothing_rate": self.friction_smoothing_rate,
                "whiteness_before": self.whiteness_before,
                "whiteness_after": self.whiteness_after,
                "fit_span_s": [list(s) for s in self.fit_span_s],
                "test_span_s": [list(s) for s in self.test_span_s],
                "candidates": [c.to_dict() for c in self.candidates],
                "levels": {"amplitude": self.level_amplitude.tolist(),
                           "nrmse_before": self.level_nrmse_before.tolist(),
                           "nrmse_after": self.level_nrmse_after.tolist(),
                           "log_se": self.level_log_se.tolist()}}


def is_deterministic(model: LinearModel) -> bool:
    """True when every input is measured (no process noise): the response path applies."""
    return not model.noise and all(i.measured for i in model.inputs)


# -- the augmented model ------------------------------------------------------------------

@dataclass(frozen=True, eq=False)
class JointSystem:
    """A model at one flight condition in explicit form, with its joint's moment as an
    extra input: ``x' = A x + B u + f m``, ``y = C x + D u + o m``, the joint's ``d =
    drow . x + d_in . u`` and ``r = rrow . x + r_in . u``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    f: np.ndarray
    o: np.ndarray
    drow: np.ndarray
    rrow: np.ndarray
    d_in: np.ndarray
    r_in: np.ndarray
    linear: np.ndarray  # inputs held linearly between samples
    stiffness: float
    damping: float


def joint_system(model: LinearModel, joint: Joint, p: Mapping[str, float]) -> JointSystem:
    """The explicit form of ``model`` at schedule values ``p`` with ``joint``'s moment
    broken out (``f = E^-1 feedback``, ``o = output_feedback + G f``)."""
    A, B, C, D = model.matrices(p)
    f = np.asarray(joint.feedback, float)
    if model.E is not None:
        f = np.linalg.solve(model.E.at(p), f)
    o = np.asarray(joint.output_feedback, float).copy()
    if model.G is not None:
        o = o + model.G.at(p) @ f
    m = len(model.inputs)
    return JointSystem(A, B, C, D, f, o, np.asarray(joint.displacement, float),
                       np.asarray(joint.rate, float),
                       np.zeros(m) if joint.displacement_input is None
                       else np.asarray(joint.displacement_input, float),
                       np.zeros(m) if joint.rate_input is None
                       else np.asarray(joint.rate_input, float),
                       np.array([i.hold == "linear" for i in model.inputs]),
                       float(joint.stiffness), float(joint.damping))


def fly_joint(js: JointSystem, u: np.ndarray, dt_s: float, law: int = LAW_NONE,
              params: np.ndarray | None = None, dk: float = 0.0, dc: float = 0.0,
              iterations: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Outputs (samples x outputs), joint displacement and rate of the model flown on
    inputs ``u`` with the joint ``dk`` stiffer and ``dc`` more damped than nominal and the
    moment change of ``law`` on top, from rest under the first inputs."""
    row, row_u = dk * js.drow + dc * js.rrow, dk * js.d_in + dc * js.r_in
    A = js.A + np.outer(js.f, row)
    B = js.B + np.outer(js.f, row_u)
    C = js.C + np.outer(js.o, row)
    D = js.D + np.outer(js.o, row_u)
    Bm = np.column_stack([B, js.f])
    if js.linear.any() or law != LAW_NONE:
        Phi, G0, G1 = foh(A, Bm, dt_s)
    else:
        (Phi, G0), G1 = zoh(A, Bm, dt_s), np.zeros_like(Bm)
    m = B.shape[1]
    du = np.zeros_like(u)
    if js.linear.any():
        du[:-1, js.linear] = np.diff(u[:, js.linear], axis=0)
    w = u @ G0[:, :m].T + du @ (G1[:, :m] * js.linear).T
    x0 = steady_state(A, B, u[0])
    p = np.zeros(3) if params is None else np.asarray(params, float)
    X, d, r, mom = joint_response(np.ascontiguousarray(Phi), np.ascontiguousarray(w),
                                  G0[:, m].copy(), G1[:, m].copy(), js.drow.copy(),
                                  js.rrow.copy(), u @ js.d_in, u @ js.r_in, int(law), p, x0,
                                  int(iterations))
    with np.errstate(invalid="ignore", over="ignore"):
        # a fit's trial step may make the model diverge; the fit rejects it (residual)
        y = X @ C.T + u @ D.T + np.outer(mom, js.o)
    return y, d, r


# -- scoring ------------------------------------------------------------------------------

def _spans_mask(t_s: np.ndarray, spans) -> np.ndarray:
    mask = np.zeros(t_s.size, bool)
    for a, b in spans:
        mask |= (t_s >= a) & (t_s <= b)
    return mask


def _split(t_s: np.ndarray, cfg: ResponseConfig) -> tuple[np.ndarray, np.ndarray, tuple, tuple]:
    settled = t_s >= t_s[0] + cfg.settle_s
    if cfg.fit_s or cfg.test_s:
        fit_spans = cfg.fit_s
        test_spans = cfg.test_s
        fit = _spans_mask(t_s, fit_spans) & settled if fit_spans else None
        test = _spans_mask(t_s, test_spans) & settled if test_spans else None
        if fit is None:
            fit = settled & ~test
        if test is None:
            test = settled & ~fit
        test = test & ~fit  # a sample is fitted or held out, not both
    else:
        edges = np.linspace(t_s[0], t_s[-1], cfg.blocks + 1)
        k = np.clip(np.searchsorted(edges, t_s, side="right") - 1, 0, cfg.blocks - 1)
        fit, test = settled & (k % 2 == 0), settled & (k % 2 == 1)
        fit_spans = tuple((edges[i], edges[i + 1]) for i in range(0, cfg.blocks, 2))
        test_spans = tuple((edges[i], edges[i + 1]) for i in range(1, cfg.blocks, 2))
    for name, m in (("fitted", fit), ("held-out", test)):
        if m.sum() < 16:
            raise ValidationError(
                f"the response path has {int(m.sum())} {name} samples in the bound stretch "
                f"{t_s[0]:.3f}-{t_s[-1]:.3f} s: give [response] fit_s / test_s inside it")
    return fit, test, tuple(fit_spans), tuple(test_spans)


def _correlation_samples(e: np.ndarray) -> float:
    """The residual's integrated autocorrelation time in samples (1 + 2 sum of the
    autocorrelation up to its first negative lag): how many samples make one independent
    one, which the Akaike criterion and the standard errors need."""
    e = e - e.mean()
    n = e.size
    spec = np.fft.rfft(e, 2 * n)
    acf = np.fft.irfft(spec * np.conj(spec))[:n]
    if not acf[0] > 0:
        return 1.0
    rho = acf / acf[0]
    neg = np.flatnonzero(rho < 0)
    stop = int(neg[0]) if neg.size else n
    return float(max(1.0, 1.0 + 2.0 * rho[1:stop].sum()))


def _band_pass(x: np.ndarray, dt_s: float, band: tuple[float, float] | None) -> np.ndarray:
    """``x`` (samples x columns) through a 4th-order Butterworth band-pass run forward and
    back (zero phase, as an offline comparison may be). Not a mask on the record's DFT: that
    wraps the start-up transient round onto the record's end and rings across every block
    boundary; this filter's reach is a few periods of the band's edges."""
    if band is None:
        return x
    nyq = 0.5 / dt_s
    lo, hi = band[0] / nyq, min(band[1] / nyq, 0.999)
    sos = butter(4, [lo, hi], btype="band", output="sos") if lo > 0 else \
        butter(4, hi, btype="low", output="sos")
    return sosfiltfilt(sos, x, axis=0)


@dataclass
class _Problem:
    js: JointSystem
    u: np.ndarray
    dt_s: float
    meas: np.ndarray  # samples x outputs, model units
    weight: np.ndarray  # 1 / rms per output
    fit: np.ndarray
    test: np.ndarray
    iterations: int
    d_rms: float
    r_rms: float

    band_hz: tuple[float, float] | None = None

    def output(self, law, params, dk, dc) -> np.ndarray:
        return _band_pass(fly_joint(self.js, self.u, self.dt_s, law, params, dk, dc,
                                    self.iterations)[0], self.dt_s, self.band_hz)

    def residual(self, y: np.ndarray, mask: np.ndarray) -> np.ndarray:
        e = ((y[mask] - self.meas[mask]) * self.weight).ravel()
        # a trial step that makes the model diverge is a bad step, not the end of the fit:
        # a large finite residual (the outputs are in units of their rms) rejects it
        return np.clip(np.nan_to_num(e, nan=1e3, posinf=1e3, neginf=-1e3), -1e3, 1e3)

    def nrmse(self, y: np.ndarray, mask: np.ndarray) -> float:
        e = self.residual(y, mask)
        ref = (self.meas[mask] * self.weight).ravel()
        return float(np.sqrt(np.sum(e**2) / np.sum(ref**2)))


# the candidates: law, parameter names, their scales (from the joint's stiffness and the
# linear response's displacement and rate rms), starts
def _law_params(mech: str, q: np.ndarray, pr: _Problem, fixed: float = 0.0):
    k = pr.js.stiffness
    if mech == "cubic":
        return LAW_CUBIC, np.array([q[0] * k / pr.d_rms**2, 0.0, 0.0])
    if mech == "friction":
        return LAW_FRICTION, np.array([q[0] * k * pr.d_rms, fixed * pr.r_rms, 0.0])
    if mech == "freeplay":
        return LAW_FREEPLAY, np.array([k + q[2] * k, fixed * pr.d_rms, q[0] * pr.d_rms])
    if mech == "stick_slip":
        return LAW_JENKINS, np.array([q[0] * k, q[1] * k * pr.d_rms, 0.0])
    return LAW_NONE, None


_EXTRA = {"linear_parameters": 0, "cubic": 1, "friction": 1, "freeplay": 1, "stick_slip": 2}


def _fit_one(pr: _Problem, mech: str, fixed: float = 0.0, start=None):
    """Least-squares output-error fit of one law with the joint's stiffness and damping:
    the parameters in scaled form (q_law..., dk / k, dc / (k / w)) and the result."""
    n_law = _EXTRA[mech]
    k = pr.js.stiffness
    c_scale = k * pr.d_rms / pr.r_rms  # a damping whose moment at the rate rms is k d_rms

    def unpack(q):
        dk, dc = q[n_law] * k, q[n_law + 1] * c_scale
        law, params = _law_params(mech, np.r_[q[:n_law], 0.0, q[n_law]] if n_law == 1
                                  else q[:max(n_law, 1)], pr, fixed)
        return law, params, dk, dc

    def res(q):
        return pr.residual(pr.output(*unpack(q)), pr.fit)

    q0 = np.zeros(n_law + 2) if start is None else np.asarray(start, float)
    lower = np.full(q0.size, -np.inf)
    if mech in ("friction", "stick_slip"):
        lower[:_EXTRA[mech]] = 0.0  # a friction that feeds energy in is not friction
    q0 = np.maximum(q0, lower)
    if np.isfinite(lower).any():
        sol = least_squares(res, q0, x_scale=np.full(q0.size, 0.01), method="trf",
                            bounds=(lower, np.inf), diff_step=1e-4, max_nfev=40)
    else:  # Levenberg-Marquardt: a few steps where a trust region from zero takes tens
        sol = least_squares(res, q0, x_scale=np.full(q0.size, 0.01), method="lm",
                            diff_step=1e-4, max_nfev=200)
    return sol, unpack


def _best_of(pr: _Problem, mech: str, starts, fixed: float = 0.0):
    """:func:`_fit_one` from each start; the fit of the lowest cost."""
    best = None
    for q0 in starts:
        sol, unpack = _fit_one(pr, mech, fixed=fixed, start=q0)
        if best is None or sol.cost < best[0].cost:
            best = (sol, unpack)
    return best


def _candidate(pr: _Problem, mech: str, sol, unpack, tau: float, n_fit: int,
               name_params: Callable[[np.ndarray], dict], profile=None) -> CandidateFit:
    law, params, dk, dc = unpack(sol.x)
    y = pr.output(law, params, dk, dc)
    e = pr.residual(y, pr.fit)
    sse = float(e @ e)
    n_par = sol.x.size + (1 if profile is not None else 0)
    n_eff = n_fit / tau
    aic = n_eff * math.log(max(sse, 1e-300) / n_fit) + 2 * n_par
    # standard errors from the Jacobian, inflated by the residuals' correlation
    J = sol.jac
    se_q = np.full(sol.x.size, np.nan)
    try:
        cov = np.linalg.inv(J.T @ J) * sse / max(n_fit - sol.x.size, 1) * tau
        se_q = np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        pass  # a singular Jacobian (a parameter the data do not move): its se stays NaN
    values = name_params(sol.x)
    ses = name_params(se_q)  # every name is a fixed scale of a q: its se scales alike
    intervals = {k: (v - 1.96 * ses[k], v + 1.96 * ses[k]) for k, v in values.items()
                 if math.isfinite(ses.get(k, math.nan))}
    if profile is not None:
        values.update(profile[0])
        intervals.update(profile[1])
    return CandidateFit(mech, values, ses, intervals, pr.nrmse(y, pr.fit),
                        pr.nrmse(y, pr.test), aic, n_par, law=mech)


def explain_response(model: LinearModel, drive: ModelDrive, config: ResponseConfig | None = None,
                     joint: str | None = None,
                     progress: Callable[[int, int], None] | None = None) -> ResponseEvidence:
    """Compare a deterministic model (:func:`is_deterministic`) with the recording by
    output error and fit each candidate law of its joint.

    Raises :class:`~telemetry_tools.errors.ValidationError` for a model without joints, a
    schedule that moves over the bound stretch (a lab model is flown at one condition), or
    fit / held-out stretches with no samples."""
    cfg = config or ResponseConfig()
    j = model.joint(joint, "the response path fits a joint's moment law")
    p = {}
    for k, v in drive.schedule.items():
        v = np.asarray(v, float)
        spread = float(np.ptp(v)) if v.size else 0.0
        if spread > 1e-3 * max(float(np.max(np.abs(v))), 1e-12):
            raise ValidationError(
                f"model {model.name!r}: schedule variable {k!r} moves over the bound stretch "
                f"({v.min():.4g}..{v.max():.4g}); the response path flies a model at one "
                "condition (give the model [[noise]] for the statistical path, or cut the "
                "recording to one condition)")
        p[k] = float(np.mean(v)) if v.size else 0.0
    js = joint_system(model, j, p)
    t_s = drive.t_ns / 1e9
    dt_s = float(np.mean(np.diff(drive.t_ns))) / 1e9
    meas = drive.measured
    if cfg.band_hz is not None and cfg.band_hz[0] >= 0.5 / dt_s:
        raise ValidationError(f"[response].band_hz = {list(cfg.band_hz)}: the record's rate "
                              f"({1 / dt_s:.4g} Hz) holds nothing above {0.5 / dt_s:.4g} Hz")
    if not np.all(np.isfinite(meas)):
        bad = [o.name for o, c in zip(model.outputs, meas.T) if not np.all(np.isfinite(c))]
        raise ValidationError(f"model {model.name!r}: the channels of outputs {bad} hold "
                              "invalid samples in the bound stretch; cut them out first")
    fit, test, fit_spans, test_spans = _split(t_s, cfg)
    meas = _band_pass(meas, dt_s, cfg.band_hz)
    rms = np.sqrt(np.mean(meas[fit | test] ** 2, axis=0))
    rms[~(rms > 0)] = 1.0
    y_lin, d_lin, r_lin = fly_joint(js, drive.u, dt_s, iterations=cfg.iterations)
    y_lin = _band_pass(y_lin, dt_s, cfg.band_hz)
    if not j.stiffness > 0:
        raise ValidationError(f"joint {j.name!r} of model {model.name!r}: stiffness "
                              f"{j.stiffness!r}; the laws are sized on a positive stiffness")
    d_rms = float(np.sqrt(np.mean((d_lin[fit] - d_lin[fit].mean()) ** 2)))
    r_rms = float(np.sqrt(np.mean(r_lin[fit] ** 2)))
    if not d_rms > 0:
        raise ValidationError(f"joint {j.name!r} of model {model.name!r} does not move in the "
                              "analyst's model over the fitted samples: nothing to fit a law to "
                              "(are the inputs bound to the excitation?)")
    laws = tuple(cfg.laws)
    if not r_rms > 0:  # no rate row: friction and damping cannot be read
        laws = tuple(x for x in laws if x != "friction")
        r_rms = d_rms
    pr = _Problem(js, drive.u, dt_s, meas, 1.0 / rms, fit, test, cfg.iterations, d_rms, r_rms,
                  band_hz=cfg.band_hz)
    n_fit = int(fit.sum()) * meas.shape[1]
    lin_fit, lin_test = pr.nrmse(y_lin, fit), pr.nrmse(y_lin, test)
    steps = 5
    done = 0

    def tick():
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, steps)

    k = js.stiffness
    c_scale = k * d_rms / r_rms

    def joint_params(q, n_law):
        return {"stiffness_change": q[n_law] * k, "damping_change": q[n_law + 1] * c_scale}

    sol, unpack = _fit_one(pr, "linear_parameters")
    # the null's residual sets the correlation time that every candidate's criterion uses
    y0 = pr.output(*unpack(sol.x))
    tau = _correlation_samples(y0[fit, 0] - meas[fit, 0])
    cands = [_candidate(pr, "linear_parameters", sol, unpack, tau, n_fit,
                        lambda q: joint_params(q, 0))]
    tick()
    # every law starts from the null's joint (a law's own parameter from none of it)
    null_q = np.array([cands[0].parameters["stiffness_change"] / k,
                       cands[0].parameters["damping_change"] / c_scale])
    if "cubic" in laws:
        # output error is multimodal where the analyst's model is far off (a strong spring
        # moves the resonance by more than its bandwidth): start hardening and softening
        # too, from the null's joint and from the analyst's, and keep the best fit
        sol, unpack = _best_of(pr, "cubic", [np.r_[q, j] for q in (0.0, 0.02, -0.01)
                                             for j in (null_q, np.zeros(2))])
        cub = _candidate(pr, "cubic", sol, unpack, tau, n_fit, lambda q: {
            "cubic_stiffness": q[0] * k / d_rms**2, "cubic_ratio": q[0], **joint_params(q, 1)})
        cands.append(replace(cub, mechanism="cubic_hardening"
                             if cub.parameters["cubic_stiffness"] > 0 else "cubic_softening"))
    tick()
    if "friction" in laws:
        # Coulomb friction beside the spring: its level in the joint's moment unit
        sol, unpack = _fit_one(pr, "friction", fixed=cfg.friction_smoothing,
                               start=np.r_[0.01, null_q])
        cands.append(replace(_candidate(pr, "friction", sol, unpack, tau, n_fit,
                                        lambda q: {
                                            "friction_level": q[0] * k * d_rms,
                                            **joint_params(q, 1)}), law="coulomb"))
        # friction that sticks: a Jenkins element (stuck stiffness, slip level)
        sol, unpack = _fit_one(pr, "stick_slip", start=np.r_[0.05, 0.01, null_q])
        cands.append(replace(_candidate(pr, "stick_slip", sol, unpack, tau, n_fit,
                                        lambda q: {
                                            "stuck_stiffness": q[0] * k,
                                            "slip_level": q[1] * k * d_rms,
                                            **joint_params(q, 2)}), mechanism="friction",
                             law="stick_slip"))
    tick()
    if "freeplay" in laws:
        cands.append(_fit_freeplay(pr, cfg, tau, n_fit, joint_params, null_q))
    tick()
    e = pr.residual(y_lin, fit)
    aic_lin = (n_fit / tau) * math.log(max(float(e @ e), 1e-300) / n_fit)
    empty = np.zeros(0)
    ev = ResponseEvidence(j.name, tuple(o.name for o in model.outputs), lin_fit, lin_test,
                          tuple(cands), tau, empty, empty, empty, empty, empty, empty, empty,
                          empty, np.zeros((0, 3)), linear_aic=aic_lin, displacement_rms=d_rms,
                          rate_rms=r_rms, friction_smoothing_rate=cfg.friction_smoothing * r_rms,
                          fit_span_s=fit_spans, test_span_s=test_spans)
    # the "after" of the plots is the candidate the verdict names (the null if none)
    shown = _named(ev, cfg)[0] or cands[0]
    y_shown = _refly(pr, shown, cfg)
    curves = _levels_and_spectra(pr, y_lin, y_shown, d_lin, t_s, cfg)
    tick()
    names = ("level_amplitude", "level_nrmse_before", "level_nrmse_after", "level_log_se",
             "f_hz", "residual_before", "residual_after", "excerpt_t_s", "excerpt")
    white = {}
    if pr.band_hz is None:
        a0, band = residual_autocorrelation(y_lin[:, 0] - pr.meas[:, 0], pr.test)
        a1, _ = residual_autocorrelation(y_shown[:, 0] - pr.meas[:, 0], pr.test)
        white = {"acf_before": a0, "acf_after": a1, "acf_band": band,
                 "whiteness_before": float(np.mean(np.abs(a0) <= band)),
                 "whiteness_after": float(np.mean(np.abs(a1) <= band))}
    return replace(ev, best=shown.mechanism, **dict(zip(names, curves)), **white)


def _fit_freeplay(pr: _Problem, cfg: ResponseConfig, tau: float, n_fit: int,
                  joint_params, null_q: np.ndarray) -> CandidateFit:
    """A gap's half-width by profile: the other parameters (centre, the joint's stiffness
    and damping) fitted at each half-width on a grid, the 95 % interval where the profile's
    effective deviance rises by 3.84."""
    tried: dict[float, tuple] = {}

    def at(h, starts):
        if h not in tried:
            sol, unpack = _best_of(pr, "freeplay", starts, fixed=h)
            tried[h] = (2 * sol.cost, sol, unpack)
        return tried[h][0]

    # a coarse grid in the half-width over the displacement rms, each from the null's joint
    # and from the analyst's (the null's softer spring stands in for a gap: from it, a gap
    # comes out too small), then halving steps around the best point from its start (the
    # profile is smooth but not convex)
    for h in (0.03, 0.07, 0.15, 0.3, 0.6, 1.0):
        at(h, [np.r_[0.0, null_q], np.zeros(3)])
    for _ in range(2):
        h = min(tried, key=lambda x: tried[x][0])
        grid = sorted(tried)
        i = grid.index(h)
        for nb in (grid[i - 1] if i > 0 else h / 2, grid[i + 1] if i + 1 < len(grid) else
                   h * 1.5):
            at(float(np.sqrt(h * nb)), [tried[h][1].x])
    grid = np.array(sorted(tried))
    sses = np.array([tried[x][0] for x in grid])
    sse_min = sses.min()
    h = float(grid[np.argmin(sses)])
    _, sol, unpack = tried[h]
    dev = (n_fit / tau) * np.log(sses / sse_min)
    inside = grid[dev <= 3.84]
    half = h * pr.d_rms
    profile = ({"half_width": half}, {"half_width": (float(inside.min() * pr.d_rms),
                                                     float(inside.max() * pr.d_rms))})
    return _candidate(pr, "freeplay", sol, unpack, tau, n_fit, lambda q: {
        "centre": q[0] * pr.d_rms, **joint_params(q, 1)}, profile=profile)


def _refly(pr: _Problem, c: CandidateFit, cfg: ResponseConfig) -> np.ndarray:
    """The outputs of a fitted candidate flown again."""
    pp = c.parameters
    dk, dc = pp["stiffness_change"], pp["damping_change"]
    if c.law == "stick_slip":
        law, params = LAW_JENKINS, np.array([pp["stuck_stiffness"], pp["slip_level"], 0.0])
    elif c.mechanism.startswith("cubic"):
        law, params = LAW_CUBIC, np.array([pp["cubic_stiffness"], 0.0, 0.0])
    elif c.mechanism == "friction":
        law, params = LAW_FRICTION, np.array([pp["friction_level"],
                                              cfg.friction_smoothing * pr.r_rms, 0.0])
    elif c.mechanism == "freeplay":
        law, params = LAW_FREEPLAY, np.array([pr.js.stiffness + dk, pp["half_width"],
                                              pp["centre"]])
    else:
        law, params = LAW_NONE, None
    return pr.output(law, params, dk, dc)


def _levels_and_spectra(pr: _Problem, y_lin, y_fit, d_lin, t_s, cfg):
    """Misfit by amplitude level (quartiles of windowed displacement rms, held-out samples)
    before and after, the residual spectra over the measured one, and an excerpt."""
    n_win = max(16, int(round(cfg.level_window_s / pr.dt_s)))
    starts = np.arange(0, t_s.size - n_win + 1, n_win)
    amp, eb, ea, ref = [], [], [], []
    for s in starts:
        sl = slice(s, s + n_win)
        m = pr.test[sl]
        if m.mean() < 0.9:
            continue
        amp.append(float(np.sqrt(np.mean((d_lin[sl] - d_lin[sl].mean()) ** 2))))
        w = pr.weight
        eb.append(float(np.sum(((y_lin[sl] - pr.meas[sl]) * w) ** 2)))
        ea.append(float(np.sum(((y_fit[sl] - pr.meas[sl]) * w) ** 2)))
        ref.append(float(np.sum((pr.meas[sl] * w) ** 2)))
    amp, eb, ea, ref = map(np.asarray, (amp, eb, ea, ref))
    if amp.size >= 4:
        q = np.quantile(amp, [0, 0.25, 0.5, 0.75, 1.0])
        lv = np.clip(np.searchsorted(q[1:-1], amp, side="right"), 0, 3)
        la = np.array([amp[lv == i].mean() for i in range(4)])
        lb = np.array([math.sqrt(eb[lv == i].sum() / ref[lv == i].sum()) for i in range(4)])
        lf = np.array([math.sqrt(ea[lv == i].sum() / ref[lv == i].sum()) for i in range(4)])
        # the scatter of the windows' log misfit within each level: the level's standard error
        lw = 0.5 * np.log(np.maximum(eb, 1e-300) / np.maximum(ref, 1e-300))
        ls = np.array([np.std(lw[lv == i], ddof=1) / math.sqrt(max((lv == i).sum(), 1))
                       if (lv == i).sum() > 1 else np.nan for i in range(4)])
    else:
        la = lb = lf = ls = np.zeros(0)
    fs = 1.0 / pr.dt_s
    idx = np.flatnonzero(pr.test)
    seg = int(min(2 ** round(math.log2(max(fs * 2.0, 64))), idx.size))
    e0 = (y_lin[:, 0] - pr.meas[:, 0])[pr.test]
    e1 = (y_fit[:, 0] - pr.meas[:, 0])[pr.test]
    f, sm = welch(pr.meas[pr.test, 0], fs, nperseg=seg)
    _, s0 = welch(e0, fs, nperseg=seg)
    _, s1 = welch(e1, fs, nperseg=seg)
    floor = 1e-12 * sm.max() if sm.size and sm.max() > 0 else 1e-300
    rb, ra = np.sqrt(s0 / np.maximum(sm, floor)), np.sqrt(s1 / np.maximum(sm, floor))
    if pr.band_hz is not None:  # outside the band both are masked out: nothing to show
        keep = (f >= pr.band_hz[0]) & (f <= pr.band_hz[1])
        f, rb, ra = f[keep], rb[keep], ra[keep]
    # an excerpt: the held-out half second around the largest measured value
    n_ex = int(min(idx.size, round(0.5 / pr.dt_s)))
    k0 = int(idx[np.argmax(np.abs(pr.meas[idx, 0]))])
    lo = max(int(idx[0]), k0 - n_ex // 2)
    sl = slice(lo, min(lo + n_ex, t_s.size))
    ex = np.column_stack([pr.meas[sl, 0], y_lin[sl, 0], y_fit[sl, 0]])
    return la, lb, lf, ls, f, rb, ra, t_s[sl], ex


def residual_autocorrelation(e: np.ndarray, keep: np.ndarray, max_lag: int = 50
                             ) -> tuple[np.ndarray, float]:
    """The normalised autocorrelation of a residual ``e`` at lags 1..``max_lag`` over the
    samples ``keep`` marks (pairs with both samples kept: held-out spans stay apart), and
    the white band's half-width 1.96 / sqrt(N) (Box & Jenkins; Ljung 1999, section 16.6:
    the residual test of a model whose output error is white measurement noise)."""
    e = np.where(keep, np.asarray(e, float), 0.0)
    e = np.where(keep, e - e[keep].mean(), 0.0) if keep.any() else e
    m = keep.astype(float)
    n = e.size
    nfft = 1 << int(math.ceil(math.log2(2 * n)))
    E, M = np.fft.rfft(e, nfft), np.fft.rfft(m, nfft)
    num = np.fft.irfft(E * np.conj(E), nfft)[: max_lag + 1]
    cnt = np.fft.irfft(M * np.conj(M), nfft)[: max_lag + 1]
    cov = num / np.maximum(np.round(cnt), 1.0)
    acf = cov[1:] / cov[0] if cov[0] > 0 else np.full(max_lag, np.nan)
    return acf, 1.96 / math.sqrt(max(int(keep.sum()), 1))


# -- locate and name ------------------------------------------------------------------------

_WORDS = {"cubic_hardening": "a hardening cubic spring", "cubic_softening":
          "a softening cubic spring", "freeplay": "freeplay (a gap)", "friction":
          "Coulomb friction", "coulomb": "Coulomb friction (a slider beside the spring)",
          "stick_slip": "friction that sticks at low amplitude (a "
          "spring in series with a Coulomb slider: stiffer and more damped at low amplitude)",
          "linear_parameters": "a change of the joint's own stiffness "
          "and damping (the null)"}


def _words(c: CandidateFit) -> str:
    """A candidate in words: its law's where the law says more than the mechanism."""
    return _WORDS.get(c.law, _WORDS[c.mechanism]) if c.law != "cubic" else _WORDS[c.mechanism]


def response_findings(ev: ResponseEvidence, z_significant: float = 5.0) -> list:
    """The response path's findings: the linear model's held-out misfit; how much it
    depends on amplitude (the log ratio of the worst amplitude level's NRMSE to the best's,
    against the windows' scatter: a wrong linear parameter's share of the response does
    not depend on amplitude, a nonlinearity's does, and a model tuned at one level misses
    both above and below it); and each candidate's held-out misfit against the null's."""
    from ._locate import Finding

    out = []

    def add(quantity, where, value, nominal, se, unit, text):
        z = (value - nominal) / se if se and math.isfinite(se) and se > 0 else 0.0
        out.append(Finding("response", quantity, where, float(value), float(nominal),
                           float(se), unit, float(z),
                           bool(math.isfinite(z) and abs(z) >= z_significant), text))

    add("nrmse_linear", "held-out samples", ev.linear_test_nrmse, 0.0, float("nan"), "1",
        f"the analyst's model misses the held-out samples by {100 * ev.linear_test_nrmse:.2f} "
        f"% (NRMSE; {100 * ev.linear_fit_nrmse:.2f} % on the fitted ones)")
    a, b, se = ev.level_amplitude, ev.level_nrmse_before, ev.level_log_se
    if a.size >= 2 and np.all(b > 0) and np.all(np.isfinite(se)):
        lo, hi = int(np.argmin(b)), int(np.argmax(b))
        add("misfit_vs_amplitude", "by amplitude level", math.log(b[hi] / b[lo]), 0.0,
            math.hypot(se[lo], se[hi]), "log",
            f"the misfit depends on amplitude: NRMSE {100 * b[lo]:.2f} % at {a[lo]:.3g} "
            f"displacement rms, {100 * b[hi]:.2f} % at {a[hi]:.3g} (a wrong linear "
            "parameter's share of the response would not change with amplitude)")
    null = ev.candidates[0]
    for c in ev.candidates[1:]:
        add(f"nrmse_{c.law or c.mechanism}", "held-out samples", c.test_nrmse, null.test_nrmse,
            float("nan"), "1", f"{_words(c)} fitted leaves "
            f"{100 * c.test_nrmse:.2f} "
            f"% held out (the null {100 * null.test_nrmse:.2f} %)")
    return out


def _passes(c: CandidateFit, null: CandidateFit, cfg: ResponseConfig) -> bool:
    gain = 1.0 - c.test_nrmse / null.test_nrmse if null.test_nrmse > 0 else 0.0
    return gain >= cfg.min_gain and null.aic - c.aic >= cfg.min_delta_aic


def _best_laws(ev: ResponseEvidence, cfg: ResponseConfig) -> dict:
    """One candidate per mechanism: of its laws (friction: a slider beside the spring, or
    one that sticks; one mechanism, not an ambiguity), the best held out among those that
    pass the naming's tests, else the best held out."""
    null = ev.candidates[0]
    best: dict[str, CandidateFit] = {}
    for c in ev.candidates[1:]:
        key = (not _passes(c, null, cfg), c.test_nrmse)
        b = best.get(c.mechanism)
        if b is None or key < (not _passes(b, null, cfg), b.test_nrmse):
            best[c.mechanism] = c
    return best


def _named(ev: ResponseEvidence, cfg: ResponseConfig) -> tuple:
    """The candidates the verdict names: the leader (and the runner-up when ambiguous), the
    null when only it helps; () for "none"."""
    naming = name_response(ev, cfg)
    if naming.verdict == "none":
        return (None,)
    out = []
    for h in naming.hypotheses[:2 if naming.verdict == "ambiguous" else 1]:
        out.append(ev.candidate_with(h.mechanism, h.parameters))
    return tuple(out)


def name_response(ev: ResponseEvidence, cfg: ResponseConfig | None = None):
    """The verdict of the response path: the candidate with the lowest held-out misfit, if
    it removes ``min_gain`` of what the null leaves and the Akaike criterion prefers it by
    ``min_delta_aic``; "ambiguous" when the runner-up does nearly as well; the null when
    only it helps; "none" when nothing does."""
    from ._name import Hypothesis, Naming

    cfg = cfg or ResponseConfig()
    null = ev.candidates[0]
    lin = ev.linear_test_nrmse
    hyps = []
    best = _best_laws(ev, cfg)
    for c in best.values():
        gain = 1.0 - c.test_nrmse / null.test_nrmse if null.test_nrmse > 0 else 0.0
        daic = null.aic - c.aic
        ok = gain >= cfg.min_gain and daic >= cfg.min_delta_aic
        params = {k: float(v) for k, v in c.parameters.items()}
        pro, con = [], []
        words = (f"held-out NRMSE {100 * lin:.2f} % -> {100 * c.test_nrmse:.2f} % ({100 * gain:.0f}"
                 f" % of what the null leaves, {100 * null.test_nrmse:.2f} %)")
        (pro if gain >= cfg.min_gain else con).append(words)
        words = (f"Akaike criterion {daic:+.1f} against the null (residuals counted as one "
                 f"independent sample in {ev.correlation_samples:.1f})")
        (pro if daic >= cfg.min_delta_aic else con).append(words)
        hyps.append((ok, c.test_nrmse, Hypothesis(
            c.mechanism, float(daic), params, tuple(pro), tuple(con),
            f"{_words(c)}: " + ", ".join(f"{k} {v:.4g}" for k, v in params.items()
                                                  if not k.endswith("_change")))))
    hyps.sort(key=lambda h: (not h[0], h[1]))
    ranked = [h for _, _, h in hyps]
    ok = [h for good, _, h in hyps if good]
    null_gain = 1.0 - null.test_nrmse / lin if lin > 0 else 0.0
    null_h = Hypothesis("linear_parameters", 0.0, dict(null.parameters),
                        (f"held-out NRMSE {100 * lin:.2f} % -> {100 * null.test_nrmse:.2f} %",),
                        (), "the joint's stiffness and damping refitted: " + ", ".join(
                            f"{k} {v:.4g}" for k, v in null.parameters.items()))
    if ok:
        top = ok[0]
        gains = [1.0 - best[h.mechanism].test_nrmse / null.test_nrmse for h in ok]
        if len(ok) > 1 and gains[1] >= cfg.ambiguity * gains[0]:
            return Naming("ambiguous", tuple(ranked) + (null_h,),
                          f"ambiguous between {ok[0].mechanism} and {ok[1].mechanism}: both "
                          f"lower the held-out misfit by {100 * gains[0]:.0f} and "
                          f"{100 * gains[1]:.0f} % of what the null leaves")
        return Naming("mechanism", tuple(ranked) + (null_h,), top.text + "; "
                      + top.evidence_for[0])
    if null_gain >= cfg.min_gain:
        return Naming("mechanism", (null_h,) + tuple(ranked), null_h.text + "; no law "
                      "beyond it lowers the held-out misfit by "
                      f"{100 * cfg.min_gain:.0f} % more")
    return Naming("none", tuple(ranked) + (null_h,),
                  f"no missing physics: no candidate lowers the held-out misfit "
                  f"({100 * lin:.2f} %) by {100 * cfg.min_gain:.0f} % of what the null leaves")



# -- the augmented model: written back, flown -------------------------------------------------

def law_code(law: JointLaw | None, stiffness: float) -> tuple[int, np.ndarray | None]:
    """The kernel's law code and parameters for a model file's joint law."""
    if law is None:
        return LAW_NONE, None
    p = law.parameters
    if law.kind == "cubic":
        return LAW_CUBIC, np.array([p["cubic_stiffness"], 0.0, 0.0])
    if law.kind == "freeplay":
        return LAW_FREEPLAY, np.array([stiffness, p["half_width"], p.get("centre", 0.0)])
    if law.kind == "stick_slip":
        return LAW_JENKINS, np.array([p["stuck_stiffness"], p["slip_level"], 0.0])
    return LAW_FRICTION, np.array([p["level"], p["smoothing_rate"], 0.0])


def _plus(m: ScheduledMatrix, delta: np.ndarray) -> ScheduledMatrix:
    """``m`` with a constant ``delta`` added wherever it is flown."""
    if m.table is not None:
        return replace(m, table=m.table + delta[None])
    return replace(m, const=m.const + delta)


def augmented_model(model: LinearModel, fit: CandidateFit, joint: str | None = None,
                    smoothing_rate: float | None = None) -> LinearModel:
    """``model`` with a fitted candidate written in: the joint's stiffness and damping
    changed in the matrices (its feedback column times the change of its moment, in E x'
    and in the outputs that measure it) and in the joint, and the law in the joint's
    ``law`` (docs/model_format.md). ``smoothing_rate``: friction's v_s, which the fit held
    fixed (``friction_smoothing`` times the rate's rms)."""
    j = model.joint(joint)
    pp = fit.parameters
    dk, dc = float(pp.get("stiffness_change", 0.0)), float(pp.get("damping_change", 0.0))
    row = dk * j.displacement + dc * j.rate
    m = len(model.inputs)
    row_u = np.zeros(m)
    if j.displacement_input is not None:
        row_u = row_u + dk * j.displacement_input
    if j.rate_input is not None:
        row_u = row_u + dc * j.rate_input
    A = _plus(model.A, np.outer(j.feedback, row))
    B = _plus(model.B, np.outer(j.feedback, row_u))
    C = _plus(model.C, np.outer(j.output_feedback, row))
    D = _plus(model.D, np.outer(j.output_feedback, row_u))
    mech = fit.mechanism
    if mech.startswith("cubic"):
        law = JointLaw("cubic", {"cubic_stiffness": float(pp["cubic_stiffness"])})
    elif mech == "freeplay":
        law = JointLaw("freeplay", {"half_width": float(pp["half_width"]),
                                    "centre": float(pp["centre"])})
    elif fit.law == "stick_slip":
        law = JointLaw("stick_slip", {"stuck_stiffness": float(pp["stuck_stiffness"]),
                                      "slip_level": float(pp["slip_level"])})
    elif mech == "friction":
        if not (smoothing_rate and smoothing_rate > 0):
            raise ValidationError("a friction law needs its smoothing_rate (the v_s of "
                                  "tanh(d' / v_s)) to be written into the model")
        law = JointLaw("friction", {"level": float(pp["friction_level"]),
                                    "smoothing_rate": float(smoothing_rate)})
    else:
        law = None
    nj = replace(j, stiffness=j.stiffness + dk, damping=j.damping + dc, law=law)
    joints = tuple(nj if x is j else x for x in model.joints)
    meta = dict(model.meta)
    meta["description"] = (str(meta.get("description", "")) + f" + {mech} fitted by lco "
                           f"explain (held-out NRMSE {100 * fit.test_nrmse:.3g} %)").strip(" +")
    return replace(model, A=A, B=B, C=C, D=D, joints=joints, meta=meta,
                   name=f"{model.name}+{mech}")


def fly_model(model: LinearModel, t_ns: np.ndarray, u: np.ndarray,
              schedule: Mapping[str, float] | None = None, iterations: int = 2) -> np.ndarray:
    """The outputs (samples x outputs, model units) of ``model`` with its joint laws flown
    on the uniform grid ``t_ns`` with inputs ``u`` at one flight condition ``schedule``,
    from rest under the first inputs. One joint may carry a law; a model with none is
    flown as :func:`~telemetry_tools.explain.simulate_linear` flies it."""
    with_law = [j for j in model.joints if j.law is not None]
    if len(with_law) > 1:
        raise ValidationError(f"model {model.name!r}: joints {[j.name for j in with_law]} "
                              "each carry a law; one joint's law can be flown at a time")
    j = with_law[0] if with_law else (model.joints[0] if model.joints else None)
    if j is None:
        from ._linsim import simulate_linear

        return simulate_linear(model, t_ns, u, {k: np.full(len(t_ns), v) for k, v in
                                                (schedule or {}).items()}).y
    t_ns = np.asarray(t_ns, np.int64)
    dt = np.diff(t_ns)
    if dt.size == 0 or dt.max() - dt.min() > 1 or dt.min() <= 0:
        raise ValidationError("fly_model needs a uniform, increasing time grid of at least "
                              "two samples")
    missing = sorted({v.name for v in model.schedule} - set(schedule or {}))
    if missing:
        raise ValidationError(f"model {model.name!r} is scheduled on {missing}: give their "
                              "values (fly_model flies one flight condition)")
    law, params = law_code(j.law, j.stiffness)
    js = joint_system(model, j, dict(schedule or {}))
    return fly_joint(js, np.asarray(u, float), float(np.mean(dt)) / 1e9, law, params,
                     iterations=iterations)[0]
