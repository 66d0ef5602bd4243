"""Units the toolkit converts, quantity by quantity.

Each quantity has one canonical unit (the one the detectors compute in) and a short list
of others with their exact factor to it. A unit of another quantity, or one not listed, is
refused with the accepted ones named: a hinge moment in ``kN·m`` is converted, never read
as N·m; an acceleration in ``1`` is refused.
"""

from __future__ import annotations

from .errors import ValidationError

__all__ = ["CANONICAL", "factor_to_canonical", "accepted_units", "quantities_of", "UnitError"]

_G = 9.80665
_LBF = 4.4482216152605
_IN = 0.0254
_FT = 0.3048
_KT = 1852.0 / 3600.0

#: quantity -> (canonical unit, {unit spelling: factor to canonical})
_TABLE = {
    "hinge_moment": ("N·m", {"N·m": 1.0, "N*m": 1.0, "N.m": 1.0, "Nm": 1.0, "N-m": 1.0,
                             "kN·m": 1e3, "kN*m": 1e3, "kNm": 1e3, "kN.m": 1e3,
                             "lbf·in": _LBF * _IN, "lbf*in": _LBF * _IN, "in·lbf": _LBF * _IN,
                             "in-lbf": _LBF * _IN, "lbf-in": _LBF * _IN, "inlb": _LBF * _IN,
                             "lbf·ft": _LBF * _FT, "lbf*ft": _LBF * _FT, "ft·lbf": _LBF * _FT,
                             "ft-lbf": _LBF * _FT, "lbf-ft": _LBF * _FT}),
    "acceleration": ("g", {"g": 1.0, "mg": 1e-3, "m/s²": 1 / _G, "m/s^2": 1 / _G,
                           "m/s2": 1 / _G, "ft/s²": _FT / _G, "ft/s^2": _FT / _G,
                           "ft/s2": _FT / _G}),
    "load_factor": ("g", {"g": 1.0, "1": 1.0}),
    "airspeed": ("kt", {"kt": 1.0, "kts": 1.0, "knot": 1.0, "m/s": 1 / _KT,
                        "km/h": 1 / 3.6 / _KT, "ft/s": _FT / _KT, "mph": 0.44704 / _KT}),
    "altitude": ("ft", {"ft": 1.0, "m": 1 / _FT, "km": 1e3 / _FT}),
    "pressure": ("Pa", {"Pa": 1.0, "kPa": 1e3, "hPa": 100.0, "mbar": 100.0, "bar": 1e5,
                        "psf": _LBF / _FT ** 2, "lbf/ft²": _LBF / _FT ** 2,
                        "lbf/ft^2": _LBF / _FT ** 2, "psi": _LBF / _IN ** 2,
                        "inHg": 3386.389}),
    "mach": ("1", {"1": 1.0, "-": 1.0, "M": 1.0}),
    "angle": ("deg", {"deg": 1.0, "°": 1.0, "rad": 57.29577951308232, "mrad": 0.05729577951308232}),
    "angular_rate": ("deg/s", {"deg/s": 1.0, "°/s": 1.0, "rad/s": 57.29577951308232}),
}

#: quantity -> its canonical unit
CANONICAL = {q: u for q, (u, _) in _TABLE.items()}


class UnitError(ValidationError):
    """A unit that cannot be converted to its quantity's canonical unit."""


def accepted_units(quantity: str) -> list[str]:
    """The unit spellings converted for ``quantity`` (empty: any unit is kept as it is)."""
    return list(_TABLE[quantity][1]) if quantity in _TABLE else []


def quantities_of(unit: str) -> list[str]:
    """The quantities ``unit`` is a spelling of (``"Pa"``: pressure; ``"g"``: acceleration and
    load_factor)."""
    return [q for q, (_, t) in _TABLE.items() if unit in t]


def factor_to_canonical(quantity: str, unit: str, where: str = "") -> float:
    """Factor that turns values in ``unit`` into the quantity's canonical unit.

    Quantities without a table (strain, voltage, other, ...) keep any unit (factor 1).

    Raises
    ------
    UnitError
        ``unit`` is not one of the quantity's; the message names ``where``, the unit, the
        quantity and the accepted spellings (and, when the unit belongs to another
        quantity, that one).
    """
    if quantity not in _TABLE:
        return 1.0
    canon, table = _TABLE[quantity]
    if unit in table:
        return table[unit]
    other = [q for q, (_, t) in _TABLE.items() if unit in t and q != quantity]
    hint = f" ({unit!r} is a unit of {', '.join(other)})" if other else ""
    raise UnitError(f"{where + ': ' if where else ''}unit {unit!r} is not a unit of "
                    f"{quantity}{hint}; accepted: {', '.join(table)} (converted to {canon})")
