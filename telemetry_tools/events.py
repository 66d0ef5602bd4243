"""Events: typed records that detectors emit and sinks show, record or report.

Every number an event carries is a :class:`Quantity` with its unit and, where the detector
has one, its standard uncertainty. Events serialise to JSON that validates against
:data:`EVENT_JSON_SCHEMA`, which is also the schema recorded in MCAP files so that generic
tools (Foxglove, the ``mcap`` CLI) can show them.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from enum import IntEnum, StrEnum
from typing import Mapping

import numpy as np

from .errors import ValidationError

__all__ = ["Severity", "EventKind", "Quantity", "Event", "EVENT_JSON_SCHEMA"]


class Severity(IntEnum):
    """How urgently an operator must act on an event."""

    INFO = 0
    ADVISORY = 1
    CAUTION = 2
    WARNING = 3


class EventKind(StrEnum):
    """The kinds of event the toolkit emits."""

    ZERO_BAND_ENTER = "zero_band_enter"
    ZERO_CROSSING = "zero_crossing"
    ZERO_BAND_EXIT = "zero_band_exit"
    ZERO_OFFSET = "zero_offset"
    LCO_ONSET = "lco_onset"
    LCO_GROWTH = "lco_growth"
    LCO_END = "lco_end"
    MODAL_ESTIMATE = "modal_estimate"
    FREQUENCY_SHIFT = "frequency_shift"
    DAMPING_DROP = "damping_drop"
    FLUTTER_MARGIN = "flutter_margin"
    DATA_GAP = "data_gap"
    SATURATION = "saturation"
    STUCK_SENSOR = "stuck_sensor"
    SPIKE = "spike"
    LINK = "link"
    TEST_POINT = "test_point"
    NOTE = "note"


@dataclass(frozen=True)
class Quantity:
    """A named value with its unit and optional standard uncertainty.

    Parameters
    ----------
    name : str
        What the value is, e.g. ``"frequency"``, ``"damping_ratio"``, ``"amplitude"``.
    value : float
        The value (NaN allowed: "not available").
    unit : str
        Its unit; ``"1"`` for dimensionless.
    sigma : float or None
        One standard uncertainty in the same unit, if known.
    """

    name: str
    value: float
    unit: str
    sigma: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise ValidationError(f"quantity name {self.name!r} must be a non-empty string")
        if not isinstance(self.unit, str) or not self.unit:
            raise ValidationError(
                f"quantity {self.name!r} has no unit: give one ('1' for dimensionless)"
            )
        object.__setattr__(self, "value", float(self.value))
        if self.sigma is not None:
            s = float(self.sigma)
            if not (s >= 0 or math.isnan(s)):
                raise ValidationError(f"quantity {self.name!r}: sigma={self.sigma!r} must be >= 0")
            object.__setattr__(self, "sigma", s)

    def __str__(self) -> str:
        unit = "" if self.unit == "1" else f" {self.unit}"
        if self.sigma is not None:
            return f"{self.name}={self.value:.4g} ± {self.sigma:.2g}{unit}"
        return f"{self.name}={self.value:.4g}{unit}"


@dataclass(frozen=True)
class Event:
    """One detection or notice.

    Parameters
    ----------
    kind : EventKind
        What happened (strings are converted; unknown kinds are rejected).
    t_ns : int
        Start time, integer ns on the recording's time base.
    source : str
        Name of the detector (or operator, link) that emitted it.
    severity : Severity
        Operator urgency.
    channels : tuple of str
        Channels involved (may be empty for link or operator events).
    message : str
        One human-readable line.
    t_end_ns : int or None
        End time, for events that span an interval.
    values : tuple of Quantity
        Numbers attached to the event, each with its unit.
    """

    kind: EventKind
    t_ns: int
    source: str
    severity: Severity = Severity.INFO
    channels: tuple[str, ...] = ()
    message: str = ""
    t_end_ns: int | None = None
    values: tuple[Quantity, ...] = field(default=())

    def __post_init__(self) -> None:
        try:
            kind = EventKind(self.kind)
        except ValueError:
            raise ValidationError(
                f"event kind {self.kind!r} is not one of {[k.value for k in EventKind]}"
            ) from None
        try:
            severity = Severity(self.severity)
        except ValueError:
            raise ValidationError(
                f"event severity {self.severity!r} is not one of {[s.name for s in Severity]}"
            ) from None
        if isinstance(self.t_ns, bool) or not isinstance(self.t_ns, int):
            try:
                t = int(self.t_ns)
            except (TypeError, ValueError):
                raise ValidationError(f"event t_ns={self.t_ns!r} must be an integer") from None
            if t != self.t_ns:
                raise ValidationError(f"event t_ns={self.t_ns!r} must be an integer")
            object.__setattr__(self, "t_ns", t)
        if not isinstance(self.source, str):
            raise ValidationError(f"event source={self.source!r} must be a string")
        if self.t_end_ns is not None:
            if isinstance(self.t_end_ns, bool) or not isinstance(self.t_end_ns, (int, np.integer)):
                raise ValidationError(f"event t_end_ns={self.t_end_ns!r} must be an integer")
            t_end = int(self.t_end_ns)
            if t_end < self.t_ns:
                raise ValidationError(
                    f"event {kind.value}: t_end_ns={t_end} is before t_ns={self.t_ns}"
                )
            object.__setattr__(self, "t_end_ns", t_end)
        values = tuple(self.values)
        if not all(isinstance(v, Quantity) for v in values):
            raise ValidationError(f"event {kind.value}: values must be Quantity objects")
        names = [v.name for v in values]
        if len(set(names)) != len(names):
            raise ValidationError(f"event {kind.value}: duplicated value names {names}")
        object.__setattr__(self, "kind", kind)
        object.__setattr__(self, "severity", severity)
        object.__setattr__(self, "channels", tuple(self.channels))
        object.__setattr__(self, "values", values)

    def value(self, name: str) -> Quantity:
        """The attached quantity called ``name``."""
        for v in self.values:
            if v.name == name:
                return v
        raise KeyError(
            f"event {self.kind.value} has no value {name!r}; it has {[v.name for v in self.values]}"
        )

    def to_dict(self) -> dict:
        """JSON-ready dict; NaN and infinities become the strings ``"NaN"``,
        ``"Infinity"``, ``"-Infinity"`` so that the JSON stays standard."""
        return {
            "kind": self.kind.value,
            "t_ns": self.t_ns,
            "t_end_ns": self.t_end_ns,
            "source": self.source,
            "severity": self.severity.name,
            "channels": list(self.channels),
            "message": self.message,
            "values": [
                {"name": v.name, "value": _to_json_number(v.value), "unit": v.unit,
                 "sigma": None if v.sigma is None else _to_json_number(v.sigma)}
                for v in self.values
            ],
        }

    def to_json(self) -> str:
        """Compact, standard JSON (no NaN tokens)."""
        return json.dumps(self.to_dict(), ensure_ascii=False, separators=(",", ":"),
                          allow_nan=False)

    @classmethod
    def from_dict(cls, data: Mapping) -> "Event":
        """Inverse of :meth:`to_dict`; unknown keys are rejected."""
        allowed = {"kind", "t_ns", "t_end_ns", "source", "severity", "channels", "message",
                   "values"}
        if not isinstance(data, Mapping):
            raise ValidationError(f"event must be a JSON object, got {type(data).__name__}")
        extra = set(data) - allowed
        if extra:
            raise ValidationError(f"event has unknown keys {sorted(extra)}; allowed {sorted(allowed)}")
        missing = [k for k in ("kind", "t_ns", "source") if k not in data]
        if missing:
            raise ValidationError(f"event {dict(data)!r} is missing required key(s) {missing}")
        sev = data.get("severity", "INFO")
        try:
            severity = Severity[sev] if isinstance(sev, str) else Severity(sev)
        except (KeyError, ValueError):
            raise ValidationError(f"event severity {sev!r} is not one of "
                                  f"{[s.name for s in Severity]}") from None
        values = []
        for v in data.get("values", []):
            extra_v = set(v) - {"name", "value", "unit", "sigma"}
            if extra_v:
                raise ValidationError(f"event value {v!r} has unknown keys {sorted(extra_v)}")
            try:
                sigma = v.get("sigma")
                values.append(Quantity(v["name"], _from_json_number(v["value"]), v["unit"],
                                       None if sigma is None else _from_json_number(sigma)))
            except (KeyError, TypeError, ValueError) as exc:
                raise ValidationError(f"event value {v!r} is not valid: {exc!r}") from None
        return cls(kind=data["kind"], t_ns=data["t_ns"], source=data["source"],
                   severity=severity, channels=tuple(data.get("channels", ())),
                   message=data.get("message", ""), t_end_ns=data.get("t_end_ns"),
                   values=tuple(values))

    @classmethod
    def from_json(cls, text: str | bytes) -> "Event":
        """Parse the output of :meth:`to_json`."""
        return cls.from_dict(json.loads(text))

    def __str__(self) -> str:
        """One line that fits a terminal: time, severity, kind, the first channel (and how
        many more), the message. Every value is in :meth:`details` and :meth:`to_json`."""
        ch = self.channels[0] if self.channels else ""
        if len(self.channels) > 1:
            ch += f" +{len(self.channels) - 1}"
        return (f"{self.t_ns / 1e9:10.3f} s  {self.severity.name:<8} {self.kind.value:<16} "
                f"{ch:<24} {self.message}")

    def details(self) -> str:
        """Every channel and value, for a line of its own under :meth:`__str__`."""
        vals = ", ".join(str(v) for v in self.values)
        return f"channels: {', '.join(self.channels) or '-'}" + (f"; {vals}" if vals else "")


_NONFINITE = {"NaN": math.nan, "Infinity": math.inf, "-Infinity": -math.inf}


def _to_json_number(x: float) -> float | str:
    """Standard JSON has no NaN or infinity: they travel as the strings of JavaScript."""
    if math.isfinite(x):
        return x
    return "NaN" if math.isnan(x) else ("Infinity" if x > 0 else "-Infinity")


def _from_json_number(x) -> float:
    if isinstance(x, str):
        if x not in _NONFINITE:
            raise ValueError(f"{x!r} is not a number, 'NaN', 'Infinity' or '-Infinity'")
        return _NONFINITE[x]
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise ValueError(f"{x!r} is not a number")
    return float(x)


#: JSON Schema (draft 2020-12) of one event message as recorded on the ``/lco/events`` topic.
EVENT_JSON_SCHEMA: dict = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://lco-toolkit.invalid/schemas/lco.Event.json",
    "title": "lco.Event",
    "description": "A detection or notice from the LCO toolkit. Times are integer nanoseconds "
                   "on the recording's time base; every value carries its unit.",
    "type": "object",
    "additionalProperties": False,
    "required": ["kind", "t_ns", "t_end_ns", "source", "severity", "channels", "message",
                 "values"],
    "properties": {
        "kind": {"type": "string", "enum": [k.value for k in EventKind]},
        "t_ns": {"type": "integer", "description": "start time, ns"},
        "t_end_ns": {"type": ["integer", "null"], "description": "end time, ns"},
        "source": {"type": "string", "description": "detector that emitted the event"},
        "severity": {"type": "string", "enum": [s.name for s in Severity]},
        "channels": {"type": "array", "items": {"type": "string"}},
        "message": {"type": "string"},
        "values": {
            "type": "array",
            "items": {
                "type": "object",
                "additionalProperties": False,
                "required": ["name", "value", "unit", "sigma"],
                "properties": {
                    "name": {"type": "string"},
                    "value": {"oneOf": [{"type": "number"},
                                        {"enum": ["NaN", "Infinity", "-Infinity"]}]},
                    "unit": {"type": "string"},
                    "sigma": {"oneOf": [{"type": "number"}, {"type": "null"},
                                        {"enum": ["NaN", "Infinity", "-Infinity"]}],
                              "description": "one standard uncertainty, same unit; null "
                                             "when unknown"},
                },
            },
        },
    },
}
