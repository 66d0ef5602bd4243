"""Scenario files (TOML): aircraft, surface, elements, sensors, test points, noise, seed.

:func:`load_scenario` reads a file or a built-in name (``lco scenarios`` lists them) and
returns a frozen :class:`Scenario`. Unknown keys, missing required values and values
outside their physical range are rejected with the file, the key and the allowed range.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field, replace
from importlib import resources
from pathlib import Path

import numpy as np

from telemetry_tools.errors import ConfigError

from ._schema import Field, Table, check
from .atmosphere import FT_TO_M, isa, speed_of_sound_mps
from .elements import Backlash, Bilinear, CubicStiffness, Freeplay, LuGreFriction
from .flight import EXCITATIONS, MANOEUVRES, Aircraft, Excitation, HingeMomentModel, Manoeuvre, TestPoint
from .model import Actuator, AeroelasticModel
from .section import SingleDof, TypicalSection, conner1997
from .sensors import Accelerometer, PositionSensor, StrainGauge

__all__ = ["Scenario", "load_scenario", "parse_scenario", "builtin_scenarios", "SCHEMA"]

F, T = Field, Table
POS = dict(min=0.0, exclusive_min=True)
NONNEG = dict(min=0.0)

_ELEMENT = {
    "type": F(str, required=True, choices=("freeplay", "backlash", "bilinear", "cubic", "lugre")),
    "node": F(str, default=None),
    "other": F(str, default="command"),
    "enabled": F(bool, default=True),
    "half_width_deg": F(float, default=None, **NONNEG, unit="deg"),
    "center_deg": F(float, default=0.0, unit="deg"),
    "stiffness": F((float, str), default="hinge"),
    "k_inner": F(float, default=None, **NONNEG),
    "k_outer": F(float, default=None, **NONNEG),
    "breakpoint_deg": F(float, default=None, **NONNEG, unit="deg"),
    "k_linear": F(float, default=None, **NONNEG),
    "k_cubic": F(float, default=None),
    "fc": F(float, default=None, **NONNEG),
    "fs": F(float, default=None, **NONNEG),
    "vs": F(float, default=None, **POS),
    "sigma0": F(float, default=None, **POS),
    "sigma1": F(float, default=None, **NONNEG),
    "sigma2": F(float, default=0.0, **NONNEG),
}

SCHEMA = {
    "scenario": T(required=True, fields={
        "name": F(str, required=True),
        "description": F(str, default=""),
        "seed": F(int, default=0, min=0),
        "output_rate_hz": F(float, default=2000.0, min=10.0, max=100000.0, unit="Hz"),
        "flight_rate_hz": F(float, default=50.0, min=1.0, max=1000.0, unit="Hz"),
        "oversampling": F(int, default=2, min=2, max=16),  # >= 2: room for the anti-alias filter
        "block_s": F(float, default=0.05, min=0.001, max=10.0, unit="s"),
        "ground_s": F(float, default=5.0, **NONNEG, unit="s"),
        "gap_s": F(float, default=20.0, **NONNEG, unit="s"),
        "transition_s": F(float, default=10.0, **NONNEG, unit="s"),
        "flight_id": F(str, default=""),
    }),
    "aircraft": T(fields={
        "name": F(str, default=""),
        "mass_kg": F(float, default=None, **POS, unit="kg"),
        "wing_area_m2": F(float, default=None, **POS, unit="m^2"),
        "cl_alpha_per_rad": F(float, default=None, **POS, unit="1/rad"),
        "cl0": F(float, default=0.0),
    }),
    "surface": T(required=True, fields={
        "kind": F(str, required=True, choices=("pitch_plunge", "flap_section", "conner1997",
                                                "modal")),
        "modes": F(list, default=None),
        "mass_matrix": F(list, default=None),
        "damping_matrix": F(list, default=None),
        "stiffness_matrix": F(list, default=None),
        "gaf_csv": F(str, default=None),
        "reference_semichord_m": F(float, default=None, **POS, unit="m"),
        "reference_mach": F(float, default=None, min=0.0, max=5.0),
        "roger_lags": F(int, default=4, min=0, max=12),
        "roger_lag_values": F(list, default=None),
        "hinge_mode": F(str, default=None),
        "gust_force": F(list, default=None),
        "semichord_m": F(float, default=None, **POS, unit="m"),
        "span_m": F(float, default=1.0, **POS, unit="m"),
        "pivot": F(float, default=None, min=-1.0, max=1.0, unit="semichords from mid-chord"),
        "hinge": F(float, default=None, min=-1.0, max=1.0, unit="semichords from mid-chord"),
        "mass_kgpm": F(float, default=None, **POS, unit="kg/m"),
        "plunge_mass_ratio": F(float, default=1.0, min=1.0),
        "x_alpha": F(float, default=0.0, min=-1.0, max=1.0),
        "r_alpha": F(float, default=None, **POS),
        "x_beta": F(float, default=0.0, min=-1.0, max=1.0),
        "r_beta": F(float, default=None, **POS),
        "bending_hz": F(float, default=None, **POS, unit="Hz"),
        "rotation_hz": F(float, default=None, **POS, unit="Hz"),
        "flap_hz": F(float, default=None, **POS, unit="Hz"),
        "damping_bending": F(float, default=0.02, min=0.0, max=1.0),
        "damping_rotation": F(float, default=0.02, min=0.0, max=1.0),
        "damping_flap": F(float, default=0.02, min=0.0, max=1.0),
        "compressibility": F(str, default="none", choices=("none", "prandtl_glauert")),
        "aerodynamics": F(str, default="jones", choices=("jones", "roger")),
    }),
    "hinge_moment": T(fields={
        "tail_area_m2": F(float, default=None, **POS, unit="m^2"),
        "tail_chord_m": F(float, default=None, **POS, unit="m"),
        "ch_per_cl": F(float, default=None),
        "zero_at_nz": F(float, default=None, min=-10.0, max=15.0, unit="g"),
        "ch0": F(float, default=None),
        "ground_nm": F(float, default=0.0, unit="N·m"),
    }),
    "actuator": T(fields={
        "inertia": F(float, default=None, **POS, unit="kg·m^2 per m"),
        "damping": F(float, default=0.0, **NONNEG),
    }),
    "elements": T(many=True, fields=_ELEMENT),
    "sensors": T(fields={
        "strain_gauge": T(fields={
            "name": F(str, default="hinge_moment_nm"),
            "gain_error": F(float, default=0.0, min=-0.5, max=0.5),
            "offset_nm": F(float, default=0.0),
            "nonlinearity_nm": F(float, default=0.0),
            "nonlinearity_width_nm": F(float, default=100.0, **POS),
            "noise_nm": F(float, default=0.0, **NONNEG),
            "full_scale_nm": F(float, default=20000.0, **POS),
            "bits": F(int, default=16, min=8, max=24),
        }),
        "accelerometers": T(many=True, fields={
            "name": F(str, required=True),
            "location": F(str, default="surface", choices=("surface", "airframe")),
            "x_m": F(float, default=0.0, unit="m aft of the pivot"),
            "on_flap": F(bool, default=False),
            "transmissibility": F(float, default=0.0),
            "mode_shape": F(list, default=None),
            "gain_error": F(float, default=0.0, min=-0.5, max=0.5),
            "bias_g": F(float, default=0.0),
            "noise_g": F(float, default=0.0, **NONNEG),
            "full_scale_g": F(float, default=50.0, **POS),
            "bits": F(int, default=16, min=8, max=24),
        }),
        "position": T(fields={
            "noise_deg": F(float, default=0.0, **NONNEG),
            "full_scale_deg": F(float, default=30.0, **POS),
            "bits": F(int, default=16, min=8, max=24),
        }),
    }),
    "turbulence": T(fields={
        "sigma_mps": F(float, default=0.0, **NONNEG, unit="m/s"),
        "length_m": F(float, default=533.0, **POS, unit="m"),
        "patch_sigma_log": F(float, default=0.0, min=0.0, max=2.0),
        "patch_time_s": F(float, default=10.0, **POS, unit="s"),
    }),
    "test_points": T(required=True, many=True, min_items=1, fields={
        "name": F(str, default=""),
        "mach": F(float, default=None, min=0.0, max=0.95),
        "tas_mps": F(float, default=None, **POS, unit="m/s"),
        "altitude_ft": F(float, default=0.0, min=-1000.0, max=65000.0, unit="ft"),
        "descent_fpm": F(float, default=0.0, min=0.0, max=30000.0, unit="ft/min"),
        "preload_nm": F(float, default=0.0, unit="N·m"),
        "kick_deg": F(float, default=0.0, unit="deg"),
        "manoeuvres": T(required=True, many=True, min_items=1, fields={
            "type": F(str, required=True, choices=MANOEUVRES),
            "duration_s": F(float, required=True, **POS, unit="s"),
            "nz": F(float, default=1.0, min=-4.0, max=10.0, unit="g"),
            "nz_start": F(float, default=1.0, min=-4.0, max=10.0, unit="g"),
            "nz_end": F(float, default=1.0, min=-4.0, max=10.0, unit="g"),
            "dnz": F(float, default=0.0, min=0.0, max=8.0, unit="g"),
        }),
        "excitations": T(many=True, fields={
            "type": F(str, required=True, choices=EXCITATIONS),
            "start_s": F(float, default=0.0, **NONNEG, unit="s"),
            "duration_s": F(float, default=1.0, **POS, unit="s"),
            "amplitude_deg": F(float, required=True, min=0.0, max=10.0, unit="deg"),
            "f0_hz": F(float, default=2.0, **POS, unit="Hz"),
            "f1_hz": F(float, default=30.0, **POS, unit="Hz"),
            "width_s": F(float, default=0.05, **POS, unit="s"),
        }),
    }),
}


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see :data:`SCHEMA` for the keys)."""

    name: str
    description: str
    source: str
    seed: int
    output_rate_hz: float
    flight_rate_hz: float
    oversampling: int
    block_s: float
    ground_s: float
    gap_s: float
    transition_s: float
    flight_id: str
    aircraft: Aircraft | None
    structure: TypicalSection | SingleDof
    compressibility: str
    hinge: HingeMomentModel | None
    ground_hinge_moment_nm: float
    elements: tuple
    actuator: Actuator | None
    strain_gauge: StrainGauge
    accelerometers: tuple[Accelerometer, ...]
    position: PositionSensor
    turbulence_sigma_mps: float
    turbulence_length_m: float
    test_points: tuple[TestPoint, ...]
    doc: dict = field(repr=False, compare=False, default_factory=dict)
    #: patchy turbulence (see simulator.flight.DrydenGust): 0 is the plain Dryden gust
    turbulence_patch_sigma_log: float = 0.0
    turbulence_patch_time_s: float = 10.0

    @property
    def model(self) -> AeroelasticModel:
        return AeroelasticModel(self.structure, self.elements, self.actuator)

    @property
    def internal_rate_hz(self) -> float:
        return self.output_rate_hz * self.oversampling

    def aero_scale(self, mach: float) -> float:
        """Factor on the aerodynamic forces at ``mach``: Prandtl-Glauert from the Mach of
        the aerodynamic data (0 for Theodorsen; the GAF table's ``reference_mach``)."""
        if self.compressibility != "prandtl_glauert":
            return 1.0
        ref = getattr(self.structure, "reference_mach", None) or 0.0
        return math.sqrt(1.0 - min(ref, 0.95) ** 2) / math.sqrt(1.0 - min(mach, 0.95) ** 2)

    def with_elements(self, **changes) -> "Scenario":
        """The same scenario with element fields changed, by element type, e.g.
        ``with_elements(lugre={"enabled": True})``."""
        new = []
        for e in self.elements:
            key = type(e).__name__.lower().replace("friction", "").replace("stiffness", "")
            ch = changes.get({"lugre": "lugre"}.get(key, key))
            new.append(replace(e, **ch) if ch else e)
        return replace(self, elements=tuple(new))


