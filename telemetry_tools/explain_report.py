"""The ``lco explain`` report: one self-contained HTML file (plotly.js inside, no network)
that a reviewer follows from "where" (the findings and their plots) to "what" (the ranked
mechanisms with the evidence for and against). An adapter at the edge: the figures are
pure builders of :class:`~telemetry_tools.explain.Explanation`, the page a thin writer.
"""

from __future__ import annotations

import html
import math

import numpy as np

from .explain import Explanation

__all__ = ["restoring_line_figure", "windows_figure", "modes_figure", "friction_figure",
           "residual_figure", "response_figures", "report_html", "write_report"]


def _go():
    import plotly.graph_objects as go

    return go


def restoring_line_figure(r: Explanation):
    """The joint's slow averages, moment against displacement, with the nominal line and
    the fitted loaded lines; None without a static line."""
    go = _go()
    line = r.evidence.line
    if line is None or line.d.size == 0:
        return None
    d_deg = np.degrees(line.d)
    fig = go.Figure()
    fig.add_trace(go.Scattergl(x=d_deg, y=line.m, mode="markers", name="slow averages",
                               marker={"size": 4, "color": "#444"}))
    x = np.linspace(d_deg.min(), d_deg.max(), 50)
    K = line.nominal_stiffness
    fig.add_trace(go.Scatter(x=x, y=K * np.radians(x), mode="lines", name="model: K d",
                             line={"dash": "dot", "color": "#888"}))
    for side, fit, sel in (("negative", line.negative, x < 0), ("positive", line.positive,
                                                                  x > 0)):
        if fit is None or not sel.any():
            continue
        xr = np.radians(x[sel])
        y = fit.intercept + fit.slope * xr + line.cubic_ratio * K * xr**3
        fig.add_trace(go.Scatter(x=x[sel], y=y, mode="lines", name=f"fitted, {side} side",
                                 line={"width": 3}))
    fig.update_layout(title=f"static restoring-force line of joint {r.evidence.joint!r}: "
                            f"split {line.split:+.3g}, offset {line.offset:+.3g}",
                      xaxis_title="measured relative displacement (deg)",
                      yaxis_title="measured joint moment", height=420)
    return fig


def windows_figure(r: Explanation):
    """Each quiet window's fitted stiffness ratio and added loss factor against its mean
    joint moment, by load class."""
    go = _go()
    from plotly.subplots import make_subplots

    ws = r.evidence.windows
    fig = make_subplots(rows=1, cols=2, subplot_titles=("joint stiffness / nominal",
                                                        "added loss factor"))
    colours = {"unloaded": "#d62728", "transition": "#ff7f0e", "loaded": "#1f77b4",
               "unknown": "#7f7f7f"}
    for load, c in colours.items():
        sel = [w for w in ws if w.load == load]
        if not sel:
            continue
        x = [w.moment_mean for w in sel]
        for col, val, se in ((1, [w.fit.psi for w in sel], [w.fit.psi_se for w in sel]),
                             (2, [w.fit.eta for w in sel], [w.fit.eta_se for w in sel])):
            se = [s if math.isfinite(s) else 0.0 for s in se]
            fig.add_trace(go.Scatter(x=x, y=val, mode="markers", name=load,
                                     legendgroup=load, showlegend=col == 1,
                                     marker={"color": c, "size": 8},
                                     error_y={"type": "data", "array": se}), row=1, col=col)
    fig.update_xaxes(title_text="window's mean joint moment")
    fig.update_layout(title="windowed spectral fits (quiet flight)", height=420)
    return fig


