"""The Dash ground-station view: thin callbacks over :class:`LiveState` and the pure
builders of :mod:`.figures`. Served on 127.0.0.1 unless told otherwise."""

from __future__ import annotations

import itertools
import logging
import threading
import time
from dataclasses import dataclass, field

import numpy as np

import dash
from dash import Input, Output, State, dcc, html

from ..detector_base import FLIGHT_KEYS
from ..live_state import LiveState
from ..sources import ReplayControl
from . import figures as fg
from ._layout import CHART_HEIGHTS, EVENT_COLUMNS, MAX_TRACES, page

__all__ = ["build_app", "render", "render_fast", "render_slow", "stream_chart",
           "replay_panel", "replay_text", "seek_replay", "shown_channels", "MAX_TRACES",
           "apply_stream",
           "serve_dashboard", "panel_channels", "ChartUpdate", "FastRender"]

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


def replay_panel(replay) -> html.Div:
    """Pause / play, speed and seek of a replay (hidden for a live source)."""
    st = replay.status() if replay is not None else None
    t0 = (st.start_ns or 0) / 1e9 if st else 0.0
    t1 = (st.end_ns or 0) / 1e9 if st else 1.0
    return html.Div([
        html.Button("Pause", id="replay-play", n_clicks=0),
        html.Label("speed", style={"marginLeft": "12px"}),
        dcc.Dropdown(id="replay-speed", options=[{"label": f"{v:g}x", "value": v}
                                                 for v in ReplayControl.SPEEDS],
                     value=st.speed if st else 1.0, clearable=False, style={"width": "90px"}),
        html.Label("seek to (s)", style={"marginLeft": "12px"}),
        dcc.Input(id="replay-seek-to", type="number", debounce=True, style={"width": "90px"}),
        html.Button("-10 s", id="replay-back", n_clicks=0),
        html.Button("+10 s", id="replay-fwd", n_clicks=0),
        html.Div(dcc.Slider(id="replay-slider", min=t0, max=max(t1, t0 + 1e-3), value=t0,
                            updatemode="mouseup", marks=None,
                            tooltip={"placement": "bottom", "always_visible": False}),
                 style={"flex": 1, "minWidth": "200px"}),
        html.Span(id="replay-status", style={"fontSize": "12px", "color": "#555"}),
    ], id="replay", style={"display": "flex", "gap": "8px", "alignItems": "center",
                           "margin": "4px 0"} if replay is not None else {"display": "none"})


def seek_replay(replay, control_id: str, *, to_s=None, slider_s=None,
                followed_s=None) -> int | None:
    """What the seek controls do: ``replay-seek-to`` / ``replay-slider`` go to a time in s,
    ``replay-back`` / ``replay-fwd`` jump 10 s from the current position. Returns the
    target (ns, clamped to the recording), or None when there is nothing to do: also for
    the slider at ``followed_s``, the value the dashboard itself gave it to follow the
    replay (that is not the operator seeking)."""
    pos = replay.status().position_ns or replay.start_ns or 0
    if control_id == "replay-slider" and slider_s is not None and followed_s is not None \
            and abs(float(slider_s) - float(followed_s)) < 1e-6:
        return None
    target = {"replay-seek-to": None if to_s is None else int(float(to_s) * 1e9),
              "replay-slider": None if slider_s is None else int(float(slider_s) * 1e9),
              "replay-back": pos - 10_000_000_000,
              "replay-fwd": pos + 10_000_000_000}.get(control_id)
    return None if target is None else replay.seek(target)


def replay_text(st) -> str:
    """One line of where a replay is (a :class:`~telemetry_tools.sources.ReplayStatus`)."""
    if st is None:
        return ""
    pos = "-" if st.position_ns is None else f"{st.position_ns / 1e9:.1f}"
    what = "at the END (seek to go on)" if st.at_end else "PAUSED" if st.paused else "playing"
    return (f"replay {what} at {st.speed:g}x | t = {pos} s "
            f"of {(st.start_ns or 0) / 1e9:.1f}-{(st.end_ns or 0) / 1e9:.1f} s"
            + (f" | {st.n_seeks} seek(s)" if st.n_seeks else ""))


