"""The response path of ``lco explain`` (a model without process noise, compared sample by
sample): the first-order hold against the closed form, the moment-law kernel against an
independent integrator (scipy's DOP853), each law named and sized on records integrated
by that independent integrator, a control with only linear errors, and the Silverbox
benchmark (Wigren & Schoukens, ECC 2013): a cubic spring, held-out NRMSE <= 1 %."""

from __future__ import annotations

import functools
import gzip
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from telemetry_tools.errors import ConfigError, ValidationError
from telemetry_tools.explain import (ExplainConfig, augmented_model, explain, fly_model,
                                    load_model, save_model, simulate_linear)
from telemetry_tools.explain._drive import ModelDrive
from telemetry_tools.explain._kernels import LAW_CUBIC, LAW_FREEPLAY, LAW_FRICTION, LAW_JENKINS
from telemetry_tools.explain._response import (ResponseConfig, _split, explain_response,
                                               fly_joint, joint_system, name_response)

ROOT = Path(__file__).resolve().parents[1]
from testgen import lab  # noqa: E402
from testgen.lab import F_HZ, RATE_HZ, ZETA, model_text  # noqa: E402

DURATION_S = 8.0
W = 2 * np.pi * F_HZ
K, C = W * W, 2 * ZETA * W


def oscillator_model(tmp_path: Path, k: float, c: float, hold: str = "linear"):
    """x'' + c x' + k x = u (unit mass), y = x; the spring is the joint (testgen/lab.py's
    analyst's model of its rig)."""
    p = tmp_path / f"osc_{hold}.toml"
    p.write_text(model_text(k, c, 1.0, hold), encoding="utf-8")
    return load_model(p)


def multisine(n: int, seed: int) -> np.ndarray:
    return lab.multisine(n, np.random.default_rng(seed))


def integrate(u: np.ndarray, restoring, damping=lambda v: C * v, dahl=None) -> np.ndarray:
    """DOP853 (testgen/lab.py): an integrator that shares nothing with the kernel."""
    return lab.integrate(u, restoring, damping, dahl)


def drive_of(u: np.ndarray, y: np.ndarray) -> ModelDrive:
    t_ns = np.round(np.arange(u.size) * 1e9 / RATE_HZ).astype(np.int64)
    return ModelDrive(t_ns, u[:, None], y[:, None], {}, {"u": "force", "y": "disp"})


def test_a_linear_hold_is_exact_for_a_ramp_and_the_two_simulators_agree(tmp_path):
    m_lin, m_zoh = oscillator_model(tmp_path, K, C), oscillator_model(tmp_path, K, C, "zero")
    n = 400
    u = multisine(n, seed=1)
    t_ns = np.round(np.arange(n) * 1e9 / RATE_HZ).astype(np.int64)
    for m in (m_lin, m_zoh):
        a = simulate_linear(m, t_ns, u[:, None]).y[:, 0]  # both from rest under u[0]
        b = fly_joint(joint_system(m, m.joints[0], {}), u[:, None], 1 / RATE_HZ)[0][:, 0]
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-12 * np.abs(a).max())
    # the ramp: x'' = t from rest is t^3 / 6 exactly (no spring, no damping)
    m0 = oscillator_model(tmp_path, 0.0, 0.0)
    tt = np.arange(50) / RATE_HZ
    y = simulate_linear(m0, (tt * 1e9).round().astype(np.int64), tt[:, None],
                        x0=np.zeros(2)).y[:, 0]
    np.testing.assert_allclose(y, tt**3 / 6, rtol=1e-9, atol=1e-15)
    assert load_model(tmp_path / "osc_linear.toml").inputs[0].hold == "linear"
    bad = (tmp_path / "osc_linear.toml").read_text().replace('hold = "linear"', 'hold = "cubic"')
    (tmp_path / "bad.toml").write_text(bad)
    with pytest.raises(ConfigError, match="hold = 'cubic'"):
        load_model(tmp_path / "bad.toml")