def builtin_scenarios() -> dict[str, str]:
    """Built-in scenario names and their first description line."""
    out = {}
    for res in sorted(resources.files("simulator.scenarios").iterdir(), key=lambda r: r.name):
        if res.name.endswith(".toml"):
            doc = tomllib.loads(res.read_text(encoding="utf-8"))
            out[res.name[:-5]] = doc.get("scenario", {}).get("description", "").split("\n")[0]
    return out


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A built-in scenario by name, or a scenario file.

    Raises
    ------
    ConfigError
        Naming the file and key for any invalid content, or listing the built-ins when the
        name is neither a file nor a built-in.
    """
    p = Path(name_or_path)
    if p.suffix == ".toml" or p.exists():
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as exc:
            raise ConfigError(f"{p}: cannot read the scenario: {exc.strerror}") from exc
        return parse_scenario(text, str(p))
    res = resources.files("simulator.scenarios") / f"{name_or_path}.toml"
    if not res.is_file():
        raise ConfigError(f"no scenario file or built-in scenario {str(name_or_path)!r}; "
                          f"built-ins: {sorted(builtin_scenarios())}")
    return parse_scenario(res.read_text(encoding="utf-8"), f"builtin:{name_or_path}")


def _need(d: dict, keys, where: str, file: str) -> None:
    missing = [k for k in keys if d.get(k) is None]
    if missing:
        raise ConfigError(f"{file}: [{where}] needs {missing} for this kind")


_SECTION_COMMON = {"kind", "span_m", "compressibility", "aerodynamics", "roger_lags",
                   "roger_lag_values"}
_PITCH_PLUNGE = _SECTION_COMMON | {"semichord_m", "pivot", "mass_kgpm", "plunge_mass_ratio",
                                   "x_alpha", "r_alpha", "bending_hz", "rotation_hz",
                                   "damping_bending", "damping_rotation"}
_SURFACE_KEYS = {
    "conner1997": _SECTION_COMMON,
    "pitch_plunge": _PITCH_PLUNGE,
    "flap_section": _PITCH_PLUNGE | {"hinge", "x_beta", "r_beta", "flap_hz", "damping_flap"},
    "modal": {"kind", "span_m", "compressibility", "modes", "mass_matrix", "damping_matrix",
              "stiffness_matrix", "gaf_csv", "reference_semichord_m", "reference_mach",
              "roger_lags", "roger_lag_values", "hinge_mode", "gust_force"},
}
_ELEMENT_COMMON = {"type", "node", "other", "enabled"}
_ELEMENT_KEYS = {
    "freeplay": _ELEMENT_COMMON | {"half_width_deg", "center_deg", "stiffness"},
    "backlash": _ELEMENT_COMMON | {"half_width_deg", "center_deg", "stiffness"},
    "bilinear": _ELEMENT_COMMON | {"k_inner", "k_outer", "breakpoint_deg"},
    "cubic": _ELEMENT_COMMON | {"k_linear", "k_cubic"},
    "lugre": _ELEMENT_COMMON | {"fc", "fs", "vs", "sigma0", "sigma1", "sigma2"},
}
_ACCEL_COMMON = {"name", "location", "gain_error", "bias_g", "noise_g", "full_scale_g", "bits"}
_ACCEL_KEYS = {"surface": _ACCEL_COMMON | {"x_m", "on_flap", "mode_shape"},
               "airframe": _ACCEL_COMMON | {"transmissibility"}}
_MANOEUVRE_KEYS = {"level": {"type", "duration_s"},
                   "steady_turn": {"type", "duration_s", "nz"},
                   "nz_hold": {"type", "duration_s", "nz"},
                   "wind_up_turn": {"type", "duration_s", "nz_start", "nz_end"},
                   "pull_up": {"type", "duration_s", "dnz"},
                   "push_over": {"type", "duration_s", "dnz"}}
_EXCITATION_KEYS = {"log_sweep": {"type", "start_s", "duration_s", "amplitude_deg", "f0_hz",
                                  "f1_hz"},
                    "rap": {"type", "start_s", "amplitude_deg", "width_s"}}


def _relevant(raw: dict, allowed: set, where: str, what: str, file: str) -> None:
    """Reject keys that are valid somewhere but would be ignored here."""
    extra = sorted(set(raw) - allowed)
    if extra:
        raise ConfigError(f"{file}: [{where}] key(s) {extra} do not apply to {what} and would "
                          f"be ignored; keys for {what}: {sorted(allowed)}")


def _check_relevance(raw: dict, doc: dict, file: str) -> None:
    su = raw.get("surface", {})
    kind = doc["surface"]["kind"]
    _relevant(su, _SURFACE_KEYS[kind], "surface", f"kind = {kind!r}", file)
    if kind != "modal" and doc["surface"]["aerodynamics"] != "roger":
        _relevant(su, _SURFACE_KEYS[kind] - {"roger_lags", "roger_lag_values"}, "surface",
                  "aerodynamics = 'jones'", file)
    for i, e in enumerate(raw.get("elements", [])):
        t = doc["elements"][i]["type"]
        _relevant(e, _ELEMENT_KEYS[t], f"elements[{i}]", f"type = {t!r}", file)
    for i, a in enumerate(raw.get("sensors", {}).get("accelerometers", [])):
        loc = doc["sensors"]["accelerometers"][i]["location"]
        _relevant(a, _ACCEL_KEYS[loc], f"sensors.accelerometers[{i}]", f"location = {loc!r}",
                  file)
        if "mode_shape" in a and kind != "modal":
            raise ConfigError(f"{file}: [sensors.accelerometers[{i}]] mode_shape applies to a "
                              "modal surface only; a section places accelerometers by x_m")
        if "mode_shape" in a and kind == "modal":
            n = len(doc["surface"]["modes"] or [])
            if len(a["mode_shape"]) != n or not all(
                    isinstance(v, (int, float)) and not isinstance(v, bool)
                    for v in a["mode_shape"]):
                raise ConfigError(f"{file}: [sensors.accelerometers[{i}]] mode_shape must hold "
                                  f"{n} numbers, one per mode {doc['surface']['modes']}")
    for i, tp in enumerate(raw.get("test_points", [])):
        for j, m in enumerate(tp.get("manoeuvres", [])):
            t = doc["test_points"][i]["manoeuvres"][j]["type"]
            _relevant(m, _MANOEUVRE_KEYS[t], f"test_points[{i}].manoeuvres[{j}]",
                      f"type = {t!r}", file)
        for j, e in enumerate(tp.get("excitations", [])):
            t = doc["test_points"][i]["excitations"][j]["type"]
            _relevant(e, _EXCITATION_KEYS[t], f"test_points[{i}].excitations[{j}]",
                      f"type = {t!r}", file)


def parse_scenario(text: str, file: str = "<string>") -> Scenario:
    """Parse and validate scenario TOML text (``file`` names it in errors)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{file}: not valid TOML: {exc}") from exc
    doc = check(raw, SCHEMA, file)
    _check_relevance(raw, doc, file)
    sc, su = doc["scenario"], doc["surface"]
    structure = _structure(su, file)
    aircraft = None
    ac = doc["aircraft"]
    if any(ac.get(k) is not None for k in ("mass_kg", "wing_area_m2", "cl_alpha_per_rad")):
        _need(ac, ("mass_kg", "wing_area_m2", "cl_alpha_per_rad"), "aircraft", file)
        aircraft = Aircraft(ac["mass_kg"], ac["wing_area_m2"], ac["cl_alpha_per_rad"], ac["cl0"])
    tps = tuple(_test_point(tp, i, file) for i, tp in enumerate(doc["test_points"]))
    hinge = _hinge(doc["hinge_moment"], structure, aircraft, tps, file)
    actuator = None
    if doc["actuator"].get("inertia") is not None:
        actuator = Actuator(doc["actuator"]["inertia"], doc["actuator"]["damping"])
    elements = tuple(_element(e, i, structure, actuator, file)
                     for i, e in enumerate(doc["elements"]))
    sens = doc["sensors"]
    sg = StrainGauge(**sens["strain_gauge"], ground_hinge_moment_nm=doc["hinge_moment"]["ground_nm"])
    accels = tuple(Accelerometer(**a) for a in sens["accelerometers"])
    names = [sg.name] + [a.name for a in accels]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ConfigError(f"{file}: sensor name(s) {dup} used twice")
    pos = PositionSensor(**sens["position"])
    scen = Scenario(
        name=sc["name"], description=sc["description"], source=file, seed=sc["seed"],
        output_rate_hz=sc["output_rate_hz"], flight_rate_hz=sc["flight_rate_hz"],
        oversampling=sc["oversampling"], block_s=sc["block_s"], ground_s=sc["ground_s"],
        gap_s=sc["gap_s"], transition_s=sc["transition_s"], flight_id=sc["flight_id"],
        aircraft=aircraft, structure=structure, compressibility=su["compressibility"],
        hinge=hinge, ground_hinge_moment_nm=doc["hinge_moment"]["ground_nm"],
        elements=elements, actuator=actuator, strain_gauge=sg, accelerometers=accels,
        position=pos, turbulence_sigma_mps=doc["turbulence"]["sigma_mps"],
        turbulence_length_m=doc["turbulence"]["length_m"], test_points=tps, doc=doc,
        turbulence_patch_sigma_log=doc["turbulence"]["patch_sigma_log"],
        turbulence_patch_time_s=doc["turbulence"]["patch_time_s"],
    )
    _check_rates(scen, file)
    return scen


