"""Binding a linear model file to a recording (telemetry_tools.explain.drive_from_blocks)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from telemetry_tools.atmosphere import isa, speed_of_sound_mps
from telemetry_tools.errors import UnknownChannelError, ValidationError
from telemetry_tools.explain import check_stable, drive_from_blocks, parse_model, simulate_linear

from test_explain_model import _example_doc


@pytest.fixture(scope="module")
def rec():
    from testgen import draw_spec, generate

    # names of another simulator: HM_ELEV_L, ELEV_POS, FCS_EXC_CMD, qbar_Pa, NZ_CG, MACH_NO
    return generate(draw_spec(7, band_rms_g=0.2))


def _model(**outputs):
    doc = _example_doc()
    doc["outputs"][0]["channel"] = outputs.get("hinge", "HM_ELEV_L")
    doc["outputs"][1]["channel"] = outputs.get("position", "ELEV_POS")
    return doc


def _series(rec, name):
    g = [b for b in rec.blocks if name in b.channels]
    return (np.concatenate([b.times_ns() for b in g]),
            np.concatenate([np.asarray(b.column(name), float) for b in g]))


def test_inputs_are_found_by_role_held_and_multiplied_in_the_model_s_units(rec):
    m = parse_model(_model(), "m.toml")
    d = drive_from_blocks(m, rec.blocks, rec.registry)
    assert d.bound["delta_cmd"] == "FCS_EXC_CMD" and d.bound["hm_qnz"] == "qbar_Pa x NZ_CG"
    assert np.all(np.diff(d.t_ns) == 500_000)  # the fastest channel's 2 kHz
    t_q, q = _series(rec, "qbar_Pa")
    t_n, nz = _series(rec, "NZ_CG")
    t_c, cmd = _series(rec, "FCS_EXC_CMD")
    # sample and hold: at each grid time, the latest sample at or before it
    for k in (0, 1, 39, 40, 41, 12_345, len(d.t_ns) - 1):
        t = d.t_ns[k]
        qk = q[np.flatnonzero(t_q <= t)[-1]]
        nk = nz[np.flatnonzero(t_n <= t)[-1]]
        ck = cmd[np.flatnonzero(t_c <= t)[-1]]
        assert d.u[k, 2] == pytest.approx(0.001 * qk * nk, rel=1e-12)
        assert d.u[k, 1] == pytest.approx(-0.002 * qk, rel=1e-12)
        assert d.u[k, 0] == pytest.approx(math.radians(ck), rel=1e-6)
        assert d.schedule["q"][k] == qk
    assert np.all(d.u[:, 3] == 0)  # the gust is not measured
    # the position channel in deg, the model's output in rad
    t_p, pos = _series(rec, "ELEV_POS")
    i = np.searchsorted(t_p, d.t_ns[100])
    assert d.measured[100, 1] == pytest.approx(math.radians(pos[i]), rel=1e-6)


def test_a_constant_input_is_held_at_its_value(rec):
    doc = _model()
    doc["inputs"].append({"name": "preload", "unit": "N·m", "value": 35.0})
    for row in doc["matrices"]["B"]["const"]:
        row.append(0.0)
    for row in doc["matrices"]["B"]["terms"]["rho_u"]:
        row.append(0.0)
    for row in doc["matrices"]["D"]["const"]:
        row.append(1.0)
    for key in ("displacement_input", "rate_input"):
        doc["joints"][0][key].append(0.0)
    d = drive_from_blocks(parse_model(doc, "m.toml"), rec.blocks, rec.registry)
    assert np.all(d.u[:, 4] == 35.0) and d.bound["preload"] == "constant 35"


def test_airspeed_and_density_come_from_mach_and_pressure_altitude_through_the_isa(rec):
    doc = _model()
    doc["schedule"]["u_tas"] = {"true_airspeed_mps": 1}
    doc["schedule"]["rho_u"] = {"density_kgpm3": 1, "true_airspeed_mps": 1}
    d = drive_from_blocks(parse_model(doc, "m.toml"), rec.blocks, rec.registry)
    t_m, mach = _series(rec, "MACH_NO")
    t_h, alt_ft = _series(rec, "ALT_PRESS")
    k = 5000
    m_k = mach[np.flatnonzero(t_m <= d.t_ns[k])[-1]]
    h_k = alt_ft[np.flatnonzero(t_h <= d.t_ns[k])[-1]] * 0.3048
    temp, _, rho = isa(h_k)
    assert d.schedule["u_tas"][k] == pytest.approx(m_k * speed_of_sound_mps(temp), rel=1e-12)
    assert d.schedule["rho_u"][k] == pytest.approx(rho * m_k * speed_of_sound_mps(temp),
                                                   rel=1e-12)
    # ISA at 11 km against the published table (ICAO Doc 7488: 216.65 K, 22 632 Pa)
    t11, p11, rho11 = isa(11_000.0)
    assert (t11, round(p11), round(rho11, 4)) == (pytest.approx(216.65), 22632, 0.3639)


def test_every_channel_or_role_the_recording_lacks_is_named_in_one_error(rec):
    doc = _model(hinge="STRAIN_GAUGE_7")
    doc["inputs"][0]["channels"] = ["role:excitation", "AOA_VANE"]
    with pytest.raises(UnknownChannelError) as e:
        drive_from_blocks(parse_model(doc, "m.toml"), rec.blocks, rec.registry)
    msg = str(e.value)
    assert "STRAIN_GAUGE_7" in msg and "AOA_VANE" in msg and "HM_ELEV_L" in msg
    assert isinstance(e.value, KeyError)
    # a role that no channel plays
    from telemetry_tools.channels import ChannelRegistry

    doc = _model()
    doc["inputs"][0]["channels"] = ["role:cas", "role:excitation"]
    without_cas = ChannelRegistry([s for s in rec.registry if s.name != "KCAS"])
    with pytest.raises(UnknownChannelError, match=r"role:cas \(no channel plays role 'cas'\)"):
        drive_from_blocks(parse_model(doc, "m.toml"), rec.blocks, without_cas)


def test_an_unstable_model_is_refused_naming_the_condition_and_eigenvalue(rec):
    m = parse_model(_model(), "m.toml")
    d = drive_from_blocks(m, rec.blocks, rec.registry)
    check_stable(m, d.schedule)  # the example is stable where this recording flew
    doc = _model()
    # aerodynamic damping of the wrong sign
    doc["matrices"]["A"]["terms"]["rho_u"] = [[+0.05, 0.0], [0.0, 0.0]]
    bad = parse_model(doc, "bad.toml")
    with pytest.raises(ValidationError, match=r"unstable at .*eigenvalue .* check the signs"):
        check_stable(bad, drive_from_blocks(bad, rec.blocks, rec.registry).schedule)


def test_the_bound_model_flies_on_the_recording_s_grid(rec):
    """End to end on a recording of another generator: bound, checked and flown over 10 s.
    Its q moves by about 1 % here, so at rel_tol = 2 % the matrices are discretised once,
    at rel_tol = 0 at every change of the held 50 Hz schedule (about 50 times a second at
    most); both flights agree to the schedule's own effect."""
    m = parse_model(_model(), "m.toml")
    d = drive_from_blocks(m, rec.blocks, rec.registry)
    check_stable(m, d.schedule)
    sl = slice(0, 20_000)
    sched = {k: v[sl] for k, v in d.schedule.items()}
    coarse = simulate_linear(m, d.t_ns[sl], d.u[sl], sched, rel_tol=0.02)
    fine = simulate_linear(m, d.t_ns[sl], d.u[sl], sched)
    assert len(coarse.rediscretised) == 1
    changes = 1 + np.count_nonzero(np.any(np.diff(np.column_stack(list(sched.values())),
                                                  axis=0) != 0, axis=1))
    assert len(fine.rediscretised) == changes and changes <= 10 * 50 + 1
    rms = np.sqrt(np.mean(fine.y[:, 0] ** 2))
    assert np.all(np.isfinite(fine.y)) and rms > 0
    # q moving 1 % changes the hinge stiffness by about 2.5e-4 of itself
    assert np.sqrt(np.mean((coarse.y[:, 0] - fine.y[:, 0]) ** 2)) < 1e-3 * rms