def build_app(state: LiveState, *, registry_of=lambda: None, title: str = "LCO monitor",
              update_ms: int = 200, slow_ms: int = 1000, replay=None,
              limits: dict | None = None) -> dash.Dash:
    """The dashboard over ``state``; ``registry_of()`` gives the channel registry once the
    stream is known (UDP channels are learnt from the sender). ``replay``: the
    :class:`~telemetry_tools.sources.ReplayControl` of a replayed source (adds pause, speed
    and seek). ``limits``: limit lines per strip chart (``"hm"`` in N·m, ``"surface"``,
    ``"airframe"``, ``"nz"`` in g) as ``(low, high)``."""
    app = dash.Dash(__name__, title=title, update_title=None)
    limits = _check_limits(limits)
    # one request in flight per part: a tick while the last one is out is skipped, so
    # no response is ever overtaken (and dropped) by a newer one
    busy = [dcc.Store(id="go", data=0), dcc.Store(id="busy", data=False),
            dcc.Store(id="go-slow", data=0), dcc.Store(id="busy-slow", data=False)]
    app.layout = page(replay_panel(replay), FAST_CHARTS, SLOW_CHARTS, update_ms=update_ms,
                      slow_ms=slow_ms, busy_stores=busy)

    # one render per state version, shared by every request (browsers, overlapping ticks):
    # requests that pile up while the monitor is busy must not each render again
    cache: dict = {}
    lock = threading.Lock()
    figure_ids = itertools.count(1)  # each full strip-chart figure gets its own id

    def cached(part, version, window_s, fn):
        with lock:
            hit = cache.get(part)
            if hit is not None and hit[0] == (version, window_s):
                return hit[1]
            out = fn(state, window_s, registry_of())
            cache[part] = ((version, window_s), out)
            return out

    @app.callback([Output(i, "figure") for i in FAST_CHARTS]
                  + [Output("stream", "data"),
                     Output("guidance", "children"), Output("guidance", "style"),
                     Output("alarm", "children"), Output("alarm", "style"),
                     Output("link", "children"), Output("updates", "children"),
                     Output("replay-status", "children"), Output("clock", "children"),
                     Output("seen", "data"), Output("busy", "data", allow_duplicate=True)],
                  Input("go", "data"), State("window", "value"), State("seen", "data"),
                  State("stream-done", "data"),
                  [State(f"{cid}-channels", "value") for cid in FAST_CHARTS],
                  prevent_initial_call=True)
    def _update(_n, window_s, seen, applied, *picked):
        # applied: what this browser holds (stream-done, reported by _STREAM_JS: per chart
        # the figure it extends and its last bin per trace); seen: what the server sent
        # last (state version, window, picks, update counts), to skip an update when
        # nothing moved
        version = state.version
        seen = seen or {}
        applied = applied or {}
        r_text = replay_text(replay.status()) if replay is not None else ""
        picked = list(picked)
        shown = dict(zip(FAST_CHARTS, picked))
        holes = set(applied.get("holes") or ())
        if seen.get("v") == version and seen.get("w") == window_s and \
                seen.get("p") == picked and not holes:
            # nothing new; the link line and the guidance still age (a stale link, and a
            # guidance that no longer holds, must show)
            # one status for both: the monitor thread may publish a new one between reads,
            # and the link must not say NO DATA while the guidance shows the newer status
            now, status = time.monotonic(), state.latest_status
            g_text, g_style = guidance_parts(state, registry_of(), now, status)
            link = fg.link_view(status, now)
            return ([dash.no_update] * (len(FAST_CHARTS) + 1) + [g_text, g_style]
                    + [dash.no_update] * 2
                    + [link, dash.no_update, r_text, dash.no_update, dash.no_update, False])
        have = {cid: h for cid, h in (applied.get("charts") or {}).items() if cid not in holes}
        f = render_fast(state, window_s, registry_of(), have, time.monotonic(), shown,
                        fid=next(figure_ids), limits=limits)
        n_upd = seen.get("n", 0) + 1
        n_full = seen.get("full", 0) + sum(c.figure is not None for c in f.charts)
        nu = dash.no_update
        stream = {"n": n_upd, "range": f.x_range_s, "ids": list(FAST_CHARTS),
                  "yrange": f.y_ranges,
                  "extend": {cid: c.extend for cid, c in zip(FAST_CHARTS, f.charts)
                             if c.extend is not None}}
        return ([nu if c.figure is None else c.figure for c in f.charts]
                + [stream, f.guidance_text, f.guidance_style, f.alarm_text,
                   f.alarm_style, f.link, f"{n_upd} ({n_full} full redraws)", r_text,
                   f.clock,
                   {"v": version, "w": window_s, "p": picked, "n": n_upd, "full": n_full},
                   False])

    app.clientside_callback(_STREAM_JS, Output("stream-done", "data"), Input("stream", "data"),
                            prevent_initial_call=True)

    @app.callback([Output(i, "figure") for i in SLOW_CHARTS]
                  + [Output("events", "data"), Output("events", "tooltip_data"),
                     Output("events", "columns"), Output("seen-slow", "data"),
                     Output("busy-slow", "data", allow_duplicate=True)]
                  + [Output(f"{cid}-channels", "options") for cid in FAST_CHARTS]
                  + [Output("replay-slider", "value"), Output("slider-followed", "data")],
                  Input("go-slow", "data"), State("window", "value"),
                  State("seen-slow", "data"), prevent_initial_call=True)
    def _update_slow(_n, window_s, seen):
        version = state.version
        # the replay slider follows the position (its own seek ignores this: see _seek)
        pos = replay.status().position_ns if replay is not None else None
        slider = dash.no_update if pos is None else round(pos / 1e9, 1)
        if seen and seen[0] == version and seen[1] == window_s:
            return [dash.no_update] * (len(SLOW_CHARTS) + 4) + [False] + [dash.no_update] * len(
                FAST_CHARTS) + [slider, slider]
        chans = panel_channels(state.channels(), registry_of())
        options = [[{"label": c, "value": c} for c in chans[_PANEL[cid]]] for cid in FAST_CHARTS]
        out = cached("slow", version, window_s, render_slow)
        rows = out[-1]
        tips = [{"channels": {"value": r["all_channels"], "type": "text"}} for r in rows]
        st = state.latest_status
        cols = [{"name": c, "id": c} for c in EVENT_COLUMNS
                if c != "utc" or (st is not None and st.start_utc)]
        return out + [tips, cols, [version, window_s], False] + options + [slider, slider]

    for tick, go, busy in (("tick", "go", "busy"), ("tick-slow", "go-slow", "busy-slow")):
        app.clientside_callback(
            # busy holds when the request went out: one that failed or whose response was
            # lost must not stop the updates (and the alarm banner) for good
            """function(n, busy) {
                if (busy && Date.now() - busy < %d) {
                    return [window.dash_clientside.no_update,
                            window.dash_clientside.no_update]; }
                return [n, Date.now()];
            }""" % BUSY_TIMEOUT_MS,
            [Output(go, "data"), Output(busy, "data")],
            Input(tick, "n_intervals"), State(busy, "data"))

    if replay is not None:
        @app.callback(Output("replay-play", "children"), Input("replay-play", "n_clicks"),
                      prevent_initial_call=True)
        def _play(_n):
            (replay.resume if replay.paused else replay.pause)()
            return "Play" if replay.paused else "Pause"

        @app.callback(Output("replay-speed", "value"), Input("replay-speed", "value"),
                      prevent_initial_call=True)
        def _speed(v):
            replay.set_speed(v)
            return v

        @app.callback(Output("replay-seek-to", "value"),
                      [Input("replay-seek-to", "value"), Input("replay-slider", "value"),
                       Input("replay-back", "n_clicks"), Input("replay-fwd", "n_clicks")],
                      State("slider-followed", "data"), prevent_initial_call=True)
        def _seek(to_s, slider_s, _b, _f, followed_s):
            # followed_s: the value this browser's slider was given to follow the replay
            seek_replay(replay, dash.ctx.triggered_id, to_s=to_s, slider_s=slider_s,
                        followed_s=followed_s)
            return dash.no_update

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