def _structure(su: dict, file: str):
    sec = _section(su, file)
    if su["aerodynamics"] == "roger" and su["kind"] != "modal":
        # Theodorsen with the exact C(k), tabulated and fitted by Roger's approximation
        # (lags given or optimised) instead of R.T. Jones' two lags.
        from .modal import modal_from_section

        return modal_from_section(sec, n_lags=su["roger_lags"], lags=su["roger_lag_values"])
    return sec


def _section(su: dict, file: str):
    kind = su["kind"]
    if kind == "modal":
        return _modal_structure(su, file)
    if kind == "conner1997":
        extra = [k for k in ("semichord_m", "pivot", "hinge", "mass_kgpm", "r_alpha", "r_beta",
                             "bending_hz", "rotation_hz", "flap_hz") if su.get(k) is not None]
        if extra:
            raise ConfigError(f"{file}: [surface] kind = 'conner1997' is the published section; "
                              f"remove {extra} (only span_m and compressibility apply)")
        return conner1997(span_m=su["span_m"])
    need = ["semichord_m", "pivot", "mass_kgpm", "r_alpha", "bending_hz", "rotation_hz"]
    if kind == "flap_section":
        need += ["hinge", "r_beta", "flap_hz"]
    _need(su, need, "surface", file)
    if kind == "flap_section" and su["hinge"] <= su["pivot"]:
        raise ConfigError(f"{file}: [surface] hinge = {su['hinge']} must lie aft of pivot = "
                          f"{su['pivot']}")
    tw = 2 * math.pi
    return TypicalSection(
        b_m=su["semichord_m"], a=su["pivot"], c=su["hinge"] if kind == "flap_section" else None,
        mass_kgpm=su["mass_kgpm"], mass_ratio_total=su["plunge_mass_ratio"],
        x_alpha=su["x_alpha"], r_alpha=su["r_alpha"], omega_h=tw * su["bending_hz"],
        omega_alpha=tw * su["rotation_hz"], zeta_h=su["damping_bending"],
        zeta_alpha=su["damping_rotation"], x_beta=su["x_beta"] if kind == "flap_section" else 0.0,
        r_beta=su["r_beta"] or 0.0, omega_beta=tw * (su["flap_hz"] or 0.0),
        zeta_beta=su["damping_flap"], span_m=su["span_m"],
    )


