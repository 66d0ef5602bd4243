"""Issue 11 row 5: flight data and the excitation command found by role, whatever their
names; a configured channel that the stream does not carry is an error."""

import dataclasses

import numpy as np
import pytest

from telemetry_tools.blocks import Block
from telemetry_tools.channels import ChannelRegistry, ChannelSpec, resolve_roles
from telemetry_tools.errors import ConfigError, ValidationError
from telemetry_tools.lco_detector import LcoConfig
from telemetry_tools.pipeline import Pipeline, PipelineConfig
from telemetry_tools.tabular import load_unit_mapping, read_table
from testgen import Mode, RecordingSpec, Sweep, Turbulence, WindUp, generate


def _crossing_flight(**kw):
    spec = RecordingSpec(seed=4, duration_s=70.0, windups=(WindUp(5.0, 25.0, 1.0, 4.0),),
                         hinge_nm_per_g=2000.0, nz_zero_g=2.0, q_pa=18000.0, **kw)
    return generate(spec)


def test_foreign_names_give_the_flight_condition_in_events():
    rec = _crossing_flight()
    assert "qbar_Pa" in rec.registry and "dynamic_pressure_pa" not in rec.registry
    ev = [e for e in Pipeline(rec.registry).run(rec.blocks) if e.kind.value == "zero_crossing"]
    assert len(ev) >= 1
    for e in ev:
        q = e.value("q").value
        assert 18000.0 * 0.98 <= q <= 18000.0 * 1.02  # the generated q (1 % drift)
        assert abs(e.value("nz").value - 2.0) < 0.3
        assert np.isfinite(e.value("mach").value) and np.isfinite(e.value("cas").value)


def _rename(rec, old, new_spec):
    """The same recording with one channel under another name (and spec)."""
    reg = ChannelRegistry([new_spec if s.name == old else s for s in rec.registry])
    blocks = [dataclasses.replace(b, channels=tuple(new_spec.name if c == old else c
                                                    for c in b.channels)) for b in rec.blocks]
    return reg, blocks


def test_units_of_a_role_channel_are_converted():
    rec = _crossing_flight()
    reg, blocks = _rename(rec, "qbar_Pa", ChannelSpec("QBAR", "kPa", "pressure", 50.0))
    blocks = [dataclasses.replace(b, data=np.where(
        np.array([c == "QBAR" for c in b.channels]), b.data / 1000.0, b.data)) for b in blocks]
    ev = [e for e in Pipeline(reg).run(blocks) if e.kind.value == "zero_crossing"]
    assert ev and all(abs(e.value("q").value / 18000.0 - 1) < 0.02 for e in ev)


def _dwell():
    """A 10 s excitation dwell at a 16.7 Hz mode: a forced 2.5 g sinusoid."""
    spec = RecordingSpec(seed=7, duration_s=40.0, modes=(Mode(16.7, 0.02, 0.02, 0.01,
                                                              command_g_per_deg=0.1),),
                         turbulence=Turbulence(sigma_log=0.0),
                         sweeps=(Sweep(10.0, 10.0, 16.6, 16.8, 1.0),))
    return generate(spec)


def _onsets(reg, blocks, **lco):
    return [e for e in Pipeline(reg, PipelineConfig(lco=LcoConfig(**lco))).run(blocks)
            if e.kind.value == "lco_onset"]


def test_an_excitation_command_of_another_name_is_known_as_excitation():
    rec = _dwell()
    assert resolve_roles(rec.registry).get("excitation") == "FCS_EXC_CMD"
    assert _onsets(rec.registry, rec.blocks) == []
    # the counterfactual: a name that says nothing, no role: the forced response alarms
    reg, blocks = _rename(rec, "FCS_EXC_CMD", ChannelSpec("CH7", "deg", "angle", 1000.0))
    assert resolve_roles(reg).get("excitation") is None
    assert len(_onsets(reg, blocks)) >= 1
    # and given the role, it is the excitation again
    reg, blocks = _rename(rec, "FCS_EXC_CMD", ChannelSpec("CH7", "deg", "angle", 1000.0,
                                                          role="excitation"))
    assert _onsets(reg, blocks) == []


