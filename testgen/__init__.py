"""An independent generator of labelled test recordings (issue 11).

Written apart from ``simulator/`` and sharing none of its code, so that the detectors can
be tuned on one family of data and scored on another. It uses the toolkit only for the
recording format (:class:`telemetry_tools.blocks.Block`, the channel registry).
"""

from .recording import (DEFAULT_NAMES, DETECTOR_BAND_HZ, LcoInsert, Mode, Rap, Recording,
                        RecordingSpec, Sweep, Truth, Turbulence, WindUp, draw_spec, generate,
                        modal_bands, slow_windup_spec)

__all__ = ["DEFAULT_NAMES", "DETECTOR_BAND_HZ", "LcoInsert", "Mode", "Rap", "Recording",
           "RecordingSpec", "Sweep", "Truth", "Turbulence", "WindUp", "draw_spec", "generate",
           "modal_bands", "slow_windup_spec"]