def _matrix(value, n: int, key: str, file: str) -> np.ndarray:
    try:
        A = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigError(f"{file}: surface.{key} must be a {n} x {n} matrix of numbers") from None
    if A.shape != (n, n) or not np.all(np.isfinite(A)):
        raise ConfigError(f"{file}: surface.{key} has shape {A.shape}, expected ({n}, {n}) for "
                          f"{n} modes, finite values")
    return A


def _modal_structure(su: dict, file: str):
    from .modal import ModalStructure
    from .roger import fit_roger, gaf_table_from_csv

    _need(su, ("modes", "mass_matrix", "stiffness_matrix", "gaf_csv", "reference_semichord_m",
               "hinge_mode"), "surface", file)
    modes = su["modes"]
    if not all(isinstance(m, str) and m for m in modes) or len(set(modes)) != len(modes):
        raise ConfigError(f"{file}: surface.modes = {modes!r} must be distinct names")
    n = len(modes)
    M = _matrix(su["mass_matrix"], n, "mass_matrix", file)
    K = _matrix(su["stiffness_matrix"], n, "stiffness_matrix", file)
    C = _matrix(su["damping_matrix"], n, "damping_matrix", file) if su["damping_matrix"] \
        is not None else np.zeros((n, n))
    if np.any(np.linalg.eigvalsh(0.5 * (M + M.T)) <= 0):
        raise ConfigError(f"{file}: surface.mass_matrix must be positive definite (a negative "
                          "or zero generalised mass is not physical)")
    if np.any(np.linalg.eigvalsh(0.5 * (K + K.T)) < 0):
        raise ConfigError(f"{file}: surface.stiffness_matrix must be positive semi-definite "
                          "(negative stiffness is not physical)")
    if su["hinge_mode"] not in modes:
        raise ConfigError(f"{file}: surface.hinge_mode = {su['hinge_mode']!r} is not one of "
                          f"{modes}")
    base = Path(file).parent if not file.startswith("builtin:") else Path(".")
    gaf_path = Path(su["gaf_csv"])
    if not gaf_path.is_absolute():
        gaf_path = base / gaf_path
    try:
        table = gaf_table_from_csv(gaf_path, tuple(modes), su["reference_semichord_m"],
                                   su["reference_mach"])
        lags = su["roger_lag_values"]
        rfa = fit_roger(table, lags=lags, n_lags=su["roger_lags"], optimise=lags is None)
    except ValueError as exc:
        raise ConfigError(f"{file}: surface.gaf_csv: {exc}") from None
    gust = None
    if su["gust_force"] is not None:
        gust = np.array(su["gust_force"], dtype=float)
        if gust.shape != (n,):
            raise ConfigError(f"{file}: surface.gust_force must have {n} values")
    return ModalStructure(tuple(modes), M, C, K, rfa, su["reference_semichord_m"],
                          su["hinge_mode"], gust, su["span_m"], su["reference_mach"])