def test_lco_model_check_reports_the_binding_or_one_error_naming_what_is_missing(rec, tmp_path,
                                                                                 capsys):
    """The command line, end to end through an MCAP file: the binding report (JSON), and
    exit status 2 with every missing channel named when the model asks for more."""
    import json

    import tomli_w

    from telemetry_tools.cli import main
    from telemetry_tools.mcap_io import write_recording

    path = tmp_path / "flight.mcap"
    write_recording(path, [b for b in rec.blocks if b.t0_ns < 20e9], registry=rec.registry)
    good = tmp_path / "good.toml"
    good.write_text(tomli_w.dumps(_model()), encoding="utf-8")
    assert main(["model", "check", str(good), str(path), "--json"]) == 0
    rep = json.loads(capsys.readouterr().out)
    assert rep["bound"]["hm_qnz"] == "qbar_Pa x NZ_CG" and rep["unmeasured"] == ["gust"]
    assert rep["rate_hz"] == pytest.approx(2000.0) and rep["schedule_range"]["q"][0] > 0
    bad = tmp_path / "bad.toml"
    bad.write_text(tomli_w.dumps(_model(hinge="HM_RUDDER", position="RUD_POS")),
                   encoding="utf-8")
    assert main(["model", "check", str(bad), str(path)]) == 2
    err = capsys.readouterr().err
    assert "lco model: error:" in err and "HM_RUDDER" in err and "RUD_POS" in err


