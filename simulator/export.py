"""A scenario as a linear model file (``docs/model_format.md``): ``lco model export``.

What the analyst who wrote the scenario believes, without the effects that ``lco explain``
is to find: the structure and aerodynamics at every flight condition (a descriptor model
affine in density, airspeed and the Prandtl-Glauert factor), the static hinge moment as
inputs in dynamic pressure and Nz, the excitation command, the Dryden gust as process
noise, the sensors with their noise, and a joint at the hinge (between the surface and the
command it follows) where the scenario's freeplay, friction or cubic spring sits, holding
the hinge spring's nominal stiffness.

Left out, as the model format or an analyst's belief leaves them out (the model's
``description`` lists them too): every nonlinear element (the model is the scenario with
its elements off); the sensors' calibration errors (gain, offset, a gauge's
near-zero nonlinearity) and quantisation; the anti-alias filter; the kicks at test-point
starts (an initial condition, not an input); the command's rate (it would only enter
through a friction element's rate); a turbulence intensity that drifts in patches.
"""

from __future__ import annotations

import math

import numpy as np

from telemetry_tools.errors import ConfigError
from telemetry_tools.explain import (
    Joint,
    LinearModel,
    ModelInput,
    ModelOutput,
    ProcessNoise,
    ScheduledMatrix,
    ScheduleVariable,
)

from .atmosphere import G0_MPS2
from .scenario import Scenario
from .section import SingleDof, TypicalSection

__all__ = ["export_linear_model", "fitted_scenario_document"]

#: the names the exported model's schedule variables carry
RHO, RHO_U, RHO_U2, SPEED = "rho_pg", "rho_v_pg", "rho_v2_pg", "v"


def _schedule(compressible: bool) -> tuple[ScheduleVariable, ...]:
    pg = {"prandtl_glauert": 1.0} if compressible else {}
    return (ScheduleVariable(RHO, {"density_kgpm3": 1.0, **pg}),
            ScheduleVariable(RHO_U, {"density_kgpm3": 1.0, "true_airspeed_mps": 1.0, **pg}),
            ScheduleVariable(RHO_U2, {"density_kgpm3": 1.0, "true_airspeed_mps": 2.0, **pg}),
            ScheduleVariable(SPEED, {"true_airspeed_mps": 1.0}))


def _check_exportable(s: Scenario) -> None:
    st = s.structure
    if not isinstance(st, (TypicalSection, SingleDof)):
        raise ConfigError(f"scenario {s.name!r} ({s.source}): [surface] kind = 'modal' (a "
                          "Roger rational-function model) cannot be exported yet; export a "
                          "typical section (pitch_plunge, flap_section, conner1997)")
    if s.actuator is not None:
        raise ConfigError(f"scenario {s.name!r} ({s.source}): an [actuator] DOF cannot be "
                          "exported yet (its load path is made of elements only)")
    hinge = st.dof_names[st.hinge_dof]
    for i, e in enumerate(s.elements):
        if (e.node, e.other) != (hinge, "command"):
            raise ConfigError(f"scenario {s.name!r} ({s.source}): elements[{i}] "
                              f"({type(e).__name__}) sits between {e.node!r} and {e.other!r}; "
                              f"an exported model has one joint, between the hinge DOF "
                              f"{hinge!r} and the command")
    preloads = {tp.preload_nm for tp in s.test_points}
    if len(preloads) > 1:
        raise ConfigError(f"scenario {s.name!r} ({s.source}): the test points' preload_nm "
                          f"differ ({sorted(preloads)}); a model input is one constant. "
                          "Export each test point's scenario on its own")


