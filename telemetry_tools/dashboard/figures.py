"""Pure figure and panel builders of the dashboard: data in, plotly figures or small view
records out; no Dash, no state, testable without a browser.

Strip charts are decimated by min/max on bins fixed in time (:func:`minmax_bins`), so no
peak is lost on screen whatever the zoom: an LCO's envelope and a single spike both survive.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal

__all__ = ["minmax_bins", "bin_width_ns", "strip_chart", "GuidanceView", "guidance_view",
           "AlarmView", "alarm_view", "spectrogram_figure", "modal_trend_figure", "event_rows",
           "link_view", "MAX_POINTS", "STALE_AFTER_S", "y_range", "empty_note", "clock_text"]

#: Points per trace sent to the browser: a min/max pair per pixel column of a 1000-px chart
#: (software-rendered SVG in a headless browser keeps 4 Hz with this, not with 2000).
MAX_POINTS = 1000


def bin_width_ns(window_s: float, max_points: int = MAX_POINTS) -> int:
    """Width of the min/max bins of a strip chart showing ``window_s`` in ``max_points``."""
    return max(1, int(round(window_s * 1e9 / max(1, max_points // 2))))


def minmax_bins(t_ns: np.ndarray, y: np.ndarray, bin_ns: int, first_bin: int | None = None,
                last_bin: int | None = None):
    """Min/max decimation on bins fixed in time (bin ``k`` is ``[k, k + 1) * bin_ns``).

    Each bin from ``first_bin`` to ``last_bin`` (inclusive; None: unbounded) keeps its
    minimum and maximum sample, in time order, and its first NaN sample (a gap) so that the
    line breaks there. Because the bins do not move with the data, decimating a record in
    pieces gives exactly the points of decimating it whole: the dashboard streams the new
    complete bins with ``extendData`` instead of redrawing the window.

    Returns ``(t_ns, y)``.
    """
    t = np.asarray(t_ns, dtype=np.int64)
    y = np.asarray(y, dtype=float)
    b = t // bin_ns
    keep = np.ones(len(t), dtype=bool)
    if first_bin is not None:
        keep &= b >= first_bin
    if last_bin is not None:
        keep &= b <= last_bin
    if not keep.all():
        t, y, b = t[keep], y[keep], b[keep]
    n = len(t)
    if n == 0:
        return t, y
    starts = np.flatnonzero(np.concatenate([[True], b[1:] != b[:-1]]))  # t is sorted
    sizes = np.diff(np.concatenate([starts, [n]]))
    nan = np.isnan(y)
    pos = np.arange(n)

    def first_where(hit):  # index of each bin's first True (n when none)
        return np.minimum.reduceat(np.where(hit, pos, n), starts)

    lo = np.where(nan, np.inf, y)
    hi = np.where(nan, -np.inf, y)
    i_min = first_where(lo == np.repeat(np.minimum.reduceat(lo, starts), sizes))
    i_max = first_where(hi == np.repeat(np.maximum.reduceat(hi, starts), sizes))
    i_nan = first_where(nan)
    has = ~np.logical_and.reduceat(nan, starts)
    idx = np.unique(np.concatenate([i_min[has], i_max[has], i_nan[i_nan < n]]))
    return t[idx], y[idx]


def y_range(values, floor: float, pad: float = 0.05) -> list | None:
    """A y range over the finite ``values`` at least ``floor`` wide (centred on them), so a
    steady channel is not drawn as its noise magnified (Mach 0.598-0.602); None when
    there is nothing to range."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return None
    lo, hi = float(v.min()), float(v.max())
    span = max(hi - lo, floor)
    mid = 0.5 * (lo + hi)
    return [round(mid - span * (0.5 + pad), 6), round(mid + span * (0.5 + pad), 6)]


def empty_note(text: str) -> dict:
    """An annotation in the middle of a panel saying why it is empty."""
    return {"xref": "paper", "yref": "paper", "x": 0.5, "y": 0.5, "showarrow": False,
            "text": text, "font": {"size": 13, "color": "#6c757d"}}


