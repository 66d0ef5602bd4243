"""The Dash ground-station view: thin callbacks over :class:`LiveState` and the pure
builders of :mod:`.figures`. Served on 127.0.0.1 unless told otherwise."""

from __future__ import annotations

import logging
import threading

import dash
from dash import Input, Output, State, dash_table, dcc, html

from ..detector_base import FLIGHT_KEYS
from ..live_state import LiveState
from . import figures as fg

__all__ = ["build_app", "render", "render_fast", "render_slow", "serve_dashboard",
           "panel_channels"]

_BANNER = {"padding": "10px 14px", "fontSize": "22px", "fontWeight": "bold",
           "color": "white", "background": "#dc3545", "borderRadius": "4px"}


def panel_channels(channels: dict[str, str], registry=None) -> dict[str, list[str]]:
    """Channels of each strip chart, by quantity (from the registry when known) or name."""
    def quantity(ch):
        if registry is not None and ch in registry:
            return registry.get(ch).quantity
        return "hinge_moment" if "hinge_moment" in ch else (
            "acceleration" if ch.endswith("_g") else "other")

    out = {"hinge_moment": [], "surface": [], "airframe": [], "nz": [], "mach": [],
           "cas": [], "altitude": []}
    for ch in sorted(channels):
        q = quantity(ch)
        if q == "hinge_moment":
            out["hinge_moment"].append(ch)
        elif ch == "nz_g":
            out["nz"].append(ch)
        elif ch == "mach":
            out["mach"].append(ch)
        elif ch == "cas_kt":
            out["cas"].append(ch)
        elif ch == "altitude_ft":
            out["altitude"].append(ch)
        elif q == "acceleration" and ch not in FLIGHT_KEYS:
            out["surface" if "surface" in ch else "airframe"].append(ch)
    return out