def export_linear_model(scenario: Scenario) -> LinearModel:
    """The scenario's linear model, its nonlinear elements off (``docs/model_format.md``).

    Flown on the scenario's flight with the same inputs (the static hinge moment from q and
    Nz, the command, the gust), it gives the simulator's true hinge moment, accelerations
    and surface angle before the sensors (``tests/test_explain_export.py``).

    Raises
    ------
    ConfigError
        For what the model format cannot hold yet: a modal surface, an actuator DOF, an
        element away from the hinge, test points with different preloads.
    """
    s = scenario
    _check_exportable(s)
    st = s.structure
    n_dof = st.n_dof
    hinge = st.hinge_dof
    span = st.span_m
    k_h = st.hinge_stiffness_nm_per_rad()
    if isinstance(st, TypicalSection):
        d = st.descriptor_terms()
        n = 2 * n_dof + d.n_aero
        E = ScheduledMatrix(d.E0, ((RHO, d.E_rho),))
        A_terms = ((RHO_U, d.A_rho_u), (RHO_U2, d.A_rho_u2), (SPEED, d.A_u))
        A0, B_force, B_gust = d.A0, d.B_force, (RHO_U, d.B_gust_rho_u)
        schedule = _schedule(s.compressibility == "prandtl_glauert")
        states = ([f"{q}_rate" for q in st.dof_names] + list(st.dof_names)
                  + [f"aero_lag_{i + 1}" for i in range(d.n_aero)])
        units = ([("m/s" if q == "h" else "rad/s") for q in st.dof_names]
                 + [("m" if q == "h" else "rad") for q in st.dof_names] + ["1"] * d.n_aero)
    else:  # a surface on a rig: no aerodynamics, nothing scheduled
        lin = st.linear_system()
        n = lin.n_states
        E, A_terms, A0, B_force, B_gust = None, (), lin.A, lin.B_force, None
        schedule = ()
        states, units = ["theta_rate", "theta"], ["rad/s", "rad"]
    vel = lambda i: i  # noqa: E731
    pos = lambda i: n_dof + i  # noqa: E731

    # -- inputs -------------------------------------------------------------------------
    inputs, B_cols, B_gust_col = [], [], None
    b_hinge = B_force[:, hinge]  # a moment per span on the hinge DOF
    if s.hinge is not None:
        a = s.aircraft
        sc = s.hinge.tail_area_m2 * s.hinge.tail_chord_m
        # HM = q S c ch0 + Nz S c ch_per_cl m g / S_w (flight.HingeMomentModel), per span
        inputs.append(ModelInput("dynamic_pressure", "Pa", ("role:q",)))
        B_cols.append(b_hinge * sc * s.hinge.ch0 / span)
        inputs.append(ModelInput("load_factor", "g", ("role:nz",)))
        B_cols.append(b_hinge * sc * s.hinge.ch_per_cl * a.mass_kg * G0_MPS2
                      / a.wing_area_m2 / span)
    else:
        inputs.append(ModelInput("load_factor", "g", ("role:nz",)))
        B_cols.append(np.zeros(n))
    preload = s.test_points[0].preload_nm
    if preload:
        inputs.append(ModelInput("hinge_preload", "N·m", value=float(preload)))
        B_cols.append(b_hinge / span)
    # The hinge spring ties the surface to the command: the command loads the hinge.
    inputs.append(ModelInput("command", "rad", ("role:excitation",), scale=math.pi / 180))
    B_cols.append(k_h * b_hinge)
    i_cmd = len(inputs) - 1
    noise = []
    if B_gust is not None:
        inputs.append(ModelInput("gust", "m/s"))
        B_cols.append(np.zeros(n))
        B_gust_col = len(inputs) - 1
        noise.append(ProcessNoise("gust", "dryden", float(s.turbulence_sigma_mps),
                                  float(s.turbulence_length_m), SPEED))
    m = len(inputs)
    B0 = np.column_stack(B_cols)
    B_terms = ()
    if B_gust_col is not None:
        Bg = np.zeros((n, m))
        Bg[:, B_gust_col] = B_gust[1]
        B_terms = ((B_gust[0], Bg),)
    i_nz = [i.name for i in inputs].index("load_factor")

    # -- outputs -------------------------------------------------------------------------
    outputs, C_rows, D_rows, G_rows = [], [], [], []

    def row():
        return np.zeros(n), np.zeros(m), np.zeros(n)

    sg = s.strain_gauge
    c, dd, g = row()
    c[pos(hinge)] = span * k_h  # the hinge spring's moment, over the span
    dd[i_cmd] = -span * k_h
    outputs.append(ModelOutput("hinge_moment", "N·m", sg.name, 1.0, float(sg.noise_nm)))
    C_rows.append(c), D_rows.append(dd), G_rows.append(g)
    flap_x = ((st.c - st.a) * st.b_m if isinstance(st, TypicalSection) and st.c is not None
              else 0.0)
    names = list(st.dof_names)
    for acc in s.accelerometers:
        c, dd, g = row()
        dd[i_nz] = 1.0
        # accel = Nz - (downward acceleration) / g0 (sensors.Accelerometer.true_g)
        if acc.location == "airframe":
            if "h" in names:
                g[vel(names.index("h"))] = -acc.transmissibility / G0_MPS2
        else:
            if "h" in names:
                g[vel(names.index("h"))] = -1.0 / G0_MPS2
            if "alpha" in names:
                g[vel(names.index("alpha"))] -= acc.x_m / G0_MPS2
            if acc.on_flap and "beta" in names:
                g[vel(names.index("beta"))] -= (acc.x_m - flap_x) / G0_MPS2
        outputs.append(ModelOutput(acc.name, "g", acc.name, 1.0, float(acc.noise_g)))
        C_rows.append(c), D_rows.append(dd), G_rows.append(g)
    c, dd, g = row()
    c[pos(hinge)] = 1.0
    outputs.append(ModelOutput("surface_angle", "rad", s.position.name, 180 / math.pi,
                               float(s.position.noise_deg)))
    C_rows.append(c), D_rows.append(dd), G_rows.append(g)
    p = len(outputs)

    # -- the joint ------------------------------------------------------------------------
    disp = np.zeros(n)
    disp[pos(hinge)] = 1.0
    rate = np.zeros(n)
    rate[vel(hinge)] = 1.0
    disp_in = np.zeros(m)
    disp_in[i_cmd] = -1.0
    ofb = np.zeros(p)
    ofb[0] = 1.0  # the gauge reads the moment the hinge carries
    # Joint moment M (N·m, total over the span) = K (theta - command); it acts on the
    # surface as -M / span per span.
    joint = Joint("hinge", disp, rate, -b_hinge / span, ofb, float(k_h * span),
                  displacement_input=disp_in)

    off = [f"{type(e).__name__}{'' if e.enabled else ' (off in the scenario too)'}"
           for e in s.elements]
    desc = (f"Exported from scenario {s.name!r} ({s.source}) by lco model export: its linear "
            f"part, nonlinear elements off ({', '.join(off) or 'none in the scenario'}). "
            "Left out: sensor calibration errors and quantisation, the anti-alias filter, "
            "test-point kicks, the command rate, patchy turbulence. Schedule: rho_pg = rho PG, "
            "rho_v_pg = rho V PG, rho_v2_pg = rho V^2 PG, v = V (PG the Prandtl-Glauert "
            "factor, 1 without compressibility).")
    zeros_g = not any(np.any(r) for r in G_rows)
    return LinearModel(
        name=f"{s.name} (linear, exported)", states=tuple(states), state_units=tuple(units),
        inputs=tuple(inputs), outputs=tuple(outputs), schedule=schedule,
        A=ScheduledMatrix(np.asarray(A0, float), A_terms),
        B=ScheduledMatrix(B0, B_terms),
        C=ScheduledMatrix(np.array(C_rows)), D=ScheduledMatrix(np.array(D_rows)),
        noise=tuple(noise), joints=(joint,), source=f"export of {s.source}",
        meta={"description": desc}, E=E,
        G=None if zeros_g else ScheduledMatrix(np.array(G_rows)))