def strip_chart(title: str, traces, *, t_end_ns: int | None, window_s: float, unit: str,
                band: tuple[float, float] | None = None, zero: float | None = None,
                gaps=(), marks=(), max_points: int | None = MAX_POINTS,
                limits: tuple[float, float] | None = None, y_floor: float | None = None,
                height: int = 210, empty: str | None = None) -> dict:
    """A strip chart of the last ``window_s`` seconds, as a plotly figure dict (plain
    dicts: building ``graph_objects`` with validation costs more than the data at 4 Hz).

    Parameters
    ----------
    traces : iterable of (name, t_ns, values)
    t_end_ns : int or None
        Right edge (latest data); None: nothing yet.
    band : (low, high), optional
        Shaded band (the hinge moment's near-zero band).
    zero : float, optional
        A dashed zero line (the gauge's zero).
    gaps : iterable of (t0_ns, t1_ns)
        Data gaps, hatched.
    marks : iterable of Mark
        Operator's test-point marks, as labelled vertical lines.
    max_points : int or None
        Points per trace for the window, as :func:`minmax_bins` pairs (a gap adds one);
        None: the traces come decimated.
    limits : (low, high), optional
        Limit lines (the test card's limits), red and dashed.
    y_floor : float, optional
        Smallest y span drawn (see :func:`y_range`).
    height : int
        Pixels.
    empty : str, optional
        Why the chart has no trace (shown in it when it has none).
    """
    traces = list(traces)
    data, shapes, notes = [], [], []
    x0 = None if t_end_ns is None else (t_end_ns / 1e9 - window_s)
    for name, t_ns, y in traces:
        t_ns = np.asarray(t_ns)
        y = np.asarray(y, dtype=float)
        if x0 is not None and len(t_ns):
            keep = t_ns >= (x0 * 1e9)
            t_ns, y = t_ns[keep], y[keep]
        td, yd = (t_ns, y) if max_points is None else minmax_bins(
            t_ns, y, bin_width_ns(window_s, max_points))
        data.append({"type": "scatter", "mode": "lines", "name": name, "line": {"width": 1},
                     "x": np.round(np.asarray(td) / 1e9, 4), "y": yd, "connectgaps": False})
    if band is not None:
        shapes.append({"type": "rect", "xref": "paper", "x0": 0, "x1": 1, "y0": band[0],
                       "y1": band[1], "fillcolor": "rgba(46, 160, 67, 0.18)",
                       "line": {"width": 0}, "layer": "below"})
        notes.append({"xref": "paper", "x": 0.0, "y": band[1], "text": "near-zero band",
                      "showarrow": False, "xanchor": "left", "yanchor": "bottom",
                      "font": {"size": 10, "color": "#2e7d32"}})
    if zero is not None:
        shapes.append({"type": "line", "xref": "paper", "x0": 0, "x1": 1, "y0": zero,
                       "y1": zero, "line": {"dash": "dash", "width": 1,
                                            "color": "rgba(0,0,0,0.5)"}})
    if limits is not None:
        for v in limits:
            shapes.append({"type": "line", "xref": "paper", "x0": 0, "x1": 1, "y0": v,
                           "y1": v, "line": {"dash": "dash", "width": 1.5, "color": "#dc3545"}})
        notes.append({"xref": "paper", "x": 1.0, "y": limits[1], "text": "limit",
                      "showarrow": False, "xanchor": "right", "yanchor": "bottom",
                      "font": {"size": 10, "color": "#dc3545"}})
    if empty and not traces:
        notes.append(empty_note(empty))
    hatched = False
    for g0, g1 in gaps:
        if x0 is None or g1 / 1e9 >= x0:
            # hatched: a patterned polygon on a hidden 0..1 axis spanning the plot height
            a, b = g0 / 1e9, g1 / 1e9
            data.append({"type": "scatter", "x": [a, b, b, a, a], "y": [0, 0, 1, 1, 0],
                         "yaxis": "y2", "fill": "toself", "mode": "lines",
                         "line": {"width": 0}, "fillcolor": "rgba(120,120,120,0.25)",
                         "fillpattern": {"shape": "/", "fgcolor": "#555"},
                         "name": "data gap", "showlegend": False, "hoverinfo": "name"})
            hatched = True
    for m in marks:
        if x0 is None or m.t_ns / 1e9 >= x0:
            shapes.append({"type": "line", "yref": "paper", "y0": 0, "y1": 1,
                           "x0": m.t_ns / 1e9, "x1": m.t_ns / 1e9,
                           "line": {"color": "#6f42c1", "width": 1}})
            notes.append({"yref": "paper", "y": 1, "x": m.t_ns / 1e9, "text": m.label,
                          "showarrow": False, "xanchor": "left", "font": {"size": 10}})
    yaxis = {"title": {"text": unit}}
    if y_floor is not None:
        yr = y_range(np.concatenate([np.asarray(d["y"], dtype=float) for d in data]
                                    + [np.zeros(0)]), y_floor)
        if yr is not None:
            yaxis.update(range=yr, autorange=False)
    layout = {"title": {"text": title, "x": 0.01, "font": {"size": 13}},
              "margin": {"l": 50, "r": 10, "t": 26, "b": 24}, "height": height,
              "uirevision": title, "showlegend": len(traces) > 1,
              "legend": {"orientation": "h", "y": 1.18, "x": 0.35},
              "xaxis": {"range": None if x0 is None else [x0, t_end_ns / 1e9]},
              "yaxis": yaxis, "shapes": shapes, "annotations": notes}
    if hatched:
        layout["yaxis2"] = {"overlaying": "y", "range": [0, 1], "visible": False,
                            "fixedrange": True}
    return {"data": data, "layout": layout}