@pytest.mark.parametrize("law", ["cubic", "freeplay", "friction"])
def test_the_kernel_matches_an_independent_integrator(tmp_path, law):
    m = oscillator_model(tmp_path, K, C)
    u = multisine(int(3 * RATE_HZ), seed=2)
    y_lin = integrate(u, lambda x: K * x)
    s = float(np.std(y_lin))
    v_s = 0.02 * float(np.std(np.gradient(y_lin, 1 / RATE_HZ)))
    if law == "cubic":
        k3 = 0.1 * K / s**2  # the cubic's stiffness at the rms a third of the spring's
        truth = integrate(u, lambda x: K * x + k3 * x**3)
        code, p = LAW_CUBIC, [k3, 0, 0]
    elif law == "freeplay":
        d = 0.3 * s
        truth = integrate(u, lambda x: K * (x - max(-d, min(d, x))))
        code, p = LAW_FREEPLAY, [K, d, 0.0]
    else:
        F = 0.2 * K * s
        truth = integrate(u, lambda x: K * x, lambda v: C * v + F * math.tanh(v / v_s))
        code, p = LAW_FRICTION, [F, v_s, 0.0]
    y = fly_joint(joint_system(m, m.joints[0], {}), u[:, None], 1 / RATE_HZ, code,
                  np.array(p, float))[0][:, 0]
    # second order at 25 samples a period: well under the mechanism's own effect
    err = np.sqrt(np.mean((y - truth) ** 2)) / np.sqrt(np.mean((truth - y_lin) ** 2))
    assert err < 0.03, err


def _jenkins_reference(u: np.ndarray, ks: float, fs: float, substeps: int = 64) -> np.ndarray:
    """x'' + C x' + K x + m_J = u with a Jenkins element (a spring ks in series with a
    slider of level fs) by classical RK4 with the slider updated at every substep, u linear
    between samples: a scheme that shares nothing with the kernel's first-order hold and
    fixed-point iterations, converged by its small step."""
    h = 1.0 / (RATE_HZ * substeps)
    x = v = 0.0
    z = 0.0
    out = np.empty(u.size)

    def moment(xx, zz):
        m = ks * (xx - zz)
        return min(max(m, -fs), fs)

    for i in range(u.size):
        out[i] = x
        if i + 1 == u.size:
            break
        for k in range(substeps):
            def acc(xx, vv, frac):
                return u[i] + frac * (u[i + 1] - u[i]) - C * vv - K * xx - moment(xx, z)
            f0 = k / substeps
            fh, f1 = f0 + 0.5 / substeps, f0 + 1.0 / substeps
            a1 = acc(x, v, f0)
            a2 = acc(x + 0.5 * h * v, v + 0.5 * h * a1, fh)
            a3 = acc(x + 0.5 * h * (v + 0.5 * h * a1), v + 0.5 * h * a2, fh)
            a4 = acc(x + h * (v + 0.5 * h * a2), v + h * a3, f1)
            x, v = (x + h * v + h * h / 6 * (a1 + a2 + a3),
                    v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4))
            m = ks * (x - z)
            if m > fs:
                z = x - fs / ks
            elif m < -fs:
                z = x + fs / ks
    return out


def test_the_stick_slip_kernel_matches_an_independent_scheme(tmp_path):
    m = oscillator_model(tmp_path, K, C)
    u = multisine(int(3 * RATE_HZ), seed=2)
    y_lin = integrate(u, lambda x: K * x)
    s = float(np.std(y_lin))
    ks, fs = 0.3 * K, 0.05 * K * s
    truth = _jenkins_reference(u, ks, fs)
    y = fly_joint(joint_system(m, m.joints[0], {}), u[:, None], 1 / RATE_HZ, LAW_JENKINS,
                  np.array([ks, fs, 0.0]))[0][:, 0]
    # 0.6 % of the element's own effect here (the reference converged to 1e-6; a stuck
    # stiffness 10 % off would leave 1.7 %)
    err = np.sqrt(np.mean((y - truth) ** 2)) / np.sqrt(np.mean((truth - y_lin) ** 2))
    assert err < 0.01, err


#: each law at a clear size (testgen/lab.py's units: the cubic's stiffness at the rms over
#: k, a gap's half-width over the rms, a friction level over k times the rms)
SIZES = {"cubic": ("cubic_hardening", 0.08, "cubic_stiffness"),
         "freeplay": ("freeplay", 0.2, "half_width"),
         "friction": ("friction", 0.05, "friction_level"),
         "stick_slip": ("stick_slip", 0.05, "slip_level"), "control": ("none", 0.0, None)}


@functools.lru_cache(maxsize=None)  # the naming and the write-back tests share the records
def _case(law: str, seed: int):
    """A record integrated by DOP853 with the law (testgen/lab.py), and its parameter."""
    name, size, param = SIZES[law]
    r = lab.lab_record(name, size, seed, duration_s=DURATION_S)
    return r["u"], r["y"], (param, r["truth"][param]) if param else None


