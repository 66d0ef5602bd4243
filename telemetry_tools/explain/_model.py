"""The linear model file (``docs/model_format.md``): what an analyst believes, as data.

A continuous-time state-space model whose matrices may be scheduled on the flight
condition, with named inputs and outputs bound to recorded channels, process and
measurement noise, and named joints in linear-fractional form (where freeplay, friction,
backlash or a cubic spring would sit). This module reads, validates and holds it; it knows
no recording format and runs nothing.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Mapping

import numpy as np

from ..errors import ConfigError, ValidationError

__all__ = [
    "FORMAT_VERSION",
    "SCHEDULE_QUANTITIES",
    "ScheduledMatrix",
    "ScheduleVariable",
    "ModelInput",
    "ModelOutput",
    "ProcessNoise",
    "Joint",
    "JointLaw",
    "LAW_KINDS",
    "LinearModel",
    "load_model",
    "parse_model",
    "model_document",
    "save_model",
]

FORMAT_VERSION = 1

#: The flight quantities a schedule variable may be built of, each with its unit. The
#: recording gives dynamic pressure and Mach by role; airspeed and density follow from Mach
#: and pressure altitude through the ISA where the recording has no channel of their own.
SCHEDULE_QUANTITIES = MappingProxyType({
    "dynamic_pressure_pa": "Pa",
    "mach": "1",
    "true_airspeed_mps": "m/s",
    "density_kgpm3": "kg/m^3",
    "prandtl_glauert": "1",  # 1 / sqrt(1 - M^2)
    "nz_g": "g",
})


@dataclass(frozen=True, eq=False)  # holds arrays: identity, not value, equality
class ScheduleVariable:
    """p = prod(quantity ** power) over the named flight quantities (``q`` is
    ``{dynamic_pressure_pa = 1}``, rho U is ``{density_kgpm3 = 1, true_airspeed_mps = 1}``)."""

    name: str
    powers: Mapping[str, float]

    def value(self, quantities: Mapping[str, np.ndarray]) -> np.ndarray:
        out = 1.0
        for q, p in self.powers.items():
            out = out * np.asarray(quantities[q], float) ** p
        return np.asarray(out, float)


@dataclass(frozen=True, eq=False)  # holds arrays: identity, not value, equality
class ScheduledMatrix:
    """M = M0 + sum_i p_i M_i over the model's schedule variables p_i (affine), or, for a
    table, M at listed values of one variable, held from each listed value up to the next
    (the way a model linearised at test points is flown)."""

    const: np.ndarray
    terms: tuple[tuple[str, np.ndarray], ...] = ()
    table_variable: str | None = None
    table_at: np.ndarray | None = None  # increasing values of table_variable
    table: np.ndarray | None = None  # (len(table_at), rows, cols)

    @property
    def shape(self) -> tuple[int, int]:
        return tuple(self.const.shape)

    def index(self, p: Mapping[str, float]) -> int:
        """The table entry in use at ``p`` (0 for an affine matrix)."""
        if self.table is None:
            return 0
        v = float(p[self.table_variable])
        return max(int(np.searchsorted(self.table_at, v, side="right")) - 1, 0)

    def at(self, p: Mapping[str, float]) -> np.ndarray:
        """The matrix at schedule values ``p`` (a mapping from variable name to value)."""
        if self.table is not None:
            v = float(p[self.table_variable])
            return self.table[self.index(p)].copy()
        out = self.const.copy()
        for name, m in self.terms:
            out += float(p[name]) * m
        return out


@dataclass(frozen=True)
class ModelInput:
    """A model input driven by the recording: the product of one or two channels (by name
    or by role) times ``scale`` (from the channels' units to the model's ``unit``); a known
    constant ``value`` (a preload, the 1 of an affine offset); or, with neither, an
    unmeasured input (process noise)."""

    name: str
    unit: str
    channels: tuple[str, ...] = ()
    scale: float = 1.0
    value: float | None = None
    hold: str = "zero"  # between samples: "zero" (as a recorder holds) or "linear"

    @property
    def measured(self) -> bool:
        return bool(self.channels) or self.value is not None


@dataclass(frozen=True)
class ModelOutput:
    """A model output measured by a recorded channel: channel = scale * y + white noise of
    ``noise_rms`` (in the channel's unit)."""

    name: str
    unit: str
    channel: str
    scale: float = 1.0
    noise_rms: float = 0.0


@dataclass(frozen=True)
class ProcessNoise:
    """The spectrum of an unmeasured input (docs/model_format.md): white, of one-sided power
    spectral density ``psd`` (unit^2/Hz); or the Dryden vertical gust (MIL-F-8785C), rms
    ``sigma`` and length scale ``length_m``, whose time scale L / U follows the schedule
    variable ``airspeed`` (true airspeed, m/s)."""

    input: str
    spectrum: str
    sigma: float | None = None
    length_m: float | None = None
    airspeed: str | None = None
    psd: float | None = None


#: A joint law's kinds and their parameters (``[joints.law]``), each in the joint's units.
LAW_KINDS = {"cubic": ("cubic_stiffness",), "freeplay": ("half_width", "centre"),
             "friction": ("level", "smoothing_rate"),
             "stick_slip": ("stuck_stiffness", "slip_level")}


@dataclass(frozen=True)
class JointLaw:
    """A mechanism in a joint, replacing part of its nominal moment k d + c d' (docs/
    model_format.md): ``cubic`` adds cubic_stiffness d^3; ``freeplay`` makes the moment
    k (x - half_width sign x) outside the gap and 0 inside, x = d - centre; ``friction``
    adds level tanh(d' / smoothing_rate); ``stick_slip`` adds a spring stuck_stiffness in
    series with a Coulomb slider of slip_level (a Jenkins element)."""

    kind: str
    parameters: Mapping[str, float]


@dataclass(frozen=True, eq=False)  # holds arrays: identity, not value, equality
class Joint:
    """A joint in linear-fractional form. Its relative displacement and rate are read from
    the states and inputs (``displacement @ x + displacement_input @ u``, ``rate @ x +
    rate_input @ u``: a hinge between the surface and the command it follows); the moment
    it carries, ``stiffness * d + damping * d'`` in the nominal model (already inside the
    matrices), enters ``E x'`` through ``feedback`` (a column like B's) and each output
    that measures it through ``output_feedback``. A mechanism (a gap, friction) replaces
    that moment by its own law m: E x' += feedback (m - m_nominal), y += output_feedback
    (m - m_nominal) (and G x' sees the change of x')."""

    name: str
    displacement: np.ndarray  # (n,)
    rate: np.ndarray  # (n,)
    feedback: np.ndarray  # (n,)
    output_feedback: np.ndarray  # (p,)
    stiffness: float
    displacement_input: np.ndarray | None = None  # (m,)
    damping: float = 0.0  # the nominal moment is stiffness * d + damping * d'
    rate_input: np.ndarray | None = None  # (m,)
    displacement_unit: str = "rad"
    moment_unit: str = "N·m"
    law: JointLaw | None = None  # a mechanism fitted into the joint (lco explain writes it)

    def relative(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(displacement, rate) of the joint for states ``x`` and inputs ``u`` (one sample
        or samples x columns)."""
        d, r = x @ self.displacement, x @ self.rate
        if self.displacement_input is not None:
            d = d + u @ self.displacement_input
        if self.rate_input is not None:
            r = r + u @ self.rate_input
        return d, r


@dataclass(frozen=True, eq=False)  # holds arrays: identity, not value, equality
class LinearModel:
    """The analyst's linear model (``docs/model_format.md``)."""

    name: str
    states: tuple[str, ...]
    state_units: tuple[str, ...]
    inputs: tuple[ModelInput, ...]
    outputs: tuple[ModelOutput, ...]
    schedule: tuple[ScheduleVariable, ...]
    A: ScheduledMatrix
    B: ScheduledMatrix
    C: ScheduledMatrix
    D: ScheduledMatrix
    noise: tuple[ProcessNoise, ...] = ()
    joints: tuple[Joint, ...] = ()
    source: str = "<model>"
    meta: Mapping[str, object] = field(default_factory=dict)
    E: ScheduledMatrix | None = None  # descriptor: E x' = A x + B u (None: identity)
    G: ScheduledMatrix | None = None  # outputs of the derivative: y += G x' (accelerometers)

    @property
    def n_states(self) -> int:
        return len(self.states)

    def joint(self, name: str | None = None, why: str = "") -> Joint:
        """The joint ``name`` (the first by default); a clear error without it. ``why``
        says what the joint is needed for."""
        if not self.joints:
            raise ValidationError(f"model {self.name!r} ({self.source}) has no [[joints]]: "
                                  + (why or "name where a mechanism could sit "
                                     "(docs/model_format.md)"))
        j = self.joints[0] if name is None else next(
            (x for x in self.joints if x.name == name), None)
        if j is None:
            raise ValidationError(f"model {self.name!r} has no joint {name!r}; its joints "
                                  f"are {[x.name for x in self.joints]}")
        return j

    def input_index(self, name: str) -> int:
        return [i.name for i in self.inputs].index(name)

    def output_index(self, name: str) -> int:
        return [o.name for o in self.outputs].index(name)

    def schedule_values(self, quantities: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
        """Every schedule variable's value from the flight quantities."""
        return {v.name: v.value(quantities) for v in self.schedule}

    def matrices(self, p: Mapping[str, float]) -> tuple[np.ndarray, ...]:
        """(A, B, C, D) of x' = A x + B u, y = C x + D u at schedule values ``p`` (a
        descriptor model's E taken out: E^-1 A, E^-1 B; outputs of the derivative G x'
        folded into C and D)."""
        A, B = self.A.at(p), self.B.at(p)
        if self.E is not None:
            E = self.E.at(p)
            try:
                A, B = np.linalg.solve(E, A), np.linalg.solve(E, B)
            except np.linalg.LinAlgError:
                raise ValidationError(f"{self.source}: [matrices.E] is singular at {dict(p)}; "
                                      "a descriptor model needs an invertible E") from None
        C, D = self.C.at(p), self.D.at(p)
        if self.G is not None:
            G = self.G.at(p)
            C, D = C + G @ A, D + G @ B
        return A, B, C, D


# -- reading ----------------------------------------------------------------------------------

_TOP = {"model", "states", "schedule", "inputs", "outputs", "matrices", "noise", "joints"}
_MODEL = {"name", "format_version", "description"}
_STATES = {"names", "units"}
_INPUT = {"name", "unit", "channels", "scale", "value", "hold"}
HOLDS = ("zero", "linear")
_OUTPUT = {"name", "unit", "channel", "scale", "noise_rms"}
_NOISE = {"input", "spectrum", "sigma", "length_m", "airspeed", "psd"}
_JOINT = {"name", "displacement", "rate", "feedback", "output_feedback", "stiffness",
          "damping", "displacement_input", "rate_input", "displacement_unit", "moment_unit",
          "law"}
_MATRIX = {"const", "terms", "table_variable", "table_at", "table"}


def _keys(file: str, where: str, table: object, allowed: set, required: set) -> dict:
    if not isinstance(table, dict):
        raise ConfigError(f"{file}: {where} must be a table")
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise ConfigError(f"{file}: unknown key(s) {unknown} in {where}; allowed: "
                          f"{sorted(allowed)}")
    missing = sorted(required - set(table))
    if missing:
        raise ConfigError(f"{file}: {where} is missing {missing}")
    return table


def _array(file: str, where: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"{file}: {where} must be numbers ({e})") from None
    if a.shape != shape:
        raise ConfigError(f"{file}: {where} has shape {a.shape}, expected {shape}")
    if not np.all(np.isfinite(a)):
        raise ConfigError(f"{file}: {where} holds a value that is not finite")
    return a


def _matrix(file: str, name: str, doc: dict, shape: tuple[int, int],
            variables: set[str]) -> ScheduledMatrix:
    where = f"[matrices.{name}]"
    m = _keys(file, where, doc.get(name, {}), _MATRIX, set())
    if "table" in m:
        if "const" in m or "terms" in m:
            raise ConfigError(f"{file}: {where} is either affine (const, terms) or a table "
                              "(table_variable, table_at, table), not both")
        var = m.get("table_variable")
        if var not in variables:
            raise ConfigError(f"{file}: {where}.table_variable = {var!r} is not a schedule "
                              f"variable; the schedule has {sorted(variables)}")
        at = np.array(m.get("table_at", []), float)
        if at.ndim != 1 or at.size < 1 or np.any(np.diff(at) <= 0):
            raise ConfigError(f"{file}: {where}.table_at must be increasing values of "
                              f"{var!r}, got {m.get('table_at')!r}")
        table = _array(file, f"{where}.table", m["table"], (at.size,) + shape)
        return ScheduledMatrix(table[0], (), var, at, table)
    const = _array(file, f"{where}.const", m["const"], shape) if "const" in m \
        else np.zeros(shape)
    terms = []
    for var, value in (m.get("terms") or {}).items():
        if var not in variables:
            raise ConfigError(f"{file}: {where}.terms.{var} names no schedule variable; the "
                              f"schedule has {sorted(variables)}")
        terms.append((var, _array(file, f"{where}.terms.{var}", value, shape)))
    return ScheduledMatrix(const, tuple(terms))


def _unique(file: str, what: str, names: list[str]) -> None:
    seen = set()
    for n in names:
        if n in seen:
            raise ConfigError(f"{file}: {what} {n!r} is named twice")
        seen.add(n)


def parse_model(doc: Mapping, source: str = "<model>") -> LinearModel:
    """A :class:`LinearModel` from the parsed TOML document ``doc`` (``source`` names the
    file in the messages). Raises :class:`~telemetry_tools.errors.ConfigError` naming the
    field and what is expected."""
    f = source
    _keys(f, "the top level", dict(doc), _TOP, {"model", "states", "inputs", "outputs",
                                                 "matrices"})
    head = _keys(f, "[model]", doc["model"], _MODEL, {"name"})
    version = head.get("format_version", FORMAT_VERSION)
    if version != FORMAT_VERSION:
        raise ConfigError(f"{f}: [model].format_version = {version!r}; this toolkit reads "
                          f"version {FORMAT_VERSION}")
    st = _keys(f, "[states]", doc["states"], _STATES, {"names"})
    for key in ("names", "units"):
        if key in st and (not isinstance(st[key], list)
                          or not all(isinstance(x, str) for x in st[key])):
            raise ConfigError(f"{f}: [states].{key} must be an array of strings, got "
                              f"{st[key]!r}")
    states = tuple(st["names"])
    _unique(f, "state", list(states))
    units = tuple(str(u) for u in st.get("units", ["1"] * len(states)))
    if len(units) != len(states):
        raise ConfigError(f"{f}: [states] has {len(states)} names but {len(units)} units")
    n = len(states)
    if n == 0:
        raise ConfigError(f"{f}: [states].names is empty")

    schedule = []
    for name, powers in (doc.get("schedule") or {}).items():
        if not isinstance(powers, dict) or not powers:
            raise ConfigError(f"{f}: [schedule].{name} must be a table of quantity = power, "
                              f"e.g. {{dynamic_pressure_pa = 1}}")
        bad = sorted(set(powers) - set(SCHEDULE_QUANTITIES))
        if bad:
            raise ConfigError(f"{f}: [schedule].{name} uses {bad}; the quantities are "
                              f"{sorted(SCHEDULE_QUANTITIES)}")
        pw = {k: float(v) for k, v in powers.items()}
        if not all(math.isfinite(v) for v in pw.values()):
            raise ConfigError(f"{f}: [schedule].{name}: every power must be finite, got {pw}")
        schedule.append(ScheduleVariable(str(name), MappingProxyType(pw)))
    variables = {v.name for v in schedule}

    inputs = []
    for k, i in enumerate(doc["inputs"]):
        i = _keys(f, f"[[inputs]] #{k + 1}", i, _INPUT, {"name", "unit"})
        ch = tuple(str(c) for c in i.get("channels", ()))
        if len(ch) > 2:
            raise ConfigError(f"{f}: input {i['name']!r} names {len(ch)} channels; an input "
                              "is one channel or the product of two")
        value = i.get("value")
        if value is not None and (ch or "scale" in i):
            raise ConfigError(f"{f}: input {i['name']!r} has a constant value {value} and "
                              f"also {'channels ' + str(list(ch)) if ch else 'a scale'}; a "
                              "constant is its value alone")
        hold = i.get("hold", "zero")
        if hold not in HOLDS:
            raise ConfigError(f"{f}: input {i['name']!r}: hold = {hold!r}; it is one of "
                              f"{list(HOLDS)}")
        inputs.append(ModelInput(str(i["name"]), str(i["unit"]), ch, float(i.get("scale", 1.0)),
                                 None if value is None else float(value), str(hold)))
    _unique(f, "input", [i.name for i in inputs])
    outputs = []
    for k, o in enumerate(doc["outputs"]):
        o = _keys(f, f"[[outputs]] #{k + 1}", o, _OUTPUT, {"name", "unit", "channel"})
        noise = float(o.get("noise_rms", 0.0))
        if noise < 0:
            raise ConfigError(f"{f}: output {o['name']!r}: noise_rms = {noise} must be >= 0")
        outputs.append(ModelOutput(str(o["name"]), str(o["unit"]), str(o["channel"]),
                                   float(o.get("scale", 1.0)), noise))
    _unique(f, "output", [o.name for o in outputs])
    m, p = len(inputs), len(outputs)
    if p == 0:
        raise ConfigError(f"{f}: the model has no [[outputs]]: nothing to compare with the "
                          "recording")

    mats = _keys(f, "[matrices]", doc["matrices"], {"E", "A", "B", "C", "D", "G"},
                 {"A", "B", "C"})
    E = _matrix(f, "E", mats, (n, n), variables) if "E" in mats else None
    G = _matrix(f, "G", mats, (p, n), variables) if "G" in mats else None
    A = _matrix(f, "A", mats, (n, n), variables)
    B = _matrix(f, "B", mats, (n, m), variables)
    C = _matrix(f, "C", mats, (p, n), variables)
    D = _matrix(f, "D", mats, (p, m), variables) if "D" in mats else \
        ScheduledMatrix(np.zeros((p, m)))

    noise = []
    names_in = [i.name for i in inputs]
    for k, w in enumerate(doc.get("noise", [])):
        w = _keys(f, f"[[noise]] #{k + 1}", w, _NOISE, {"input", "spectrum"})
        who = f"[[noise]] {w['input']!r}"
        if w["input"] not in names_in:
            raise ConfigError(f"{f}: [[noise]] input {w['input']!r} is not an input; the "
                              f"inputs are {names_in}")
        if inputs[names_in.index(w["input"])].measured:
            raise ConfigError(f"{f}: {who} is bound to channels "
                              f"{inputs[names_in.index(w['input'])].channels} or a value; "
                              "process noise is an unmeasured input (neither)")
        if any(x.input == w["input"] for x in noise):
            raise ConfigError(f"{f}: {who} is described twice")
        if w["spectrum"] == "white":
            if "psd" not in w or set(w) & {"sigma", "length_m", "airspeed"}:
                raise ConfigError(f"{f}: {who}: a white spectrum takes psd (one-sided, "
                                  "unit^2/Hz) and nothing else")
            if not float(w["psd"]) >= 0:
                raise ConfigError(f"{f}: {who}: psd = {w['psd']} must be >= 0")
            noise.append(ProcessNoise(w["input"], "white", psd=float(w["psd"])))
        elif w["spectrum"] == "dryden":
            if not {"sigma", "length_m", "airspeed"} <= set(w) or "psd" in w:
                raise ConfigError(f"{f}: {who}: a Dryden spectrum takes sigma, length_m and "
                                  "airspeed (a schedule variable of true airspeed)")
            var = next((v for v in schedule if v.name == w["airspeed"]), None)
            if var is None or dict(var.powers) != {"true_airspeed_mps": 1.0}:
                raise ConfigError(f"{f}: {who}: airspeed = {w['airspeed']!r} must name a "
                                  "schedule variable that is {true_airspeed_mps = 1}")
            if not (float(w["sigma"]) >= 0 and float(w["length_m"]) > 0):
                raise ConfigError(f"{f}: {who}: sigma = {w['sigma']} must be >= 0 and "
                                  f"length_m = {w['length_m']} > 0")
            noise.append(ProcessNoise(w["input"], "dryden", float(w["sigma"]),
                                      float(w["length_m"]), str(w["airspeed"])))
        else:
            raise ConfigError(f"{f}: {who}: spectrum {w['spectrum']!r}; use 'white' or "
                              "'dryden'")
    silent = [i.name for i in inputs if not i.measured
              and not any(w.input == i.name for w in noise)]
    if silent:
        raise ConfigError(f"{f}: inputs {silent} have no channels, no value and no [[noise]] "
                          "spectrum: bind them to channels, give a value, or describe them")

    joints = []
    for k, j in enumerate(doc.get("joints", [])):
        j = _keys(f, f"[[joints]] #{k + 1}", j, _JOINT,
                  {"name", "displacement", "feedback", "stiffness"})
        where = f"[[joints]] {j['name']!r}"
        ofb = j.get("output_feedback", {})
        unknown = sorted(set(ofb) - {o.name for o in outputs})
        if unknown:
            raise ConfigError(f"{f}: {where}.output_feedback names {unknown}, not outputs")
        joints.append(Joint(
            str(j["name"]),
            _array(f, f"{where}.displacement", j["displacement"], (n,)),
            _array(f, f"{where}.rate", j.get("rate", [0.0] * n), (n,)),
            _array(f, f"{where}.feedback", j["feedback"], (n,)),
            np.array([float(ofb.get(o.name, 0.0)) for o in outputs]),
            float(j["stiffness"]),
            _array(f, f"{where}.displacement_input", j["displacement_input"], (m,))
            if "displacement_input" in j else None,
            float(j.get("damping", 0.0)),
            _array(f, f"{where}.rate_input", j["rate_input"], (m,))
            if "rate_input" in j else None,
            str(j.get("displacement_unit", "rad")), str(j.get("moment_unit", "N·m")),
            _law(f, where, j["law"]) if "law" in j else None))
    _unique(f, "joint", [j.name for j in joints])
    model = LinearModel(str(head["name"]), states, units, tuple(inputs), tuple(outputs),
                        tuple(schedule), A, B, C, D, tuple(noise), tuple(joints), f,
                        MappingProxyType({"description": head.get("description", "")}), E, G)
    return model


def _law(f: str, where: str, t: object) -> JointLaw:
    if not isinstance(t, dict) or t.get("kind") not in LAW_KINDS:
        kind = t.get("kind") if isinstance(t, dict) else t
        raise ConfigError(f"{f}: {where}.law: kind = {kind!r}; it is one of "
                          f"{sorted(LAW_KINDS)}")
    names = LAW_KINDS[t["kind"]]
    t = _keys(f, f"{where}.law", t, {"kind", *names},
              {"kind", *(n for n in names if n != "centre")})
    params = {}
    for n in names:
        v = t.get(n, 0.0)
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
            raise ConfigError(f"{f}: {where}.law.{n} = {v!r}: must be a finite number")
        params[n] = float(v)
    for n in ("half_width", "smoothing_rate", "level", "stuck_stiffness", "slip_level"):
        if n in params and params[n] < 0 or (n == "smoothing_rate" and n in params
                                             and params[n] == 0):
            raise ConfigError(f"{f}: {where}.law.{n} = {params[n]!r}: must be "
                              + ("positive" if n == "smoothing_rate" else "0 or more"))
    return JointLaw(str(t["kind"]), MappingProxyType(params))


def _matrix_doc(m: ScheduledMatrix) -> dict:
    if m.table is not None:
        return {"table_variable": m.table_variable, "table_at": m.table_at.tolist(),
                "table": m.table.tolist()}
    out: dict = {"const": m.const.tolist()}
    if m.terms:
        out["terms"] = {name: a.tolist() for name, a in m.terms}
    return out


def model_document(model: LinearModel) -> dict:
    """The TOML document of ``model`` (:func:`parse_model` reads it back unchanged)."""
    doc: dict = {
        "model": {"name": model.name, "format_version": FORMAT_VERSION,
                  "description": str(model.meta.get("description", ""))},
        "states": {"names": list(model.states), "units": list(model.state_units)},
        "schedule": {v.name: dict(v.powers) for v in model.schedule},
        "inputs": [{"name": i.name, "unit": i.unit, "value": i.value} if i.value is not None
                   else {"name": i.name, "unit": i.unit, "channels": list(i.channels),
                         "scale": i.scale, **({"hold": i.hold} if i.hold != "zero" else {})}
                   for i in model.inputs],
        "outputs": [{"name": o.name, "unit": o.unit, "channel": o.channel, "scale": o.scale,
                     "noise_rms": o.noise_rms} for o in model.outputs],
        "matrices": {k: _matrix_doc(getattr(model, k)) for k in ("A", "B", "C", "D")},
    }
    for k in ("E", "G"):
        if getattr(model, k) is not None:
            doc["matrices"][k] = _matrix_doc(getattr(model, k))
    if model.noise:
        doc["noise"] = [{k: v for k, v in (("input", w.input), ("spectrum", w.spectrum),
                                            ("sigma", w.sigma), ("length_m", w.length_m),
                                            ("airspeed", w.airspeed), ("psd", w.psd))
                                  if v is not None}
                        for w in model.noise]
    if model.joints:
        doc["joints"] = [{
            "name": j.name, "displacement": j.displacement.tolist(), "rate": j.rate.tolist(),
            "feedback": j.feedback.tolist(),
            "output_feedback": {o.name: float(c) for o, c in zip(model.outputs,
                                                                 j.output_feedback) if c},
            "stiffness": j.stiffness, "damping": j.damping,
            "displacement_unit": j.displacement_unit,
            "moment_unit": j.moment_unit,
            **({"displacement_input": j.displacement_input.tolist()}
               if j.displacement_input is not None else {}),
            **({"rate_input": j.rate_input.tolist()} if j.rate_input is not None else {}),
            **({"law": {"kind": j.law.kind, **dict(j.law.parameters)}}
               if j.law is not None else {}),
            } for j in model.joints]
    return doc


def save_model(model: LinearModel, path: str | Path) -> Path:
    """Write ``model`` as a model file (TOML)."""
    import tomli_w

    path = Path(path)
    path.write_text(tomli_w.dumps(model_document(model)), encoding="utf-8")
    return path


def load_model(path: str | Path) -> LinearModel:
    """Read a model file (TOML, ``docs/model_format.md``)."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            doc = tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{path}: no such model file") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"{path}: not valid TOML ({e})") from None
    return parse_model(doc, str(path))
