"""The `lco` command: thin wrappers, clear errors, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from telemetry_tools.cli import build_parser, main
from telemetry_tools.mcap_io import open_recording, write_recording

from conftest import make_blocks

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_flights" / "f16_gvt_multisine.mcap"


def run_lco(*args):
    return subprocess.run([sys.executable, "-m", "telemetry_tools.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT)


def test_help_lists_every_subcommand_with_one_line():
    out = run_lco("--help")
    assert out.returncode == 0
    sub = build_parser()._subparsers._group_actions[0]
    for name in sub.choices:
        assert f"    {name} " in out.stdout, name
    assert {"demo", "info", "convert", "recover", "send", "receive"} <= set(sub.choices)


def test_info_on_the_sample_flight(capsys):
    assert main(["info", str(SAMPLE)]) == 0
    text = capsys.readouterr().out
    assert "group gvt: 400 Hz, 3 channels, 32768 samples" in text
    assert "force_shaker_norm" in text and "complete" in text
    assert main(["info", "--json", str(SAMPLE)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["groups"]["gvt"]["n_samples"] == 32768


def test_sample_flight_matches_its_source_data():
    """The committed recording holds the published F-16 GVT numbers (5 significant digits)."""
    src = ROOT.parent / "shared" / "data" / "realdata" / "f16_subset.txt"
    if not src.exists():
        pytest.skip("shared/data is not beside this checkout")
    ref = np.loadtxt(src, delimiter=",")
    with open_recording(SAMPLE) as rec:
        df = rec.to_dataframe("gvt")
    assert df.shape == ref.shape
    assert np.array_equal(df.to_numpy(), ref.astype(np.float32))


def test_errors_exit_2_with_a_message(tmp_path):
    bad = tmp_path / "x.csv"
    bad.write_text("t_ns,nz_g\nns,g\n0,1\n0,2\n")
    out = run_lco("convert", bad, tmp_path / "x.mcap")
    assert out.returncode == 2
    assert "row 4" in out.stderr and "repeats the previous time" in out.stderr
    assert "Traceback" not in out.stderr
    out = run_lco("info", bad)
    assert out.returncode == 2 and "not an MCAP file" in out.stderr and str(bad) in out.stderr


def test_recover_command(tmp_path):
    path = tmp_path / "f.mcap"
    write_recording(path, make_blocks(n_fast=100), chunk_size_bytes=8192)
    raw = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(raw[: len(raw) * 2 // 3])
    out = run_lco("recover", cut, tmp_path / "ok.mcap")
    assert out.returncode == 0, out.stderr
    assert "source was incomplete" in out.stdout
    with open_recording(tmp_path / "ok.mcap") as rec:
        assert rec.integrity.complete and rec.groups["fast"].n_samples > 0


def test_send_and_receive_commands_round_trip(tmp_path):
    """`lco receive` records what `lco send` replays, sample for sample."""
    import re

    rx = subprocess.Popen([sys.executable, "-m", "telemetry_tools.cli", "receive",
                           "udp://127.0.0.1:0", "-o", str(tmp_path / "rx.mcap"),
                           "--idle-timeout", "1.0"], stdout=subprocess.PIPE, text=True, cwd=ROOT)
    first = rx.stdout.readline()
    m = re.search(r"listening on udp://127.0.0.1:(\d+)", first)
    assert m, first
    tx = run_lco("send", SAMPLE, "--to", f"udp://127.0.0.1:{m.group(1)}", "--speed", "0")
    assert tx.returncode == 0, tx.stderr
    out, _ = rx.communicate(timeout=30)
    assert rx.returncode == 0
    assert "lost 0" in out and "recorded" in out
    with open_recording(SAMPLE) as a, open_recording(tmp_path / "rx.mcap") as b:
        da, db = a.to_dataframe("gvt"), b.to_dataframe("gvt")
        assert b.integrity.complete
    assert np.array_equal(da.index, db.index)
    assert da.to_numpy().tobytes() == db.to_numpy().tobytes()
    assert db.attrs["units"] == da.attrs["units"]


def test_simulate_and_flutter_commands(tmp_path):
    out = tmp_path / "b.mcap"
    res = run_lco("simulate", "ht_clearance_lco", "-o", out, "--duration", "3")
    assert res.returncode == 0, res.stderr
    truth = json.loads((tmp_path / "b.truth.json").read_text())
    assert truth["scenario"] == "ht_clearance_lco" and truth["parameters"]["elements"]
    with open_recording(out) as rec:
        assert set(rec.groups) == {"fast", "flight"} and rec.integrity.complete
        assert "ht_clearance" not in json.dumps(rec.metadata.to_dict())
    res = run_lco("flutter", "conner_tunnel_sweep", "--plot", tmp_path / "vg.html")
    assert res.returncode == 0, res.stderr
    assert "flutter speed 23.8" in res.stdout and "LCO amplitude" in res.stdout
    assert (tmp_path / "vg.html").stat().st_size > 1000
    res = run_lco("simulate", tmp_path / "missing.toml", "-o", out)
    assert res.returncode == 2 and "missing.toml" in res.stderr and "Traceback" not in res.stderr


def test_detect_command_prints_the_pipelines_events_in_time_order(tmp_path):
    """`lco detect` is a thin wrapper: the same events as the library, one line each with
    units, or JSON lines that validate against the event schema; the documented example
    configuration is accepted."""
    import jsonschema

    from telemetry_tools import EVENT_JSON_SCHEMA
    from telemetry_tools.pipeline import run_pipeline
    from telemetry_tools.sources import RecordingSource

    flight = ROOT / "sample_flights" / "sim_b_lco.mcap"
    text = run_lco("detect", flight)
    assert text.returncode == 0, text.stderr
    lines = text.stdout.splitlines()
    assert any("lco_onset" in ln and "KNOCK IT OFF" in ln and " Hz" in ln for ln in lines)
    assert any("zero_crossing" in ln and "N·m/s" in ln for ln in lines)
    js = run_lco("detect", "--json", flight)
    docs = [json.loads(ln) for ln in js.stdout.splitlines()]
    for d in docs:
        jsonschema.validate(d, EVENT_JSON_SCHEMA)
    times = [d["t_ns"] for d in docs]
    assert times == sorted(times)
    ref = run_pipeline(RecordingSource(flight))
    assert [(d["kind"], d["t_ns"]) for d in docs] == [(e.kind.value, e.t_ns) for e in ref]
    # the documented example runs on every sample flight; the scenario (d) one names its
    # channels (the sample flights of the simulator have them)
    for f in ("sim_b_lco.mcap", "f16_gvt_multisine.mcap"):
        cfg = run_lco("detect", "--config", ROOT / "docs" / "detect_example.toml",
                      ROOT / "sample_flights" / f)
        assert cfg.returncode == 0, (f, cfg.stderr)
    cfg = run_lco("detect", "--config", ROOT / "docs" / "detect_scenario_d.toml", flight)
    assert cfg.returncode == 0, cfg.stderr
    gvt = run_lco("detect", "--config", ROOT / "docs" / "detect_scenario_d.toml",
                  ROOT / "sample_flights" / "f16_gvt_multisine.mcap")
    assert gvt.returncode == 2 and "not in the stream" in gvt.stderr
    bad = tmp_path / "bad.toml"
    bad.write_text("[lco]\nk_sgima = 3\n")
    err = run_lco("detect", "--config", bad, flight)
    assert err.returncode == 2 and "k_sgima" in err.stderr
