"""The dashboard's page (private): what is where, no behaviour.

The main view fits a 1920 x 1080 screen: the header (time of day, link health, window,
test-point mark), the KNOCK IT OFF banner, the hinge-moment guidance, then the strip charts
the engineer watches during a test point (hinge moment, surface and airframe accelerations,
Nz) beside the event log. Flight condition, spectrogram, modal trends and the choice of
channels per chart are in panels below it.
"""

from __future__ import annotations

from dash import dash_table, dcc, html

__all__ = ["page", "CHART_HEIGHTS", "SEVERITY_COLOURS", "MAX_TRACES", "EVENT_COLUMNS"]

#: Pixel heights of the strip charts of the main view (the sum fits 1080 px with the header,
#: the banner and the guidance).
CHART_HEIGHTS = {"hm": 235, "surface": 190, "airframe": 190, "nz": 150}

#: Event-log row colours by severity (background, text).
SEVERITY_COLOURS = {"WARNING": ("#f8d7da", "#842029"), "CAUTION": ("#fff3cd", "#664d03"),
                    "ADVISORY": ("#cfe2ff", "#084298"), "INFO": ("#ffffff", "#212529")}

#: Traces a strip chart draws unless the operator picks others: each SVG trace costs the
#: browser about 4 ms per redraw (software rendering), and a chart of 18 overlaid
#: accelerometers is unreadable anyway.
MAX_TRACES = 4

_SMALL = {"fontSize": "12px", "color": "#444"}
#: Event-log column widths; the message takes the rest and wraps.
_EVENT_WIDTHS = {"t_s": "58px", "utc": "76px", "severity": "66px", "kind": "100px",
                 "channels": "128px", "message": "270px"}
#: Event-log columns (``utc`` only where the source gives a time of day).
EVENT_COLUMNS = ("t_s", "utc", "severity", "kind", "channels", "message")
_GRAPH = {"config": {"displaylogo": False, "displayModeBar": "hover"}}


def _panel(title: str, children, note_id: str | None = None) -> html.Div:
    return html.Div([html.H4(title, style={"margin": "10px 0 2px 0"}), *children],
                    style={"borderTop": "1px solid #ddd", "marginTop": "8px"})


def page(replay_panel, fast_charts, slow_charts, *, update_ms: int, slow_ms: int,
         busy_stores) -> html.Div:
    """The layout; ``replay_panel`` is the replay control bar (hidden for a live source)."""
    header = html.Div([
        html.B("LCO monitor", style={"fontSize": "15px"}),
        html.Span(id="clock", style={"fontSize": "15px", "fontFamily": "monospace"}),
        html.Span([html.Span(id="link"), html.Span(" | updates: "),
                   html.Span("0", id="updates")], style={**_SMALL, "flex": 1}),
        html.Label("window", style=_SMALL),
        dcc.Dropdown(id="window", options=[{"label": f"{w} s", "value": w}
                                           for w in (10, 30, 60, 120)],
                     value=30, clearable=False, style={"width": "90px", "fontSize": "13px"}),
        dcc.Input(id="mark-label", placeholder="test point", debounce=True,
                  style={"width": "140px"}),
        html.Button("Mark test point", id="mark", n_clicks=0),
    ], style={"display": "flex", "gap": "10px", "alignItems": "center", "minHeight": "34px"})
    banner = html.Div([
        html.Div(id="alarm", style={"display": "none"}),
        html.Button("Acknowledge", id="ack", n_clicks=0, style={"marginLeft": "8px"}),
    ], style={"display": "flex", "alignItems": "center", "minHeight": "6px"})
    guidance = html.Div(id="guidance", style={"fontSize": "19px", "padding": "6px 8px",
                                              "color": "white", "background": "#6c757d",
                                              "borderRadius": "4px", "margin": "4px 0"})
    charts = html.Div([dcc.Graph(id=cid, **_GRAPH, style={"height": f"{CHART_HEIGHTS[cid]}px"})
                       for cid in fast_charts], style={"flex": "62 1 0", "minWidth": 0})
    colours = [{"if": {"filter_query": f'{{severity}} = "{sev}"'}, "backgroundColor": bg,
                "color": fg} for sev, (bg, fg) in SEVERITY_COLOURS.items()]
    events = html.Div([
        html.Div("Events (newest first)", style={"fontWeight": "bold", "fontSize": "13px"}),
        dash_table.DataTable(
            id="events", columns=[{"name": c, "id": c} for c in EVENT_COLUMNS if c != "utc"],
            filter_action="native", sort_action="native", page_action="none",
            fixed_rows={"headers": True}, export_format="csv",
            style_table={"height": f"{sum(CHART_HEIGHTS.values()) - 40}px",
                         "overflowY": "auto", "overflowX": "hidden"},
            style_cell={"textAlign": "left", "fontSize": "12px", "whiteSpace": "normal",
                        "height": "auto", "padding": "2px 4px", "overflowWrap": "anywhere"},
            style_cell_conditional=[{"if": {"column_id": c}, "width": w, "minWidth": w,
                                     "maxWidth": w} for c, w in _EVENT_WIDTHS.items()],
            tooltip_delay=300, tooltip_duration=None,
            style_data_conditional=colours),
    ], style={"flex": "38 1 0", "minWidth": 0, "marginLeft": "8px"})
    slow = dict(zip(slow_charts, slow_charts))
    below = [
        _panel("Flight condition", [html.Div(
            [dcc.Graph(id=slow["mach"], **_GRAPH, style={"flex": 1}),
             dcc.Graph(id=slow["cas"], **_GRAPH, style={"flex": 1}),
             dcc.Graph(id=slow["altitude"], **_GRAPH, style={"flex": 1})],
            style={"display": "flex"})]),
        _panel("Spectrogram", [dcc.Graph(id=slow["spectrogram"], **_GRAPH)]),
        _panel("Modal frequency and damping", [
            dcc.Graph(id=slow["modal-time"], **_GRAPH),
            html.Div([dcc.Graph(id=slow["modal-nz"], **_GRAPH, style={"flex": 1}),
                      dcc.Graph(id=slow["modal-hm"], **_GRAPH, style={"flex": 1})],
                     style={"display": "flex"})]),
        _panel("Channels drawn (the detectors watch every channel)", [html.Div(
            [html.Div([html.Label(cid, style=_SMALL),
                       dcc.Dropdown(id=f"{cid}-channels", multi=True, options=[],
                                    placeholder=f"default: the first {MAX_TRACES}",
                                    style={"fontSize": "12px"})], style={"flex": 1})
             for cid in fast_charts], style={"display": "flex", "gap": "8px"})]),
    ]
    return html.Div([
        replay_panel, header, banner, guidance,
        html.Div([charts, events], id="main-view", style={"display": "flex"}),
        *below,
        dcc.Interval(id="tick", interval=update_ms),
        dcc.Interval(id="tick-slow", interval=slow_ms),
        # what the server sent last (see _update): an update is skipped when nothing moved
        dcc.Store(id="seen", data={}),
        # new min/max bins for the strip charts, applied in the browser (_STREAM_JS), and
        # what the browser then holds
        dcc.Store(id="stream"), dcc.Store(id="stream-done"),
        dcc.Store(id="seen-slow", data=[-1, None]),
        # the value the replay slider was last given to follow the replay (per browser)
        dcc.Store(id="slider-followed"),
        *busy_stores,
    ], style={"fontFamily": "sans-serif", "margin": "6px 10px"})
