"""Flight metadata carried by a recording."""

from __future__ import annotations

import datetime
from dataclasses import asdict, dataclass, fields
from typing import Mapping

from .errors import ValidationError

__all__ = ["FlightMetadata", "FLIGHT_METADATA_JSON_SCHEMA", "parse_utc", "format_utc"]


def parse_utc(text: str) -> datetime.datetime:
    """An ISO-8601 UTC time (``2026-12-17T15:14:37.25Z``) as an aware datetime.

    Raises
    ------
    ValidationError
        If ``text`` is not such a time (naming it).
    """
    try:
        t = datetime.datetime.fromisoformat(text.replace("Z", "+00:00"))
    except (ValueError, AttributeError):
        raise ValidationError(f"start_utc={text!r} is not an ISO-8601 time such as "
                              f"2026-12-17T15:14:37.25Z") from None
    if t.tzinfo is None:
        raise ValidationError(f"start_utc={text!r} has no time zone: write it in UTC "
                              f"with a trailing Z")
    return t.astimezone(datetime.timezone.utc)


def format_utc(t: datetime.datetime) -> str:
    """The ISO-8601 form :func:`parse_utc` reads (UTC, milliseconds, trailing Z)."""
    return t.astimezone(datetime.timezone.utc).isoformat(timespec="milliseconds").replace(
        "+00:00", "Z")


@dataclass(frozen=True)
class FlightMetadata:
    """What a recording is: flight, aircraft, test point, and how it was made.

    Parameters
    ----------
    flight_id : str
        Identifier of the flight (required, non-empty).
    aircraft : str
        Aircraft type and tail number.
    test_point : str
        Test-point description (Mach, altitude, manoeuvre, configuration).
    description : str
        Free text.
    source : str
        What produced the data: ``"simulator"``, ``"udp"``, ``"csv:<file>"``...
    scenario : str
        For a synthetic flight, the scenario text that made it (empty otherwise). A
        scenario describes the flight to fly; the simulator keeps its true element
        parameters in a separate truth record, never in the recording.
    start_utc : str
        UTC of data time 0 (ISO 8601, ``...Z``), where the source gives one: the
        recording's time of day is ``start_utc + t_ns``. Empty when unknown (a simulated
        flight, a table without dates).
    """

    flight_id: str
    aircraft: str = ""
    test_point: str = ""
    description: str = ""
    source: str = ""
    scenario: str = ""
    start_utc: str = ""

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not isinstance(v, str):
                raise ValidationError(f"flight metadata field {f.name!r}={v!r} must be a string")
        if not self.flight_id.strip():
            raise ValidationError("flight metadata: flight_id must be a non-empty string")
        if self.start_utc:
            parse_utc(self.start_utc)

    def utc_at(self, t_ns: int) -> datetime.datetime | None:
        """The UTC time of data time ``t_ns`` (None when the start time is unknown)."""
        if not self.start_utc:
            return None
        return parse_utc(self.start_utc) + datetime.timedelta(microseconds=t_ns / 1000)

    def to_dict(self) -> dict[str, str]:
        """Flat string mapping (the form of an MCAP metadata record)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, str]) -> "FlightMetadata":
        """Inverse of :meth:`to_dict`; unknown keys are rejected with their names."""
        allowed = {f.name for f in fields(cls)}
        extra = set(data) - allowed
        if extra:
            raise ValidationError(
                f"flight metadata has unknown keys {sorted(extra)}; allowed: {sorted(allowed)}"
            )
        if "flight_id" not in data:
            raise ValidationError("flight metadata: missing required key 'flight_id'")
        return cls(**dict(data))


#: JSON Schema of the flight-metadata message recorded on the ``/lco/flight`` topic.
FLIGHT_METADATA_JSON_SCHEMA: dict = {
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "$id": "https://lco-toolkit.invalid/schemas/lco.FlightMetadata.json",
    "title": "lco.FlightMetadata",
    "type": "object",
    "additionalProperties": False,
    "required": ["flight_id"],
    "properties": {f.name: {"type": "string"} for f in fields(FlightMetadata)},
}
