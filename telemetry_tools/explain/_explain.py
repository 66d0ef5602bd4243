"""``lco explain``'s core: bind the model to the recording, locate, name.

Pure: blocks and a registry in (any source), an :class:`Explanation` out; the CLI and the
report are adapters around it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields
from typing import Callable, Iterable, Mapping

import numpy as np

from ..blocks import Block
from ..channels import ChannelRegistry
from ..errors import ConfigError, ValidationError
from ._drive import check_stable, drive_from_blocks
from ._fit import (MechanismFit, WindowPrediction, equivalent_joint, fit_delay, fit_friction,
                   fit_missing_mode, fit_static)
from ._locate import Evidence, LocateConfig, locate
from ._model import LinearModel
from ._name import NameConfig, Naming, name_mechanisms
from ._response import (ResponseConfig, ResponseEvidence, explain_response, is_deterministic,
                        name_response, response_findings)

__all__ = ["ExplainConfig", "Explanation", "explain"]


@dataclass(frozen=True)
class ExplainConfig:
    """``[locate]``, ``[name]`` (the statistical path) and ``[response]`` (a model without
    process noise, compared sample by sample) settings (docs/explain.md); unknown keys are
    refused."""

    locate: LocateConfig = LocateConfig()
    name: NameConfig = NameConfig()
    response: ResponseConfig = ResponseConfig()

    @classmethod
    def from_dict(cls, d: Mapping) -> "ExplainConfig":
        unknown = sorted(set(d) - {"locate", "name", "response"})
        if unknown:
            raise ConfigError(f"explain configuration: unknown table(s) {unknown}; allowed: "
                              "['locate', 'name', 'response']")
        return cls(LocateConfig.from_dict(d.get("locate", {})),
                   NameConfig.from_dict(d.get("name", {})),
                   ResponseConfig.from_dict(d.get("response", {})))


@dataclass(frozen=True, eq=False)
class Explanation:
    """What ``lco explain`` found: which channels played the model's names, the stretch
    flown, the evidence (where) and the naming (what)."""

    model: str
    bound: Mapping[str, str]
    t_range_ns: tuple[int, int]
    left_out_ns: tuple[tuple[int, int], ...]
    evidence: Evidence
    naming: Naming
    elapsed_s: float
    fits: tuple[MechanismFit, ...] = ()
    response: ResponseEvidence | None = None  # the response path's (a model without noise)
    predictions: tuple[WindowPrediction, ...] = ()  # the fitted law's, per window

    @property
    def spectral_share(self) -> float:
        """Of the spectral likelihood a free joint stiffness and damping gain over the
        analyst's joint, summed over the windows where that gain is significant
        (likelihood ratio >= 6), the share the fitted law's linearisation recovers (NaN
        without predictions or such windows). The law's parameters come from the static
        line or the gauge, not from these spectra: a check held out by source."""
        law = free = 0.0
        for w, p in zip(self.evidence.windows, self.predictions):
            g = w.fit.nll_nominal - w.fit.nll
            if 2 * g >= 6:
                free += g
                # a linearisation the model cannot hold (unstable) recovers nothing
                law += (w.fit.nll_nominal - p.nll) if math.isfinite(p.nll) else 0.0
        return law / free if free > 0 else float("nan")

    def to_dict(self) -> dict:
        """JSON-ready (strict JSON: a value that is not finite is null)."""
        return _clean(self._dict())

    def _dict(self) -> dict:
        ev = self.evidence
        line = ev.line
        return {
            "model": self.model,
            "bound": dict(self.bound),
            "t_range_ns": list(self.t_range_ns),
            "left_out_ns": [list(x) for x in self.left_out_ns],
            "joint": ev.joint,
            "verdict": self.naming.verdict,
            "top": self.naming.top,
            "pair": list(self.naming.pair),
            "text": self.naming.text,
            "hypotheses": [h.to_dict() for h in self.naming.hypotheses],
            "findings": [f.to_dict() for f in ev.findings],
            "windows": [{"t_start_ns": w.t_start_ns, "t_end_ns": w.t_end_ns,
                         "moment_mean": w.moment_mean, "load": w.load,
                         "load_sigma": w.load_sigma, "amplitude": w.amplitude,
                         "stiffness_ratio": w.fit.psi, "stiffness_ratio_se": w.fit.psi_se,
                         "loss_factor": w.fit.eta, "loss_factor_se": w.fit.eta_se,
                         "likelihood_ratio": 2 * (w.fit.nll_nominal - w.fit.nll),
                         "rate_amplitude": w.rate_amplitude,
                         "model_mode_hz": w.model_mode_hz,
                         "model_mode_damping": w.model_mode_damping,
                         "mode_hz": w.mode_hz, "mode_hz_se": w.mode_hz_se,
                         "mode_damping": w.mode_damping,
                         "mode_damping_se": w.mode_damping_se}
                        for w in ev.windows],
            "restoring_line": None if line is None else {
                "nominal_stiffness": line.nominal_stiffness,
                **{k: getattr(line, k) for k in (
                    "split", "split_se", "offset", "offset_se", "slope_ratio",
                    "slope_ratio_se", "cubic_ratio", "cubic_ratio_se", "central_slope_ratio",
                    "central_slope_ratio_se", "vibration", "band_centre")}},
            "friction": None if ev.friction is None else {
                k: getattr(ev.friction, k) for k in (
                    "level", "level_se", "rate", "residual_joint", "residual_surface",
                    "n_common", "n_samples", "threshold_rate", "damping")},
            "fits": [f.to_dict() for f in self.fits],
            "spectral_share": self.spectral_share,
            "predictions": [{"t_start_ns": x.t_start_ns, "moment_mean": x.moment_mean,
                             "stiffness_ratio": x.psi, "loss_factor": x.eta,
                             "mode_hz": x.mode_hz, "mode_damping": x.mode_damping,
                             "nll": x.nll, "share_of_gain": x.share_of_gain}
                            for x in self.predictions],
            "response": None if self.response is None else self.response.to_dict(),
            "model_modes_hz": list(ev.model_modes_hz),
            "residual_band": list(ev.residual_band) if self.response is None else None,
            "residual_whiteness": dict(zip(ev.residual_outputs, ev.residual_whiteness))
            if self.response is None else None,
            "notes": list(ev.notes),
            "elapsed_s": self.elapsed_s,
        }

    def summary(self) -> str:
        n = self.naming
        lines = [f"model {self.model!r}, joint {self.evidence.joint!r}, "
                 f"{(self.t_range_ns[1] - self.t_range_ns[0]) / 1e9:.1f} s bound "
                 + (f"({len(self.evidence.windows)} quiet windows)" if self.response is None
                    else "(compared sample by sample)") + f" in {self.elapsed_s:.1f} s",
                 f"verdict: {n.verdict}: {n.text}"]
        for h in n.hypotheses:
            params = ", ".join(f"{k} {v:.4g}" for k, v in h.parameters.items())
            lines.append(f"  {h.mechanism:<24} score {h.score:6.1f}  {params}")
            lines += [f"      for: {t}" for t in h.evidence_for]
            lines += [f"      against: {t}" for t in h.evidence_against]
        for f in self.fits:
            iv = ", ".join(f"{k} {a:.4g}..{b:.4g}" for k, (a, b) in f.intervals.items())
            lines.append(f"fitted {f.mechanism}: "
                         + ", ".join(f"{k} {v:.4g}" for k, v in f.parameters.items())
                         + (f" (95 %: {iv})" if iv else "")
                         + f"; {f.metric} {f.misfit_before:.3g} -> {f.misfit_after:.3g} "
                         f"{f.unit} ({100 * f.improvement:.0f} % less), delta AIC "
                         f"{f.delta_aic:.1f}")
        sig = [f for f in self.evidence.findings if f.significant]
        lines.append(f"significant findings ({len(sig)} of {len(self.evidence.findings)}):")
        lines += [f"  {f.source}.{f.quantity} at {f.where}: {f.value:.4g} (nominal "
                  f"{f.nominal:.4g}, z {f.z:+.1f})" for f in sig]
        lines += [f"note: {x}" for x in self.evidence.notes]
        lines += [f"left out beyond a gap: {a / 1e9:.3f}-{b / 1e9:.3f} s"
                  for a, b in self.left_out_ns]
        return "\n".join(lines)


def _clean(v):
    """``v`` with every float that is not finite replaced by None, recursively."""
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_clean(x) for x in v]
    if isinstance(v, (float, np.floating)):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    return v


def explain(model: LinearModel, blocks: Iterable[Block], registry: ChannelRegistry,
            config: ExplainConfig | None = None,
            progress: Callable[[int, int], None] | None = None) -> Explanation:
    """Bind ``model`` to the recording, check it is stable there, locate where the
    recording departs from it, and name the mechanism.

    Raises the binding's errors (a channel the model names that the recording lacks, an
    unstable model, invalid samples), each naming what is missing."""
    cfg = config or ExplainConfig()
    t0 = time.perf_counter()
    lawful = [j.name for j in model.joints if j.law is not None]
    if lawful:
        raise ValidationError(
            f"model {model.name!r}: joint(s) {lawful} already carry a law; explain compares "
            "a recording with the analyst's model before a mechanism is added (fly an "
            "augmented model with telemetry_tools.explain.fly_model)")
    drive = drive_from_blocks(model, blocks, registry)
    check_stable(model, drive.schedule)
    if is_deterministic(model):
        return _explain_response(model, drive, cfg, t0, progress)
    ev = locate(model, drive, cfg.locate, progress=progress)
    naming = name_mechanisms(ev, cfg.name)
    lead = naming.hypotheses[:2 if naming.verdict == "ambiguous" else 1] \
        if naming.verdict != "none" else ()
    fits = tuple(f for f in (fit_static(ev, h) or fit_friction(ev, h)
                             or fit_missing_mode(ev, h) or fit_delay(ev, h) for h in lead)
                 if f is not None)
    predictions = _predictions(model, drive, ev, naming, fits)
    return Explanation(model.name, dict(drive.bound), (int(drive.t_ns[0]), int(drive.t_ns[-1])),
                       drive.left_out_ns, ev, naming, time.perf_counter() - t0, fits,
                       predictions=predictions)


def _predictions(model: LinearModel, drive, ev: Evidence, naming: Naming,
                 fits: tuple[MechanismFit, ...]) -> tuple[WindowPrediction, ...]:
    """The leading joint law's statistical linearisation in every window, the joint mode it
    gives, and the window's spectral likelihood with the joint held there: what the law,
    fitted on the static line or the gauge, says the spectral fits should have found (an
    independent check: the windows' spectra did not fit its parameters)."""
    from ._whittle import fit_window, joint_mode, joint_mode_hz

    if naming.verdict == "none" or not naming.hypotheses:
        return ()
    top = naming.hypotheses[0]
    if not (top.mechanism in ("freeplay", "freeplay_with_friction", "friction")
            or top.mechanism.startswith("cubic")):
        return ()
    fit = next((f for f in fits if f.mechanism == top.mechanism), None)
    params = {**top.parameters, **(fit.parameters if fit else {})}
    j = model.joint(ev.joint)
    rate = 1e9 / float(np.mean(np.diff(drive.t_ns)))
    rates = [w.rate_amplitude for w in ev.windows if w.rate_amplitude > 0]
    v_s = 0.1 * (ev.friction.threshold_rate if ev.friction is not None else
                 (float(np.median(rates)) if rates else float("nan")))
    out = []
    for w in ev.windows:
        w_j = 2 * math.pi * joint_mode_hz(model, w.schedule, j)
        psi, eta = equivalent_joint(top.mechanism, params, np.asarray(w.displacement_slow),
                                    w.amplitude_true, w.rate_amplitude, w_j, j.stiffness, v_s)
        f_m, z_m = joint_mode(model, w.schedule, j, psi, eta)
        nll = share = float("nan")
        if math.isfinite(psi) and math.isfinite(eta) and ev.segment_samples:
            a = int(np.searchsorted(drive.t_ns, w.t_start_ns))
            b = int(np.searchsorted(drive.t_ns, w.t_end_ns)) + 1
            held = fit_window(model, w.schedule, drive.measured[a:b], rate, j.name,
                              ev.band_hz, list(range(len(model.outputs))),
                              nperseg=ev.segment_samples, at=(psi, eta))
            nll = held.nll
            gain = w.fit.nll_nominal - w.fit.nll
            share = (w.fit.nll_nominal - nll) / gain if gain > 0 else float("nan")
        out.append(WindowPrediction(w.t_start_ns, w.moment_mean, psi, eta, f_m, z_m, nll,
                                    share))
    return tuple(out)


def _explain_response(model, drive, cfg: ExplainConfig, t0: float, progress) -> Explanation:
    """The response path: every input measured, so the outputs are compared sample by
    sample and each candidate law fitted by output error (:mod:`._response`)."""
    from ._locate import _modes

    r = explain_response(model, drive, cfg.response, progress=progress)
    findings = tuple(response_findings(r, cfg.locate.z_significant))
    empty = np.zeros(0)
    ev = Evidence(model.name, r.joint, None, (), findings, empty, np.zeros((0, 0)), (),
                  _modes(model, drive),
                  ("the model has no process noise: compared sample by sample (output "
                   "error), fitted on " + ", ".join(f"{a:.2f}-{b:.2f} s" for a, b in
                                                     r.fit_span_s)
                   + ", held out " + ", ".join(f"{a:.2f}-{b:.2f} s" for a, b in r.test_span_s),))
    naming = name_response(r, cfg.response)
    lead = naming.hypotheses[:2 if naming.verdict == "ambiguous" else 1] \
        if naming.verdict != "none" else ()
    fits = []
    for h in lead:
        c = r.candidate_with(h.mechanism, h.parameters)
        if c is None:
            continue
        fits.append(MechanismFit(c.mechanism, dict(c.parameters), dict(c.intervals),
                                 r.linear_test_nrmse, c.test_nrmse, "held-out NRMSE", "1",
                                 r.linear_aic - c.aic))
    return Explanation(model.name, dict(drive.bound), (int(drive.t_ns[0]), int(drive.t_ns[-1])),
                       drive.left_out_ns, ev, naming, time.perf_counter() - t0, tuple(fits), r)
