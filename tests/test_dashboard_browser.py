"""A real headless Chromium (Debian's chromium and chromium-driver) on the live dashboard:
scenario (b) streamed over UDP into the monitor shows updating strip charts, ZERO LOAD and
then the LCO alarm; scenario (a) shows crossings and never an alarm. Screenshots are saved
in ``artifacts/`` (or ``$LCO_TEST_ARTIFACTS``)."""

from __future__ import annotations

import contextlib
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

webdriver = pytest.importorskip("selenium.webdriver")
pytest.importorskip("dash")

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
DRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
pytestmark = pytest.mark.skipif(not (os.path.exists(CHROMIUM) and os.path.exists(DRIVER)),
                                reason="Debian chromium / chromium-driver not installed "
                                "(.ci/run installs them)")

ARTIFACTS = Path(os.environ.get("LCO_TEST_ARTIFACTS",
                                Path(__file__).resolve().parents[1] / "artifacts"))


def _free_tcp_port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _browser():
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    os.environ["SE_OFFLINE"] = "true"  # never let Selenium Manager download a driver
    opts = Options()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--disable-background-networking", "--disable-component-update",
              "--disable-sync", "--no-first-run", "--window-size=1920,1080"):
        opts.add_argument(a)
    return webdriver.Chrome(service=Service(DRIVER), options=opts)


