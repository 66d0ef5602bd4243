"""The linear model file of `lco explain` (docs/model_format.md) and flying it."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from telemetry_tools.errors import ConfigError, LcoError, ValidationError
from telemetry_tools.explain import (
    load_model,
    model_document,
    parse_model,
    save_model,
    simulate_linear,
)

DOC = Path(__file__).resolve().parents[1] / "docs" / "model_format.md"


def _example_doc() -> dict:
    """The complete example of docs/model_format.md, read from the document itself (so the
    documentation cannot drift from what the reader accepts)."""
    text = DOC.read_text(encoding="utf-8")
    (block,) = re.findall(r"```toml\n(.*?)```", text, flags=re.S)
    return tomllib.loads(block)


def _example():
    return parse_model(_example_doc(), "docs/model_format.md")


def test_the_documented_example_is_read_with_its_shapes_and_bindings():
    m = _example()
    assert m.states == ("alpha_dot", "alpha")
    assert [i.name for i in m.inputs] == ["delta_cmd", "hm_q", "hm_qnz", "gust"]
    assert m.inputs[2].channels == ("role:q", "role:nz")
    assert m.A.shape == (2, 2) and m.B.shape == (2, 4) and m.C.shape == (2, 2)
    assert m.D.shape == (2, 4)
    assert m.noise[0].spectrum == "dryden" and m.noise[0].airspeed == "u_tas"
    (j,) = m.joints
    assert j.stiffness == 8000.0 and list(j.output_feedback) == [1.0, 0.0]
    # the hinge moment the gauge reads is the joint's nominal moment k (alpha - delta)
    x, u = np.array([0.3, 0.01]), np.array([0.004, 0.0, 0.0, 0.0])
    d, _ = j.relative(x, u)
    A, B, C, D = m.matrices({"q": 0.0, "rho_u": 0.0, "u_tas": 0.0})
    assert (C @ x + D @ u)[0] == pytest.approx(j.stiffness * d)
    # ... and its feedback is where that moment enters: -k d / I on alpha''
    assert (A @ x + B @ u)[0] == pytest.approx(-4.0 * 0.3 + j.feedback[0] * j.stiffness * d)


def test_affine_schedule_is_const_plus_each_variable_times_its_matrix():
    m = _example()
    p = {"q": 12_000.0, "rho_u": 180.0, "u_tas": 200.0}
    A = m.A.at(p)
    want = np.array([[-4.0 - 0.008 * 180.0, -16000.0 - 0.02 * 12_000.0], [1.0, 0.0]])
    np.testing.assert_allclose(A, want, rtol=0, atol=1e-12)
    assert m.B.at(p)[0, 3] == pytest.approx(0.01 * 180.0)  # the gust through rho U
    # the schedule variables from flight quantities: rho U is their product
    v = m.schedule_values({"dynamic_pressure_pa": np.array([1e4]),
                           "density_kgpm3": np.array([0.9]),
                           "true_airspeed_mps": np.array([200.0])})
    assert v["rho_u"][0] == pytest.approx(180.0) and v["q"][0] == 1e4


def test_save_and_load_give_back_the_same_model(tmp_path):
    m = _example()
    path = save_model(m, tmp_path / "m.toml")
    back = load_model(path)
    # field by field against the model read from the document (a field the writer dropped
    # would come back as its default)
    assert (back.name, back.states, back.state_units) == (m.name, m.states, m.state_units)
    assert back.inputs == m.inputs and back.outputs == m.outputs and back.noise == m.noise
    assert [dict(v.powers) for v in back.schedule] == [dict(v.powers) for v in m.schedule]
    assert back.meta["description"] == m.meta["description"] != ""
    for k in ("A", "B", "C", "D"):
        a, b = getattr(m, k), getattr(back, k)
        np.testing.assert_array_equal(a.const, b.const)
        assert [n for n, _ in a.terms] == [n for n, _ in b.terms]
        for (_, x), (_, y) in zip(a.terms, b.terms):
            np.testing.assert_array_equal(x, y)
    (j,), (jb,) = m.joints, back.joints
    for f in ("displacement", "rate", "feedback", "output_feedback", "displacement_input",
              "rate_input"):
        np.testing.assert_array_equal(getattr(j, f), getattr(jb, f))
    assert (jb.name, jb.stiffness, jb.damping) == (j.name, j.stiffness, j.damping)


def test_a_step_of_the_command_against_the_analytic_second_order_response():
    """alpha'' + 2 zeta w alpha' + w^2 alpha = w_c^2 delta from rest, delta a step: the exact
    solution 1 - exp(-zeta w t) (cos wd t + zeta w / wd sin wd t), scaled. The zero-order
    hold is exact for a step, so the two agree to rounding."""
    m = _example()
    q, rho_u = 12_000.0, 180.0
    fs = 2000.0
    t_ns = np.round(np.arange(4000) * 1e9 / fs).astype(np.int64)
    u = np.zeros((t_ns.size, 4))
    u[:, 0] = 0.01
    r = simulate_linear(m, t_ns, u, {"q": q, "rho_u": rho_u, "u_tas": 200.0},
                        x0=np.zeros(2))
    k_eff = 16000.0 + 0.02 * q  # per unit inertia
    c_eff = 4.0 + 0.008 * rho_u
    w = math.sqrt(k_eff)
    zeta = c_eff / (2 * w)
    wd = w * math.sqrt(1 - zeta ** 2)
    t = t_ns / 1e9
    final = 16000.0 * 0.01 / k_eff
    exact = final * (1 - np.exp(-zeta * w * t) * (np.cos(wd * t)
                                                  + zeta * w / wd * np.sin(wd * t)))
    np.testing.assert_allclose(r.x[:, 1], exact, rtol=0, atol=1e-12)
    # the gauge reads K (alpha - delta)
    np.testing.assert_allclose(r.y[:, 0], 8000.0 * (exact - 0.01), rtol=0, atol=1e-8)
    assert list(r.rediscretised) == [0]


def test_flying_a_varying_schedule_against_scipy_zoh_piece_by_piece():
    """The flight condition changes at known samples: with rel_tol = 0 every change
    discretises again, and each piece matches scipy's cont2discrete + dlsim from the state
    the last piece ended in. With rel_tol = 5 % the small steps are held."""
    m = _example()
    rng = np.random.default_rng(12)
    fs = 1000.0
    N = 3000
    t_ns = np.round(np.arange(N) * 1e9 / fs).astype(np.int64)
    u = np.column_stack([0.01 * rng.standard_normal(N), 50 + 10 * rng.standard_normal(N),
                         np.zeros(N), 0.002 * rng.standard_normal(N)])
    q = np.repeat([10_000.0, 10_200.0, 14_000.0], N // 3)
    sched = {"q": q, "rho_u": 0.015 * q, "u_tas": 200.0}
    r = simulate_linear(m, t_ns, u, sched)
    assert list(r.rediscretised) == [0, 1000, 2000]
    x = r.x[0]
    for a in (0, 1000, 2000):
        A, B, C, D = m.matrices({"q": q[a], "rho_u": 0.015 * q[a], "u_tas": 200.0})
        Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), 1 / fs, method="zoh")
        _, y, xs = signal.dlsim((Ad, Bd, Cd, Dd, 1 / fs), u[a:a + 1000], x0=x)
        np.testing.assert_allclose(r.y[a:a + 1000], y, rtol=1e-9, atol=1e-9)
        x = Ad @ xs[-1] + Bd @ u[a + 999]
    held = simulate_linear(m, t_ns, u, sched, rel_tol=0.05)
    assert list(held.rediscretised) == [0, 2000]  # 10 000 -> 10 200 is within 5 %


def test_a_table_is_held_from_each_listed_value_to_the_next():
    doc = _example_doc()
    a0 = doc["matrices"]["A"]["const"]
    doc["matrices"]["A"] = {"table_variable": "q", "table_at": [0.0, 10_000.0],
                            "table": [a0, [[-5.0, -17000.0], [1.0, 0.0]]]}
    m = parse_model(doc, "table.toml")
    assert m.A.at({"q": 9_999.0})[0, 1] == -16000.0
    assert m.A.at({"q": 10_000.0})[0, 1] == -17000.0
    assert m.A.at({"q": 50_000.0})[0, 1] == -17000.0
    assert m.A.at({"q": -1.0})[0, 1] == -16000.0  # below the table: its first entry


@pytest.mark.parametrize(("edit", "says"), [
    (lambda d: d["model"].update(colour="red"), "unknown key(s) ['colour'] in [model]"),
    (lambda d: d["matrices"]["B"].update(const=[[0.0, 1.0], [0.0, 0.0]]),
     "[matrices.B].const has shape (2, 2), expected (2, 4)"),
    (lambda d: d["schedule"].update(qbar={"dynamic_pressure_psf": 1}),
     "[schedule].qbar uses ['dynamic_pressure_psf']"),
    (lambda d: d["matrices"]["A"].update(terms={"mach2": [[0.0, 0.0], [0.0, 0.0]]}),
     "[matrices.A].terms.mach2 names no schedule variable"),
    (lambda d: d["noise"][0].update(input="delta_cmd"),
     "is bound to channels ('role:excitation',) or a value"),
    (lambda d: d["inputs"][0].update(value=1.0), "has a constant value 1.0 and also channels"),
    (lambda d: d["noise"].clear(), "inputs ['gust'] have no channels, no value and no [[noise]]"),
    (lambda d: d["noise"].append(dict(d["noise"][0])), "[[noise]] 'gust' is described twice"),
    (lambda d: d["noise"][0].update(airspeed="q"), "must name a schedule variable that is"),
    (lambda d: d["noise"][0].update(sigma=-1.0), "sigma = -1.0 must be >= 0"),
    (lambda d: d["noise"][0].update(spectrum="white"), "a white spectrum takes psd"),
    (lambda d: d["states"].update(names="ab"), "[states].names must be an array of strings"),
    (lambda d: d["noise"][0].update(input="turbulence"),
     "input 'turbulence' is not an input"),
    (lambda d: d["joints"][0].update(output_feedback={"strain": 1.0}),
     "output_feedback names ['strain'], not outputs"),
    (lambda d: d["inputs"].append(dict(d["inputs"][0])), "input 'delta_cmd' is named twice"),
    (lambda d: d["model"].update(format_version=2), "format_version = 2"),
    (lambda d: d["inputs"][2].update(channels=["a", "b", "c"]), "names 3 channels"),
    (lambda d: d["matrices"]["A"].update(table_variable="q", table_at=[0.0], table=[[[0.0]]]),
     "either affine (const, terms) or a table"),
])
def test_a_bad_model_file_is_refused_naming_the_field(edit, says):
    doc = _example_doc()
    edit(doc)
    with pytest.raises(ConfigError) as e:
        parse_model(doc, "bad.toml")
    assert says in str(e.value) and "bad.toml" in str(e.value)
    assert isinstance(e.value, ValueError) and isinstance(e.value, LcoError)


def test_a_missing_or_broken_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="no such model file"):
        load_model(tmp_path / "none.toml")
    (tmp_path / "x.toml").write_text("[model\nname = 1", encoding="utf-8")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_model(tmp_path / "x.toml")


def test_flying_needs_every_input_and_schedule_variable_on_an_even_grid():
    m = _example()
    t = np.arange(10, dtype=np.int64) * 1_000_000
    with pytest.raises(ValidationError, match=r"needs \(10, 4\)"):
        simulate_linear(m, t, np.zeros((10, 3)), {"q": 1.0, "rho_u": 1.0, "u_tas": 1.0})
    with pytest.raises(ValidationError, match=r"scheduled on \['rho_u', 'u_tas'\]"):
        simulate_linear(m, t, np.zeros((10, 4)), {"q": 1.0})
    t2 = t.copy()
    t2[5] += 300_000
    with pytest.raises(ValidationError, match="not evenly spaced"):
        simulate_linear(m, t2, np.zeros((10, 4)), {"q": 1.0, "rho_u": 1.0, "u_tas": 1.0})


def test_the_explain_core_knows_no_format_ui_or_simulator():
    """The pure core imports none of the edge's libraries (a fresh interpreter: other tests
    have loaded them into this one)."""
    import subprocess
    import sys

    code = ("import sys, telemetry_tools.explain; print(sorted({m.split('.')[0] for m in "
            "sys.modules} & {'dash', 'plotly', 'rerun', 'mcap', 'simulator', 'testgen'}))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_a_descriptor_model_flies_as_its_explicit_form():
    """E x' = A x + B u with E = diag(I, 1) scheduled on rho (an apparent mass I + rho m_a):
    the same flight as the explicit model whose first row is divided by E's, and a
    singular E is refused naming the schedule values."""
    doc = _example_doc()
    # write the example as I_eff alpha'' = ...: multiply the alpha'' rows by I_eff = 0.5 + 0.2 rho
    rho = 0.9
    i_eff = 0.5 + 0.2 * rho
    doc["schedule"]["rho"] = {"density_kgpm3": 1}
    doc["matrices"]["E"] = {"const": [[0.5, 0.0], [0.0, 1.0]],
                            "terms": {"rho": [[0.2, 0.0], [0.0, 0.0]]}}
    for k in ("A", "B"):
        d = doc["matrices"][k]
        d["const"][0] = [v * 0.5 for v in d["const"][0]]
        for name in d.get("terms", {}):
            d["terms"][name][0] = [v * 0.5 for v in d["terms"][name][0]]
    desc = parse_model(doc, "descriptor.toml")
    plain = _example()
    p = {"q": 12_000.0, "rho_u": 180.0, "u_tas": 200.0, "rho": rho}
    A1, B1, _, _ = desc.matrices(p)
    A0, B0, _, _ = plain.matrices(p)
    np.testing.assert_allclose(A1[0], A0[0] * 0.5 / i_eff, rtol=1e-12)
    np.testing.assert_allclose(B1[0], B0[0] * 0.5 / i_eff, rtol=1e-12)
    np.testing.assert_allclose(A1[1], A0[1], rtol=1e-12)
    back = parse_model(model_document(desc), "again.toml")
    np.testing.assert_array_equal(back.E.terms[0][1], desc.E.terms[0][1])
    with pytest.raises(ValidationError, match="singular"):
        desc.matrices({**p, "rho": -2.5})


def test_an_output_of_the_state_derivative_reads_the_acceleration():
    """An accelerometer measures x'': ``[matrices.G]`` (y += G x') on the command step of
    the analytic test gives alpha'' = final w^2 / wd exp(-zeta w t) (wd cos - zeta w sin)."""
    doc = _example_doc()
    doc["outputs"].append({"name": "alpha_ddot", "unit": "rad/s^2", "channel": "AZ"})
    for k in ("C", "D"):
        doc["matrices"][k]["const"].append([0.0] * len(doc["matrices"][k]["const"][0]))
    doc["matrices"]["G"] = {"const": [[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]]}
    m = parse_model(doc, "acc.toml")
    q, rho_u, fs = 12_000.0, 180.0, 2000.0
    t_ns = np.round(np.arange(2000) * 1e9 / fs).astype(np.int64)
    u = np.zeros((t_ns.size, 4))
    u[:, 0] = 0.01
    r = simulate_linear(m, t_ns, u, {"q": q, "rho_u": rho_u, "u_tas": 200.0}, x0=np.zeros(2))
    k_eff, c_eff = 16000.0 + 0.02 * q, 4.0 + 0.008 * rho_u
    w = math.sqrt(k_eff)
    zeta = c_eff / (2 * w)
    wd = w * math.sqrt(1 - zeta ** 2)
    t = t_ns / 1e9
    final = 16000.0 * 0.01 / k_eff
    exact = final * w ** 2 / wd * np.exp(-zeta * w * t) * (wd * np.cos(wd * t)
                                                           - zeta * w * np.sin(wd * t))
    np.testing.assert_allclose(r.y[:, 2], exact, rtol=0, atol=1e-9 * np.abs(exact).max())
    assert model_document(parse_model(model_document(m), "again")) == model_document(m)


def test_a_table_entry_change_or_a_large_move_discretises_again_a_small_one_does_not():
    """rel_tol is relative to the variable's largest magnitude over the flight (q passes
    near zero on the ground), and crossing a table's breakpoint always discretises again."""
    doc = _example_doc()
    a0 = doc["matrices"]["A"]["const"]
    doc["matrices"]["A"] = {"table_variable": "q", "table_at": [0.0, 10_000.0],
                            "table": [a0, [[-5.0, -17000.0], [1.0, 0.0]]]}
    m = parse_model(doc, "table.toml")
    N = 400
    t = np.arange(N, dtype=np.int64) * 1_000_000
    q = np.r_[np.full(100, 1e-3), np.full(100, -1e-3), np.full(100, 9_990.0),
              np.full(100, 10_010.0)]
    r = simulate_linear(m, t, np.zeros((N, 4)), {"q": q, "rho_u": 150.0, "u_tas": 200.0},
                        rel_tol=0.05)
    # 1e-3 -> -1e-3 and 9 990 -> 10 010 are far inside 5 % of 10 010; the last crosses 10 000
    assert list(r.rediscretised) == [0, 200, 300]


def test_a_free_mode_is_not_unstable_but_a_growing_one_is():
    from telemetry_tools.explain import check_stable

    doc = _example_doc()
    doc["matrices"]["A"] = {"const": [[-3.0, 3.0], [0.7, -0.7]]}  # eigenvalues -3.7 and 0
    check_stable(parse_model(doc, "free.toml"), {"q": 1.0, "rho_u": 1.0, "u_tas": 1.0})
    doc["matrices"]["A"] = {"const": [[-3.0, 3.0], [0.8, -0.7]]}
    with pytest.raises(ValidationError, match="unstable"):
        check_stable(parse_model(doc, "grow.toml"), {"q": 1.0, "rho_u": 1.0, "u_tas": 1.0})