def _test_point(tp: dict, i: int, file: str) -> TestPoint:
    where = f"test_points[{i}]"
    if (tp["mach"] is None) == (tp["tas_mps"] is None):
        raise ConfigError(f"{file}: [{where}] give exactly one of 'mach' (flight) or 'tas_mps' "
                          "(wind tunnel)")
    mans = tuple(Manoeuvre(m["type"], m["duration_s"], m["nz"], m["nz_start"], m["nz_end"],
                           m["dnz"]) for m in tp["manoeuvres"])
    exc = []
    for j, e in enumerate(tp["excitations"]):
        if e["type"] == "log_sweep" and not e["f1_hz"] > e["f0_hz"]:
            raise ConfigError(f"{file}: [{where}.excitations[{j}]] f1_hz = {e['f1_hz']} must "
                              f"exceed f0_hz = {e['f0_hz']}")
        exc.append(Excitation(e["type"], e["start_s"], e["duration_s"], e["amplitude_deg"],
                              e["f0_hz"], e["f1_hz"], e["width_s"]))
    mach = tp["mach"]
    if mach is None:
        T, _, _ = isa(tp["altitude_ft"] * FT_TO_M)
        mach = float(tp["tas_mps"] / speed_of_sound_mps(T))
    return TestPoint(mach, tp["altitude_ft"], mans, tuple(exc), tp["descent_fpm"],
                     tp["name"] or f"TP{i + 1}", tp["tas_mps"], tp["preload_nm"], tp["kick_deg"])