def test_a_configured_channel_that_is_not_in_the_stream_is_an_error_listing_what_is():
    rec = _dwell()
    with pytest.raises(ConfigError, match=r"excitation_channel 'excitation_cmd_deg' is not in "
                                          r"the stream.*FCS_EXC_CMD"):
        Pipeline(rec.registry, PipelineConfig(lco=LcoConfig(excitation_channel="excitation_cmd_deg")))
    with pytest.raises(ConfigError, match=r"\[lco\] channels \['accel_g'\].*AZ_ELEV_TIP"):
        Pipeline(rec.registry, PipelineConfig(lco=LcoConfig(channels=("accel_g",))))


def test_role_resolution_rules():
    a = ChannelSpec("P1", "Pa", "pressure", 50.0)
    b = ChannelSpec("P2", "Pa", "pressure", 50.0)
    # two pressures, neither named like a dynamic pressure: none chosen, and said why
    rm = resolve_roles(ChannelRegistry([a, b]))
    assert rm.get("q") is None and "P1" in rm.notes[0] and 'role = "q"' in rm.notes[0]
    # the name decides; a given role decides over the name and the standard name
    assert resolve_roles(ChannelRegistry([a, ChannelSpec("qc_pa", "Pa", "pressure")])).get("q") == "qc_pa"
    reg = ChannelRegistry([ChannelSpec("dynamic_pressure_pa", "Pa", "pressure"),
                           dataclasses.replace(b, role="q")])
    assert resolve_roles(reg).get("q") == "P2"
    # tas and cas are both airspeeds: CAS by name
    reg = ChannelRegistry([ChannelSpec("TAS", "kt", "airspeed"), ChannelSpec("KCAS", "kt", "airspeed")])
    assert resolve_roles(reg).get("cas") == "KCAS"
    with pytest.raises(ValidationError, match="role 'q'"):
        resolve_roles(ChannelRegistry([dataclasses.replace(a, role="q"),
                                       dataclasses.replace(b, role="q")]))
    with pytest.raises(ValidationError, match="role 'speed'"):
        ChannelSpec("X", "kt", "airspeed", role="speed")


def test_a_units_map_renames_a_column_and_gives_it_a_role(tmp_path):
    csv = tmp_path / "flight.csv"
    t = np.arange(100) / 50.0
    csv.write_text("t_s,P7,HM\ns,Pa,N·m\n" + "".join(f"{a:.2f},{15000 + a:.1f},{a:.1f}\n" for a in t))
    m = tmp_path / "units.toml"
    m.write_text('[channels.P7]\nname = "dyn_press"\nunit = "Pa"\nquantity = "pressure"\n'
                 'role = "q"\n[channels.HM]\nunit = "N·m"\nquantity = "hinge_moment"\n')
    imp = read_table(csv, mapping=load_unit_mapping(m))
    assert imp.registry.get("dyn_press").role == "q"
    assert imp.blocks[0].channels == ("dyn_press", "HM")
    assert resolve_roles(imp.registry).get("q") == "dyn_press"
    # and the role survives a round trip through a channel spec dict (MCAP metadata)
    s = imp.registry.get("dyn_press")
    assert ChannelSpec.from_dict(s.to_dict()) == s
    assert "role" not in imp.registry.get("HM").to_dict()
    m.write_text('[channels.P7]\nunit = "Pa"\nrole = "speed"\n')
    with pytest.raises(ConfigError, match="role='speed'"):
        load_unit_mapping(m)


def test_a_role_channel_in_a_unit_of_another_quantity_is_refused_with_a_note():
    rec = _crossing_flight()
    reg, blocks = _rename(rec, "qbar_Pa", ChannelSpec("P9", "deg", "angle", 50.0, role="q"))
    p = Pipeline(reg)
    assert any("'deg' is not a unit of pressure" in n and "not used as q" in n for n in p.notes)
    ev = [e for e in p.run(blocks) if e.kind.value == "zero_crossing"]
    assert ev and all("q" not in [v.name for v in e.values] for e in ev)  # left out, not 0
