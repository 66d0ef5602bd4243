"""Channel registry: what every channel measures and in which unit.

One registry is used by every writer and reader. It is a plain object (no module-level
mutable state): :func:`default_registry` returns a fresh registry holding the standard
channels of the toolkit, and recordings carry the specs of their own channels so that a
reader never has to guess a unit.
"""

from __future__ import annotations

import math
import re
from dataclasses import asdict, dataclass
from typing import Iterable, Iterator, Mapping

from .errors import UnknownChannelError, ValidationError

__all__ = ["ChannelSpec", "ChannelRegistry", "default_registry", "QUANTITIES", "ROLES",
           "RoleMap", "resolve_roles"]

#: Physical quantities a channel may measure. Kept small on purpose: a detector selects its
#: inputs by quantity (every ``hinge_moment`` channel, every ``acceleration`` channel).
QUANTITIES = frozenset(
    {
        "hinge_moment",
        "acceleration",
        "load_factor",
        "angle",
        "angular_rate",
        "mach",
        "airspeed",
        "altitude",
        "pressure",
        "force",
        "strain",
        "voltage",
        "displacement",
        "temperature",
        "time",
        "other",
    }
)

_NAME_RE = re.compile(r"^[A-Za-z][A-Za-z0-9_.\-]{0,63}$")


@dataclass(frozen=True)
class ChannelSpec:
    """Definition of one telemetry channel.

    Parameters
    ----------
    name : str
        Unique channel name (letters, digits, ``_ . -``; starts with a letter).
    unit : str
        Unit of the samples, e.g. ``"N·m"``, ``"g"``, ``"kt"``; ``"1"`` for dimensionless.
    quantity : str
        What it measures, one of :data:`QUANTITIES`.
    rate_hz : float
        Nominal sample rate; the rate actually recorded is carried by each block.
    description : str
        Free text: sensor, position, sign convention.
    role : str
        What the detectors use it for, one of :data:`ROLES` (``nz``, ``q``, ...), or ""
        (found by quantity and name, see :func:`resolve_roles`).
    """

    name: str
    unit: str
    quantity: str = "other"
    rate_hz: float = 0.0
    description: str = ""
    role: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME_RE.match(self.name):
            raise ValidationError(
                f"channel name {self.name!r} is not valid: use 1-64 letters, digits, '_', '.', "
                "'-', starting with a letter"
            )
        if not isinstance(self.unit, str) or not self.unit.strip():
            raise ValidationError(
                f"channel {self.name!r} has no unit: give one (use '1' for dimensionless)"
            )
        if self.quantity not in QUANTITIES:
            raise ValidationError(
                f"channel {self.name!r}: quantity {self.quantity!r} is not one of "
                f"{sorted(QUANTITIES)}"
            )
        if self.role and self.role not in ROLES:
            raise ValidationError(f"channel {self.name!r}: role {self.role!r} is not one of "
                                  f"{sorted(ROLES)}")
        rate = float(self.rate_hz)
        if not math.isfinite(rate) or rate < 0:
            raise ValidationError(
                f"channel {self.name!r}: nominal rate_hz={self.rate_hz!r} must be finite and >= 0"
            )
        object.__setattr__(self, "rate_hz", rate)

    def to_dict(self) -> dict:
        """Plain-dict form used in file headers and packets (no ``role`` key when it is
        empty: recordings written before roles existed stay byte for byte the same)."""
        d = asdict(self)
        if not d["role"]:
            del d["role"]
        return d

    @classmethod
    def from_dict(cls, data: Mapping) -> "ChannelSpec":
        """Inverse of :meth:`to_dict`; unknown keys are rejected."""
        allowed = {"name", "unit", "quantity", "rate_hz", "description", "role"}
        extra = set(data) - allowed
        if extra:
            raise ValidationError(
                f"channel spec {dict(data)!r} has unknown keys {sorted(extra)}; "
                f"allowed: {sorted(allowed)}"
            )
        return cls(**dict(data))


