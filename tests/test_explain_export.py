"""A scenario exported as a linear model file (simulator.export, ``lco model export``).

The reference is the simulator itself: the exported model, flown on the scenario's own
inputs (the static hinge moment from q and Nz, the command, the gust sequence the
simulator drew), gives the simulator's true sensor signals before the sensors. The
simulator propagates its own assembly (explicit form, 4 kHz zero-order hold); the model
goes through the file, its descriptor form and ``simulate_linear``.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

import simulator.run as run
from simulator.atmosphere import FT_TO_M, isa, speed_of_sound_mps
from simulator.export import export_linear_model
from simulator.scenario import load_scenario
from simulator.section import conner1997
from telemetry_tools.errors import ConfigError
from telemetry_tools.explain import (
    check_binding,
    load_model,
    model_document,
    save_model,
    simulate_linear,
)


@pytest.mark.parametrize("structure", ["pitch_plunge", "conner1997"])
def test_descriptor_terms_solve_to_the_section_s_state_space(structure):
    st = (load_scenario("ht_clearance_lco").structure if structure == "pitch_plunge"
          else conner1997(0.52))
    d = st.descriptor_terms()
    for U, rho, s in [(12.0, 1.225, 1.0), (230.0, 0.55, 1.37), (0.0, 1.0, 1.0)]:
        lin = st.linear_system(U, rho, aero_scale=s)
        E, A, Bf, Bg = d.at(U, rho, s)
        assert np.allclose(np.linalg.solve(E, A), lin.A, rtol=0, atol=1e-12 * abs(lin.A).max())
        assert np.allclose(np.linalg.solve(E, Bf), lin.B_force, rtol=0,
                           atol=1e-12 * abs(lin.B_force).max())
        assert np.allclose(np.linalg.solve(E, Bg), lin.B_gust, rtol=0,
                           atol=1e-12 * max(abs(lin.B_gust).max(), 1e-30))
    # without the hinge spring: what the joint's nominal moment takes out
    d0 = st.descriptor_terms(hinge_stiffness=False)
    j = st.hinge_dof
    k = st.hinge_stiffness_nm_per_rad()
    diff = d.A0 - d0.A0
    assert np.allclose(diff, -k * np.outer(d.B_force[:, j], np.eye(d.A0.shape[0])[st.n_dof + j]),
                       rtol=0, atol=1e-12 * abs(d.A0).max())


def _steady(name: str) -> "run.Scenario":
    """The scenario's first test point flown level (no descent: one flight condition), with
    no kick (an initial condition the model file has no field for), its elements off and
    turbulence on."""
    s = load_scenario(name)
    tp = replace(s.test_points[0], descent_fpm=0.0, kick_deg=0.0)
    return replace(s, test_points=(tp,), elements=tuple(replace(e, enabled=False)
                                                        for e in s.elements),
                   turbulence_sigma_mps=max(s.turbulence_sigma_mps, 0.5))


def _fly_capturing(monkeypatch, s, duration_s):
    """Fly ``s``, keeping the true fast signals (before the anti-alias filter) and the gust."""
    got = {"true": [], "gust": []}

    class Capture(run.AntiAlias):
        def __call__(self, x):
            got["true"].append(np.array(x))
            return super().__call__(x)

    class Gust(run.DrydenGust):
        def sample(self, *a, **k):
            g = super().sample(*a, **k)
            got["gust"].append(np.array(g))
            return g

    monkeypatch.setattr(run, "AntiAlias", Capture)
    monkeypatch.setattr(run, "DrydenGust", Gust)
    sim = run.FlightSimulator(s, duration_s=duration_s)
    blocks = sim.run()
    return sim, blocks, np.concatenate(got["true"]), np.concatenate(got["gust"])


@pytest.mark.parametrize("name,duration_s", [("ht_clearance_lco", 12.0),
                                             ("conner_tunnel_sweep", 4.0)])
def test_the_exported_model_flies_the_scenario_s_flight(monkeypatch, tmp_path, name,
                                                        duration_s):
    """Pitch-plunge tail with Prandtl-Glauert aerodynamics, a wind-up turn (Nz through the
    static hinge moment) and a sweep; the Conner flap section in a tunnel: every output
    within 1e-6 of its rms (the issue's bound; found ~1e-13)."""
    s = _steady(name)
    sim, _, true, gust = _fly_capturing(monkeypatch, s, duration_s)
    model = load_model(save_model(export_linear_model(s), tmp_path / "m.toml"))
    N = len(true)
    t = np.arange(N) / s.internal_rate_hz
    ser = sim.truth.series
    t_truth = (ser["t_ns"] - sim.t_flight0_ns) / 1e9
    tp = s.test_points[0]
    T, _, rho = isa(tp.altitude_ft * FT_TO_M)
    a = float(speed_of_sound_mps(T))
    V = tp.tas_mps if tp.tas_mps is not None else tp.mach * a
    q = 0.5 * rho * V**2
    drive = {"dynamic_pressure": np.full(N, q),
             # the simulator interpolates Nz between its 50 Hz flight samples
             "load_factor": np.interp(t, t_truth, ser["nz_g"]),
             "command": true[:, -1], "gust": gust}
    assert set(drive) >= {i.name for i in model.inputs}
    u = np.column_stack([drive[i.name] for i in model.inputs])
    pg = 1 / math.sqrt(1 - (V / a) ** 2) if s.compressibility == "prandtl_glauert" else 1.0
    sched = model.schedule_values({"density_kgpm3": rho, "true_airspeed_mps": V,
                                   "prandtl_glauert": pg})
    sched = {k: np.full(N, float(v)) for k, v in sched.items()}
    r = simulate_linear(model, np.round(t * 1e9).astype(np.int64), u, sched)
    assert len(r.rediscretised) == 1
    # beyond the last 50 Hz flight sample Nz would be extrapolated: not compared
    ok = t <= t_truth[-1]
    reference = [true[:, 0]] + [true[:, 1 + j] for j in range(len(s.accelerometers))] \
        + [true[:, -2]]
    assert [o.channel for o in model.outputs] == list(sim.fast_channels[:-1])
    for o, y, y_sim in zip(model.outputs, r.y.T, reference):
        scale = np.std(y_sim[ok])
        assert scale > 0, o.name
        err = np.abs(y - y_sim)[ok].max() / scale
        assert err < 1e-6, (o.name, err)


def test_the_joint_carries_the_gauge_s_moment_and_the_hinge_spring():
    """The joint's nominal moment, K (theta - command), is what the gauge output reads, and
    feeding it back through the joint is the hinge spring in A and B."""
    s = load_scenario("ht_clearance_lco")
    m = export_linear_model(s)
    (j,) = m.joints
    rng = np.random.default_rng(12)
    x, u = rng.standard_normal(m.n_states), rng.standard_normal(len(m.inputs))
    d, _ = j.relative(x, u)
    p = {v.name: 1.0 for v in m.schedule}
    g = m.output_index("hinge_moment")
    assert m.C.at(p)[g] @ x + m.D.at(p)[g] @ u == pytest.approx(j.stiffness * d, rel=1e-12)
    assert j.output_feedback[g] == 1.0
    # the spring is the joint's nominal moment fed back: E x' += feedback K d
    st = s.structure
    A_free = st.descriptor_terms(hinge_stiffness=False).A0
    A_spring = A_free + np.outer(j.feedback, j.stiffness * j.displacement)
    assert np.allclose(m.A.const, A_spring, rtol=0, atol=1e-12 * abs(m.A.const).max())
    i_cmd = m.input_index("command")
    assert np.allclose(m.B.const[:, i_cmd],
                       j.feedback * j.stiffness * j.displacement_input[i_cmd], rtol=1e-12)


def test_the_export_round_trips_through_its_file(tmp_path):
    for name in ("ht_clearance_lco", "conner_tunnel_sweep", "ht_envelope_expansion"):
        m = export_linear_model(load_scenario(name))
        back = load_model(save_model(m, tmp_path / f"{name}.toml"))
        assert model_document(back) == model_document(m)


def test_the_export_binds_to_the_scenario_s_recording():
    """Every channel and role the exported model names is in the scenario's recording."""
    s = load_scenario("ht_clearance_lco")
    sim = run.FlightSimulator(s, duration_s=7.0)
    report = check_binding(export_linear_model(s), sim.run(), sim.registry)
    # the flight (7 s) is bound, the ground run (5 s) before the recording gap left out
    assert report.t_range_ns[0] == sim.t_flight0_ns
    assert report.left_out_ns == ((0, int(s.ground_s * 1e9) - 500_000),)
    bound = report.to_dict()["bound"]
    assert bound["command"] == "excitation_cmd_deg"
    assert bound["dynamic_pressure"] == "dynamic_pressure_pa" and bound["load_factor"] == "nz_g"


def test_what_the_format_cannot_hold_is_refused_by_name():
    s = load_scenario("conner_tunnel_sweep")
    tps = tuple(replace(tp, preload_nm=float(i)) for i, tp in enumerate(s.test_points))
    with pytest.raises(ConfigError, match=r"preload_nm differ \(\[0\.0, 1\.0, 2\.0"):
        export_linear_model(replace(s, test_points=tps))
    e = replace(s.elements[0], other="ground")
    with pytest.raises(ConfigError, match=r"elements\[0\] \(Freeplay\) sits between 'beta' and "
                                          r"'ground'"):
        export_linear_model(replace(s, elements=(e,)))

    class Modal:  # any structure other than a typical section or a rig
        pass

    with pytest.raises(ConfigError, match="kind = 'modal'"):
        export_linear_model(replace(s, structure=Modal()))


def test_lco_model_export_writes_a_file_lco_model_check_reads(tmp_path, capsys):
    from telemetry_tools.cli import main

    out = tmp_path / "ht.toml"
    assert main(["model", "export", "ht_clearance_lco", "-o", str(out)]) == 0
    m = load_model(out)
    assert [j.name for j in m.joints] == ["hinge"]
    assert "Freeplay" in m.meta["description"]
    assert main(["model", "export", "no_such_scenario", "-o", str(tmp_path / "x.toml")]) == 2
    assert "no_such_scenario" in capsys.readouterr().err
