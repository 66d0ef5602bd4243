"""V-g / V-f figure of a flutter analysis, with the describing-function LCO prediction
(plotly; an adapter at the edge). The HTML carries plotly.js inside it: ground stations are
often offline, and a page that loads its library from a CDN is blank there."""

from __future__ import annotations

import numpy as np

__all__ = ["vg_figure", "write_vg_plot", "MODE_COLOURS"]

#: One colour per mode, the same in every panel (plotly's qualitative "D3" order).
MODE_COLOURS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
                "#7f7f7f", "#bcbd22", "#17becf")


def vg_figure(analysis, title: str = ""):
    """Pure figure builder: damping ratio (V-g) and frequency (V-f) of every mode against
    airspeed, each mode in one colour in both panels and in both legends; the linear
    flutter speed V_F marked and labelled; the describing-function LCO amplitude predicted
    at each test point (stable filled, unstable open) in a third panel."""
    import plotly.graph_objects as go
    from plotly.subplots import make_subplots

    sw = analysis.sweep
    fig = make_subplots(rows=3, cols=1, shared_xaxes=True, vertical_spacing=0.07,
                        row_heights=[0.38, 0.38, 0.24],
                        subplot_titles=("damping (V-g)", "frequency (V-f)",
                                        "describing-function LCO prediction"))
    for j in range(sw.frequency_hz.shape[1]):
        name = f"mode {j + 1}"
        colour = MODE_COLOURS[j % len(MODE_COLOURS)]
        line = {"color": colour}
        fig.add_trace(go.Scatter(x=sw.speeds_mps, y=sw.g[:, j], name=name, legendgroup=name,
                                 line=line, legend="legend"), row=1, col=1)
        fig.add_trace(go.Scatter(x=sw.speeds_mps, y=sw.frequency_hz[:, j], name=name,
                                 legendgroup=name, line=line, legend="legend2"), row=2, col=1)
    fig.add_hline(y=0, line_dash="dot", row=1, col=1)
    fp = analysis.flutter
    if fp is not None:
        for row in (1, 2, 3):
            fig.add_vline(x=fp.speed_mps, line_dash="dash", line_color="red", row=row, col=1)
        fig.add_annotation(x=fp.speed_mps, y=1.0, xref="x", yref="y domain", showarrow=False,
                           xanchor="left", yanchor="top", font={"color": "red"},
                           text=f" V_F = {fp.speed_mps:.2f} m/s, {fp.frequency_hz:.2f} Hz "
                                f"(mode {fp.mode + 1})")
    _lco_traces(fig, analysis, go)
    fig.update_yaxes(title_text="g = 2 zeta [1]", row=1, col=1)
    fig.update_yaxes(title_text="frequency [Hz]", row=2, col=1)
    fig.update_yaxes(title_text="LCO amplitude [deg]", rangemode="tozero", row=3, col=1)
    fig.update_xaxes(title_text="true airspeed [m/s]", row=3, col=1)
    fig.update_layout(title=title, height=950,
                      legend={"title": {"text": "V-g"}, "y": 1.0, "yanchor": "top"},
                      legend2={"title": {"text": "V-f"}, "y": 0.6, "yanchor": "top"})
    return fig


def _lco_traces(fig, analysis, go) -> None:
    """The predicted LCO amplitude at each test point's airspeed (and its frequency on the
    V-f panel); an empty panel says why there is none."""
    xs, amps, freqs, stable, names = [], [], [], [], []
    for name, speed, preds, _, _ in analysis.lco:
        for p in preds:
            xs.append(speed)
            amps.append(float(np.degrees(p.amplitude_rad)))
            freqs.append(p.frequency_hz)
            stable.append(p.stable)
            names.append(name)
    if not xs:
        fig.add_annotation(text=analysis.note or "no describing-function prediction",
                           xref="x domain", yref="y3 domain", x=0.5, y=0.5, showarrow=False)
        return
    st = np.array(stable)
    for ok, label, symbol in ((True, "LCO (stable)", "circle"),
                              (False, "LCO (unstable branch)", "circle-open")):
        sel = st == ok
        if not sel.any():
            continue
        pts = np.flatnonzero(sel)
        hover = [f"{names[i]}: {amps[i]:.3f} deg at {freqs[i]:.2f} Hz" for i in pts]
        fig.add_trace(go.Scatter(x=[xs[i] for i in pts], y=[amps[i] for i in pts],
                                 mode="markers", name=label, legendgroup=label,
                                 marker={"symbol": symbol, "size": 9, "color": "black"},
                                 hovertext=hover, hoverinfo="text", legend="legend3"),
                      row=3, col=1)
        fig.add_trace(go.Scatter(x=[xs[i] for i in pts], y=[freqs[i] for i in pts],
                                 mode="markers", name=label, legendgroup=label,
                                 marker={"symbol": symbol, "size": 9, "color": "black"},
                                 hovertext=hover, hoverinfo="text", showlegend=False,
                                 legend="legend2"), row=2, col=1)
    if analysis.freeplay_half_width_deg is not None:
        fig.add_hline(y=analysis.freeplay_half_width_deg, line_dash="dot", row=3, col=1,
                      annotation_text=f"freeplay half-width {analysis.freeplay_half_width_deg:.3g}"
                                      " deg", annotation_position="bottom right")
    fig.update_layout(legend3={"title": {"text": "LCO"}, "y": 0.22, "yanchor": "top"})


def write_vg_plot(analysis, path: str, title: str = "") -> None:
    """Write the figure as one standalone HTML file that opens offline (plotly.js inside),
    atomically."""
    from ._atomic import atomic_path

    with atomic_path(path) as tmp:
        vg_figure(analysis, title).write_html(tmp, include_plotlyjs=True, full_html=True)
