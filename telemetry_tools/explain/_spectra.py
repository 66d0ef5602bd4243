"""What a model says of the random response: the spectra of its outputs under its process
noise, at one flight condition. The comparison of a recording's random response with the
model is statistical (spectra, not samples), and this is the model's side of it.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from ..errors import ValidationError
from ._model import LinearModel, ProcessNoise

__all__ = ["input_psd", "output_psd"]


def input_psd(noise: ProcessNoise, f_hz: np.ndarray, p: Mapping[str, float]) -> np.ndarray:
    """One-sided power spectral density (input unit^2 / Hz) of a process-noise input at
    frequencies ``f_hz``, the schedule at ``p`` (the Dryden airspeed is read there)."""
    f = np.asarray(f_hz, float)
    if noise.spectrum == "white":
        return np.full(f.shape, float(noise.psd))
    u = float(p[noise.airspeed])
    if not u > 0:
        raise ValidationError(f"Dryden input {noise.input!r}: airspeed {noise.airspeed} = {u} must "
                         "be > 0")
    lw = noise.length_m * 2.0 * np.pi * f / u
    # MIL-F-8785C vertical component, one-sided per rad/s, times 2 pi: per Hz
    per_rad = noise.sigma ** 2 * noise.length_m / (np.pi * u) * (1 + 3 * lw ** 2) \
        / (1 + lw ** 2) ** 2
    return 2.0 * np.pi * per_rad


def output_psd(model: LinearModel, p: Mapping[str, float], f_hz: np.ndarray) -> np.ndarray:
    """One-sided PSD (output unit^2 / Hz; samples of ``f_hz`` x outputs) of every output
    under the model's process noise at schedule ``p``: sum over the noise inputs of
    |H_k(j 2 pi f)|^2 S_k(f), H the transfer from input k (the inputs independent). The
    measurement noise is not included: white at the channel's rate fs, it adds
    noise_rms^2 / (fs / 2) per Hz to its output's channel."""
    A, B, C, D = model.matrices(p)
    f = np.asarray(f_hz, float)
    n = A.shape[0]
    out = np.zeros((f.size, C.shape[0]))
    cols = [(model.input_index(w.input), w) for w in model.noise]
    if not cols:
        return out
    eye = np.eye(n)
    idx = [k for k, _ in cols]
    S = np.column_stack([input_psd(w, f, p) for _, w in cols])  # (frequencies, inputs)
    for i, fi in enumerate(f):
        # (j w I - A)^-1 B for the noise columns only
        X = np.linalg.solve(2j * np.pi * fi * eye - A, B[:, idx])
        H = C @ X + D[:, idx]
        out[i] = (np.abs(H) ** 2) @ S[i]
    return out
