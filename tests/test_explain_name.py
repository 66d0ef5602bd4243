"""``lco explain`` end to end on simulator flights with a concealed effect (in-family: the
simulator made both the recording and, by export, the analyst's model).

Each flight is the first test point of ``ht_clearance_lco_free`` (a wind-up turn through
zero hinge moment, a sweep, turbulence) with one effect added to the truth; the model is
the scenario's linear part with a perfect gauge. The effect is concealed: no oscillation
of the surface above 0.05 deg.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest

from simulator.elements import CubicStiffness
from simulator.export import export_linear_model
from simulator.run import FlightSimulator
from simulator.scenario import load_scenario
from telemetry_tools.explain import ExplainConfig, explain


def _flight(kind: str, size: float):
    s = load_scenario("ht_clearance_lco_free")
    clean_gauge = replace(s.strain_gauge, offset_nm=0.0, nonlinearity_nm=0.0, gain_error=0.0)
    s = replace(s, test_points=s.test_points[:1], strain_gauge=clean_gauge)
    model = export_linear_model(s)
    K = s.structure.hinge_stiffness_nm_per_rad()
    els = []
    for e in s.elements:
        if type(e).__name__ == "Freeplay":
            els.append(replace(e, half_width_rad=math.radians(size), enabled=kind == "freeplay"))
        elif type(e).__name__ == "LuGreFriction":
            els.append(replace(e, enabled=kind == "friction", fc=size, fs=1.5 * size))
        else:
            els.append(e)
    if kind == "cubic":
        hinge = s.structure.dof_names[s.structure.hinge_dof]
        els.append(CubicStiffness(hinge, "command", K, size * K))
    gauge = replace(clean_gauge, offset_nm=size if kind == "bias" else 0.0,
                    nonlinearity_nm=size if kind == "gauge" else 0.0,
                    nonlinearity_width_nm=40.0)
    s = replace(s, elements=tuple(els), strain_gauge=gauge)
    sim = FlightSimulator(s)
    blocks = sim.run()
    # Concealed: no oscillation above 0.05 deg. (The truth record's own criterion, an
    # envelope above half the freeplay, counts the random response of a 0.02 deg gap.)
    assert all(x["amplitude_deg"] < 0.05 for x in sim.truth.lco_intervals)
    return model, blocks, sim


@pytest.fixture(scope="module")
def control():
    model, blocks, sim = _flight("none", 0.0)
    return model, blocks, sim, explain(model, blocks, sim.registry)


def test_a_flight_as_modelled_has_no_missing_physics(control):
    model, blocks, sim, r = control
    assert r.naming.verdict == "none", r.summary()
    # the ground run before the recording gap is left out, and said so
    assert r.left_out_ns and r.t_range_ns[0] == sim.t_flight0_ns
    doc = json.loads(json.dumps(r.to_dict(), allow_nan=False))  # strict JSON
    assert doc["verdict"] == "none" and doc["windows"]
    # the model right: the residual spectrum stays in its 95 % Gamma band at about 95 % of
    # the bins on every output (the spectral form of a white residual)
    white = doc["residual_whiteness"]
    assert len(white) == len(model.outputs)
    assert all(0.85 <= w <= 1.0 for w in white.values()), white
    lo, hi = doc["residual_band"]
    assert 0.6 < lo < 1 < hi < 1.4


def test_a_concealed_freeplay_is_named_and_its_half_width_read(control, tmp_path):
    model, blocks, sim = _flight("freeplay", 0.02)
    r = explain(model, blocks, sim.registry)
    assert r.naming.top == "freeplay", r.summary()
    hw = r.naming.hypotheses[0].parameters["half_width_deg"]
    assert hw == pytest.approx(0.02, rel=0.2)
    assert "freeplay" in r.naming.text and "0.02" in r.naming.text
    # the fitted law, its profile-likelihood interval, and the held-out fit improving
    (fit,) = r.fits
    lo, hi = fit.intervals["half_width_deg"]
    assert 0 < hi - lo < 0.2 * 0.02  # a real interval, narrower than 20 % of the gap
    assert lo - 0.1 * 0.02 < 0.02 < hi + 0.1 * 0.02  # about the truth
    assert fit.parameters["half_width_deg"] == pytest.approx(0.02, rel=0.1)
    assert fit.improvement > 0.7 and fit.delta_aic > 10
    # the gap, fitted on the static line, linearised per window: the joint softens where
    # the surface crosses the band, as the spectral fit found there, and nowhere else
    w_u, p_u = max(zip(r.evidence.windows, r.predictions),
                   key=lambda x: x[0].fit.nll_nominal - x[0].fit.nll)
    assert w_u.load == "unloaded" and p_u.psi < 0.9 and p_u.share_of_gain > 0.7
    assert all(p.psi > 0.98 for w, p in zip(r.evidence.windows, r.predictions)
               if w.load == "loaded")
    # written back into the analyst's model (the joint's law) and read again
    from telemetry_tools.explain import flight_fitted_model, load_model, save_model

    fitted, notes = flight_fitted_model(model, "freeplay", fit.parameters, r.evidence)
    assert notes == ()
    back = load_model(save_model(fitted, tmp_path / "fitted.toml"))
    law = back.joint().law
    assert law.kind == "freeplay"
    assert law.parameters["half_width"] == pytest.approx(
        math.radians(fit.parameters["half_width_deg"]), rel=1e-9)
    p = {v.name: 1.0 for v in model.schedule}
    assert np.array_equal(back.A.at(p), model.A.at(p))
    # the scenario with the element added: flown again and explained, it gives the gap back
    import tomllib
    from importlib import resources

    from simulator.export import fitted_scenario_document
    from simulator.scenario import parse_scenario
    import tomli_w

    doc = tomllib.loads((resources.files("simulator.scenarios")
                         / "ht_clearance_lco_free.toml").read_text(encoding="utf-8"))
    sdoc, notes = fitted_scenario_document(doc, "freeplay", dict(fit.parameters))
    assert notes == ()
    s2 = parse_scenario(tomli_w.dumps(sdoc), "fitted")
    on = [e for e in s2.elements if e.enabled]
    assert len(on) == 1 and type(on[0]).__name__ == "Freeplay"
    assert math.degrees(on[0].half_width_rad) == pytest.approx(
        fit.parameters["half_width_deg"], rel=1e-9)
    sim2 = FlightSimulator(replace(s2, test_points=s2.test_points[:1]))
    again = explain(model, sim2.run(), sim2.registry)
    assert again.naming.top == "freeplay"
    assert again.fits[0].parameters["half_width_deg"] == pytest.approx(
        fit.parameters["half_width_deg"], rel=0.1)
    assert fitted_scenario_document(doc, "missing_mode", {"frequency_hz": 17.0})[0] is None
    # a gauge's bias is an output map, not a joint element: nothing is written
    none, why = flight_fitted_model(model, "gauge_bias", {"bias": 3.0}, r.evidence)
    assert none is None and "not an element" in why[0]


def test_a_concealed_friction_is_named_and_its_level_read_from_the_gauge(tmp_path):
    # LuGre (Canudas de Wit et al. 1995), Coulomb level 1 N·m per span, static 1.5: the
    # sweep drives the joint well past its Stribeck speed, where it holds the Coulomb level
    model, blocks, sim = _flight("friction", 1.0)
    r = explain(model, blocks, sim.registry)
    assert r.naming.top == "friction", r.summary()
    span = load_scenario("ht_clearance_lco_free").structure.span_m
    fr = r.evidence.friction
    assert fr is not None and fr.rate == "joint"  # the element sits between surface and command
    assert r.naming.hypotheses[0].parameters["coulomb_moment"] == pytest.approx(
        1.0 * span, rel=0.2)
    assert abs(fr.level - span) < 0.2 * span and fr.z > 5
    # the level, read from the gauge, linearised per window, explains the spectra: it
    # recovers most of what a free joint damping gains there (an independent check)
    assert r.spectral_share > 0.8
    assert all(abs(p.eta - w.fit.eta) < 4 * w.fit.eta_se + 0.1
               for w, p in zip(r.evidence.windows, r.predictions))
    # its fit: held out, the level removes misfit and earns its parameter
    (fit,) = r.fits
    assert fit.mechanism == "friction" and fit.improvement > 0.1 and fit.delta_aic > 10
    lo, hi = fit.intervals["coulomb_moment"]
    assert lo < fr.level < hi
    from telemetry_tools.explain_report import friction_figure, report_html

    assert friction_figure(r) is not None
    # line, windows, modes, friction, residual
    assert report_html(r).count("Plotly.newPlot") == 5
    from telemetry_tools.explain import flight_fitted_model

    fitted, _ = flight_fitted_model(model, "friction", r.naming.hypotheses[0].parameters,
                                    r.evidence)
    law = fitted.joint().law
    assert law.kind == "friction" and law.parameters["level"] == pytest.approx(fr.level)
    assert 0 < law.parameters["smoothing_rate"] < fr.threshold_rate
    # through the CLI, the scenario as the model: both write-backs
    import tomllib

    from telemetry_tools.cli import main
    from telemetry_tools.explain import load_model
    from telemetry_tools.mcap_io import write_recording

    rec = tmp_path / "friction.mcap"
    write_recording(rec, blocks, registry=sim.registry, metadata=sim.metadata)
    out = tmp_path / "out"
    assert main(["explain", str(rec), "--model", "ht_clearance_lco_free", "-o", str(out)]) == 0
    assert load_model(out / "model_fitted.toml").joint().law.kind == "friction"
    sdoc = tomllib.loads((out / "scenario_fitted.toml").read_text(encoding="utf-8"))
    (lugre,) = [e for e in sdoc["elements"] if e.get("enabled", True)]
    assert lugre["type"] == "lugre" and lugre["fc"] == pytest.approx(fr.level / span, rel=0.05)


def test_a_gauge_bias_is_named_and_read(control):
    model, blocks, sim = _flight("bias", 25.0)
    r = explain(model, blocks, sim.registry)
    assert r.naming.top == "gauge_bias", r.summary()
    assert r.naming.hypotheses[0].parameters["bias"] == pytest.approx(25.0, rel=0.2)
    assert r.fits[0].parameters["bias"] == pytest.approx(25.0, rel=0.05)


def test_a_gauge_near_zero_nonlinearity_is_an_output_map_error(control):
    model, blocks, sim = _flight("gauge", 15.0)
    r = explain(model, blocks, sim.registry)
    assert r.naming.top == "gauge_nonlinearity", r.summary()
    (fit,) = r.fits  # HM + 15 tanh(HM / 40) fitted: amplitude and width read back
    assert fit.parameters["amplitude"] == pytest.approx(15.0, rel=0.2)
    assert fit.parameters["width"] == pytest.approx(40.0, rel=0.3)
    assert fit.improvement > 0.7


def test_a_cubic_hardening_spring_is_named(control):
    # k3 = 300 K per rad^2: the slope K + 3 k3 d^2 is 14 % up at the flight's 0.7 deg
    model, blocks, sim = _flight("cubic", 300.0)
    r = explain(model, blocks, sim.registry)
    assert r.naming.top == "cubic_hardening", r.summary()
    ratio = r.naming.hypotheses[0].parameters["k_cubic"] / model.joints[0].stiffness
    assert ratio == pytest.approx(300.0, rel=0.25)


def test_a_command_path_delay_is_named_and_read(control):
    """The recorded command written 3 ms ahead of the one the surface followed: to the
    model the command path holds 3 ms."""
    from telemetry_tools.blocks import Block

    model, blocks, sim, _ = control
    ch = "excitation_cmd_deg"
    fast = [b for b in blocks if ch in b.channels]
    x = np.concatenate([np.asarray(b.column(ch)) for b in fast])
    n = int(round(0.003 * fast[0].rate_hz))
    x = np.concatenate([x[n:], np.repeat(x[-1:], n)])
    out, i = [], 0
    col = fast[0].channels.index(ch)
    for b in blocks:
        if ch in b.channels:
            data = np.array(b.data)
            data[:, col] = x[i:i + len(data)]
            i += len(data)
            b = Block(b.group, b.seq, b.t0_ns, b.rate_hz, b.channels, data)
        out.append(b)
    r = explain(model, out, sim.registry)
    assert r.naming.top == "command_delay", r.summary()
    assert r.naming.hypotheses[0].parameters["delay_s"] == pytest.approx(0.003, abs=0.001)
    # fitted held out on alternate groups of the transfer's bins
    (fit,) = r.fits
    lo, hi = fit.intervals["delay_s"]
    assert lo < 0.003 < hi and hi - lo < 0.002
    assert fit.improvement > 0.5 and fit.delta_aic > 10
    # and the flight as recorded shows none
    delay = control[3].evidence.finding("command_transfer", "delay")
    assert abs(delay.value) < 0.0005 and not delay.significant


def test_explain_config_refuses_unknown_keys():
    from telemetry_tools.errors import ConfigError

    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['windows_s'\]"):
        ExplainConfig.from_dict({"locate": {"windows_s": 3.0}})
    with pytest.raises(ConfigError, match=r"unknown table\(s\) \['model'\]"):
        ExplainConfig.from_dict({"model": {}})
    with pytest.raises(ConfigError, match=r"\[name\].min_gap_deg = 'small': must be a finite"):
        ExplainConfig.from_dict({"name": {"min_gap_deg": "small"}})
    with pytest.raises(ConfigError, match=r"\[locate\].band_hz = \[30, 5\]"):
        ExplainConfig.from_dict({"locate": {"band_hz": [30, 5]}})
    cfg = ExplainConfig.from_dict({"locate": {"band_hz": [5, 60], "window_s": 8}})
    assert cfg.locate.band_hz == (5.0, 60.0) and cfg.locate.window_s == 8


def test_lco_explain_reads_a_recording_and_names_what_is_missing(control, tmp_path, capsys):
    """The CLI on a recorded flight, with the scenario as the model (form 1), and the bad
    inputs of the issue: a channel the recording lacks, an unstable model, a recording
    without the inputs the model needs. Each is one line naming what is missing."""
    from telemetry_tools.cli import main
    from telemetry_tools.explain import model_document, parse_model, save_model
    from telemetry_tools.mcap_io import write_recording

    model, blocks, sim, _ = control
    rec = tmp_path / "flight.mcap"
    write_recording(rec, blocks, registry=sim.registry, metadata=sim.metadata)
    assert main(["explain", str(rec), "--model", "ht_clearance_lco_free", "--json",
                 "-o", str(tmp_path / "report")]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["verdict"] == "none" and doc["recording"] == str(rec)
    assert json.loads((tmp_path / "report" / "explain.json").read_text())["verdict"] == "none"
    assert not (tmp_path / "report" / "model_fitted.toml").exists()  # nothing to write in

    bad = model_document(model)
    bad["outputs"][0]["channel"] = "HM_NOT_RECORDED"
    save_model(parse_model(bad), tmp_path / "missing.toml")
    assert main(["explain", str(rec), "--model", str(tmp_path / "missing.toml")]) == 2
    err = capsys.readouterr().err
    assert "HM_NOT_RECORDED" in err and "The recording has" in err

    unstable = model_document(model)
    A = np.array(unstable["matrices"]["A"]["const"])
    A[:2, :2] += 50.0 * np.eye(2)  # negative damping on both modes
    unstable["matrices"]["A"]["const"] = A.tolist()
    save_model(parse_model(unstable), tmp_path / "unstable.toml")
    assert main(["explain", str(rec), "--model", str(tmp_path / "unstable.toml")]) == 2
    assert "is unstable at" in capsys.readouterr().err

    no_cmd = [b for b in blocks if "excitation_cmd_deg" not in b.channels]
    reg = sim.registry.__class__()
    for spec in sim.registry:
        if spec.name not in sim.fast_channels:
            reg.register(spec)
    rec2 = tmp_path / "no_fast.mcap"
    write_recording(rec2, no_cmd, registry=reg, metadata=sim.metadata)
    assert main(["explain", str(rec2), "--model", "ht_clearance_lco_free"]) == 2
    err = capsys.readouterr().err
    assert "input 'command': role:excitation" in err and "hinge_moment_nm" in err


def test_a_band_the_recording_cannot_hold_is_one_clear_error(control):
    from telemetry_tools.errors import ValidationError

    model, blocks, sim, _ = control
    cfg = ExplainConfig.from_dict({"locate": {"band_hz": [5.0, 1500.0]}})
    with pytest.raises(ValidationError, match=r"spectral band 5-1.5e\+03 Hz at a sample rate "
                                              r"of 2000 Hz"):
        explain(model, blocks, sim.registry, cfg)