def test_a_channel_in_another_unit_of_its_quantity_is_converted_and_an_invalid_one_refused(rec):
    """The same recording with the gauge in kN·m binds to the same numbers; a gauge with
    invalid (NaN) samples is refused naming the channel and the count."""
    from dataclasses import replace

    from telemetry_tools.blocks import Block
    from telemetry_tools.channels import ChannelRegistry

    m = parse_model(_model(), "m.toml")
    base = drive_from_blocks(m, rec.blocks, rec.registry)
    reg = ChannelRegistry([replace(s, unit="kN·m") if s.name == "HM_ELEV_L" else s
                           for s in rec.registry])

    def scaled(b, f):
        if "HM_ELEV_L" not in b.channels:
            return b
        data = np.array(b.data, copy=True)
        j = b.channels.index("HM_ELEV_L")
        data[:, j] = f(data[:, j])
        return Block(b.group, b.seq, b.t0_ns, b.rate_hz, b.channels, data)

    knm = drive_from_blocks(m, [scaled(b, lambda x: x / 1000.0) for b in rec.blocks], reg)
    np.testing.assert_allclose(knm.measured[:, 0], base.measured[:, 0], rtol=1e-6)
    k = [i for i, b in enumerate(rec.blocks) if "HM_ELEV_L" in b.channels][10]
    holed = [scaled(b, lambda x: np.where(np.arange(len(x)) == 3, np.nan, x))
             if i == k else b for i, b in enumerate(rec.blocks)]
    with pytest.raises(ValidationError, match=r"channel 'HM_ELEV_L' holds 1 invalid"):
        drive_from_blocks(m, holed, rec.registry)


def test_timestamps_jittered_by_a_few_ns_are_no_gap(rec):
    """A recorder that rounds its block times (a few ns either way) has no gap: the whole
    stretch is bound, nothing left out."""
    from telemetry_tools.blocks import Block

    rng = np.random.default_rng(5)
    jittered = [Block(b.group, b.seq, b.t0_ns + int(rng.integers(-2, 3)), b.rate_hz,
                      b.channels, b.data) if b.group != "flight" else b for b in rec.blocks]
    m = parse_model(_model(), "m.toml")
    whole = drive_from_blocks(m, rec.blocks, rec.registry)
    d = drive_from_blocks(m, jittered, rec.registry)
    # (the jitter may move the common stretch's ends by a sample)
    assert not d.left_out_ns and abs(d.t_ns.size - whole.t_ns.size) <= 2
