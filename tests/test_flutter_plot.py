"""The V-g / V-f page (issue 10 row 6): it opens offline (plotly.js inside, no CDN), each
mode keeps one colour across both panels and is in both legends, V_F is labelled, and the
describing-function LCO prediction is plotted, not only printed."""

from __future__ import annotations

import re

import numpy as np
import pytest

pytest.importorskip("plotly")

from simulator import load_scenario  # noqa: E402
from simulator.analysis import analyse_scenario  # noqa: E402
from telemetry_tools.flutter_plot import vg_figure, write_vg_plot  # noqa: E402


@pytest.fixture(scope="module")
def analysis():
    return analyse_scenario(load_scenario("conner_tunnel_sweep"))


def test_the_page_opens_offline(analysis, tmp_path):
    out = tmp_path / "vg.html"
    write_vg_plot(analysis, str(out), title="conner")
    html = out.read_text(encoding="utf-8")
    # no script, link or stylesheet from anywhere but the page itself
    assert re.findall(r'<(?:script|link)[^>]+(?:src|href)=', html) == []
    assert "Plotly.newPlot" in html and len(html) > 2_000_000  # plotly.js is inside
    assert [p.name for p in tmp_path.iterdir()] == ["vg.html"]  # written atomically


def test_one_colour_per_mode_both_legends_v_f_and_the_lco_prediction(analysis):
    fig = vg_figure(analysis).to_plotly_json()
    modes = [t for t in fig["data"] if t["name"].startswith("mode ")]
    vg = {t["name"]: t for t in modes if t.get("yaxis", "y") == "y"}
    vf = {t["name"]: t for t in modes if t.get("yaxis") == "y2"}
    n = analysis.sweep.frequency_hz.shape[1]
    assert len(vg) == len(vf) == n
    colours = [vg[m]["line"]["color"] for m in vg]
    assert len(set(colours)) == n
    for m in vg:
        assert vg[m]["line"]["color"] == vf[m]["line"]["color"]
        assert vg[m].get("showlegend", True) and vf[m].get("showlegend", True)
        assert vg[m]["legend"] == "legend" and vf[m]["legend"] == "legend2"
    fp = analysis.flutter
    notes = [a["text"] for a in fig["layout"]["annotations"]]
    assert any(t.strip().startswith(f"V_F = {fp.speed_mps:.2f} m/s") for t in notes), notes
    lco = [t for t in fig["data"] if t["name"].startswith("LCO") and t.get("yaxis") == "y3"]
    assert lco
    want = sorted(float(np.degrees(p.amplitude_rad)) for _, _, preds, _, _ in analysis.lco
                  for p in preds)
    got = sorted(y for t in lco for y in t["y"])
    assert got == pytest.approx(want)
    # the stable ones are filled, the unstable branch open
    assert {t["marker"]["symbol"] for t in lco} <= {"circle", "circle-open"}