@pytest.mark.parametrize("law", ["cubic", "freeplay", "friction", "stick_slip", "control"])
def test_each_law_is_named_and_sized_on_independently_integrated_records(tmp_path, law):
    u, y, truth = _case(law, seed=7)
    # the analyst's model: the joint 3 % too stiff, its damping 15 % off
    model = oscillator_model(tmp_path, 1.03 * K, 0.85 * C)
    cfg = ResponseConfig()
    ev = explain_response(model, drive_of(u, y), cfg)
    naming = name_response(ev, cfg)
    if law == "control":
        # only linear errors: the null explains them, no law is named
        assert naming.verdict == "mechanism" and naming.top == "linear_parameters", naming.text
        null = ev.candidate("linear_parameters")
        assert null.parameters["stiffness_change"] == pytest.approx(-0.03 * K, rel=0.1)
        assert null.test_nrmse < 0.02
        return
    want = {"cubic": "cubic_hardening", "stick_slip": "friction"}.get(law, law)
    assert naming.verdict == "mechanism" and naming.top == want, naming.text
    c = ev.candidate(want)
    # friction's two laws: the one of the truth fits better
    assert c.law == {"friction": "coulomb"}.get(law, law)
    name, value = truth
    assert c.parameters[name] == pytest.approx(value, rel=0.15), (name, c.parameters)
    assert c.test_nrmse < 0.3 * ev.candidate("linear_parameters").test_nrmse


@pytest.mark.parametrize("law", ["cubic", "freeplay", "friction", "stick_slip"])
def test_the_fitted_law_written_into_the_model_flies_as_it_was_fitted(tmp_path, law):
    u, y, _ = _case(law, seed=7)
    model = oscillator_model(tmp_path, 1.03 * K, 0.85 * C)
    drive = drive_of(u, y)
    ev = explain_response(model, drive)
    c = ev.candidate({"cubic": "cubic_hardening", "stick_slip": "friction"}.get(law, law))
    path = save_model(augmented_model(model, c, smoothing_rate=ev.friction_smoothing_rate),
                      tmp_path / "fitted.toml")
    back = load_model(path)
    assert back.joints[0].law.kind == law
    assert back.joints[0].stiffness == pytest.approx(1.03 * K + c.parameters["stiffness_change"])
    out = fly_model(back, drive.t_ns, drive.u)[:, 0]
    _, test, _, _ = _split(drive.t_ns / 1e9, ResponseConfig())
    nrmse = np.sqrt(np.mean((out - y)[test] ** 2) / np.mean(y[test] ** 2))
    assert nrmse == pytest.approx(c.test_nrmse, rel=1e-6)
    # and explain refuses it: it takes the analyst's model before the mechanism
    with pytest.raises(ValidationError, match="already carry a law"):
        explain(back, [], None)


def test_a_joint_law_in_a_model_file_is_checked(tmp_path):
    oscillator_model(tmp_path, K, C)
    base = (tmp_path / "osc_linear.toml").read_text()
    for law, match in (('kind = "gap"', "kind = 'gap'"),
                       ('kind = "cubic"', r"missing \['cubic_stiffness'\]"),
                       ('kind = "freeplay"\nhalf_width = -1.0', "half_width = -1.0"),
                       ('kind = "friction"\nlevel = 1.0\nsmoothing_rate = 0.0',
                        "smoothing_rate = 0.0"),
                       ('kind = "cubic"\ncubic_stiffness = 1.0\nspring = 2.0', "spring")):
        (tmp_path / "law.toml").write_text(base + "[joints.law]\n" + law + "\n")
        with pytest.raises(ConfigError, match=match):
            load_model(tmp_path / "law.toml")


def test_response_settings_refuse_what_they_do_not_know():
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['fit'\]"):
        ExplainConfig.from_dict({"response": {"fit": 1}})
    with pytest.raises(ConfigError, match=r"\[response\].fit_s"):
        ResponseConfig.from_dict({"fit_s": [[3, 1]]})
    with pytest.raises(ConfigError, match=r"\[response\].blocks"):
        ResponseConfig.from_dict({"blocks": 1.5})
    assert ResponseConfig.from_dict({"test_s": [[0, 1.5]]}).test_s == ((0.0, 1.5),)
    with pytest.raises(ConfigError, match=r"\[response\].laws"):
        ResponseConfig.from_dict({"laws": ["cubic", "backlash"]})
    with pytest.raises(ConfigError, match=r"\[response\].band_hz"):
        ResponseConfig.from_dict({"band_hz": [15, 2]})
    assert ResponseConfig.from_dict({"laws": ["friction"]}).laws == ("friction",)