def _hinge(hm: dict, structure, aircraft, tps, file: str):
    if hm.get("ch_per_cl") is None:
        if hm.get("zero_at_nz") is not None or hm.get("ch0") is not None:
            raise ConfigError(f"{file}: [hinge_moment] needs 'ch_per_cl' to use 'zero_at_nz' or "
                              "'ch0'")
        return None
    if aircraft is None:
        raise ConfigError(f"{file}: [hinge_moment] needs an [aircraft] (mass_kg, wing_area_m2, "
                          "cl_alpha_per_rad) to relate Nz to the hinge moment")
    if (hm.get("zero_at_nz") is None) == (hm.get("ch0") is None):
        raise ConfigError(f"{file}: [hinge_moment] give exactly one of 'zero_at_nz' or 'ch0'")
    # The surface's own chord and span unless the tail's are given (a modal model's span is
    # often 1, its loads being totals).
    chord = hm.get("tail_chord_m") or 2 * structure.b_m
    area = hm.get("tail_area_m2") or chord * structure.span_m
    if hm.get("ch0") is not None:
        return HingeMomentModel(area, chord, hm["ch0"], hm["ch_per_cl"])
    tp = tps[0]
    alt = tp.altitude_ft * FT_TO_M
    T, _, rho = isa(alt)
    V = tp.tas_mps if tp.tas_mps is not None else tp.mach * float(speed_of_sound_mps(T))
    q = 0.5 * rho * V**2
    return HingeMomentModel.crossing_at(hm["zero_at_nz"], q, aircraft, area, chord,
                                        hm["ch_per_cl"])