def modes_figure(r: Explanation):
    """The joint mode's frequency and damping ratio against the window's mean joint
    moment: the model's at each window's flight condition (open) and what the window's
    spectral fit implies (filled, with standard errors), by load class. A freeplay dips
    the frequency near zero load; a friction raises the damping at low amplitude."""
    go = _go()
    from plotly.subplots import make_subplots

    ws = [w for w in r.evidence.windows if math.isfinite(w.mode_hz)]
    if not ws:
        return None
    fig = make_subplots(rows=1, cols=2, subplot_titles=("joint mode frequency (Hz)",
                                                        "joint mode damping ratio (%)"))
    colours = {"unloaded": "#d62728", "transition": "#ff7f0e", "loaded": "#1f77b4",
               "unknown": "#7f7f7f"}
    x_all = [w.moment_mean for w in ws]
    for col, key in ((1, "hz"), (2, "damping")):
        scale = 1.0 if key == "hz" else 100.0
        y = [scale * getattr(w, f"model_mode_{key}") for w in ws]
        fig.add_trace(go.Scatter(x=x_all, y=y, mode="markers", name="model",
                                 legendgroup="model", showlegend=col == 1,
                                 marker={"symbol": "circle-open", "size": 10,
                                         "color": "#444"}), row=1, col=col)
    for load, c in colours.items():
        sel = [w for w in ws if w.load == load]
        if not sel:
            continue
        x = [w.moment_mean for w in sel]
        for col, key in ((1, "hz"), (2, "damping")):
            scale = 1.0 if key == "hz" else 100.0
            val = [scale * getattr(w, f"mode_{key}") for w in sel]
            se = [scale * getattr(w, f"mode_{key}_se") for w in sel]
            se = [v if math.isfinite(v) else 0.0 for v in se]
            fig.add_trace(go.Scatter(x=x, y=val, mode="markers", name=f"fitted, {load}",
                                     legendgroup=load, showlegend=col == 1,
                                     marker={"color": c, "size": 8},
                                     error_y={"type": "data", "array": se}), row=1, col=col)
    pred = sorted((x for x in r.predictions if math.isfinite(x.mode_hz)),
                  key=lambda x: x.moment_mean)
    if pred:
        name = f"with the fitted {r.naming.top.replace('_', ' ')}"
        for col, key in ((1, "mode_hz"), (2, "mode_damping")):
            scale = 1.0 if key == "mode_hz" else 100.0
            fig.add_trace(go.Scatter(x=[x.moment_mean for x in pred],
                                     y=[scale * getattr(x, key) for x in pred],
                                     mode="lines+markers", name=name, legendgroup="law",
                                     showlegend=col == 1,
                                     marker={"symbol": "x", "size": 9, "color": "#2ca02c"},
                                     line={"color": "#2ca02c"}), row=1, col=col)
    fig.update_xaxes(title_text="window's mean joint moment")
    fig.update_layout(title="the joint mode against load: the model, the flight"
                            + (" and the fitted law" if pred else ""), height=420)
    return fig


def friction_figure(r: Explanation):
    """The gauge's moment beyond ``K d`` (its stiffness and viscous parts fitted out)
    against the rate its friction follows, in bins of the fast samples, with the fitted
    Coulomb step; None unless a friction is among the hypotheses and was read."""
    fr = r.evidence.friction
    if fr is None or not any("friction" in h.mechanism for h in r.naming.hypotheses):
        return None
    go = _go()
    ok = np.isfinite(fr.v_bins) & np.isfinite(fr.r_bins)
    fig = go.Figure()
    fig.add_trace(go.Scatter(x=fr.v_bins[ok], y=fr.r_bins[ok], mode="markers+lines",
                             name="measured, binned", marker={"size": 8, "color": "#444"}))
    v = fr.v_bins[ok]
    if v.size:
        x = np.array([v.min(), -fr.threshold_rate, np.nan, fr.threshold_rate, v.max()])
        fig.add_trace(go.Scatter(x=x, y=[-fr.level, -fr.level, np.nan, fr.level, fr.level],
                                 mode="lines", name=f"Coulomb {fr.level:.3g}",
                                 line={"width": 3}))
    fig.add_hline(y=0.0, line_dash="dot", line_color="#888")
    fig.update_layout(title=f"joint {r.evidence.joint!r}: the gauge beyond K d against the "
                            f"{fr.rate}'s rate ({fr.n_samples} samples faster than "
                            f"{fr.threshold_rate:.2g} rad/s; high-passed, so the step is "
                            "rounded)",
                      xaxis_title="rate (rad/s)", yaxis_title="moment beyond K d",
                      height=380)
    return fig