class ChannelRegistry:
    """A set of :class:`ChannelSpec` addressed by name.

    Parameters
    ----------
    specs : iterable of ChannelSpec, optional
        Initial channels.
    """

    def __init__(self, specs: Iterable[ChannelSpec] = ()):
        self._specs: dict[str, ChannelSpec] = {}
        for spec in specs:
            self.register(spec)

    def register(self, spec: ChannelSpec) -> ChannelSpec:
        """Add a channel; re-registering an identical spec is a no-op.

        Raises
        ------
        ValidationError
            If a different spec is already registered under the same name.
        """
        old = self._specs.get(spec.name)
        if old is not None and old != spec:
            if old.unit != spec.unit or old.quantity != spec.quantity:
                raise ValidationError(
                    f"channel {spec.name!r} is already registered as {old.quantity} in "
                    f"{old.unit!r}; cannot register it again as {spec.quantity} in {spec.unit!r}"
                )
            # Same unit and quantity: only description/nominal rate differ; keep the first.
            return old
        self._specs[spec.name] = spec
        return spec

    def get(self, name: str) -> ChannelSpec:
        """Return the spec of ``name``.

        Raises
        ------
        UnknownChannelError
            If the channel is not registered; the message lists close names.
        """
        try:
            return self._specs[name]
        except KeyError:
            close = [n for n in self._specs if n.split("_")[0] == str(name).split("_")[0]]
            hint = f"; similar: {close[:5]}" if close else ""
            raise UnknownChannelError(
                f"unknown channel {name!r}: register it (name, unit, quantity) before use{hint}"
            ) from None

    def check(self, names: Iterable[str]) -> None:
        """Raise :class:`UnknownChannelError` naming every unknown channel in ``names``."""
        unknown = [n for n in names if n not in self._specs]
        if unknown:
            raise UnknownChannelError(
                f"unknown channel(s) {unknown}: register them (name, unit, quantity) in the "
                "channel registry, or give units in the import mapping"
            )

    def unit(self, name: str) -> str:
        """Unit of channel ``name``."""
        return self.get(name).unit

    def by_quantity(self, quantity: str) -> list[ChannelSpec]:
        """All channels measuring ``quantity``, in registration order."""
        return [s for s in self._specs.values() if s.quantity == quantity]

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __iter__(self) -> Iterator[ChannelSpec]:
        return iter(self._specs.values())

    def __len__(self) -> int:
        return len(self._specs)

    def __repr__(self) -> str:
        return f"ChannelRegistry({len(self)} channels)"

    def copy(self) -> "ChannelRegistry":
        """An independent registry with the same channels."""
        return ChannelRegistry(self._specs.values())


_STANDARD = [
    # name, unit, quantity, nominal rate, description
    ("hinge_moment_nm", "N·m", "hinge_moment", 2000.0,
     "control-surface hinge moment from the actuator strain-gauge bridge (calibrated)"),
    ("hinge_moment_left_nm", "N·m", "hinge_moment", 2000.0, "left surface hinge moment"),
    ("hinge_moment_right_nm", "N·m", "hinge_moment", 2000.0, "right surface hinge moment"),
    ("strain_bridge_mv_v", "mV/V", "strain", 2000.0, "raw strain-gauge bridge output"),
    ("accel_surface_tip_g", "g", "acceleration", 2000.0,
     "accelerometer at the surface tip, normal to the surface"),
    ("accel_surface_root_g", "g", "acceleration", 2000.0, "accelerometer at the surface root"),
    ("accel_surface_te_g", "g", "acceleration", 2000.0,
     "accelerometer at the surface trailing edge"),
    ("accel_fuselage_aft_g", "g", "acceleration", 2000.0, "airframe accelerometer, aft fuselage"),
    ("accel_pilot_seat_g", "g", "acceleration", 2000.0, "airframe accelerometer at the pilot seat"),
    ("surface_position_deg", "deg", "angle", 2000.0, "surface rotation about the hinge"),
    ("nz_g", "g", "load_factor", 50.0, "normal load factor at the centre of gravity"),
    ("mach", "1", "mach", 50.0, "Mach number"),
    ("cas_kt", "kt", "airspeed", 50.0, "calibrated airspeed"),
    ("tas_kt", "kt", "airspeed", 50.0, "true airspeed"),
    ("altitude_ft", "ft", "altitude", 50.0, "pressure altitude"),
    ("aoa_deg", "deg", "angle", 50.0, "angle of attack"),
    ("dynamic_pressure_pa", "Pa", "pressure", 50.0, "dynamic pressure"),
    ("roll_rate_dps", "deg/s", "angular_rate", 50.0, "roll rate"),
    ("bank_angle_deg", "deg", "angle", 50.0, "bank angle"),
    ("excitation_cmd_deg", "deg", "angle", 2000.0, "flight-control excitation command (sweep, rap)"),
]