def _fly(scenario, duration_s, speed, watch, idle_s=10.0):
    """Stream ``scenario`` over UDP (another process) into a monitor with the dashboard;
    ``watch(driver, monitor_thread)`` observes the page. Returns what watch returns."""
    from telemetry_tools.dashboard import build_app, serve_dashboard
    from telemetry_tools.live_state import LiveState
    from telemetry_tools.monitor import Monitor, open_source

    state = LiveState()
    src = open_source("udp://127.0.0.1:0", idle_timeout_s=idle_s)  # > the flight's 20 s gap / speed
    port = src.receiver.address[1]
    http = _free_tcp_port()
    serve_dashboard(build_app(state, registry_of=lambda: src.registry), port=http)
    mon = threading.Thread(target=Monitor(src, sinks=[state]).run, daemon=True)
    mon.start()
    drv = _browser()
    lco = Path(sys.executable).parent / "lco"
    proc = None
    try:
        drv.get(f"http://127.0.0.1:{http}/")
        from selenium.webdriver.support.ui import WebDriverWait

        WebDriverWait(drv, 60).until(lambda d: d.find_elements("id", "updates"))
        proc = subprocess.Popen([str(lco), "stream", scenario, "--to", f"udp://127.0.0.1:{port}",
                                 "--speed", str(speed), "--duration", str(duration_s)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        return watch(drv, mon, state)
    finally:
        if proc is not None:
            proc.kill()
            proc.wait()
        drv.quit()
        mon.join(20)  # the UDP source ends idle_s after the last datagram
        src.receiver.close()


def _text(drv, el_id):
    els = drv.find_elements("id", el_id)
    return els[0].text if els else ""


def _hm_point(drv):
    return drv.execute_script(
        "var g = document.querySelector('#hm .js-plotly-plot');"
        "if (!(g && g.data && g.data.length && g.data[0].x.length)) return [0, 0, 0];"
        "var x = g.data[0].x; return [x.length, x[x.length - 1],"
        " g._fullLayout.xaxis.range[1]];")


def test_scenario_b_shows_charts_updating_zero_load_then_the_alarm():
    """Waits for each condition with a generous deadline (issue 10 row 7: on a loaded
    machine the alarm came before a fourth distinct chart update was seen)."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)

    def watch(drv, mon, state):
        seen, updates, points = {}, set(), []
        t0 = time.monotonic()

        def streamed():
            p = np.array(points, dtype=float)
            return any(a[2] > 0 and b[1] == a[1] and b[0] > a[0] and b[3] > a[3]
                       for a, b in zip(p[:-1], p[1:]))

        def distinct():  # the hinge-moment chart's last x seen at 4 values at least
            p = np.array(points, dtype=float).reshape(-1, 5)
            return len(np.unique(p[p[:, 2] > 0, 3])) >= 4

        while time.monotonic() - t0 < 240 and not (
                "alarm" in seen and len(updates - {"", "0"}) >= 4 and streamed()
                and distinct()):
            u = _text(drv, "updates")
            updates.add(u)
            g, a = _text(drv, "guidance"), _text(drv, "alarm")
            if "ZERO LOAD" in g and "zero" not in seen:
                seen["zero"] = time.monotonic()
                drv.save_screenshot(str(ARTIFACTS / "dashboard_b_zero_load.png"))
            if "KNOCK IT OFF" in a and "alarm" not in seen:
                seen["alarm"] = time.monotonic()
                drv.save_screenshot(str(ARTIFACTS / "dashboard_b_lco_alarm.png"))
            points.append((*_counts(u), *_hm_point(drv)))
            time.sleep(0.2)
        seen["clock"] = _text(drv, "clock")  # the time of day of a live link
        drv.save_screenshot(str(ARTIFACTS / "dashboard_b_end.png"))
        return seen, updates, points

    seen, updates, points = _fly("ht_clearance_lco", 60, 4, watch)
    assert len(updates - {"", "0"}) >= 4, updates          # the charts were updated
    p = np.array(points, dtype=float)  # n updates, n full redraws, n points, last x, right
    assert p[:, 2].max() > 100                               # with hinge-moment data
    has = p[:, 2] > 0
    assert np.all(np.diff(p[has, 3]) >= 0) and len(np.unique(p[has, 3])) >= 4
    assert np.all(np.abs(p[has, 4] - p[has, 3]) < 1.0)      # the x range follows the data
    # streamed: between two samples with no full redraw in between, updates came and the
    # browser's own trace grew at its end (the points were appended, not redrawn)
    streamed = [(a, b) for a, b in zip(p[:-1], p[1:]) if a[2] > 0 and b[1] == a[1]
                and b[0] > a[0] and b[3] > a[3]]
    assert streamed, points
    assert "zero" in seen and "alarm" in seen, seen
    assert seen["zero"] <= seen["alarm"]                     # ZERO LOAD, then the alarm
    assert seen["clock"].startswith("UTC ") and "(ground receipt)" in seen["clock"]


_TRACES_JS = """
var out = {};
['hm', 'surface', 'airframe', 'nz'].forEach(function(id) {
    var g = document.querySelector('#' + id + ' .js-plotly-plot');
    if (!(g && g.data && g._fullLayout)) { return; }
    out[id] = {range: g._fullLayout.xaxis.range, traces: g.data.filter(function(t) {
        return t.name != 'data gap'; }).map(function(t) {
        return {name: t.name, x: Array.from(t.x || []), y: Array.from(t.y || [])}; })};
});
return out;"""


def _joins(traces, bin_s):
    """Segments joining two drawn points whose bins are not the same or adjacent (a bin
    skipped is a line across data the page lacks; a gap marker is a null y). Points are at
    their samples' times (0.1 ms rounding), so a bin's index is floor(x / bin_s)."""
    bad = []
    for cid, chart in traces.items():
        for t in chart["traces"]:
            x = np.array(t["x"], dtype=float)
            y = np.array([np.nan if v is None else v for v in t["y"]], dtype=float)
            ok = np.isfinite(y[:-1]) & np.isfinite(y[1:])
            k = np.floor((x + 5e-5) / bin_s)
            for i in np.flatnonzero(ok & (np.diff(k) > 1)):
                bad.append((cid, t["name"], x[i], x[i + 1]))
    return bad


def test_no_invented_lines_with_the_cpu_loaded_and_a_reload_draws_the_same():
    """Acceptance (issue 10 row 2): with a CPU-bound process beside the monitor, no chart
    joins two points more than a bin apart without a gap marker, and the reloaded page
    draws the points the live page drew."""
    from telemetry_tools.dashboard import figures as fg

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    window_s = 30
    bin_s = fg.bin_width_ns(window_s) / 1e9
    busy = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(2)]
    try:
        def watch(drv, mon, state):
            from selenium.webdriver.support.ui import WebDriverWait

            bad, samples, shown = [], 0, []
            while mon.is_alive():  # the whole flight, checked every second
                traces = drv.execute_script(_TRACES_JS)
                bad += _joins(traces, bin_s)
                samples += bool(traces)
                shown.append((_text(drv, "link"), _text(drv, "guidance")))
                time.sleep(1.0)
            # row 3 through the page: while the link says NO DATA (the monitor waiting out
            # its idle timeout), the guidance says so too, never a live ZERO LOAD
            quiet = [g for link, g in shown if link.startswith("NO DATA for")
                     and float(link.split()[3]) >= 2.5]
            assert quiet, shown[-8:]
            live = ("ZERO LOAD", "TOO FAST", "APPROACHING", "MOVING AWAY")
            assert not [g for g in quiet if g.startswith(live)], quiet
            # the stream has ended: once the live page has caught up, reload and compare
            WebDriverWait(drv, 60).until(lambda d: _text(d, "link").startswith("NO DATA"))
            time.sleep(3.0)
            live = drv.execute_script(_TRACES_JS)
            drv.save_screenshot(str(ARTIFACTS / "dashboard_loaded_live.png"))
            drv.refresh()
            WebDriverWait(drv, 60).until(lambda d: (lambda t: len(t) == 4 and all(
                c["traces"] and c["traces"][0]["x"] for c in t.values())
                and t["hm"]["range"] == live["hm"]["range"])(d.execute_script(_TRACES_JS)))
            time.sleep(1.0)
            reloaded = drv.execute_script(_TRACES_JS)
            drv.save_screenshot(str(ARTIFACTS / "dashboard_loaded_reloaded.png"))
            return bad + _joins(live, bin_s), samples, live, reloaded

        # a 10 s idle timeout: time for the page to be looked at while the link is quiet,
        # however slowly the loaded machine samples it
        bad, samples, live, reloaded = _fly("ht_clearance_lco", 144, 6, watch, idle_s=10.0)
    finally:
        for p in busy:
            p.kill()
            p.wait()
    assert samples >= 3  # looked at during the flight (a loaded machine samples slowly)
    assert bad == [], bad[:10]
    for cid in ("hm", "surface", "airframe", "nz"):
        left, right = live[cid]["range"]
        a = {t["name"]: t for t in live[cid]["traces"]}
        b = {t["name"]: t for t in reloaded[cid]["traces"]}
        assert a.keys() == b.keys(), cid
        for name in a:
            xa, xb = np.array(a[name]["x"], float), np.array(b[name]["x"], float)
            ya = np.array([np.nan if v is None else v for v in a[name]["y"]], float)
            yb = np.array([np.nan if v is None else v for v in b[name]["y"]], float)
            sa, sb = xa >= left + bin_s, xb >= left + bin_s  # the left edge's bin aside
            assert np.array_equal(xa[sa], xb[sb]), (cid, name)
            assert np.allclose(ya[sa], yb[sb], equal_nan=True, rtol=0, atol=1e-9), (cid, name)


def _counts(text):
    """(updates, full redraws) from the page's "N (M full redraws)"."""
    try:
        return int(text.split()[0]), int(text.split("(")[1].split()[0])
    except (IndexError, ValueError):
        return 0, 0


def test_scenario_a_shows_crossings_and_no_alarm():
    ARTIFACTS.mkdir(parents=True, exist_ok=True)

    def watch(drv, mon, state):
        from selenium.webdriver.support.ui import WebDriverWait

        alarm = False
        t0 = time.monotonic()
        picked = None
        while time.monotonic() - t0 < 120 and mon.is_alive():
            alarm |= "KNOCK IT OFF" in _text(drv, "alarm")
            if picked is None and time.monotonic() - t0 > 8:
                # the operator picks one airframe channel: that chart draws it alone
                from selenium.webdriver.common.keys import Keys

                drv.find_element("id", "airframe-channels").click()  # opens, search focused
                time.sleep(0.5)
                drv.switch_to.active_element.send_keys("pilot_seat")
                opt = ("//*[contains(@class, 'dash-options-list-option-text')]"
                       "[normalize-space(.)='accel_pilot_seat_g']")
                WebDriverWait(drv, 20).until(lambda d: d.find_elements("xpath", opt))
                drv.find_elements("xpath", opt)[-1].click()
                drv.switch_to.active_element.send_keys(Keys.ESCAPE)
                WebDriverWait(drv, 20).until(lambda d: d.execute_script(
                    "var g = document.querySelector('#airframe .js-plotly-plot');"
                    "return g && g.data.filter(function(t) { return t.name != 'data gap'; })"
                    ".map(function(t) { return t.name; }).join(',');") == "accel_pilot_seat_g")
                picked = True
            time.sleep(0.25)
        time.sleep(2.0)  # the last slow update (event log)
        alarm |= "KNOCK IT OFF" in _text(drv, "alarm")
        table = _text(drv, "events")
        drv.save_screenshot(str(ARTIFACTS / "dashboard_a_end.png"))
        return alarm, table, state

    alarm, table, state = _fly("ht_clearance_lco_free", 70, 8, watch)
    # both airframe channels were there; only the picked one was drawn (checked in watch)
    assert {"accel_fuselage_aft_g", "accel_pilot_seat_g"} <= set(state.channels())
    crossings = [e for e in state.event_list() if e.kind.value == "zero_crossing"]
    assert len(crossings) >= 2 and "zero_crossing" in table
    assert not alarm and state.alarm is None


@contextlib.contextmanager
def _replay_in_the_browser(**app_kw):
    """Sample flight (b) replayed at 8x into a monitor with the dashboard, a browser on it:
    yields (driver, replay control, monitor)."""
    from telemetry_tools.dashboard import build_app, serve_dashboard
    from telemetry_tools.live_state import LiveState
    from telemetry_tools.monitor import Monitor, open_source

    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    flight = Path(__file__).resolve().parents[1] / "sample_flights" / "sim_b_lco.mcap"
    src = open_source(f"replay:{flight}", speed=8.0)
    ctl = src.control
    state = LiveState()
    http = _free_tcp_port()
    serve_dashboard(build_app(state, registry_of=lambda: src.registry, replay=ctl, **app_kw),
                    port=http)
    mon = Monitor(src, sinks=[state])
    stop = threading.Event()
    th = threading.Thread(target=mon.run, kwargs={"stop": stop}, daemon=True)
    th.start()
    drv = _browser()
    try:
        drv.get(f"http://127.0.0.1:{http}/")
        yield drv, ctl, mon
    finally:
        drv.quit()
        stop.set()
        ctl.resume()
        ctl.stop()
        th.join(30)


def test_replay_pause_speed_and_seek_from_the_browser():
    """``replay:`` in the dashboard: Pause holds the position, a typed seek goes back, and
    the speed menu sets the control (the monitor restarts its detectors at the seek)."""
    from selenium.webdriver.common.keys import Keys
    from selenium.webdriver.support.ui import WebDriverWait

    with _replay_in_the_browser() as (drv, ctl, mon):
        wait = WebDriverWait(drv, 60)
        wait.until(lambda d: "playing" in _text(d, "replay-status"))
        wait.until(lambda d: (ctl.position_ns or 0) > 30e9)
        drv.find_element("id", "replay-play").click()
        wait.until(lambda d: "PAUSED" in _text(d, "replay-status"))
        time.sleep(0.5)
        p1 = ctl.position_ns
        time.sleep(1.0)
        assert ctl.paused and ctl.position_ns == p1
        box = drv.find_element("id", "replay-seek-to")
        box.send_keys("10", Keys.ENTER)
        wait.until(lambda d: ctl.status().n_seeks == 1)
        drv.find_element("id", "replay-play").click()  # play on from 10 s
        wait.until(lambda d: (ctl.position_ns or 0) > 12e9 and ctl.position_ns < p1)
        wait.until(lambda d: " 1 seek(s)" in _text(d, "replay-status"))
        drv.find_element("id", "replay-speed").click()  # opens the menu
        wait.until(lambda d: d.find_elements("xpath", "//*[normalize-space(text())='2x']"))
        drv.find_elements("xpath", "//*[normalize-space(text())='2x']")[-1].click()
        wait.until(lambda d: ctl.speed == 2.0)
        drv.save_screenshot(str(ARTIFACTS / "dashboard_replay.png"))
    assert mon.n_seeks == 1
    assert any("replay seek to t = 10.0 s" in e.message for e in mon.events)


_RECTS_JS = """
var out = {inner: window.innerHeight, width: window.innerWidth};
['alarm', 'guidance', 'hm', 'surface', 'airframe', 'nz', 'events', 'clock'].forEach(
    function(id) { var el = document.getElementById(id);
                   if (el) { var r = el.getBoundingClientRect();
                             out[id] = [r.top, r.bottom, r.left, r.right]; } });
return out;"""


def test_main_view_fits_a_1920x1080_screen_and_the_panels_say_why_they_are_empty():
    """Issue 10 row 9: the page was 2 584 px tall at 1600 px (three charts a screen), the
    modal panels empty with dummy axes, Mach autoscaled to 0.598-0.602, the event table
    out of time order and uncoloured, the replay slider stuck at 0, no limit lines and no
    time of day."""
    from selenium.webdriver.support.ui import WebDriverWait

    with _replay_in_the_browser(limits={"surface": (-10.0, 10.0), "nz": (-3.0, 8.0)}) as (
            drv, ctl, _):
        wait = WebDriverWait(drv, 180)
        wait.until(lambda d: "KNOCK IT OFF" in _text(d, "alarm"))
        wait.until(lambda d: len(d.find_elements("css selector", "#events tr")) > 5)
        time.sleep(2.0)  # a slow update after the alarm (events, panels, slider)
        drv.save_screenshot(str(ARTIFACTS / "dashboard_1920x1080.png"))
        rects = drv.execute_script(_RECTS_JS)
        # the main view (alarm, guidance, hinge moment, accelerations, events) on screen
        for el in ("alarm", "guidance", "hm", "surface", "airframe", "events"):
            assert rects[el][1] <= rects["inner"] + 1, (el, rects)
        assert rects["events"][2] > rects["hm"][3] - 5  # the log beside the charts
        body = drv.find_element("tag name", "body").text
        assert "modal tracking is off" in body               # an empty panel says why
        assert "no UTC in the source" in _text(drv, "clock")  # the sample has no start time
        mach = drv.execute_script("var g = document.querySelector('#mach .js-plotly-plot');"
                                  "return g._fullLayout.yaxis.range;")
        assert mach[1] - mach[0] >= 0.02
        assert drv.execute_script("var g = document.querySelector('#mach .js-plotly-plot');"
                                  "return g._fullLayout.yaxis.title.text;") == "Mach number"
        surf = drv.execute_script("var g = document.querySelector('#surface .js-plotly-plot');"
                                  "return [g.layout.title.text, g.layout.shapes.filter("
                                  "function(s) { return s.line && s.line.color == '#dc3545'; })"
                                  ".map(function(s) { return s.y0; })];")
        assert "limits -10 / 10 g" in surf[0] and sorted(surf[1]) == [-10.0, 10.0]
        # events newest first, coloured by severity, the message whole
        rows = drv.execute_script(
            "var col = function(r, id) { return r.querySelector('td[data-dash-column=\"' + id"
            " + '\"]'); };"
            "return Array.from(document.querySelectorAll('#events tr')).map(function(r) {"
            " var t = col(r, 't_s'), s = col(r, 'severity'), m = col(r, 'message');"
            " if (!(t && s && m)) return null;"
            " return [t.innerText, s.innerText, getComputedStyle(s).backgroundColor,"
            " m.innerText]; }).filter(function(r) { return r; });")
        t = [float(r[0]) for r in rows]
        assert t == sorted(t, reverse=True) and len(t) > 5
        colours = {r[1]: r[2] for r in rows}
        assert colours.get("WARNING") == "rgb(248, 215, 218)", colours
        assert colours.get("INFO") != colours.get("WARNING")
        onset = next(r for r in rows if r[1] == "WARNING" and "KNOCK IT OFF" in r[3])
        assert onset[3].endswith("near-zero band")  # not cut
        # the replay slider follows the replay
        wait.until(lambda d: float(d.find_element(
            "css selector", "#replay-slider [role=slider]").get_attribute("aria-valuenow")
            or 0) > 20)
        val = float(drv.find_element("css selector", "#replay-slider [role=slider]")
                    .get_attribute("aria-valuenow"))
        pos = ctl.position_ns / 1e9  # read after the slider: the replay goes on meanwhile
        # it followed (never ahead of the replay; how far behind depends on the machine)
        assert 20 < val <= pos + 0.5 and ctl.status().n_seeks == 0  # and made no seek
