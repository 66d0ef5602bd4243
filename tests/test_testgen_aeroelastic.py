"""The second aeroelastic generator (testgen.aeroelastic) against its own model file.

Two implementations meet here: the generator's integrator (its state holds the gust
filter, the joint's law is applied step by step) and the model file it writes from
docs/model_format.md, read by ``explain``'s reader and flown by ``simulate_linear``. With
no mechanism and the analyst's values as the truth they must give the same flight.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from telemetry_tools.explain import parse_model, simulate_linear
from testgen.aeroelastic import Airframe, FlightPlan, Mechanism, analyst_model_document, fly


@pytest.fixture(scope="module")
def flight():
    plan = replace(FlightPlan(), duration_s=12.0, windup=(4.0, 8.0, 1.0, 2.5))
    from testgen.aeroelastic import _atmosphere

    rho, a_s = _atmosphere(plan.altitude_ft)
    U = plan.mach * a_s
    q = 0.5 * rho * U**2
    a = Airframe()
    a = replace(a, ch0=-a.hm_per_g * plan.nz_zero_g / (q * a.area_m2 * a.chord_m))
    f = fly(a, Mechanism(), plan, seed=3, oversample=8)
    return a, plan, f, rho, U, q


def test_the_generator_flies_what_its_model_file_says(flight):
    a, plan, f, rho, U, q = flight
    model = parse_model(analyst_model_document(a, plan), "testgen model")
    t = f["t_s"]
    N = t.size
    U_in = f["inputs"]
    nz = (U_in[:, 0] - q * a.area_m2 * a.chord_m * a.ch0) / a.hm_per_g
    # the gust at the start of each step, held (the generator's is its filter's output)
    drive = {"q_static": np.full(N, q), "nz": nz, "command": U_in[:, 1],
             "gust": f["true"]["gust"]}
    u = np.column_stack([drive[i.name] for i in model.inputs])
    sched = {"q": np.full(N, q), "rho_u": np.full(N, rho * U), "u": np.full(N, U)}
    r = simulate_linear(model, np.round(t * 1e9).astype(np.int64), u, sched,
                        x0=f["states"][0, [0, 1, 3, 4, 6]])  # (h', th', e', h, th, e, x, g1, g2)
    ref = {"hinge_moment": f["true"]["hinge"], "surface_angle": np.radians(f["true"]["position"]),
           "surface_accel": f["true"]["surface"], "tail_cone_accel": f["true"]["airframe"]}
    # The only difference: the model holds the gust over each 1/8000 s step where the
    # generator's filter moves it; the accelerations, a derivative further, feel it most.
    bound = {"hinge_moment": 2e-3, "surface_angle": 2e-3, "surface_accel": 6e-3,
             "tail_cone_accel": 6e-3}
    for k, o in enumerate(model.outputs):
        y = ref[o.name]
        err = np.abs(r.y[:, k] - y).max() / np.std(y)
        assert err < bound[o.name], (o.name, err)


def test_the_model_file_is_stable_and_its_modes_are_the_airframe_s(flight):
    a, plan, f, rho, U, q = flight
    model = parse_model(analyst_model_document(a, plan), "testgen model")
    A = model.matrices({"q": q, "rho_u": rho * U, "u": U})[0]
    w = np.linalg.eigvals(A)
    assert w.real.max() < 0
    f_hz = sorted(np.abs(w[w.imag > 0].imag) / (2 * np.pi))
    # bending near 9 Hz, the surface on its spring near 32 Hz (aerodynamics shift them)
    assert f_hz[0] == pytest.approx(a.bending_hz, rel=0.1)
    assert f_hz[1] == pytest.approx(np.sqrt(a.joint_stiffness / a.inertia_kgm2) / 2 / np.pi,
                                    rel=0.15)