#: Seconds without data after which the guidance is shown as stale (a ground station
#: must never show an old ZERO LOAD as if it were now).
STALE_AFTER_S = 1.0


@dataclass(frozen=True)
class GuidanceView:
    """What the hinge-moment indicator shows the pilot's controller."""

    state: str  # "ZERO LOAD", "TOO FAST", "APPROACHING", "MOVING AWAY", "NO DATA", "STALE"
    distance_nm: float  # to zero, signed
    rate_nm_per_s: float
    time_to_zero_s: float
    text: str
    colour: str


def guidance_view(g, age_s: float | None = None, ended: bool = False) -> GuidanceView:
    """From a :class:`~telemetry_tools.zero_crossing.Guidance` (or None). ``age_s``: wall
    seconds since the latest data arrived; past :data:`STALE_AFTER_S` (or once the stream
    has ``ended``) the guidance is STALE and says what it last was, and when."""
    if g is None:
        return GuidanceView("NO DATA", math.nan, math.nan, math.inf, "no hinge-moment data",
                            "#6c757d")
    if ended or (age_s is not None and age_s > STALE_AFTER_S):
        last = guidance_view(g)
        why = "STREAM ENDED" if ended else f"NO DATA for {age_s:.0f} s"
        return GuidanceView("STALE", last.distance_nm, math.nan, math.inf,
                            f"{why} | last guidance, at t = {g.t_ns / 1e9:.1f} s: "
                            f"{last.text}", "#495057")
    approaching = math.isfinite(g.time_to_zero_s)
    if g.in_band:
        state, colour = "ZERO LOAD", "#198754"
    elif g.too_fast and approaching:
        state, colour = "TOO FAST", "#dc3545"
    elif approaching:
        state, colour = "APPROACHING", "#0d6efd"
    else:
        state, colour = "MOVING AWAY", "#6c757d"
    ttz = f"{g.time_to_zero_s:.1f} s" if approaching else "-"
    # inside the band but beyond its edge: the detector's hysteresis keeps it in
    edge = " (hysteresis)" if g.in_band and abs(g.hinge_moment_nm) > g.band_nm else ""
    text = (f"{state} | {g.hinge_moment_nm:+.0f} N·m from zero{edge}, band "
            f"±{g.band_nm:.0f} | rate {g.rate_nm_per_s:+.0f} N·m/s | time to zero {ttz}"
            + ("" if g.offset_known else " | zero not measured on ground"))
    return GuidanceView(state, g.hinge_moment_nm, g.rate_nm_per_s, g.time_to_zero_s, text,
                        colour)


