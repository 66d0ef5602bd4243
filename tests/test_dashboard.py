"""Dashboard without a browser: the pure figure builders, the live state (alarm latch,
marks, series with gaps) and the render functions the callbacks return."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("dash")

from simulator import load_scenario  # noqa: E402
from telemetry_tools import Block  # noqa: E402
from telemetry_tools.dashboard import figures as fg  # noqa: E402
from telemetry_tools.dashboard.app import (FAST_CHARTS, SLOW_CHARTS,  # noqa: E402
                                           apply_stream, build_app, panel_channels,
                                           render_fast, render_slow, stream_chart)
from telemetry_tools.events import Event, EventKind, Quantity, Severity  # noqa: E402
from telemetry_tools.live_state import LiveState, MonitorStatus  # noqa: E402
from telemetry_tools.monitor import Monitor  # noqa: E402
from telemetry_tools.sources import SimulatorSource  # noqa: E402
from telemetry_tools.zero_crossing import Guidance  # noqa: E402


def test_minmax_bins_never_lose_a_peak_or_a_gap():
    rng = np.random.default_rng(15)
    t = np.arange(200_000) * 500_000
    y = 0.01 * rng.standard_normal(len(t))
    y[123_457] = 5.0      # one spike
    y[50_000] = -4.0
    y[150_000:150_010] = np.nan  # a gap
    bin_ns = fg.bin_width_ns(100.0, 1000)  # the 100 s record on a 1000-point chart
    td, yd = fg.minmax_bins(t, y, bin_ns)
    assert len(yd) <= 1000 + 1  # min and max per bin, one more for the gap
    assert np.nanmax(yd) == 5.0 and np.nanmin(yd) == -4.0
    assert np.isnan(yd).sum() == 1 and np.all(np.diff(td) > 0)
    # each bin's extremes are those of the raw samples in it
    k = bin_ns // 500_000  # samples per bin
    for b in (0, 123, 400):
        seg = y[b * k:(b + 1) * k]
        sel = (td >= t[b * k]) & (td < t[b * k] + bin_ns)
        assert np.nanmax(yd[sel]) == np.nanmax(seg) and np.nanmin(yd[sel]) == np.nanmin(seg)
    short_t, short_y = fg.minmax_bins(t[:500], y[:500], 500_000)  # a sample per bin: all kept
    assert np.array_equal(short_y, y[:500])


def _bins_by_loop(t, y, bin_ns):
    """Reference for minmax_bins: each bin's first minimum, first maximum and first NaN."""
    keep = []
    b = t // bin_ns
    for k in np.unique(b):
        i = np.flatnonzero(b == k)
        seg = y[i]
        ok = ~np.isnan(seg)
        if ok.any():
            keep += [i[ok][np.argmin(seg[ok])], i[ok][np.argmax(seg[ok])]]
        if (~ok).any():
            keep.append(i[~ok][0])
    keep = np.unique(keep)
    return t[keep], y[keep]


