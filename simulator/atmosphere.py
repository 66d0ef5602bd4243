"""The International Standard Atmosphere and airspeed conversions, from the toolkit's core
(:mod:`telemetry_tools.atmosphere`): the simulator flies in the same atmosphere that the
analysis tools read a recording's flight condition in."""

from telemetry_tools.atmosphere import *  # noqa: F401,F403
from telemetry_tools.atmosphere import __all__  # noqa: F401