@dataclass(frozen=True)
class AlarmView:
    """The LCO banner: shown until acknowledged."""

    visible: bool
    text: str


def alarm_view(alarm) -> AlarmView:
    """From a :class:`~telemetry_tools.live_state.Alarm` (or None)."""
    if alarm is None or alarm.acknowledged:
        return AlarmView(False, "")
    e = alarm.event
    f = next((v.value for v in e.values if v.name == "frequency"), math.nan)
    a = next((v.value for v in e.values if v.name == "amplitude"), math.nan)
    where = ""
    if any(v.name == "in_zero_band" for v in e.values):
        inside = next(v.value for v in e.values if v.name == "in_zero_band") > 0.5
        where = " | surface UNLOADED (near-zero hinge moment)" if inside else ""
    what = "DIVERGENT OSCILLATION" if any(v.name == "divergent" and v.value > 0.5
                                          for v in e.values) else "LCO"
    on = e.channels[0] if e.channels else "?"
    if len(e.channels) > 1:
        on += f" (+{len(e.channels) - 1} more)"
    return AlarmView(True, f"KNOCK IT OFF - {what} {f:.2f} Hz, {a:.2f} g on {on} at "
                           f"t = {e.t_ns / 1e9:.1f} s{where}")


def spectrogram_figure(t_ns: np.ndarray, y: np.ndarray, rate_hz: float, *, title: str,
                       f_max_hz: float = 60.0, segment_s: float = 1.0,
                       empty: str | None = None) -> dict:
    """Spectrogram (dB) of one channel: 1 s Hann segments, half overlap; an empty one says
    why (``empty``, or that it waits for data)."""
    data = []
    y = np.asarray(y, dtype=float)
    nper = int(segment_s * rate_hz)
    ok = np.isfinite(y)
    if nper >= 4 and ok.sum() >= 2 * nper:
        y = np.where(ok, y, 0.0)
        f, tt, S = signal.spectrogram(y - np.mean(y), fs=rate_hz, nperseg=nper,
                                      noverlap=nper // 2, window="hann")
        sel = f <= f_max_hz
        data.append({"type": "heatmap", "x": np.round(t_ns[0] / 1e9 + tt, 3), "y": f[sel],
                     "z": np.round(10 * np.log10(S[sel] + 1e-20), 1), "colorscale": "Viridis",
                     "colorbar": {"title": {"text": "dB"}}})
    notes = [] if data else [empty_note(empty or f"waiting for {2 * segment_s:g} s of data")]
    return {"data": data, "layout": {"title": {"text": title, "x": 0.01, "font": {"size": 13}},
                                     "height": 230, "uirevision": title,
                                     "margin": {"l": 50, "r": 10, "t": 30, "b": 30},
                                     "yaxis": {"title": {"text": "Hz"}},
                                     "xaxis": {"title": {"text": "t (s)"}},
                                     "annotations": notes}}


def modal_trend_figure(estimates, *, x: str = "time", title: str,
                       empty: str = "no modal estimate yet") -> dict:
    """Frequency and damping of each mode with 1-sigma error bars, side by side, against
    time or a flight value. ``estimates``: iterable of (x value, mode, f, sigma_f, zeta,
    sigma_zeta); with none, the panel says ``empty`` (why) instead of dummy axes."""
    by_mode: dict[str, list] = {}
    for row in estimates:
        by_mode.setdefault(row[1], []).append(row)
    data = []
    for mode, rows in sorted(by_mode.items()):
        rows.sort(key=lambda r: r[0])
        xs = [r[0] for r in rows]
        for axis, (k, ks, scale) in (("", (2, 3, 1.0)), ("2", (4, 5, 100.0))):
            data.append({"type": "scatter", "mode": "markers+lines", "name": mode,
                         "legendgroup": mode, "showlegend": axis == "", "x": xs,
                         "y": [r[k] * scale for r in rows], "xaxis": f"x{axis}",
                         "yaxis": f"y{axis}",
                         "error_y": {"type": "data", "array": [r[ks] * scale for r in rows],
                                     "visible": True}})
    xt = {"time": "t (s)", "nz": "Nz (g)", "hinge_moment": "hinge moment (N·m)"}.get(x, x)
    if not data:
        return {"data": [], "layout": {
            "title": {"text": title, "x": 0.01, "font": {"size": 13}}, "height": 120,
            "margin": {"l": 20, "r": 10, "t": 40, "b": 10}, "uirevision": title,
            "xaxis": {"visible": False}, "yaxis": {"visible": False},
            "annotations": [empty_note(empty)]}}
    return {"data": data, "layout": {
        "title": {"text": title, "x": 0.01, "font": {"size": 13}}, "height": 250,
        "margin": {"l": 50, "r": 10, "t": 50, "b": 40}, "uirevision": title,
        "xaxis": {"domain": [0, 0.45], "title": {"text": xt}},
        "xaxis2": {"domain": [0.55, 1], "title": {"text": xt}, "anchor": "y2"},
        "yaxis": {"title": {"text": "frequency (Hz)"}},
        "yaxis2": {"title": {"text": "damping (%)"}, "anchor": "x2"}}}


def event_rows(events, kinds=None, utc_at=None) -> list[dict]:
    """Rows of the event log table, newest (by data time) first, optionally only some
    kinds; ``utc_at(t_ns)`` gives the time of day (a datetime) where it is known."""
    rows = []
    for e in sorted(events, key=lambda e: e.t_ns, reverse=True):
        if kinds and e.kind.value not in kinds:
            continue
        utc = utc_at(e.t_ns) if utc_at is not None else None
        chans = e.channels[0] if e.channels else ""
        if len(e.channels) > 1:
            chans += f" +{len(e.channels) - 1}"
        rows.append({"t_s": round(e.t_ns / 1e9, 3),
                     "utc": utc.strftime("%H:%M:%S.%f")[:-4] if utc is not None else "",
                     "severity": e.severity.name, "kind": e.kind.value,
                     "channels": chans, "message": e.message,
                     "all_channels": ", ".join(e.channels)})
    return rows


def clock_text(status, t_ns: int | None) -> str:
    """The header's time: UTC time of day of the latest data where the source gives it,
    and the data time."""
    if t_ns is None:
        return "t = - (no data yet)"
    utc = None
    if status is not None and status.start_utc:
        from ..metadata import FlightMetadata

        utc = FlightMetadata("clock", start_utc=status.start_utc).utc_at(t_ns)
    t = f"t = {t_ns / 1e9:.1f} s"
    if utc is None:
        return f"{t} (no UTC in the source)"
    return f"UTC {utc.strftime('%H:%M:%S.%f')[:-5]} ({status.start_utc_from}) | {t}"


def link_view(status, now_s: float | None = None) -> str:
    """One line of link health from a :class:`MonitorStatus` (or None): packets, the link
    delay above its floor, and the age of the latest data when ``now_s`` (the monitor's
    ``time.monotonic()``) is given and it is over half a second (a stale link)."""
    if status is None:
        return "waiting for data"
    parts = [f"{status.n_blocks} blocks"]
    if now_s is not None and status.arrival_wall_s and now_s - status.arrival_wall_s > 0.5:
        parts.insert(0, f"NO DATA for {now_s - status.arrival_wall_s:.1f} s")
    if getattr(status, "recording_error", None):
        parts.insert(0, f"RECORDING FAILED ({status.recording_error}): "
                        f"{status.unrecorded_samples} samples not recorded")
    link = status.link
    if link is not None:
        parts.append(f"packets {link.delivered} delivered, {link.lost} lost, {link.late} late, "
                     f"{link.rejected} rejected"
                     + (f", {link.held_apart} held apart" if link.held_apart else ""))
    parts.append(f"delay +{1e3 * status.delay_s:.0f} ms over its floor "
                 f"(95th +{1e3 * status.delay_p95_s:.0f} ms)")
    for name, (b, e) in status.sink_drops.items():
        if b or e:
            parts.append(f"{name} dropped {b} blocks / {e} events")
    return " | ".join(parts)