#: Applies a streamed update in the browser (the JavaScript twin of :func:`apply_stream`).
#: The browser is the authority on what each chart holds: the figure it extends (``fid``,
#: from the full figure's ``layout.meta``), and the last bin of every trace. It appends
#: only bins it does not hold (an overlap is trimmed), breaks the line with a gap where a
#: stretch was skipped, and reports its holdings, from which the server sends the next
#: update; a chart redrawn from its figure prop (or never drawn) starts again from that
#: figure's ``meta``. Appending and moving the x range are one ``Plotly.update`` per chart
#: (Dash's extendData prop costs three redraws per chart).
_STREAM_JS = """function(s) {
    var nu = window.dash_clientside.no_update;
    if (!s) { return nu; }
    var out = {n: s.n, charts: {}, holes: []};
    if (!window.Plotly) { return out; }
    var gd_of = function(id) { return document.querySelector('#' + id + ' .js-plotly-plot'); };
    var lastx = function(gd, j) {
        var x = gd.data[j] && gd.data[j].x;
        return (x && x.length) ? x[x.length - 1] : null;
    };
    s.ids.forEach(function(id) {
        var gd = gd_of(id);
        if (!(gd && gd.data && gd.layout)) { return; }
        var meta = (gd.layout.meta || {}).lco;
        var h = gd._lco;
        var reset = !h || !meta || h.fid !== meta.fid || h.names.some(function(nm, j) {
            return lastx(gd, j) !== h.lastx[j]; });
        if (reset) {
            if (!meta) { return; }
            h = gd._lco = {fid: meta.fid, sig: meta.sig, names: meta.names.slice(),
                           bins: Object.assign({}, meta.bins),
                           lastx: meta.names.map(function(nm, j) { return lastx(gd, j); })};
        }
        var lay = {};
        if (s.range) { lay['xaxis.range'] = s.range; }
        if (s.yrange && s.yrange[id]) {
            lay['yaxis.range'] = s.yrange[id]; lay['yaxis.autorange'] = false; }
        var moved = Object.keys(lay).length > 0;
        var e = s.extend[id];
        if (e && e.fid === h.fid) {
            var xs = [], ys = [], idx = [], hole = false;
            e.names.forEach(function(nm, k) {
                var j = h.names.indexOf(nm);
                var have = h.bins[nm];
                if (j < 0 || have === undefined || e.to[k] <= have) { return; }
                var x = e.x[k], y = e.y[k], cut = 0;
                if (e.from[k] <= have) {        // an overlap: drop the bins it holds
                    var edge = (have + 1) * e.bin_s - 1e-6;
                    while (cut < x.length && x[cut] < edge) { cut++; }
                    x = x.slice(cut); y = y.slice(cut);
                } else if (e.from[k] > have + 1) {  // a stretch it never got: a gap
                    if (x.length) { x = [x[0]].concat(x); y = [null].concat(y); }
                    if (e.after[k] !== have) { hole = true; }
                }
                xs.push(Array.from(gd.data[j].x || []).concat(x).slice(-e.max));
                ys.push(Array.from(gd.data[j].y || []).concat(y).slice(-e.max));
                idx.push(j);
                h.bins[nm] = e.to[k];
            });
            if (idx.length) {
                Plotly.update(gd, {x: xs, y: ys}, lay, idx);
                idx.forEach(function(j) { h.lastx[j] = lastx(gd, j); });
            } else if (moved) {
                Plotly.relayout(gd, lay);
            }
            if (hole) { out.holes.push(id); }
        } else if (moved && gd._fullLayout) {
            Plotly.relayout(gd, lay);
        }
        out.charts[id] = {fid: h.fid, sig: h.sig, bins: Object.assign({}, h.bins)};
    });
    return out;
}"""

