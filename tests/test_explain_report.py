"""The ``lco explain`` report: one HTML file that opens with no network and shows its
plots, in Debian's headless Chromium (screenshot in ``artifacts/``)."""

from __future__ import annotations

import os
import re
import shutil
import time
from pathlib import Path

import pytest

from test_explain_name import _flight

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
DRIVER = shutil.which("chromedriver") or "/usr/bin/chromedriver"
ARTIFACTS = Path(os.environ.get("LCO_TEST_ARTIFACTS",
                                Path(__file__).resolve().parents[1] / "artifacts"))


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    from telemetry_tools.explain import explain
    from telemetry_tools.explain_report import write_report

    model, blocks, sim = _flight("freeplay", 0.02)
    r = explain(model, blocks, sim.registry)
    path = tmp_path_factory.mktemp("report") / "explain.html"
    write_report(r, path, "freeplay flight")
    return r, path


def test_the_report_is_self_contained_and_follows_where_to_what(report):
    r, path = report
    text = path.read_text(encoding="utf-8")
    # no resource fetched from anywhere: every script is inline
    assert not re.search(r"<script[^>]+src=", text)
    assert not re.search(r"<link[^>]+href=[\"']https?:", text)
    assert text.count("Plotly.newPlot") == 4  # line, windows, modes, residual spectrum
    assert text.index("What: the mechanisms") < text.index("Where: the findings")
    assert "freeplay" in text and "half_width_deg" in text


@pytest.mark.skipif(not (os.path.exists(CHROMIUM) and os.path.exists(DRIVER)),
                    reason="Debian chromium / chromium-driver not installed (.ci/run "
                    "installs them)")
def test_the_report_opens_offline_in_headless_chromium_and_shows_its_plots(report):
    webdriver = pytest.importorskip("selenium.webdriver")
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By

    r, path = report
    os.environ["SE_OFFLINE"] = "true"  # never let Selenium Manager download a driver
    opts = Options()
    opts.binary_location = CHROMIUM
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--disable-background-networking", "--disable-component-update",
              "--disable-sync", "--no-first-run", "--window-size=1400,2600",
              # no network at all: a resource from outside would fail to load
              "--proxy-server=127.0.0.1:9", "--proxy-bypass-list=<-loopback>"):
        opts.add_argument(a)
    driver = webdriver.Chrome(service=Service(DRIVER), options=opts)
    try:
        driver.get(path.as_uri())
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            plots = driver.find_elements(By.CSS_SELECTOR, "div.js-plotly-plot")
            drawn = driver.find_elements(By.CSS_SELECTOR, "div.js-plotly-plot .main-svg")
            if len(plots) == 4 and len(drawn) >= 4:
                break
            time.sleep(0.5)
        assert len(plots) == 4, "the four plots did not render"
        points = driver.find_elements(By.CSS_SELECTOR, "div.js-plotly-plot .scatterlayer .point")
        assert len(points) > 10  # the windows' markers
        ARTIFACTS.mkdir(parents=True, exist_ok=True)
        driver.save_screenshot(str(ARTIFACTS / "explain_report.png"))
        assert (ARTIFACTS / "explain_report.png").stat().st_size > 20_000
    finally:
        driver.quit()
