"""Where a simulation and a recording differ, and which physics the model left out.

The pure core of ``lco explain`` (issue 12): :func:`explain` binds the analyst's model to a
recording, locates where they differ (:func:`locate`: the joint's static restoring-force
line, windowed spectral fits of its stiffness and damping by load, the residual
spectrum) and names the mechanism (:func:`name_mechanisms`); a model without process
noise is compared sample by sample instead and each joint law fitted by output error
(:func:`explain_response`), the fitted law written into the model
(:func:`augmented_model`; on the flight path :func:`flight_fitted_model`) and flown
(:func:`fly_model`). It holds the analyst's linear model as data (``docs/model_format.md``: a continuous-time state space scheduled on the
flight condition, inputs and outputs bound to recorded channels, process and measurement
noise, named joints where a freeplay or a friction would sit) and flies it on a sampled
grid, bound to a recording's channels by name or by role. It knows no recording format
and no UI.
"""

from ._drive import BindingReport, ModelDrive, check_binding, check_stable, drive_from_blocks
from ._explain import ExplainConfig, Explanation, explain
from ._fit import flight_fitted_model
from ._friction import SlidingFriction, sliding_friction
from ._locate import CommandTransfer, Evidence, Finding, LocateConfig, WindowEvidence, locate
from ._name import MECHANISMS, Hypothesis, NameConfig, Naming, name_mechanisms
from ._spectra import input_psd, output_psd
from ._linsim import LinearResponse, foh, simulate_linear, steady_state, zoh
from ._response import (CandidateFit, ResponseConfig, ResponseEvidence, augmented_model,
                        explain_response, fly_model)
from ._model import (
    FORMAT_VERSION,
    SCHEDULE_QUANTITIES,
    LAW_KINDS,
    Joint,
    JointLaw,
    LinearModel,
    ModelInput,
    ModelOutput,
    ProcessNoise,
    ScheduledMatrix,
    ScheduleVariable,
    load_model,
    model_document,
    parse_model,
    save_model,
)

__all__ = [
    "BindingReport",
    "Evidence",
    "ExplainConfig",
    "Explanation",
    "Finding",
    "Hypothesis",
    "LocateConfig",
    "MECHANISMS",
    "NameConfig",
    "Naming",
    "WindowEvidence",
    "explain",
    "locate",
    "name_mechanisms",
    "FORMAT_VERSION",
    "SCHEDULE_QUANTITIES",
    "Joint",
    "JointLaw",
    "LAW_KINDS",
    "LinearModel",
    "LinearResponse",
    "ModelDrive",
    "ModelInput",
    "ModelOutput",
    "ProcessNoise",
    "ScheduledMatrix",
    "ScheduleVariable",
    "check_binding",
    "check_stable",
    "input_psd",
    "drive_from_blocks",
    "load_model",
    "model_document",
    "output_psd",
    "parse_model",
    "save_model",
    "simulate_linear",
    "steady_state",
    "zoh",
    "foh",
    "CandidateFit",
    "ResponseConfig",
    "ResponseEvidence",
    "augmented_model",
    "flight_fitted_model",
    "SlidingFriction",
    "sliding_friction",
    "CommandTransfer",
    "explain_response",
    "fly_model",
]