#: Smallest y span of each strip chart (its unit): a steady channel is not drawn as its
#: noise magnified. The range follows the window's data (a limit line far outside it does
#: not squash the trace; the limits are in the title).
Y_FLOORS = {"hm": 100.0, "surface": 0.2, "airframe": 0.1, "nz": 0.5}
#: What an empty strip chart says.
_EMPTY_CHART = {"hm": "no hinge-moment channel (quantity hinge_moment) in the stream",
                "surface": "no surface accelerometer (an acceleration named *surface*)",
                "airframe": "no airframe accelerometer in the stream",
                "nz": "no Nz channel (nz_g) in the stream"}


def _check_limits(limits) -> dict:
    """Limit lines per chart: ``{"hm" | "surface" | "airframe" | "nz": (low, high)}``."""
    from ..errors import ConfigError

    out = {}
    for cid, lim in (limits or {}).items():
        if cid not in FAST_CHARTS:
            raise ConfigError(f"limit for {cid!r}: the charts with limits are "
                              f"{list(FAST_CHARTS)}")
        lo, hi = (float(v) for v in lim)
        if not lo < hi:
            raise ConfigError(f"limit for {cid!r}: low {lo:g} must be below high {hi:g}")
        out[cid] = (lo, hi)
    return out


#: Which panel_channels() list each fast chart draws from.
_PANEL = {"hm": "hinge_moment", "surface": "surface", "airframe": "airframe", "nz": "nz"}

#: A request of the dashboard's not answered in this time is taken as lost (ms).
BUSY_TIMEOUT_MS = 3000

#: Redrawn at every tick (4 Hz): what the engineer watches during a test point.
FAST_CHARTS = ("hm", "surface", "airframe", "nz")
#: Redrawn once a second: flight condition, spectrogram, modal trends (and the event log).
SLOW_CHARTS = ("mach", "cas", "altitude", "spectrogram", "modal-time", "modal-nz", "modal-hm")


def _chart(state, window_s, title, names, unit, **kw):
    t_end = state.latest_ns
    since = None if t_end is None else int(t_end - window_s * 1e9)
    traces = [(ch, *state.series(ch, since)) for ch in names]
    return fg.strip_chart(title, traces, t_end_ns=t_end, window_s=window_s, unit=unit,
                          gaps=state.gaps(), marks=state.marks, **kw)