def _element(e: dict, i: int, structure, actuator, file: str):
    where = f"elements[{i}]"
    node = e["node"] or structure.dof_names[structure.hinge_dof]
    names = list(structure.dof_names) + (["actuator"] if actuator else [])
    for key in ("node", "other"):
        v = node if key == "node" else e["other"]
        if v not in names + (["command", "ground"] if key == "other" else []):
            raise ConfigError(f"{file}: [{where}] {key} = {v!r} is not a DOF of this surface "
                              f"({names}" + (", command, ground)" if key == "other" else ")"))
    t = e["type"]

    def need(*keys):
        _need(e, keys, where, file)

    try:
        if t in ("freeplay", "backlash"):
            need("half_width_deg")
            k = e["stiffness"]
            if k == "hinge":
                k = structure.hinge_stiffness_nm_per_rad()
            elif isinstance(k, str):
                raise ConfigError(f"{file}: [{where}] stiffness = {k!r} must be a number "
                                  "(N·m/rad per m) or 'hinge'")
            elif k < 0:
                raise ConfigError(f"{file}: [{where}] stiffness = {k!r} is outside the allowed "
                                  "range [0, inf] N·m/rad per m")
            cls = Freeplay if t == "freeplay" else Backlash
            return cls(node, e["other"], float(k), math.radians(e["half_width_deg"]),
                       math.radians(e["center_deg"]), e["enabled"])
        if t == "bilinear":
            need("k_inner", "k_outer", "breakpoint_deg")
            return Bilinear(node, e["other"], e["k_inner"], e["k_outer"],
                            math.radians(e["breakpoint_deg"]), e["enabled"])
        if t == "cubic":
            need("k_linear", "k_cubic")
            return CubicStiffness(node, e["other"], e["k_linear"], e["k_cubic"], e["enabled"])
        need("fc", "fs", "vs", "sigma0", "sigma1")
        return LuGreFriction(node, e["other"], e["fc"], e["fs"], e["vs"], e["sigma0"],
                             e["sigma1"], e["sigma2"], e["enabled"])
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        raise ConfigError(f"{file}: [{where}] {exc}") from None