def build_app(state: LiveState, *, registry_of=lambda: None, title: str = "LCO monitor",
              update_ms: int = 250, slow_ms: int = 1000) -> dash.Dash:
    """The dashboard over ``state``; ``registry_of()`` gives the channel registry once the
    stream is known (UDP channels are learnt from the sender)."""
    app = dash.Dash(__name__, title=title, update_title=None)
    graph = {"config": {"displaylogo": False}}
    app.layout = html.Div([
        html.Div([
            html.Div(id="alarm", style={"display": "none"}),
            html.Button("Acknowledge", id="ack", n_clicks=0, style={"marginLeft": "8px"}),
        ], style={"display": "flex", "alignItems": "center", "minHeight": "10px"}),
        html.Div(id="guidance", style={"fontSize": "20px", "padding": "8px", "color": "white",
                                        "background": "#6c757d", "borderRadius": "4px",
                                        "margin": "6px 0"}),
        html.Div([html.Span(id="link"), html.Span(" | updates: "), html.Span("0", id="updates")],
                 style={"fontSize": "12px", "color": "#555"}),
        html.Div([
            html.Label("window"),
            dcc.Dropdown(id="window", options=[{"label": f"{w} s", "value": w}
                                               for w in (10, 30, 60, 120)],
                         value=30, clearable=False, style={"width": "100px"}),
            dcc.Input(id="mark-label", placeholder="test point", debounce=True,
                      style={"marginLeft": "20px"}),
            html.Button("Mark test point", id="mark", n_clicks=0),
        ], style={"display": "flex", "gap": "8px", "alignItems": "center"}),
        dcc.Graph(id="hm", **graph), dcc.Graph(id="surface", **graph),
        dcc.Graph(id="airframe", **graph), dcc.Graph(id="nz", **graph),
        html.Div([dcc.Graph(id="mach", **graph, style={"flex": 1}),
                  dcc.Graph(id="cas", **graph, style={"flex": 1}),
                  dcc.Graph(id="altitude", **graph, style={"flex": 1})],
                 style={"display": "flex"}),
        dcc.Graph(id="spectrogram", **graph),
        html.Div([dcc.Graph(id="modal-time", **graph, style={"flex": 1}),
                  dcc.Graph(id="modal-nz", **graph, style={"flex": 1})],
                 style={"display": "flex"}),
        html.H4("Events"),
        dash_table.DataTable(id="events", columns=[{"name": c, "id": c} for c in
                                                   ("t_s", "severity", "kind", "channels",
                                                    "message")],
                             filter_action="native", sort_action="native", page_size=12,
                             export_format="csv", style_cell={"textAlign": "left",
                                                              "fontSize": "12px"}),
        dcc.Interval(id="tick", interval=update_ms),
        dcc.Interval(id="tick-slow", interval=slow_ms),
        # what this browser last applied: a response it dropped (a newer tick overtook it)
        # is drawn again at the next tick instead of being skipped as already sent
        dcc.Store(id="seen", data=[-1, None, 0]),
        dcc.Store(id="seen-slow", data=[-1, None, 0]),
        # one request in flight per part: a tick while the last one is out is skipped, so
        # no response is ever overtaken (and dropped) by a newer one
        dcc.Store(id="go", data=0), dcc.Store(id="busy", data=False),
        dcc.Store(id="go-slow", data=0), dcc.Store(id="busy-slow", data=False),
    ], style={"fontFamily": "sans-serif", "margin": "8px"})

    # one render per state version, shared by every request (browsers, overlapping ticks):
    # requests that pile up while the monitor is busy must not each render again
    cache: dict = {}
    lock = threading.Lock()

    def cached(part, version, window_s, fn):
        with lock:
            hit = cache.get(part)
            if hit is not None and hit[0] == (version, window_s):
                return hit[1]
            out = fn(state, window_s, registry_of())
            cache[part] = ((version, window_s), out)
            return out

    @app.callback([Output(i, "figure") for i in FAST_CHARTS]
                  + [Output("guidance", "children"), Output("guidance", "style"),
                     Output("alarm", "children"), Output("alarm", "style"),
                     Output("link", "children"), Output("updates", "children"),
                     Output("seen", "data"), Output("busy", "data", allow_duplicate=True)],
                  Input("go", "data"), State("window", "value"), State("seen", "data"),
                  prevent_initial_call=True)
    def _update(_n, window_s, seen):
        version = state.version
        if seen and seen[0] == version and seen[1] == window_s:
            return [dash.no_update] * (len(FAST_CHARTS) + 7) + [False]
        n_upd = (seen[2] if seen else 0) + 1
        return cached("fast", version, window_s, render_fast) + [
            str(n_upd), [version, window_s, n_upd], False]

    @app.callback([Output(i, "figure") for i in SLOW_CHARTS]
                  + [Output("events", "data"), Output("seen-slow", "data"),
                     Output("busy-slow", "data", allow_duplicate=True)],
                  Input("go-slow", "data"), State("window", "value"),
                  State("seen-slow", "data"), prevent_initial_call=True)
    def _update_slow(_n, window_s, seen):
        version = state.version
        if seen and seen[0] == version and seen[1] == window_s:
            return [dash.no_update] * (len(SLOW_CHARTS) + 2) + [False]
        return cached("slow", version, window_s, render_slow) + [[version, window_s, 0], False]

    for tick, go, busy in (("tick", "go", "busy"), ("tick-slow", "go-slow", "busy-slow")):
        app.clientside_callback(
            """function(n, busy) {
                if (busy) { return [window.dash_clientside.no_update,
                                    window.dash_clientside.no_update]; }
                return [n, true];
            }""",
            [Output(go, "data"), Output(busy, "data")],
            Input(tick, "n_intervals"), State(busy, "data"))

    @app.callback(Output("ack", "n_clicks"), Input("ack", "n_clicks"), prevent_initial_call=True)
    def _ack(n):
        state.acknowledge()
        return n

    @app.callback(Output("mark", "n_clicks"), Input("mark", "n_clicks"),
                  State("mark-label", "value"), prevent_initial_call=True)
    def _mark(n, label):
        state.mark(label or f"TP {n}")
        return n

    return app


#: Redrawn at every tick (4 Hz): what the engineer watches during a test point.
FAST_CHARTS = ("hm", "surface", "airframe", "nz")
#: Redrawn once a second: flight condition, spectrogram, modal trends (and the event log).
SLOW_CHARTS = ("mach", "cas", "altitude", "spectrogram", "modal-time", "modal-nz")


def _chart(state, window_s, title, names, unit, **kw):
    t_end = state.latest_ns
    since = None if t_end is None else int(t_end - window_s * 1e9)
    traces = [(ch, *state.series(ch, since)) for ch in names]
    return fg.strip_chart(title, traces, t_end_ns=t_end, window_s=window_s, unit=unit,
                          gaps=state.gaps(), marks=state.marks, **kw)


