"""Name: which mechanism the located departures point to, ranked, with the evidence for
and against each in plain words, and its parameters read cheaply from the signatures
(the characterisation step of Kerschen et al. 2006).

Each candidate is a named element of the model at its joint (or of an output map):

==========================  ===========================================================
freeplay                    loaded lines parted by ``+2 K delta``; the unloaded band
                            soft (static slope, dynamic stiffness near zero load)
friction                    stiffer and more damped than nominal, most at low amplitude
freeplay_with_friction      both of the above
cubic_hardening/_softening  the loaded lines bend (a cubic term), no parting
gauge_bias                  both loaded intercepts moved together; the structure as
                            modelled (no parting, no stiffness change)
gauge_nonlinearity          loaded lines parted the other way (``-2 a``), the centre
                            steeper: an output-map error, not structure
missing_mode                an excess of measured over fitted spectrum, seen by two
                            sensors, away from every modelled mode
command_delay               the command-to-output transfer's phase residual linear in
                            frequency (a delay in the command path)
linear_parameters           the null alternative: a uniform stiffness or damping error,
                            a gauge gain, within what an analyst's model misses
none                        nothing departs beyond the thresholds
==========================  ===========================================================

Pure: an :class:`~telemetry_tools.explain.Evidence` in, a :class:`Naming` out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from ._locate import Evidence, Finding, config_kwargs

__all__ = ["NameConfig", "Hypothesis", "Naming", "name_mechanisms", "MECHANISMS"]

MECHANISMS = ("freeplay", "friction", "freeplay_with_friction", "cubic_hardening",
              "cubic_softening", "gauge_bias", "gauge_nonlinearity", "missing_mode",
              "command_delay", "linear_parameters", "none")


@dataclass(frozen=True)
class NameConfig:
    """Thresholds of practical size (beyond statistical significance, which
    :class:`~telemetry_tools.explain.LocateConfig` sets).

    min_gap_deg : smallest freeplay half-width named.
    soft_band : the unloaded band is soft when its stiffness is below this of nominal.
    bias_fraction : a gauge bias is named when it exceeds this fraction of the largest
        static moment of the flight.
    nonlinearity_fraction : a gauge's near-zero nonlinearity is named when its amplitude
        (half the loaded lines' reverse parting) exceeds this fraction of the largest
        static moment.
    min_bend : a cubic spring is named when it changes the loaded slope by this much at
        the largest displacement flown.
    min_loss_factor : friction is named when it adds this loss factor (or the stiffness
        rises by ``min_stiffening``).
    min_stiffening : see ``min_loss_factor``.
    mode_excess : a missing mode's spectral excess over the fitted model (1 = none).
    mode_clearance : ... at least this relative distance from every modelled mode.
    ambiguity : a second hypothesis scoring this fraction of the first makes the verdict
        "ambiguous".
    min_delay_s : smallest command-path delay named ...
    delay_share : ... when a delay explains at least this share of the transfer's phase
        residual.
    """

    min_gap_deg: float = 0.003
    soft_band: float = 0.7
    bias_fraction: float = 0.01
    min_bend: float = 0.01
    min_loss_factor: float = 0.03
    min_stiffening: float = 0.10
    nonlinearity_fraction: float = 0.002
    mode_excess: float = 1.6
    mode_clearance: float = 0.15
    ambiguity: float = 0.8
    min_delay_s: float = 0.0005
    delay_share: float = 0.5

    @classmethod
    def from_dict(cls, d: Mapping) -> "NameConfig":
        return cls(**config_kwargs(cls, d, "name"))


@dataclass(frozen=True)
class Hypothesis:
    """A candidate mechanism: its ``score`` (the significance of the signatures that
    support it, capped per signature, less those that contradict it), the parameters read
    from the signatures, and the evidence for and against it in words."""

    mechanism: str
    score: float
    parameters: Mapping[str, float]
    evidence_for: tuple[str, ...]
    evidence_against: tuple[str, ...]
    text: str

    def to_dict(self) -> dict:
        return {"mechanism": self.mechanism, "score": self.score,
                "parameters": dict(self.parameters), "evidence_for": list(self.evidence_for),
                "evidence_against": list(self.evidence_against), "text": self.text}


@dataclass(frozen=True)
class Naming:
    """The verdict: ``"mechanism"`` (the first hypothesis), ``"ambiguous"`` (between the
    first two), or ``"none"`` (no missing physics); the ranked hypotheses (the null
    ``linear_parameters`` among them when its signatures are there)."""

    verdict: str
    hypotheses: tuple[Hypothesis, ...]
    text: str
    notes: tuple[str, ...] = field(default_factory=tuple)

    @property
    def top(self) -> str:
        if self.verdict == "none" or not self.hypotheses:
            return "none"
        return self.hypotheses[0].mechanism

    @property
    def pair(self) -> tuple[str, ...]:
        if self.verdict == "ambiguous":
            return tuple(h.mechanism for h in self.hypotheses[:2])
        return (self.top,)

    def to_dict(self) -> dict:
        return {"verdict": self.verdict, "top": self.top, "pair": list(self.pair),
                "text": self.text, "hypotheses": [h.to_dict() for h in self.hypotheses],
                "notes": list(self.notes)}


_CAP = 30.0  # a signature counts at most this many standard errors
# A gap anywhere in the joint's load path parts its static line the same way: the model's
# sensors see only the joint's two ends (surface and command), not the point between them.
_WHERE_GAP = ("a gap in the joint's load path: at the hinge, or backlash in the actuator's "
              "gearing; sensors at the joint's two ends cannot tell these apart")


def _sig(f: Finding | None) -> float:
    return min(abs(f.z), _CAP) if f is not None and math.isfinite(f.z) else 0.0


def name_mechanisms(ev: Evidence, config: NameConfig | None = None) -> Naming:
    """Rank the mechanisms the evidence points to (see the module docstring)."""
    cfg = config or NameConfig()
    F = ev.finding
    split, offset = F("restoring_line", "split"), F("restoring_line", "offset")
    slope, cubic = F("restoring_line", "slope"), F("restoring_line", "cubic")
    central = F("restoring_line", "central_slope")
    psi_l, eta_l = F("joint_spectra", "stiffness_loaded"), F("joint_spectra", "loss_factor_loaded")
    psi_u = F("joint_spectra", "stiffness_unloaded")
    psi_a = F("joint_spectra", "stiffness_vs_amplitude")
    peak = F("residual_spectrum", "peak")
    line = ev.line
    K = line.nominal_stiffness if line is not None else float("nan")
    k_fit = K * (slope.value if slope is not None else 1.0)
    m_range = float(np.max(np.abs(line.m - (offset.value if offset else 0.0)))) \
        if line is not None and line.m.size else float("nan")
    d_max = float(np.max(np.abs(line.d))) if line is not None and line.d.size else float("nan")
    hyps: list[Hypothesis] = []

    def sig_pos(f):  # significant and positive (value above nominal)
        return f is not None and f.significant and f.value > f.nominal

    def sig_neg(f):
        return f is not None and f.significant and f.value < f.nominal

    # -- freeplay ---------------------------------------------------------------------
    gap_deg = math.degrees(split.value / (2 * k_fit)) if split is not None and k_fit > 0 \
        else float("nan")
    soft_static = central is not None and sig_neg(central) and central.value < cfg.soft_band
    soft_dyn = psi_u is not None and sig_neg(psi_u) and psi_u.value < cfg.soft_band
    parted = sig_pos(split) and gap_deg >= cfg.min_gap_deg
    fp_for, fp_against = [], []
    if parted:
        fp_for.append(split.text)
    if soft_static:
        fp_for.append(central.text)
    if soft_dyn:
        fp_for.append(psi_u.text)
    if split is not None and not parted:
        fp_against.append(f"the loaded lines are not parted beyond +-{cfg.min_gap_deg:g} deg "
                          f"({split.value:+.3g} +- {split.se:.2g} {split.unit})")
    if parted and not (soft_static or soft_dyn):
        fp_against.append("the unloaded band is not measured soft (too few averages in it, "
                          "or a friction holding the surface there)")
    fp_score = _sig(split) * parted + _sig(central) * soft_static + _sig(psi_u) * soft_dyn
    # Only a gap parts the loaded lines this way (a gauge's nonlinearity parts them the
    # other way): the parting alone names it; the soft band, when measured, supports it.
    freeplay_ok = parted
    fp_params: dict[str, float] = {}
    if freeplay_ok:
        fp_params["half_width_deg"] = gap_deg
        # the band's centre and the gauge's bias: the gauge reads the bias while the surface
        # floats in the band, where the central line runs (see the docs)
        if central is not None and line is not None and line.central is not None \
                and line.central.slope < k_fit:
            s, c0 = line.central.slope, line.central.intercept
            b = (c0 - s * offset.value / k_fit) / (1 - s / k_fit)
            fp_params["centre_deg"] = math.degrees((b - offset.value) / k_fit)
            fp_params["gauge_bias"] = b

    # -- friction ---------------------------------------------------------------------
    stiff = psi_l is not None and sig_pos(psi_l) and psi_l.value - 1 >= cfg.min_stiffening
    damped = eta_l is not None and sig_pos(eta_l) and eta_l.value >= cfg.min_loss_factor
    amp_dep = psi_a is not None and sig_neg(psi_a)
    fr_for = [f.text for f, ok in ((psi_l, stiff), (eta_l, damped), (psi_a, amp_dep)) if ok]
    fr_score = _sig(psi_l) * stiff + _sig(eta_l) * damped + _sig(psi_a) * amp_dep
    friction_ok = damped or (stiff and amp_dep)
    fr_params: dict[str, float] = {}
    fr_against: list[str] = []
    if friction_ok and ev.friction is not None and ev.friction.z >= 3:
        fr = ev.friction
        fr_params["coulomb_moment"] = fr.level
        where = ("the surface's rate (a friction in the hinge bearing)" if fr.rate == "surface"
                 else "the joint's rate (a friction in the actuator path)")
        fr_for.append(f"the gauge reads {fr.level:.3g} +- {fr.level_se:.2g} beyond K d "
                      f"against the sign of {where}, over {fr.n_samples} samples moving "
                      f"faster than {fr.threshold_rate:.2g} rad/s")
    elif friction_ok and line is not None:
        if ev.friction is not None:
            fr_against.append(
                f"the gauge reads only {ev.friction.level:.3g} +- {ev.friction.level_se:.2g} "
                f"beyond K d against the sign of the rate over {ev.friction.n_samples} fast "
                "samples")
        # No clear fast samples: the equivalent linearisation of Coulomb friction under a
        # Gaussian relative velocity of rms sigma_v (Caughey 1963; Roberts & Spanos 1990,
        # ch. 5) is a viscous damping c = F_c sqrt(2 / pi) / sigma_v; the fitted loss
        # factor eta at the joint's mode is that c times omega_j / K. A regularised law
        # (tanh(v / v_s)) dissipates less than the sign law at the same level, so this is
        # a lower bound when the surface moves slower than v_s.
        loaded = [w for w in ev.windows if w.load == "loaded"] or list(ev.windows)
        fc = [w.fit.eta * K / (2 * math.pi * w.fit.joint_mode_hz) * w.rate_amplitude
              * math.sqrt(math.pi / 2) for w in loaded if math.isfinite(w.rate_amplitude)]
        if fc:
            fr_params["coulomb_moment"] = float(np.median(fc))
            fr_for.append("the level read from the equivalent damping (a lower bound): "
                          + ("the direct reading against the rate's sign is not significant"
                             if ev.friction is not None else
                             "too few samples move fast enough to read it directly"))

    if freeplay_ok and friction_ok:
        hyps.append(Hypothesis(
            "freeplay_with_friction", fp_score + fr_score, {**fp_params, **fr_params},
            tuple(fp_for + fr_for), tuple(fp_against + fr_against),
            f"freeplay +-{gap_deg:.3g} deg with friction in the joint: {'; '.join(fp_for + fr_for)}"))
    if freeplay_ok:
        hyps.append(Hypothesis(
            "freeplay", fp_score, fp_params, tuple(fp_for),
            tuple(fp_against + ([] if not friction_ok else
                                ["the joint is also stiffer and more damped than nominal"])),
            f"freeplay +-{gap_deg:.3g} deg at joint {ev.joint}: {'; '.join(fp_for)} "
            f"({_WHERE_GAP})"))
    if friction_ok:
        hyps.append(Hypothesis(
            "friction", fr_score, fr_params, tuple(fr_for),
            tuple(fr_against + ([] if not freeplay_ok else
                                ["the loaded lines are parted as by a gap"])),
            f"friction at joint {ev.joint}: {'; '.join(fr_for)}"))

    # -- cubic --------------------------------------------------------------------------
    if cubic is not None and cubic.significant and math.isfinite(d_max):
        bend = 3 * cubic.value * d_max**2 / (slope.value if slope else 1.0)
        # a cubic spring is odd and continuous: it bends the lines without parting them
        # (a part goes with a gap, or with a gauge's saturating nonlinearity)
        if abs(bend) >= cfg.min_bend and not (split is not None and split.significant):
            kind = "cubic_hardening" if bend > 0 else "cubic_softening"
            hyps.append(Hypothesis(
                kind, _sig(cubic), {"k_cubic": float(cubic.value * K),
                                    "k_cubic_ratio": float(cubic.value),
                                    "slope_change_at_max": float(bend)},
                (cubic.text + f" (the slope {100 * bend:+.1f} % at the largest displacement)",),
                (), f"{kind.replace('_', ' ')} at joint {ev.joint}: {cubic.text}"))

    # -- the gauge ----------------------------------------------------------------------
    if offset is not None and offset.significant and math.isfinite(m_range) and \
            abs(offset.value) >= cfg.bias_fraction * m_range and not freeplay_ok:
        against = []
        if sig_pos(split) or sig_neg(split):
            against.append(split.text)
        hyps.append(Hypothesis(
            "gauge_bias", _sig(offset) - 0.5 * _sig(split) * bool(against),
            {"bias": float(offset.value)}, (offset.text,), tuple(against),
            f"a strain-gauge bias of {offset.value:+.3g} {offset.unit}: {offset.text}, with "
            "the structure as modelled"))
    nl_parted = sig_neg(split) and math.isfinite(m_range) and \
        -split.value >= 2 * cfg.nonlinearity_fraction * m_range
    if nl_parted:
        steep = central is not None and sig_pos(central)
        hyps.append(Hypothesis(
            "gauge_nonlinearity", _sig(split) + _sig(central) * steep,
            {"amplitude": float(-split.value / 2)},
            tuple([split.text] + ([central.text] if steep else [])),
            tuple(["the joint's dynamic stiffness near zero load is as loaded"]
                  if psi_u is not None and not psi_u.significant else []),
            f"a near-zero calibration nonlinearity of the gauge, about {-split.value / 2:.3g} "
            f"{split.unit}: the loaded lines part the way no gap parts them ({split.text})"))

    # -- a missing mode ---------------------------------------------------------------------
    if peak is not None and peak.significant and peak.value >= cfg.mode_excess:
        f_pk = float(peak.frequency_hz)
        clear = min((abs(f_pk - fm) / fm for fm in ev.model_modes_hz), default=1.0)
        low_edge = ev.residual_f_hz.size and f_pk <= ev.residual_f_hz[2]
        if clear >= cfg.mode_clearance and not low_edge:
            hyps.append(Hypothesis(
                "missing_mode", _sig(peak), {"frequency_hz": f_pk}, (peak.text,), (),
                f"a structural mode the model lacks near {f_pk:.3g} Hz: {peak.text}"))

    # -- a command-path delay --------------------------------------------------------------
    delay = F("command_transfer", "delay")
    share = F("command_transfer", "delay_r2")
    if delay is not None and delay.significant and abs(delay.value) >= cfg.min_delay_s and \
            share is not None and share.value >= cfg.delay_share:
        hyps.append(Hypothesis(
            "command_delay", _sig(delay), {"delay_s": float(delay.value)}, (delay.text,), (),
            f"a delay of {1e3 * delay.value:.2f} ms in the command path: {delay.text}"))

    # -- the null: linear parameters --------------------------------------------------------
    lin_for = [f.text for f in (psi_l, eta_l, slope) if f is not None and f.significant]
    if lin_for and not hyps:
        hyps.append(Hypothesis(
            "linear_parameters", 0.0,
            {"stiffness_ratio": float(psi_l.value) if psi_l else 1.0,
             "added_loss_factor": float(eta_l.value) if eta_l else 0.0},
            tuple(lin_for), (), "the linear model's own parameters are off (uniformly over "
            "load and amplitude): " + "; ".join(lin_for)))

    hyps.sort(key=lambda h: -h.score)
    real = [h for h in hyps if h.mechanism != "linear_parameters"]
    if not real:
        text = "no missing physics: " + (hyps[0].text if hyps else
                                         "the recording departs from the model nowhere "
                                         "beyond the thresholds")
        return Naming("none", tuple(hyps), text, ev.notes)
    top = real[0]
    # a combined mechanism outranks its parts; only two distinct explanations are ambiguous
    rivals = [h for h in real[1:] if h.mechanism not in top.mechanism
              and top.mechanism not in h.mechanism]
    if rivals and rivals[0].score >= cfg.ambiguity * top.score:
        ordered = [top, rivals[0]] + [h for h in hyps if h not in (top, rivals[0])]
        return Naming("ambiguous", tuple(ordered),
                      f"ambiguous between {top.mechanism} and {rivals[0].mechanism}: "
                      f"{top.text}; {rivals[0].text}", ev.notes)
    ordered = [top] + [h for h in hyps if h is not top]
    return Naming("mechanism", tuple(ordered), top.text, ev.notes)