def residual_figure(r: Explanation):
    """Measured over fitted auto-spectrum per output, averaged over the windows, with the
    modelled modes marked."""
    go = _go()
    ev = r.evidence
    fig = go.Figure()
    if ev.residual_f_hz.size:
        for k, name in enumerate(ev.residual_outputs):
            fig.add_trace(go.Scatter(x=ev.residual_f_hz, y=ev.residual_ratio[:, k],
                                     mode="lines", name=name))
    for f in ev.model_modes_hz:
        fig.add_vline(x=f, line_dash="dot", line_color="#888")
    fig.add_hline(y=1.0, line_color="#444")
    lo, hi = ev.residual_band
    white = ", ".join(f"{n} {100 * w:.0f} %" for n, w in zip(ev.residual_outputs,
                                                             ev.residual_whiteness))
    if math.isfinite(lo):
        for y in (lo, hi):
            fig.add_hline(y=y, line_dash="dash", line_color="#aaa")
    fig.update_layout(title="residual spectrum: measured / fitted (1 where the model is "
                            "right; dashed: its 95 % band; dotted: the model's modes)"
                            + (f"<br><sup>bins inside the band: {white}</sup>" if white
                               else ""),
                      xaxis_title="frequency (Hz)", yaxis_title="ratio", height=380)
    return fig


def response_figures(r: Explanation) -> list:
    """The response path's plots (a model without process noise): a held-out excerpt of
    the first output (measured, the analyst's model, the fitted law), the held-out misfit
    by amplitude level before and after, the residual spectra over the measured one, and
    (when the comparison is not band-passed) the residual's autocorrelation against the
    white band. Empty for the statistical path."""
    go = _go()
    rs = r.response
    if rs is None:
        return []
    best = rs.best or "fitted"
    out = rs.outputs[0] if rs.outputs else "output"
    f1 = go.Figure()
    for k, (name, dash) in enumerate((("measured", None), ("analyst's model", "dot"),
                                      (best, "dash"))):
        f1.add_trace(go.Scatter(x=rs.excerpt_t_s, y=rs.excerpt[:, k], mode="lines",
                                name=name, line={"dash": dash}))
    f1.update_layout(title=f"{out} on held-out data, its largest stretch", height=380,
                     xaxis_title="time (s)", yaxis_title=out)
    f2 = go.Figure()
    if rs.level_amplitude.size:
        f2.add_trace(go.Scatter(x=rs.level_amplitude, y=100 * rs.level_nrmse_before,
                                mode="lines+markers", name="analyst's model"))
        f2.add_trace(go.Scatter(x=rs.level_amplitude, y=100 * rs.level_nrmse_after,
                                mode="lines+markers", name=best))
    f2.update_layout(title="held-out misfit by vibration amplitude (a wrong linear parameter "
                           "is flat; a nonlinearity is not)", height=380,
                     xaxis_title=f"joint {rs.joint!r} displacement rms",
                     yaxis_title="NRMSE (%)", yaxis_type="log")
    f3 = go.Figure()
    f3.add_trace(go.Scatter(x=rs.f_hz, y=rs.residual_before, mode="lines",
                            name="analyst's model"))
    f3.add_trace(go.Scatter(x=rs.f_hz, y=rs.residual_after, mode="lines", name=best))
    for f in r.evidence.model_modes_hz:
        f3.add_vline(x=f, line_dash="dot", line_color="#888")
    f3.update_layout(title=f"held-out residual of {out} over its measured amplitude spectrum "
                           "(dotted: the model's modes)", height=380,
                     xaxis_title="frequency (Hz)", yaxis_title="ratio", yaxis_type="log")
    figs = [f1, f2, f3]
    if rs.acf_before.size:
        f4 = go.Figure()
        lags = np.arange(1, rs.acf_before.size + 1)
        f4.add_trace(go.Scatter(x=lags, y=rs.acf_before, mode="markers+lines",
                                name=f"analyst's model ({100 * rs.whiteness_before:.0f} % of "
                                     "lags inside)"))
        f4.add_trace(go.Scatter(x=lags, y=rs.acf_after, mode="markers+lines",
                                name=f"{best} ({100 * rs.whiteness_after:.0f} % inside)"))
        for y in (rs.acf_band, -rs.acf_band):
            f4.add_hline(y=y, line_dash="dot", line_color="#888")
        f4.update_layout(title=f"whiteness: the held-out residual's autocorrelation ({out}; "
                               "dotted: the 95 % band of a white residual)", height=380,
                         xaxis_title="lag (samples)", yaxis_title="autocorrelation")
        figs.append(f4)
    return figs


def _esc(x) -> str:
    return html.escape(str(x))


