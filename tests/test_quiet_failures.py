"""Nothing fails quietly (issue 10 row 10): a detector that cannot run says why, once; no
event is stamped before the first sample; recovering nothing is an error."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from telemetry_tools import Block, ChannelRegistry, ChannelSpec
from telemetry_tools.errors import ConfigError
from telemetry_tools.lco_detector import LcoConfig
from telemetry_tools.pipeline import Pipeline, PipelineConfig

ROOT = Path(__file__).resolve().parents[1]


def _ramp(name, quantity, unit):
    reg = ChannelRegistry([ChannelSpec(name, unit, quantity, 100.0)])
    t = np.arange(3000) / 100
    return reg, [Block("g", k, k * 10**9, 100.0, (name,), (50 + 10 * t[k * 100:(k + 1) * 100])
                       [:, None]) for k in range(30)]


def test_a_detector_that_cannot_run_says_why_once():
    reg, blocks = _ramp("x", "other", "1")  # a CSV whose channel has quantity "other"
    ev = Pipeline(reg).run(blocks)
    notes = [e.message for e in ev if e.kind.value == "note"]
    assert len(notes) == 3 and all(e.t_ns == 0 for e in ev if e.kind.value == "note")
    assert any("no hinge-moment channel" in n and "no zero-crossing" in n for n in notes)
    assert any("no accelerometer" in n and "LCO detector does not run" in n for n in notes)
    assert any("quantity 'other'" in n and "(x)" in n for n in notes)
    # said once: chunked differently, the same notes
    assert Pipeline(reg).run(blocks[:3]) and len(
        [e for e in Pipeline(reg).run(blocks) if e.kind.value == "note"]) == 3


def test_no_event_before_the_first_sample():
    """A moment that starts inside the band was reported at t = -0.150 s (the smoothing
    delay taken off the first sample's time)."""
    reg, blocks = _ramp("hinge_moment_nm", "hinge_moment", "N·m")
    ev = Pipeline(reg).run(blocks)
    assert min(e.t_ns for e in ev) == 0
    enter = [e for e in ev if e.kind.value == "zero_band_enter"]
    assert enter and enter[0].t_ns == 0
    offset = next(e for e in ev if e.kind.value == "zero_offset")
    assert "no dynamic-pressure channel" in offset.message  # not "0.0 s on the ground"


def test_a_configured_channel_that_is_not_in_the_stream_is_an_error():
    reg, _ = _ramp("accel_g", "acceleration", "g")
    with pytest.raises(ConfigError, match=r"\[lco\] channels \['acc_tip_g'\] are not in the "
                       r"stream; its accelerometers: \['accel_g'\]"):
        Pipeline(reg, PipelineConfig(lco=LcoConfig(channels=("acc_tip_g",))))


def test_recovering_nothing_is_an_error_and_writes_nothing(tmp_path):
    from telemetry_tools.mcap_io import write_recording

    reg, blocks = _ramp("accel_g", "acceleration", "g")
    full = tmp_path / "f.mcap"
    write_recording(full, blocks, registry=reg)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(full.read_bytes()[:40])  # the header only
    r = subprocess.run([sys.executable, "-m", "telemetry_tools.cli", "recover", str(cut),
                        str(tmp_path / "out.mcap")], capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and "nothing to recover" in r.stderr, (r.stdout, r.stderr)
    assert "Traceback" not in r.stderr and not (tmp_path / "out.mcap").exists()