def test_fixed_bins_match_a_loop_and_decimating_in_pieces_equals_whole():
    rng = np.random.default_rng(21)
    t = np.cumsum(rng.integers(400_000, 600_000, 30_000))   # jittered 2 kHz
    y = rng.standard_normal(len(t))
    y[rng.integers(0, len(t), 40)] = np.nan
    y[7_000] = 9.0
    y[100:200] = 1.5                                          # ties: the first one is kept
    bin_ns = fg.bin_width_ns(10.0)
    td, yd = fg.minmax_bins(t, y, bin_ns)
    rt, ry = _bins_by_loop(t, y, bin_ns)
    assert np.array_equal(td, rt) and np.array_equal(yd, ry, equal_nan=True)
    assert np.nanmax(yd) == 9.0
    assert np.isnan(yd).sum() == len(np.unique((t // bin_ns)[np.isnan(y)]))  # a NaN per bin
    # pieces cut anywhere, each decimated over its own bins, join to the whole
    cuts = np.sort(rng.integers(0, int(t[-1]), 25))
    last, pt, py = -1, [], []
    for c in list(cuts) + [int(t[-1]) + bin_ns]:
        sel = t < c
        k_last = int(c // bin_ns) - 1  # bins complete before the cut
        a, b = fg.minmax_bins(t[sel], y[sel], bin_ns, last + 1, k_last)
        pt.append(a)
        py.append(b)
        last = max(last, k_last)
    assert np.array_equal(np.concatenate(pt), td)
    assert np.array_equal(np.concatenate(py), yd, equal_nan=True)


def test_streamed_chart_equals_a_full_redraw_and_sends_only_new_bins():
    """A browser emulated with extendTraces semantics (append, keep the last maxPoints):
    after a flight streamed in packets, it holds exactly what a full redraw draws."""
    rng = np.random.default_rng(22)
    st = LiveState(window_s=60.0)
    blocks = []
    for k in range(800):  # 40 s of 2 kHz in 50 ms packets, a 1 s gap at 20 s
        t0 = k * 50_000_000 + (1_000_000_000 if k >= 400 else 0)
        blocks.append(Block("fast", k, t0, 2000.0, ("a_g", "b_g"),
                            rng.standard_normal((100, 2))))
    window = 10.0
    shown = None
    n_full = n_ext = 0
    sizes = []
    for i in range(0, len(blocks), 5):   # the monitor delivers; the browser polls between
        st.blocks(blocks[i:i + 5])
        report = shown and {k: shown[k] for k in ("fid", "sig", "bins")}
        u = stream_chart(st, "Acc", ["a_g", "b_g"], "g", window, report, fid=i)
        n_full += u.figure is not None
        n_ext += u.extend is not None
        if u.extend is not None:
            sizes += [len(x) for x in u.extend["x"]]
        shown = apply_stream(shown, u.figure, u.extend)
        assert not shown["hole"]
        assert {k: shown[k] for k in ("fid", "sig", "bins")} == u.have
    assert n_full == 1 and n_ext > 100  # the first draw, then only new bins
    assert max(sizes) <= 3 * 5 * 50 // 20 + 3   # only the bins the new packets completed
    ref = stream_chart(st, "Acc", ["a_g", "b_g"], "g", window).figure
    left = ref["layout"]["xaxis"]["range"][0]
    for j in range(2):
        x = np.array(shown["x"][j])
        y = np.array(shown["y"][j], dtype=float)
        sel = x >= left
        assert np.array_equal(x[sel], np.asarray(ref["data"][j]["x"]))
        assert np.array_equal(y[sel], np.asarray(ref["data"][j]["y"]), equal_nan=True)
    # a test-point mark changes the layout: the next update is a full redraw
    st.mark("TP 1")
    assert stream_chart(st, "Acc", ["a_g", "b_g"], "g", window, u.have).figure


def test_a_browser_that_missed_an_update_is_sent_its_bins_again_never_joined():
    """Issue 10 row 2: with the machine busy, live charts drew straight lines across
    0.3-2 s holes that a reload filled. The browser reports what it holds; an update it
    never applied is sent again, one it applied twice is trimmed, and a stretch it lacks
    is broken by a gap and redrawn, never joined by a line."""
    rng = np.random.default_rng(4)
    st = LiveState(window_s=60.0)
    blocks = [Block("fast", k, k * 50_000_000, 2000.0, ("a_g",), rng.standard_normal((100, 1)))
              for k in range(400)]
    window = 10.0
    st.blocks(blocks[:40])
    u = stream_chart(st, "Acc", ["a_g"], "g", window, None, fid="f1")
    shown = apply_stream(None, u.figure, None)
    lost = None
    for i in range(40, 400, 5):
        st.blocks(blocks[i:i + 5])
        report = {k: shown[k] for k in ("fid", "sig", "bins")}
        u = stream_chart(st, "Acc", ["a_g"], "g", window, report)
        if i == 100:
            lost = u  # this response never reaches the browser
            continue
        shown = apply_stream(shown, u.figure, u.extend)
        if i == 200:
            shown = apply_stream(shown, u.figure, u.extend)  # applied twice: trimmed
        assert not shown["hole"]
    assert lost is not None and lost.extend is not None
    ref = stream_chart(st, "Acc", ["a_g"], "g", window).figure
    left = ref["layout"]["xaxis"]["range"][0]
    x, y = np.array(shown["x"][0]), np.array(shown["y"][0], dtype=float)
    sel = x >= left
    assert np.array_equal(x[sel], np.asarray(ref["data"][0]["x"]))
    assert np.array_equal(y[sel], np.asarray(ref["data"][0]["y"]), equal_nan=True)
    bin_s = fg.bin_width_ns(window) / 1e9
    assert np.all(np.diff(x) > 0) and np.max(np.diff(x)) < 2 * bin_s + 1e-6
    # an extend that skips bins the browser lacks (it was reset behind the server's back)
    # is drawn after a gap and marks the chart for a redraw
    behind = dict(shown, bins={"a_g": shown["bins"]["a_g"] - 30})
    st.blocks([Block("fast", 401, 400 * 50_000_000, 2000.0, ("a_g",),
                     rng.standard_normal((100, 1)))])
    u = stream_chart(st, "Acc", ["a_g"], "g", window, {k: shown[k] for k in
                                                       ("fid", "sig", "bins")})
    got = apply_stream(behind, None, u.extend)
    new = len(u.extend["y"][0])
    assert got["hole"] and np.isnan(got["y"][0][-new - 1])  # a gap before the new bins


def test_strip_chart_band_zero_gaps_and_marks():
    from telemetry_tools.live_state import Mark

    t = np.arange(0, 40_000) * 500_000  # 20 s at 2 kHz
    fig = fg.strip_chart("Hinge moment", [("hm", t, np.sin(t / 1e9))], t_end_ns=int(t[-1]),
                         window_s=10.0, unit="N·m", band=(-365.0, 435.0), zero=35.0,
                         gaps=[(int(12e9), int(13e9))], marks=[Mark(int(15e9), "TP 3")])
    line = fig["data"][0]
    assert line["x"][0] >= 9.99 and line["x"][-1] == pytest.approx(t[-1] / 1e9, abs=1e-3)
    assert len(line["x"]) <= fg.MAX_POINTS + 1
    rect = [s for s in fig["layout"]["shapes"] if s["type"] == "rect"][0]
    assert (rect["y0"], rect["y1"]) == (-365.0, 435.0)
    assert any(s["type"] == "line" and s.get("y0") == 35.0 for s in fig["layout"]["shapes"])
    gap = [d for d in fig["data"] if d["name"] == "data gap"][0]
    assert gap["fillpattern"]["shape"] == "/" and min(gap["x"]) == 12.0
    assert any(a["text"] == "TP 3" for a in fig["layout"]["annotations"])
    assert fig["layout"]["xaxis"]["range"] == [pytest.approx(t[-1] / 1e9 - 10), t[-1] / 1e9]


def _guidance(**kw):
    base = dict(t_ns=0, hinge_moment_nm=800.0, rate_nm_per_s=-200.0, time_to_zero_s=4.0,
                dwell_estimate_s=4.0, too_fast=False, in_band=False, band_nm=400.0,
                offset_nm=35.0, offset_known=True)
    base.update(kw)
    return Guidance(**base)


def test_guidance_states():
    assert fg.guidance_view(None).state == "NO DATA"
    assert fg.guidance_view(_guidance()).state == "APPROACHING"
    assert "time to zero 4.0 s" in fg.guidance_view(_guidance()).text
    assert fg.guidance_view(_guidance(too_fast=True)).state == "TOO FAST"
    assert fg.guidance_view(_guidance(in_band=True, hinge_moment_nm=50.0)).state == "ZERO LOAD"
    away = fg.guidance_view(_guidance(rate_nm_per_s=200.0, time_to_zero_s=math.inf))
    assert away.state == "MOVING AWAY" and "time to zero -" in away.text


def test_guidance_goes_stale_with_the_link_and_says_so():
    """Issue 10 row 3: after the stream ended the guidance stayed "ZERO LOAD | -422 N·m
    from zero" for 84 s beside NO DATA (and -422 is outside +-400: the hysteresis)."""
    g = _guidance(in_band=True, hinge_moment_nm=-422.0, t_ns=int(103.4e9))
    live = fg.guidance_view(g, age_s=0.2)
    assert live.state == "ZERO LOAD" and "(hysteresis), band ±400" in live.text
    stale = fg.guidance_view(g, age_s=84.0)
    assert stale.state == "STALE" and stale.text.startswith("NO DATA for 84 s")
    assert "last guidance, at t = 103.4 s: ZERO LOAD" in stale.text
    assert stale.colour != live.colour
    assert fg.guidance_view(g, age_s=0.2, ended=True).text.startswith("STREAM ENDED")
    # through the dashboard's renderer: the monitor's status ages with the wall clock
    state = LiveState()
    state.blocks([Block("fast", 0, 0, 100.0, ("hinge_moment_nm",), np.zeros((100, 1)))])
    state.status(MonitorStatus(int(1e9), guidance={"hinge_moment_nm": g}, n_blocks=1,
                               arrival_wall_s=50.0))
    assert render_fast(state, 10.0, None, now_s=50.5).guidance_text.startswith("ZERO LOAD")
    assert render_fast(state, 10.0, None, now_s=60.0).guidance_text.startswith("NO DATA for")


def test_link_and_guidance_describe_one_status_even_if_a_new_one_arrives_mid_render():
    """The monitor thread publishes statuses while the dashboard renders. The link line and
    the guidance were read from the status at two moments: after a 3 s stall of the data,
    the link said "NO DATA for 3.0 s" (the status at the start of the render) beside a live
    "APPROACHING" (the new status that arrived during it), as the browser test caught
    under CPU load. Both now come from one read."""
    g_old = _guidance(in_band=False, hinge_moment_nm=+679.0, t_ns=int(10e9))
    g_new = _guidance(in_band=False, hinge_moment_nm=+660.0, t_ns=int(13e9))

    class Publishing(LiveState):
        """Returns the old status on the first read of a render, the new one after."""
        reads = 0

        @property
        def latest_status(self):
            self.reads += 1
            return old if self.reads == 1 else new

    state = Publishing()
    state.blocks([Block("fast", 0, 0, 100.0, ("hinge_moment_nm",), np.zeros((100, 1)))])
    old = MonitorStatus(int(10e9), guidance={"hinge_moment_nm": g_old}, n_blocks=1,
                        arrival_wall_s=50.0)
    new = MonitorStatus(int(13e9), guidance={"hinge_moment_nm": g_new}, n_blocks=2,
                        arrival_wall_s=53.0)
    f = render_fast(state, 10.0, None, now_s=53.0)
    assert f.link.startswith("NO DATA for 3.0 s")
    # the old status's guidance (+679 N·m at 10 s), marked stale, not the new one's
    assert f.guidance_text.startswith("NO DATA for 3 s") and "+679 N·m" in f.guidance_text
    assert state.reads == 1  # and the header's clock from the same read


def _onset(t_s, f=10.5, a=4.4, inside=True):
    return Event(EventKind.LCO_ONSET, int(t_s * 1e9), "lco", Severity.WARNING,
                 ("accel_surface_tip_g",), "KNOCK IT OFF",
                 values=(Quantity("frequency", f, "Hz"), Quantity("amplitude", a, "g"),
                         Quantity("in_zero_band", 1.0 if inside else 0.0, "1"),
                         Quantity("divergent", 0.0, "1")))


def test_alarm_stays_until_acknowledged_and_marks_sit_at_the_data_time():
    st = LiveState()
    assert st.alarm is None and st.mark("TP 1") is None
    st.blocks([Block("fast", 0, 0, 2000.0, ("a_g",), np.zeros((100, 1)))])
    st.events([_onset(0.02)])
    v = fg.alarm_view(st.alarm)
    assert v.visible and "KNOCK IT OFF - LCO 10.50 Hz, 4.40 g" in v.text and "UNLOADED" in v.text
    st.blocks([Block("fast", 1, 50_000_000, 2000.0, ("a_g",), np.zeros((100, 1)))])
    assert fg.alarm_view(st.alarm).visible  # still standing after more data
    assert st.acknowledge() == 1 and st.alarm is None and not fg.alarm_view(st.alarm).visible
    st.events([_onset(0.08, f=11.0)])
    assert "11.00 Hz" in fg.alarm_view(st.alarm).text
    assert st.mark("TP 2").t_ns == 100_000_000


def test_series_keeps_every_sample_and_breaks_at_gaps():
    st = LiveState(window_s=60.0)
    rng = np.random.default_rng(16)
    blocks = [Block("fast", k, k * 50_000_000 + (2_000_000_000 if k >= 10 else 0), 2000.0,
                    ("a_g", "b_g"), rng.standard_normal((100, 2))) for k in range(20)]
    st.blocks(blocks)
    t, y = st.series("b_g")
    ref_t = np.concatenate([b.times_ns() for b in blocks])
    ref_y = np.concatenate([b.data[:, 1] for b in blocks])
    ok = np.isfinite(y)
    assert np.isnan(y).sum() == 1 and np.array_equal(t[ok], ref_t) and np.array_equal(y[ok], ref_y)
    t2, _ = st.series("b_g", since_ns=int(2.6e9))
    assert t2[0] >= 2.6e9 and len(t2) == np.sum(ref_t >= 2.6e9)


@pytest.fixture(scope="module")
def flown_state():
    """Scenario (b) until just after its first LCO, through the monitor into a LiveState."""
    state = LiveState()
    src = SimulatorSource(load_scenario("ht_clearance_lco"), duration_s=30.0)
    Monitor(src, sinks=[state]).run()
    return state, src


def test_render_shows_zero_load_the_alarm_and_every_panel(flown_state):
    state, src = flown_state
    fast = render_fast(state, 30, src.registry)
    figs = fast.figures
    g_text, g_style, a_text, a_style, link = (fast.guidance_text, fast.guidance_style,
                                              fast.alarm_text, fast.alarm_style, fast.link)
    assert [f["layout"]["title"]["text"] for f in figs] == [
        "Hinge moment", "Surface accelerations", "Airframe accelerations", "Nz"]
    hm = figs[0]
    assert hm["data"][0]["name"] == "hinge_moment_nm" and len(hm["data"][0]["x"]) > 100
    rect = [s for s in hm["layout"]["shapes"] if s["type"] == "rect"][0]
    assert rect["y1"] - rect["y0"] == pytest.approx(800.0)  # +-2 % of the 20 kN·m limit
    assert "KNOCK IT OFF - LCO" in a_text and a_style.get("display") != "none"
    # the flight is over: the guidance says so, and what it last was
    assert g_text.startswith("STREAM ENDED | last guidance, at t = ")
    assert g_text.split(": ", 1)[1].split(" | ")[0] in ("ZERO LOAD", "APPROACHING",
                                                        "MOVING AWAY", "TOO FAST")
    assert "blocks" in link and g_style["background"].startswith("#")
    slow = render_slow(state, 30, src.registry)
    assert len(slow) == len(SLOW_CHARTS) + 1
    rows = slow[-1]
    assert rows and rows[0]["t_s"] >= rows[-1]["t_s"]  # newest first
    assert {"lco_onset", "zero_band_enter", "zero_offset"} <= {r["kind"] for r in rows}
    spec = slow[3]
    assert spec["data"] and spec["data"][0]["type"] == "heatmap"


def test_modal_trends_against_time_nz_and_the_static_hinge_moment():
    """The hinge-moment axis is the mean gauge reading over the second before each
    estimate less the ground zero: the oscillation averages out (a 10 Hz sine of 300 N·m
    on a ramp, checked against the ramp's own mean)."""
    st = LiveState(window_s=60.0)
    t = np.arange(40_000) * 500_000  # 20 s at 2 kHz
    static = 1000.0 - 50.0 * t / 1e9
    hm = static + 300.0 * np.sin(2 * np.pi * 10.0 * t / 1e9)
    st.blocks([Block("fast", k, int(t[k * 100]), 2000.0, ("hinge_moment_nm",),
                     hm[k * 100:(k + 1) * 100, None]) for k in range(400)])
    st.blocks([Block("flight", 0, 0, 50.0, ("nz_g",), (1.0 + 0.1 * np.arange(1000) / 50)[:, None])])
    at_s = (5.0, 10.0, 15.0)
    st.events([Event(EventKind.MODAL_ESTIMATE, int(a * 1e9), "modal", Severity.INFO,
                     ("accel_surface_tip_g",), f"surface_bending: estimate at {a} s",
                     values=(Quantity("frequency", 10.0 + k, "Hz", 0.1),
                             Quantity("damping_ratio", 0.02, "1", 0.005)))
               for k, a in enumerate(at_s)])
    st.status(MonitorStatus(int(20e9), guidance={"hinge_moment_nm": Guidance(
        int(20e9), 0.0, 0.0, math.inf, 0.0, False, False, 400.0, 200.0, True)}))
    slow = render_slow(st, 30, None)
    by_id = dict(zip(SLOW_CHARTS, slow))
    for cid in ("modal-time", "modal-nz", "modal-hm"):
        f = [d for d in by_id[cid]["data"] if d["xaxis"] == "x"]
        assert len(f) == 1 and sorted(f[0]["y"]) == [10.0, 11.0, 12.0]
    d = by_id["modal-hm"]["data"][0]  # plotted in order of hinge moment (falling here)
    assert d["y"] == [12.0, 11.0, 10.0]
    # mean of the ramp over [a - 1, a) is 1000 - 50 (a - 0.5); less the 200 N·m zero
    assert d["x"] == pytest.approx([1000 - 50 * (a - 0.5) - 200 for a in at_s[::-1]], abs=0.5)
    assert by_id["modal-nz"]["data"][0]["x"] == pytest.approx([1 + 0.1 * a for a in at_s],
                                                               abs=1e-9)
    assert by_id["modal-hm"]["layout"]["xaxis"]["title"]["text"] == "hinge moment (N·m)"


def test_link_view_shows_delay_and_a_stale_link():
    from telemetry_tools.udp import LinkStats

    st = MonitorStatus(0, link=LinkStats(), n_blocks=10, arrival_wall_s=100.0,
                       delay_s=0.012, delay_p95_s=0.040)
    text = fg.link_view(st, now_s=100.2)
    assert "delay +12 ms over its floor (95th +40 ms)" in text and "NO DATA" not in text
    assert fg.link_view(st, now_s=103.0).startswith("NO DATA for 3.0 s")


def test_panels_by_quantity_and_the_app_builds(flown_state):
    state, src = flown_state
    p = panel_channels(state.channels(), src.registry)
    assert p["hinge_moment"] == ["hinge_moment_nm"] and "accel_surface_tip_g" in p["surface"]
    assert "accel_pilot_seat_g" in p["airframe"] and p["nz"] == ["nz_g"]
    app = build_app(state, registry_of=lambda: src.registry)
    ids = {c.id for c in _walk(app.layout) if getattr(c, "id", None)}
    assert {"alarm", "guidance", "ack", "events", "tick", *FAST_CHARTS, *SLOW_CHARTS} <= ids


def _walk(node):
    yield node
    children = getattr(node, "children", None)
    if isinstance(children, (list, tuple)):
        for c in children:
            yield from _walk(c)
    elif children is not None and hasattr(children, "children"):
        yield from _walk(children)


def test_strip_charts_draw_the_picked_channels_or_the_first_few():
    from telemetry_tools.dashboard.app import MAX_TRACES, shown_channels

    names = ("hinge_moment_nm",) + tuple(f"accel_{k:02d}_g" for k in range(12))
    st = LiveState()
    st.blocks([Block("fast", 0, 0, 2000.0, names,
                     np.random.default_rng(23).standard_normal((400, len(names))))])
    f = render_fast(st, 10, None)
    air = f.figures[FAST_CHARTS.index("airframe")]
    assert [d["name"] for d in air["data"]] == [f"accel_{k:02d}_g" for k in range(MAX_TRACES)]
    assert air["layout"]["title"]["text"] == f"Airframe accelerations ({MAX_TRACES} of 12 shown)"
    f2 = render_fast(st, 10, None, shown={"airframe": ["accel_07_g", "gone_g"]})
    air2 = f2.figures[FAST_CHARTS.index("airframe")]
    assert [d["name"] for d in air2["data"]] == ["accel_07_g"]
    assert shown_channels(["a", "b"], []) == ["a", "b"]


def test_time_going_back_restarts_the_window_and_withdraws_later_alarms():
    st = LiveState()

    def blk(k):
        return Block("fast", k, k * 50_000_000, 2000.0, ("a_g",), np.zeros((100, 1)))
    st.blocks([blk(k) for k in range(40)])           # 0 .. 2 s
    st.events([_onset(0.5), _onset(1.5)])
    before = stream_chart(st, "Acc", ["a_g"], "g", 10.0)
    assert stream_chart(st, "Acc", ["a_g"], "g", 10.0, before.have).figure is None
    epoch = st.epoch
    st.blocks([blk(20)])                               # back to 1.0 s (a seek)
    assert st.epoch == epoch + 1 and st.latest_ns == 1_050_000_000
    t, _ = st.series("a_g")
    assert t[0] == 1_000_000_000 and len(t) == 100     # the old window is gone
    assert st.alarm is not None and st.alarm.event.t_ns == 500_000_000  # 1.5 s withdrawn
    u = stream_chart(st, "Acc", ["a_g"], "g", 10.0, before.have)
    assert u.figure is not None                        # a new epoch: redrawn whole


def test_extent_is_the_min_and_max_of_what_is_held():
    """The y range of every strip chart comes from per-chunk extremes (cheap at 4 Hz)."""
    rng = np.random.default_rng(9)
    st = LiveState(window_s=20.0)
    data = rng.standard_normal((40 * 100, 2))
    data[1234, 0] = 9.0
    data[3999, 1] = np.nan
    for k in range(40):
        st.blocks([Block("fast", k, k * 100_000_000, 1000.0, ("a_g", "b_g"),
                         data[k * 100:(k + 1) * 100])])
    t, y = st.series("a_g")
    assert st.extent("a_g") == (np.nanmin(y), np.nanmax(y)) and st.extent("a_g")[1] == 9.0
    _, yb = st.series("b_g", since_ns=2_000_000_000)
    lo, hi = st.extent("b_g", since_ns=2_000_000_000)
    assert lo <= np.nanmin(yb) and hi >= np.nanmax(yb)  # whole chunks: never narrower
    assert st.extent("nope_g") is None