def test_held_out_stretches_outside_the_record_are_a_clear_error(tmp_path):
    u = multisine(400, seed=3)
    model = oscillator_model(tmp_path, K, C)
    y = u / K
    with pytest.raises(ValidationError, match="held-out samples"):
        explain_response(model, drive_of(u, y), ResponseConfig(test_s=((500.0, 600.0),)))


def test_silverbox_names_its_cubic_spring_and_reaches_published_accuracy(tmp_path):
    """Silverbox (Wigren & Schoukens, ECC 2013), an electronic Duffing oscillator, with the
    shipped best linear model (docs/realdata/): a hardening cubic spring named, the arrow's
    held-out NRMSE from 27 % to <= 1 % (published nonlinear models: 0.4-1.1 %). The fit
    uses the first 33 s of the multisine part and leaves the freeplay law out (the
    README's command fits all of it and tries every law: freeplay leaves 20 % held out), to
    keep the test short."""
    import tomllib

    from telemetry_tools.convert import convert
    from telemetry_tools.sources import RecordingSource

    csv = tmp_path / "silverbox_SNLS80mV.csv"
    csv.write_bytes(gzip.decompress(
        (ROOT / "tests" / "data" / "realdata" / "silverbox_SNLS80mV.csv.gz").read_bytes()))
    list(convert([csv], tmp_path / "sb.mcap", units=ROOT / "docs" / "import" / "silverbox.toml",
                 rate_hz=610.35))
    src = RecordingSource(tmp_path / "sb.mcap")
    blocks = [b for b in src if b.t0_ns < 101e9]
    doc = tomllib.loads((ROOT / "docs" / "realdata" / "silverbox_explain.toml").read_text())
    doc["response"]["fit_s"] = [[doc["response"]["fit_s"][0][0], 100.0]]
    doc["response"]["laws"] = ["cubic", "friction"]
    model = load_model(ROOT / "docs" / "realdata" / "silverbox_linear.toml")
    r = explain(model, blocks, src.registry, ExplainConfig.from_dict(doc))
    assert r.naming.verdict == "mechanism" and r.naming.top == "cubic_hardening", r.naming.text
    rs = r.response
    assert rs.linear_test_nrmse > 0.2
    assert rs.candidate("cubic_hardening").test_nrmse <= 0.01
    # the other laws do not come close, and the misfit's dependence on amplitude is seen
    assert rs.candidate("friction").test_nrmse > 0.1
    assert r.evidence.finding("response", "misfit_vs_amplitude").significant
    assert r.fits and r.fits[0].improvement > 0.95
    doc = r.to_dict()
    assert doc["response"]["best"] == "cubic_hardening" and doc["top"] == "cubic_hardening"


def test_f16_gvt_names_friction_at_the_interface_mode(tmp_path):
    """The F-16 ground vibration test (Noel & Schoukens 2017), one full-multisine level,
    with the shipped linear modal model (docs/realdata/): friction named at the 7.2 Hz
    wing-to-payload interface mode, sticking at low amplitude, and the held-out period's
    error in that band below the linear model's. The freeplay law is left out of the
    candidates here to keep the test short (the README's command tries it: it fits
    worse than the null, 11.5 % against 9.8 %)."""
    import tomllib

    from telemetry_tools.convert import convert
    from telemetry_tools.sources import RecordingSource

    txt = tmp_path / "f16_subset.txt"
    txt.write_bytes(gzip.decompress(
        (ROOT / "tests" / "data" / "realdata" / "f16_subset.txt.gz").read_bytes()))
    list(convert([txt], tmp_path / "f16.mcap", units=ROOT / "docs" / "import" / "f16_gvt.toml",
                 rate_hz=400.0, columns=["x1", "x2", "y"]))
    src = RecordingSource(tmp_path / "f16.mcap")
    doc = tomllib.loads((ROOT / "docs" / "realdata" / "f16_explain.toml").read_text())
    doc["response"]["laws"] = ["cubic", "friction"]
    model = load_model(ROOT / "docs" / "realdata" / "f16_linear.toml")
    r = explain(model, src, src.registry, ExplainConfig.from_dict(doc))
    assert r.naming.verdict == "mechanism" and r.naming.top == "friction", r.naming.text
    rs = r.response
    c = rs.candidate("friction")
    assert c.law == "stick_slip"
    assert c.test_nrmse < 0.8 * rs.linear_test_nrmse
    # the joint's mode is the interface mode, and the held-out error falls in its band
    k = model.joints[0].stiffness
    assert 7.0 < np.sqrt(k) / (2 * np.pi) < 7.4
    band = (rs.f_hz >= 6.5) & (rs.f_hz < 8.0)
    before = np.sqrt(np.mean(rs.residual_before[band] ** 2))
    after = np.sqrt(np.mean(rs.residual_after[band] ** 2))
    assert after < 0.75 * before, (before, after)
    # amplitude-dependent stiffness: stiffer than nominal when stuck, softer when slipping
    p = c.parameters
    assert p["stiffness_change"] < 0 < p["stiffness_change"] + p["stuck_stiffness"]