def fitted_scenario_document(doc: dict, mechanism: str, parameters: dict
                             ) -> tuple[dict | None, tuple[str, ...]]:
    """The scenario document ``doc`` (a parsed scenario TOML) as the analyst's model that
    ``lco explain`` compared with, plus the mechanism it named: flyable by ``lco simulate``.

    The analyst's model is the scenario's linear part (:func:`export_linear_model`: its
    elements off, its sensors without calibration errors), so every element is switched
    off, the strain gauge's gain error, offset and near-zero nonlinearity and the
    accelerometers' gain errors and biases are zeroed;
    then the named mechanism is added, from ``parameters`` in the naming's units (angles in
    deg, moments in N·m over the whole span): a freeplay element at the hinge; a LuGre
    friction of Coulomb level ``coulomb_moment`` / span with no Stribeck excess (fs = fc;
    flight data read the sliding level only), its bristle constants from the scenario's own
    LuGre element when it has one; a cubic spring replacing the hinge spring; or the
    gauge's offset or nonlinearity. A delay, a missing mode or the null have no element:
    the document is None, with a note saying so. Freeplay with friction adds both
    elements."""
    import copy

    import tomli_w

    from .scenario import parse_scenario

    s = parse_scenario(tomli_w.dumps(doc), "<scenario>")
    st = s.structure
    node = st.dof_names[st.hinge_dof]
    span = st.span_m
    k_h = st.hinge_stiffness_nm_per_rad()
    out = copy.deepcopy(doc)
    elements = [dict(e, enabled=False) for e in out.get("elements", [])]
    gauge = out.setdefault("sensors", {}).setdefault("strain_gauge", {})
    gauge.update(gain_error=0.0, offset_nm=0.0, nonlinearity_nm=0.0)
    for acc in out["sensors"].get("accelerometers", []):
        acc.update(gain_error=0.0, bias_g=0.0)
    p = parameters
    added = []
    if mechanism in ("freeplay", "freeplay_with_friction"):
        added.append({"type": "freeplay", "node": node, "other": "command",
                      "half_width_deg": float(p["half_width_deg"]),
                      "center_deg": float(p.get("centre_deg", 0.0)), "stiffness": "hinge"})
    if mechanism in ("friction", "freeplay_with_friction") and "coulomb_moment" in p:
        fc = max(float(p["coulomb_moment"]), 0.0) / span
        own = next((e for e in doc.get("elements", []) if e.get("type") == "lugre"), {})
        added.append({"type": "lugre", "node": node, "other": "command", "fc": fc, "fs": fc,
                      "vs": float(own.get("vs", 0.01)),
                      "sigma0": float(own.get("sigma0", 1.0e6)),
                      "sigma1": float(own.get("sigma1", 1.0e3)),
                      "sigma2": float(own.get("sigma2", 0.0))})
    if mechanism.startswith("cubic"):
        added.append({"type": "cubic", "node": node, "other": "command", "k_linear": k_h,
                      "k_cubic": float(p["k_cubic_ratio"]) * k_h})
    if mechanism == "gauge_bias":
        gauge["offset_nm"] = float(p["bias"])
    if mechanism == "gauge_nonlinearity":
        gauge["nonlinearity_nm"] = float(p["amplitude"])
        if "width" in p:
            gauge["nonlinearity_width_nm"] = float(p["width"])
    if not added and mechanism not in ("gauge_bias", "gauge_nonlinearity"):
        return None, (f"{mechanism} has no element in a scenario (a delay, a missing mode "
                      "or the linear model's own parameters): no fitted scenario is written",)
    out["elements"] = elements + added
    sc = out.setdefault("scenario", {})
    sc["name"] = f"{sc.get('name', 'scenario')}_fitted"
    sc["description"] = (f"{sc.get('description', '')} + {mechanism} fitted by lco explain "
                         "(elements off and the gauge calibrated, as the analyst's model "
                         "was)").strip(" +")
    return out, ()