def report_html(r: Explanation, recording: str = "") -> str:
    """The whole report as one HTML page (plotly.js inline once)."""
    n = r.naming
    parts = [f"<h1>lco explain: {_esc(n.verdict)}</h1>",
             f"<p><b>recording</b> {_esc(recording)} &nbsp; <b>model</b> {_esc(r.model)} "
             f"&nbsp; <b>joint</b> {_esc(r.evidence.joint)} &nbsp; "
             f"{(r.t_range_ns[1] - r.t_range_ns[0]) / 1e9:.1f} s bound, "
             + (f"{len(r.evidence.windows)} quiet windows" if r.response is None else
                "compared sample by sample") + f", {r.elapsed_s:.1f} s</p>",
             f"<p class='verdict'>{_esc(n.text)}</p>",
             "<h2>What: the mechanisms, ranked</h2>"]
    if not n.hypotheses:
        parts.append("<p>No candidate: nothing departs beyond the thresholds.</p>")
    for h in n.hypotheses:
        params = ", ".join(f"{_esc(k)} = {v:.4g}" for k, v in h.parameters.items())
        parts.append(f"<h3>{_esc(h.mechanism)} (score {h.score:.1f})</h3><p>{params}</p><ul>"
                     + "".join(f"<li>for: {_esc(t)}</li>" for t in h.evidence_for)
                     + "".join(f"<li>against: {_esc(t)}</li>" for t in h.evidence_against)
                     + "</ul>")
    parts.append("<h2>Where: the findings</h2><table><tr><th>source</th><th>quantity</th>"
                 "<th>where</th><th>value</th><th>nominal</th><th>se</th><th>z</th></tr>")
    for f in r.evidence.findings:
        cls = " class='sig'" if f.significant else ""
        parts.append(f"<tr{cls}><td>{_esc(f.source)}</td><td>{_esc(f.quantity)}</td>"
                     f"<td>{_esc(f.where)}</td><td>{f.value:.4g} {_esc(f.unit)}</td>"
                     f"<td>{f.nominal:.4g}</td><td>{f.se:.3g}</td><td>{f.z:+.1f}</td></tr>")
    parts.append("</table>")
    if r.response is None:
        figs = [f for f in (restoring_line_figure(r), windows_figure(r), modes_figure(r),
                            friction_figure(r), residual_figure(r)) if f is not None]
    else:
        figs = response_figures(r)
    for i, fig in enumerate(figs):
        parts.append(fig.to_html(include_plotlyjs=True if i == 0 else False, full_html=False))
    parts.append("<h2>How much better</h2>")
    if not r.fits:
        parts.append("<p>No fitted law: nothing was named, or the mechanism named has no "
                     "held-out fit here (the null; a friction without a significant reading "
                     "from the fast samples; too few windows or transfer bins to hold half "
                     "out).</p>")
    for f in r.fits:
        iv = ", ".join(f"{_esc(k)} {a:.4g} to {b:.4g}" for k, (a, b) in f.intervals.items())
        parts.append(
            f"<p><b>{_esc(f.mechanism)}</b> fitted: "
            + ", ".join(f"{_esc(k)} = {v:.4g}" for k, v in f.parameters.items())
            + (f" (95 % intervals: {iv})" if iv else "")
            + f". {_esc(f.metric)} on held-out data: {f.misfit_before:.3g} with the analyst's "
            f"model, {f.misfit_after:.3g} {_esc(f.unit)} with the fitted law "
            f"({100 * f.improvement:.0f} % less); delta AIC {f.delta_aic:.1f}.</p>")
    if r.predictions and math.isfinite(r.spectral_share):
        parts.append(
            f"<p>The fitted {_esc(r.naming.top.replace('_', ' '))}, linearised in each quiet "
            "window at its slow displacements and vibration, recovers "
            f"{100 * r.spectral_share:.0f} % of the spectral likelihood that a free joint "
            "stiffness and damping gain over the analyst's joint in the windows where that "
            "gain is significant (the law's parameters came from the static line or the "
            "gauge, not from these spectra; the modes plot shows it window by window).</p>")
    for note in r.evidence.notes:
        parts.append(f"<p>note: {_esc(note)}</p>")
    style = ("body{font-family:sans-serif;max-width:1200px;margin:auto}"
             "table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;"
             "padding:2px 6px}tr.sig{background:#fde}.verdict{font-size:18px}")
    return ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>lco explain</title>"
            f"<style>{style}</style></head><body>" + "\n".join(parts) + "</body></html>")


def write_report(r: Explanation, path, recording: str = "") -> None:
    """Write :func:`report_html` atomically."""
    from ._atomic import atomic_path

    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(report_html(r, recording))