def test_residual_autocorrelation_against_an_ar1_process():
    """An AR(1) residual's autocorrelation is phi^k (Box & Jenkins); white noise leaves
    about 95 % of lags inside the band; held-out spans are not joined across a gap."""
    from telemetry_tools.explain._response import residual_autocorrelation

    rng = np.random.default_rng(21)
    n, phi = 200_000, 0.6
    w = rng.standard_normal(n)
    e = signal.lfilter([1.0], [1.0, -phi], w)
    keep = np.ones(n, bool)
    acf, band = residual_autocorrelation(e, keep, max_lag=10)
    assert np.allclose(acf, phi ** np.arange(1, 11), atol=0.01)
    acf_w, band_w = residual_autocorrelation(w, keep, max_lag=200)
    assert 0.9 <= np.mean(np.abs(acf_w) <= band_w) <= 1.0
    # a fitted stretch of one large value between held-out halves is left out
    e2 = w.copy()
    e2[n // 3: 2 * n // 3] = 50.0
    keep2 = np.ones(n, bool)
    keep2[n // 3: 2 * n // 3] = False
    acf2, band2 = residual_autocorrelation(e2, keep2, max_lag=20)
    assert np.all(np.abs(acf2) < 4 * band2)
    # held-out spans of 10 samples, each one value, +1 and -1 by turns, 10 fitted samples
    # apart: within a span the residual is constant (autocorrelation 1 at lags 1-9); a
    # join across the gaps would pair spans of opposite sign (1 - 2 k / 10 at lag k)
    idx = np.arange(4000)
    span = idx // 10
    keep3 = span % 2 == 0
    e3 = np.where(keep3, np.where((span // 2) % 2 == 0, 1.0, -1.0), 99.0)
    acf3, _ = residual_autocorrelation(e3, keep3, max_lag=9)
    assert np.all(acf3 > 0.95), acf3


def test_lco_explain_on_a_lab_record_writes_the_report_with_its_whiteness_plot(tmp_path,
                                                                                capsys):
    """The CLI on the response path: the JSON's whiteness figures, the report's four plots
    (excerpt, misfit by amplitude, residual spectrum, residual autocorrelation) and the
    fitted model written back."""
    import json

    from telemetry_tools.cli import main

    rec, mod, _ = lab.write_lab_case("cubic", SIZES["cubic"][1], 7, tmp_path)
    out = tmp_path / "report"
    assert main(["explain", str(rec), "--model", str(mod), "--json", "-o", str(out)]) == 0
    doc = json.loads(capsys.readouterr().out)
    rs = doc["response"]
    assert 0 <= rs["whiteness_before"] <= rs["whiteness_after"] <= 1
    assert (out / "explain.html").read_text().count("Plotly.newPlot") == 4
    assert load_model(out / "model_fitted.toml").joints[0].law.kind == "cubic"


def test_the_joint_mode_a_fit_implies_against_the_oscillator_formula(tmp_path):
    """joint_mode on x'' + c x' + k x = u: the damped frequency sqrt(k - c^2/4) / 2 pi and
    the damping ratio c / (2 sqrt k), at nominal and with the joint's stiffness psi k and
    the damping c + eta k / omega_j (omega_j the nominal damped frequency), the change
    the windowed spectral fit makes."""
    from telemetry_tools.explain._whittle import joint_mode

    model = oscillator_model(tmp_path, K, C)
    j = model.joint()

    def formula(k, c):
        return math.sqrt(k - c * c / 4) / (2 * math.pi), c / (2 * math.sqrt(k))

    f0, z0 = joint_mode(model, {}, j)
    assert (f0, z0) == pytest.approx(formula(K, C), rel=1e-9)
    psi, eta = 0.7, 0.05
    f1, z1 = joint_mode(model, {}, j, psi, eta)
    assert (f1, z1) == pytest.approx(formula(psi * K, C + eta * K / (2 * math.pi * f0)),
                                     rel=1e-9)
    assert all(math.isnan(v) for v in joint_mode(model, {}, j, float("nan"), 0.0))