@dataclass(frozen=True)
class ChartUpdate:
    """What one strip chart needs: a full ``figure`` (its ``layout.meta["lco"]`` says what
    it holds) or an ``extend`` (``{"fid", "names", "after", "from", "to", "x", "y", "max",
    "bin_s"}``: the new complete bins per trace, for the figure ``fid``), or neither when
    nothing new is complete; ``have`` is what the browser holds once it applied this
    (``{"fid", "sig", "bins"}``), the form in which it reports its holdings back."""

    figure: dict | None
    extend: dict | None
    have: dict


@dataclass(frozen=True)
class FastRender:
    """The 4 Hz part of the dashboard (:func:`render_fast`)."""

    charts: tuple            # ChartUpdate per FAST_CHARTS
    x_range_s: list | None   # [left, right] of every strip chart
    guidance_text: str
    guidance_style: dict
    alarm_text: str
    alarm_style: dict
    link: str
    y_ranges: dict = field(default_factory=dict)  # chart id -> [low, high] (a floored range)
    clock: str = ""          # the header's time, from the same status as link and guidance

    @property
    def figures(self) -> list:
        return [c.figure for c in self.charts]


#: Points a browser keeps per streamed trace (``maxPoints``): a window's bins at up to three
#: points each (minimum, maximum, a gap), so the visible window is always complete.
def _max_points(window_s: float) -> int:
    return 3 * int(round(window_s * 1e9 / fg.bin_width_ns(window_s))) + 3