def render_fast(state: LiveState, window_s: float, registry) -> list:
    """Strip charts of FAST_CHARTS, guidance text and style, alarm text and style, link
    health: a pure function of the state, testable without a browser."""
    chans = panel_channels(state.channels(), registry)
    hm = chans["hinge_moment"]
    status = state.latest_status
    g = status.guidance.get(hm[0]) if status is not None and hm else None
    band = (g.offset_nm, g.band_nm) if g is not None else None  # in the gauge's units
    figs = [
        _chart(state, window_s, "Hinge moment", hm, "N·m", zero=band[0] if band else None,
               band=(band[0] - band[1], band[0] + band[1]) if band else None),
        _chart(state, window_s, "Surface accelerations", chans["surface"], "g"),
        _chart(state, window_s, "Airframe accelerations", chans["airframe"], "g"),
        _chart(state, window_s, "Nz", chans["nz"], "g"),
    ]
    gv = fg.guidance_view(g)
    av = fg.alarm_view(state.alarm)
    g_style = {"fontSize": "20px", "padding": "8px", "color": "white", "background": gv.colour,
               "borderRadius": "4px", "margin": "6px 0"}
    a_style = dict(_BANNER) if av.visible else {"display": "none"}
    return figs + [gv.text, g_style, av.text, a_style, fg.link_view(status)]


def render_slow(state: LiveState, window_s: float, registry) -> list:
    """Figures of SLOW_CHARTS and the event-log rows."""
    chans = panel_channels(state.channels(), registry)
    figs = [_chart(state, window_s, "Mach", chans["mach"], "-"),
            _chart(state, window_s, "CAS", chans["cas"], "kt"),
            _chart(state, window_s, "Altitude", chans["altitude"], "ft")]
    t_end = state.latest_ns
    since = None if t_end is None else int(t_end - window_s * 1e9)
    surf = chans["surface"][:1]
    if surf:
        t, y = state.series(surf[0], since)
        rate = 1e9 / max(float(t[1] - t[0]), 1.0) if len(t) > 1 else 1.0
        figs.append(fg.spectrogram_figure(t, y, rate, title=f"Spectrogram of {surf[0]}"))
    else:
        figs.append(fg.spectrogram_figure([0], [0.0], 1.0, title="Spectrogram"))
    est = _modal_rows(state)
    figs.append(fg.modal_trend_figure([(r[0], *r[2:]) for r in est], x="time",
                                      title="Modal frequency and damping against time"))
    figs.append(fg.modal_trend_figure([(r[1], *r[2:]) for r in est if r[1] == r[1]], x="nz",
                                      title="... against Nz"))
    return figs + [fg.event_rows(state.event_list())]


def render(state: LiveState, window_s: float, registry) -> list:
    """Everything the dashboard draws (fast and slow parts)."""
    return render_fast(state, window_s, registry) + render_slow(state, window_s, registry)


def _modal_rows(state: LiveState) -> list[tuple]:
    """(t_s, Nz at t, mode, f, sigma_f, zeta, sigma_zeta) of each modal estimate event."""
    import numpy as np

    rows = []
    t_nz, nz = state.series("nz_g")
    for e in state.event_list():
        if e.kind.value != "modal_estimate":
            continue
        f = next((v for v in e.values if v.name == "frequency"), None)
        z = next((v for v in e.values if v.name == "damping_ratio"), None)
        if f is None or z is None:
            continue
        nz_at = float(np.interp(e.t_ns, t_nz, nz)) if len(t_nz) else float("nan")
        rows.append((e.t_ns / 1e9, nz_at, e.message.split(":")[0], f.value, f.sigma or 0.0,
                     z.value, z.sigma or 0.0))
    return rows


def serve_dashboard(app: dash.Dash, host: str = "127.0.0.1", port: int = 8050):
    """Serve ``app`` on a background thread; returns ``(thread, url)``."""
    logging.getLogger("werkzeug").setLevel(logging.WARNING)
    th = threading.Thread(target=app.run, kwargs=dict(host=host, port=port, debug=False,
                                                      use_reloader=False),
                          name="dashboard", daemon=True)
    th.start()
    return th, f"http://{host}:{port}/"