def _check_rates(s: Scenario, file: str) -> None:
    """Output rate at least twice the highest modelled mode; flight rate dividing it."""
    st = s.structure
    if isinstance(st, TypicalSection):
        f_modes = max(st.omega_h, st.omega_alpha, st.omega_beta) / (2 * math.pi)
    elif hasattr(st, "natural_frequencies_hz"):
        f_modes = float(st.natural_frequencies_hz().max())
    else:
        f_modes = math.sqrt(st.stiffness / st.inertia) / (2 * math.pi)
    if s.actuator is not None:
        k_act = max((getattr(e, "stiffness", 0.0) for e in s.elements
                     if "actuator" in (e.node, e.other)), default=0.0)
        f_modes = max(f_modes, math.sqrt(k_act / s.actuator.inertia) / (2 * math.pi))
    if s.output_rate_hz < 2 * f_modes:
        raise ConfigError(f"{file}: [scenario] output_rate_hz = {s.output_rate_hz} is below twice "
                          f"the highest modelled mode ({f_modes:.1f} Hz): allowed range "
                          f"[{2 * f_modes:.1f}, 100000.0] Hz")
    ratio = s.output_rate_hz / s.flight_rate_hz
    if abs(ratio - round(ratio)) > 1e-9 or round(1e9 / s.output_rate_hz * 1) <= 0:
        raise ConfigError(f"{file}: [scenario] flight_rate_hz = {s.flight_rate_hz} must divide "
                          f"output_rate_hz = {s.output_rate_hz}")
    step_ns = 1e9 / s.internal_rate_hz
    if abs(step_ns - round(step_ns)) > 1e-6:
        raise ConfigError(f"{file}: [scenario] output_rate_hz x oversampling = "
                          f"{s.internal_rate_hz} Hz must give a whole number of ns per step")
    n_block = s.block_s * s.output_rate_hz
    if abs(n_block - round(n_block)) > 1e-9:
        raise ConfigError(f"{file}: [scenario] block_s = {s.block_s} must hold a whole number of "
                          f"samples at output_rate_hz = {s.output_rate_hz}")