def stream_chart(state: LiveState, title: str, names, unit: str, window_s: float,
                 have: dict | None = None, fid: int | str = 0, **kw) -> ChartUpdate:
    """One strip chart as a full figure, or as the min/max bins completed since ``have``.

    ``have`` is what the browser reports it holds (``{"fid", "sig", "bins"}``: the figure
    it extends, its layout signature, the last bin per trace); the browser is the authority,
    so a bin that did not reach it is sent again, never skipped. Bins are fixed in time
    (:func:`~.figures.minmax_bins`) and only complete bins are sent, so the streamed points
    are exactly those a full redraw would draw. A redraw (figure id ``fid``) is sent when
    the layout changes (window, channels, band, gaps or marks in view, time going back) or
    the browser holds nothing this chart can extend.
    """
    names = list(names)
    t_end = state.latest_ns
    bin_ns = fg.bin_width_ns(window_s)
    window_ns = int(round(window_s * 1e9))
    if t_end is None:
        fig = fg.strip_chart(title, [(ch, [], []) for ch in names], t_end_ns=None,
                             window_s=window_s, unit=unit, max_points=None, **kw)
        fig["layout"]["meta"] = {"lco": {"fid": fid, "sig": None, "names": names, "bins": {}}}
        return ChartUpdate(fig, None, {"fid": fid, "sig": None, "bins": {}})
    left = t_end - window_ns
    gaps = [g for g in state.gaps() if g[1] >= left]
    marks = [m for m in state.marks if m.t_ns >= left]
    sig = repr((state.epoch, window_s, names, kw, gaps, [(m.t_ns, m.label) for m in marks]))
    first = left // bin_ns
    bins = dict((have or {}).get("bins") or {})
    stream = have is not None and have.get("sig") == sig and set(names) <= set(bins)
    held = {ch: int(bins[ch]) for ch in names} if stream else {}
    xs, ys, froms, tos, traces = [], [], [], [], []
    for ch in names:
        # a channel more than a window behind (a group that stalled) goes on from the
        # window's start (the browser breaks its line there): the others keep streaming
        after = max(held[ch], first - 1) if stream else first - 1
        t, y = state.series(ch, since_ns=(after + 1) * bin_ns)
        last = after if len(t) == 0 else max(after, int(t[-1] // bin_ns) - 1)
        td, yd = fg.minmax_bins(t, y, bin_ns, after + 1, last)
        bins[ch] = last
        froms.append(after + 1)
        tos.append(last)
        xs.append(np.round(td / 1e9, 4))
        ys.append(yd)
        traces.append((ch, td, yd))
    out_have = {"fid": fid if not stream else have.get("fid"), "sig": sig,
                "bins": {ch: bins[ch] for ch in names}}
    if not stream:
        fig = fg.strip_chart(title, traces, t_end_ns=t_end, window_s=window_s, unit=unit,
                             gaps=gaps, marks=marks, max_points=None, **kw)
        fig["layout"]["meta"] = {"lco": {"fid": fid, "sig": sig, "names": names,
                                         "bins": out_have["bins"]}}
        return ChartUpdate(fig, None, out_have)
    if not any(len(x) for x in xs):
        return ChartUpdate(None, None, out_have)
    return ChartUpdate(None, {"fid": have.get("fid"), "names": names,
                              "after": [held[ch] for ch in names], "from": froms, "to": tos,
                              "x": xs, "y": ys, "max": _max_points(window_s),
                              "bin_s": bin_ns / 1e9}, out_have)


def apply_stream(held: dict, figure: dict | None, extend: dict | None) -> dict:
    """What the browser does with one chart's update (the reference of ``_STREAM_JS``, for
    tests): ``held`` is ``{"fid", "sig", "names", "bins", "x", "y"}`` (the traces it draws)
    and is returned updated, with ``"hole"`` set when bins it never got were skipped (the
    line is broken there with a NaN and the chart is redrawn at the next update)."""
    if figure is not None:
        meta = figure["layout"]["meta"]["lco"]
        n = len(meta["names"])
        return {"fid": meta["fid"], "sig": meta["sig"], "names": list(meta["names"]),
                "bins": dict(meta["bins"]), "hole": False,
                "x": [list(d["x"]) for d in figure["data"][:n]],
                "y": [list(d["y"]) for d in figure["data"][:n]]}
    held = dict(held, hole=False)
    if extend is None or extend["fid"] != held["fid"]:
        return held
    held["x"], held["y"], held["bins"] = list(held["x"]), list(held["y"]), dict(held["bins"])
    for k, nm in enumerate(extend["names"]):
        if nm not in held["names"] or nm not in held["bins"]:
            continue  # as the browser does: a trace it does not draw
        j = held["names"].index(nm)
        have, frm, to = held["bins"][nm], extend["from"][k], extend["to"][k]
        x, y = list(extend["x"][k]), list(extend["y"][k])
        if to <= have:
            continue
        if frm <= have:  # overlap: drop the bins it holds already
            edge = (have + 1) * extend["bin_s"]
            cut = next((i for i, v in enumerate(x) if v >= edge - 1e-6), len(x))
            x, y = x[cut:], y[cut:]
        elif frm > have + 1:  # a stretch it never got: break the line, redraw later
            if x:
                x, y = [x[0]] + x, [float("nan")] + y
            held["hole"] = held["hole"] or extend["after"][k] != have
        held["x"][j] = (held["x"][j] + x)[-extend["max"]:]
        held["y"][j] = (held["y"][j] + y)[-extend["max"]:]
        held["bins"][nm] = to
    return held


def shown_channels(all_names, picked=None) -> list[str]:
    """The channels a strip chart draws: those the operator picked (still present), else
    the first MAX_TRACES (every channel is still watched by the detectors)."""
    if picked:
        return [c for c in picked if c in all_names]
    return list(all_names)[:MAX_TRACES]


def render_fast(state: LiveState, window_s: float, registry,
                have: dict | None = None, now_s: float | None = None,
                shown: dict | None = None, fid: int | str = 0,
                limits: dict | None = None) -> FastRender:
    """Strip charts of FAST_CHARTS (full, or streamed from what the browser ``have``s: chart
    id -> :attr:`ChartUpdate.have`), guidance, alarm and link health (``now_s``: the
    monitor's ``time.monotonic()``, for the age of the latest data): a pure function of its
    arguments, testable without a browser."""
    have = have or {}
    chans = panel_channels(state.channels(), registry)
    hm = chans["hinge_moment"]
    status = state.latest_status
    g = status.guidance.get(hm[0]) if status is not None and hm else None
    band = (g.offset_nm, g.band_nm) if g is not None else None  # in the gauge's units
    hm_kw = {}
    if band:
        # rounded: the band moves with each ground-zero estimate, a redraw needs a real move
        zero, half = float(f"{band[0]:.4g}"), float(f"{band[1]:.4g}")
        hm_kw = {"zero": zero, "band": (zero - half, zero + half)}
    shown = shown or {}
    limits = limits or {}
    titles = {"hm": "Hinge moment", "surface": "Surface accelerations",
              "airframe": "Airframe accelerations", "nz": "Nz"}
    t_end = state.latest_ns
    charts, y_ranges = [], {}
    for cid in FAST_CHARTS:
        every = chans[_PANEL[cid]]
        names = shown_channels(every, shown.get(cid))
        title = titles[cid] + (f" ({len(names)} of {len(every)} shown)"
                               if len(names) < len(every) else "")
        kw = dict(hm_kw if cid == "hm" else {}, height=CHART_HEIGHTS[cid],
                  empty=_EMPTY_CHART[cid])
        if cid in limits:
            kw["limits"] = lo, hi = tuple(limits[cid])
            title += f" | limits {lo:g} / {hi:g} {'N·m' if cid == 'hm' else 'g'}"
        floor = Y_FLOORS.get(cid)
        if floor is not None and t_end is not None and names:
            # a steady channel is not drawn as its noise magnified; the range follows the
            # window's data (in every update, as the x range does)
            since = int(t_end - window_s * 1e9)
            ext = [e for e in (state.extent(ch, since) for ch in names) if e is not None]
            y_ranges[cid] = fg.y_range(np.ravel(ext), floor) if ext else None
        charts.append(stream_chart(state, title, names, "N·m" if cid == "hm" else "g",
                                   window_s, have.get(cid), fid=f"{fid}.{cid}", **kw))
        if charts[-1].figure is not None and y_ranges.get(cid):
            charts[-1].figure["layout"]["yaxis"].update(range=y_ranges[cid], autorange=False)
    charts = tuple(charts)
    x_range = None if t_end is None else [round(t_end / 1e9 - window_s, 4),
                                          round(t_end / 1e9, 4)]
    # (the status read once, above: guidance and link describe the same moment)
    g_text, g_style = guidance_parts(state, registry, now_s, status)
    av = fg.alarm_view(state.alarm)
    a_style = dict(_BANNER) if av.visible else {"display": "none"}
    return FastRender(charts, x_range, g_text, g_style, av.text, a_style,
                      fg.link_view(status, now_s), {k: v for k, v in y_ranges.items() if v},
                      fg.clock_text(status, t_end))


def guidance_parts(state: LiveState, registry, now_s: float | None,
                   status) -> tuple[str, dict]:
    """The guidance bar's text and style now: it ages with the wall clock (stale past
    :data:`~.figures.STALE_AFTER_S` without data), so it is drawn at every tick, also when
    nothing new has arrived. ``status``: the monitor status to describe (None: none yet),
    the one read for the link line, so the two agree."""
    hm = panel_channels(state.channels(), registry)["hinge_moment"]
    g = status.guidance.get(hm[0]) if status is not None and hm else None
    age = (now_s - status.arrival_wall_s) if (status is not None and now_s is not None
                                               and status.arrival_wall_s) else None
    gv = fg.guidance_view(g, age, ended=status is not None and status.ended)
    return gv.text, {"fontSize": "19px", "padding": "6px 8px", "color": "white",
                     "background": gv.colour, "borderRadius": "4px", "margin": "4px 0"}


def render_slow(state: LiveState, window_s: float, registry) -> list:
    """Figures of SLOW_CHARTS and the event-log rows; an empty panel says why."""
    chans = panel_channels(state.channels(), registry)
    status = state.latest_status
    figs = [_chart(state, window_s, "Mach", chans["mach"], "Mach number", y_floor=0.02,
                   empty="no Mach channel (mach) in the stream"),
            _chart(state, window_s, "CAS", chans["cas"], "kt", y_floor=10.0,
                   empty="no calibrated airspeed channel (cas_kt) in the stream"),
            _chart(state, window_s, "Altitude", chans["altitude"], "ft", y_floor=200.0,
                   empty="no altitude channel (altitude_ft) in the stream")]
    t_end = state.latest_ns
    since = None if t_end is None else int(t_end - window_s * 1e9)
    surf = chans["surface"][:1]
    if surf:
        t, y = state.series(surf[0], since)
        rate = 1e9 / max(float(t[1] - t[0]), 1.0) if len(t) > 1 else 1.0
        figs.append(fg.spectrogram_figure(t, y, rate, title=f"Spectrogram of {surf[0]}"))
    else:
        figs.append(fg.spectrogram_figure([0], [0.0], 1.0, title="Spectrogram",
                                          empty="no surface accelerometer in the stream"))
    hm = (chans["hinge_moment"] or [None])[0]
    est = _modal_rows(state, hm)
    g = status.guidance.get(hm) if status is not None and hm else None
    if g is not None and g.offset_known:  # from the gauge's zero measured on the ground
        est = [r[:2] + (r[2] - g.offset_nm,) + r[3:] for r in est]
    if status is not None and not status.modal_configured:
        why = ("modal tracking is off: give the monitor a [modal] section with --config "
               "(docs/detectors.md)")
    elif status is not None and not status.modal_running:
        why = "modal tracking is configured but has no accelerometer to track"
    else:
        why = "no modal estimate yet (each needs window_s of data)"
    figs.append(fg.modal_trend_figure([(r[0], *r[3:]) for r in est], x="time", empty=why,
                                      title="Modal frequency and damping against time"))
    figs.append(fg.modal_trend_figure([(r[1], *r[3:]) for r in est if r[1] == r[1]], x="nz",
                                      title="... against Nz", empty=why))
    figs.append(fg.modal_trend_figure([(r[2], *r[3:]) for r in est if r[2] == r[2]],
                                      x="hinge_moment", title="... against hinge moment",
                                      empty=why))
    utc_at = None
    if status is not None and status.start_utc:
        from ..metadata import FlightMetadata

        utc_at = FlightMetadata("clock", start_utc=status.start_utc).utc_at
    return figs + [fg.event_rows(state.event_list(), utc_at=utc_at)]


def render(state: LiveState, window_s: float, registry) -> list:
    """Everything the dashboard draws as full figures and texts (fast and slow parts)."""
    f = render_fast(state, window_s, registry)
    return f.figures + [f.guidance_text, f.guidance_style, f.alarm_text, f.alarm_style,
                        f.link] + render_slow(state, window_s, registry)


def _mean_before(t_ns: np.ndarray, y: np.ndarray, at_ns, span_ns: int) -> np.ndarray:
    """Mean of the finite samples of ``y`` in ``[at - span, at)`` for each ``at`` (NaN where
    none): the static hinge moment under a modal estimate, without its oscillation."""
    ok = np.isfinite(y)
    cs = np.concatenate([[0.0], np.cumsum(np.where(ok, y, 0.0))])
    cn = np.concatenate([[0], np.cumsum(ok)])
    at = np.asarray(at_ns, dtype=np.int64)
    i0 = np.searchsorted(t_ns, at - span_ns)
    i1 = np.searchsorted(t_ns, at)
    n = cn[i1] - cn[i0]
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, (cs[i1] - cs[i0]) / np.maximum(n, 1), np.nan)


def _modal_rows(state: LiveState, hm_channel: str | None = None) -> list[tuple]:
    """(t_s, Nz at t, mean hinge moment over the second before t, mode, f, sigma_f, zeta,
    sigma_zeta) of each modal estimate event held."""
    est = []
    for e in state.event_list():
        if e.kind.value != "modal_estimate":
            continue
        f = next((v for v in e.values if v.name == "frequency"), None)
        z = next((v for v in e.values if v.name == "damping_ratio"), None)
        if f is not None and z is not None:
            est.append((e, f, z))
    if not est:
        return []
    at = [e.t_ns for e, _, _ in est]
    t_nz, nz = state.series("nz_g")
    nz_at = np.interp(at, t_nz, nz) if len(t_nz) else np.full(len(at), np.nan)
    if hm_channel is not None:
        t_hm, hm = state.series(hm_channel)
        hm_at = _mean_before(t_hm, hm, at, 1_000_000_000)
    else:
        hm_at = np.full(len(at), np.nan)
    return [(e.t_ns / 1e9, float(n), float(h), e.message.split(":")[0], f.value,
             f.sigma or 0.0, z.value, z.sigma or 0.0)
            for (e, f, z), n, h in zip(est, nz_at, hm_at)]


def serve_dashboard(app: dash.Dash, host: str = "127.0.0.1", port: int = 8050,
                    allowed_hosts=()):
    """Serve ``app`` on a background thread; returns ``(thread, url)``.

    The port is bound here, before the thread starts: a port in use (an old monitor still
    serving) is a :class:`~telemetry_tools.errors.TransportError` at start, never a
    dashboard that silently is not there. Only requests addressed to this server are
    answered (``Host``: localhost, an IP literal or one of ``allowed_hosts``; else 403),
    and malformed ones get a 4xx without a traceback (see ``_http``).
    """
    from werkzeug.serving import make_server

    from ..errors import TransportError
    from ._http import HostGuard, install_error_handlers

    logging.getLogger("werkzeug").setLevel(logging.WARNING)
    try:
        server = make_server(host, int(port), app.server, threaded=True)
    except (OSError, SystemExit) as exc:  # werkzeug exits on a port in use
        why = exc if isinstance(exc, OSError) else "address already in use"
        raise TransportError(f"dashboard {host}:{port}: cannot serve there ({why}); "
                             f"is another monitor running? give another with --dashboard "
                             f"HOST:PORT") from None
    install_error_handlers(app.server)
    app.server.wsgi_app = HostGuard(app.server.wsgi_app, server.server_port,
                                    (*allowed_hosts, host))
    th = threading.Thread(target=server.serve_forever, name="dashboard", daemon=True)
    th.start()
    return th, f"http://{host}:{server.server_port}/"