def default_registry() -> ChannelRegistry:
    """A new registry holding the toolkit's standard channels.

    Returns
    -------
    ChannelRegistry
        Fresh object; adding channels to it does not affect any other registry.
    """
    return ChannelRegistry(
        ChannelSpec(name=n, unit=u, quantity=q, rate_hz=r, description=d)
        for n, u, q, r, d in _STANDARD
    )


#: Roles the detectors find channels by: role -> (quantity, standard name, context key,
#: name pattern used to choose among several channels of the quantity). The context key
#: is the name under which the flight condition is kept (and the unit it is kept in).
ROLES = {
    "nz": ("load_factor", "nz_g", r"(^|[_.\-])(nz|n_z|load_?factor)($|[_.\-])|^nz"),
    "q": ("pressure", "dynamic_pressure_pa",
          r"(^|[_.\-])(q|qbar|qc|qdyn|pdyn|dyn(amic)?[_.\-]?(press(ure)?)?)($|[_.\-])|^q"),
    "mach": ("mach", "mach", r"mach"),
    "cas": ("airspeed", "cas_kt", r"(^|[_.\-])(k?cas|vcas|vc|k?ias|calibrated)($|[_.\-])|^k?cas"),
    "altitude": ("altitude", "altitude_ft", r"alt|(^|[_.\-])hp($|[_.\-])"),
    "excitation": ("", "excitation_cmd_deg", r"exc|sweep|(^|[_.\-])(fcs[_.\-]?)?cmd($|[_.\-])"),
}


@dataclass(frozen=True)
class RoleMap:
    """Which channel plays each role (None: no channel does), and why not when unsure.

    Attributes
    ----------
    channels : dict
        role -> channel name or None.
    notes : tuple of str
        A role with several candidates and nothing to choose between them.
    """

    channels: Mapping[str, str | None]
    notes: tuple[str, ...] = ()

    def get(self, role: str) -> str | None:
        return self.channels.get(role)


def resolve_roles(registry: ChannelRegistry) -> RoleMap:
    """Find each role's channel in a stream: a channel given that ``role``; else the standard
    name (``nz_g``, ``dynamic_pressure_pa``, ...); else the one channel of the role's
    quantity, or among several the one whose name says it (``qbar_Pa``, ``KCAS``,
    ``FCS_EXC_CMD``); else none, with a note when several are equally likely.

    Raises
    ------
    ValidationError
        Two channels are given the same role.
    """
    out, notes = {}, []
    specs = list(registry)
    for role, (quantity, standard, pattern) in ROLES.items():
        given = [s.name for s in specs if s.role == role]
        if len(given) > 1:
            raise ValidationError(f"channels {given} are all given role {role!r}: one "
                                  "channel per role")
        if given:
            out[role] = given[0]
            continue
        # a channel given another role does not play this one
        free = [s for s in specs if not s.role]
        if any(s.name == standard for s in free):
            out[role] = standard
            continue
        if quantity:
            cand = [s for s in free if s.quantity == quantity]
        else:  # the excitation command has no quantity of its own: the name must say it
            cand = [s for s in free if s.quantity not in ("hinge_moment", "acceleration")
                    and re.search(pattern, s.name, re.IGNORECASE)]
        if len(cand) > 1:
            named = [s for s in cand if re.search(pattern, s.name, re.IGNORECASE)]
            cand = named if named else cand
        if len(cand) == 1:
            out[role] = cand[0].name
        else:
            out[role] = None
            if cand:
                notes.append(f"role {role!r}: channels {[s.name for s in cand]} could each be "
                             f"it; give one role = \"{role}\" in the units map")
    return RoleMap(out, tuple(notes))
