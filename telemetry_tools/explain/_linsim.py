"""Flying a linear model file: exact zero-order-hold propagation on a sampled time grid.

Pure functions of arrays: the inputs and schedule values are given per sample, held over
each step (as the recorder held them), and the matrices are discretised again only when a
schedule variable moves by more than ``rel_tol`` from where they were last discretised
(0: at every change). No recording format is known here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping

import numpy as np
from scipy.linalg import expm

from ..errors import ValidationError
from ._model import LinearModel

__all__ = ["zoh", "foh", "steady_state", "LinearResponse", "simulate_linear"]


def zoh(A: np.ndarray, B: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(Phi, Gamma) of x[k+1] = Phi x[k] + Gamma u[k] for x' = A x + B u with u held over
    ``dt_s``: one matrix exponential of the augmented [[A, B], [0, 0]]."""
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = A, B
    e = expm(aug * dt_s)
    return e[:n, :n], e[:n, n:]


def foh(A: np.ndarray, B: np.ndarray, dt_s: float) -> tuple[np.ndarray, ...]:
    """(Phi, Gamma0, Gamma1) of x[k+1] = Phi x[k] + Gamma0 u[k] + Gamma1 (u[k+1] - u[k]) for
    x' = A x + B u with u linear between samples (a first-order hold, exact for a ramp):
    one matrix exponential of [[A, B, 0], [0, 0, I / dt], [0, 0, 0]]."""
    n, m = B.shape
    aug = np.zeros((n + 2 * m, n + 2 * m))
    aug[:n, :n], aug[:n, n:n + m] = A, B
    aug[n:n + m, n + m:] = np.eye(m) / dt_s
    e = expm(aug * dt_s)
    return e[:n, :n], e[:n, n:n + m], e[:n, n + m:]


def steady_state(A: np.ndarray, B: np.ndarray, u: np.ndarray) -> np.ndarray:
    """The state at rest under a constant input: A x = -B u (least squares when A is
    singular, e.g. a free rigid-body mode)."""
    return np.linalg.lstsq(A, -B @ u, rcond=None)[0]


@dataclass(frozen=True)
class LinearResponse:
    """What a linear model gives on a time grid: outputs ``y`` (samples x outputs, model
    units), states ``x`` (samples x states), and the sample indices at which the matrices
    were discretised (``rediscretised``)."""

    t_ns: np.ndarray
    y: np.ndarray
    x: np.ndarray
    rediscretised: np.ndarray


def _uniform_step(t_ns: np.ndarray) -> float:
    d = np.diff(t_ns)
    if d.size == 0:
        raise ValidationError("a simulation needs at least two samples")
    if np.any(d <= 0):
        k = int(np.flatnonzero(d <= 0)[0])
        raise ValidationError(f"time does not advance at sample {k + 1} "
                              f"({t_ns[k]} -> {t_ns[k + 1]} ns)")
    if d.max() - d.min() > 1:  # 1 ns: the rounding of a rate that does not divide 1e9
        raise ValidationError(f"samples are not evenly spaced (steps {d.min()}-{d.max()} ns); "
                              "resample the inputs first")
    return float(np.mean(d)) / 1e9


def simulate_linear(model: LinearModel, t_ns: np.ndarray, u: np.ndarray,
                    schedule: Mapping[str, np.ndarray] | None = None,
                    x0: np.ndarray | None = None, rel_tol: float = 0.0) -> LinearResponse:
    """Fly ``model`` on the grid ``t_ns`` with inputs ``u`` (samples x inputs, model
    units, each held over its step) and schedule variables ``schedule`` (name -> samples).

    ``x0``: the initial state; by default the model at rest under the first inputs. The
    matrices are discretised at the first sample and again wherever a schedule variable has
    moved by more than ``rel_tol`` times the largest magnitude it takes in this flight from
    its value at the last discretisation (a variable passing through zero, Nz or q on the
    ground, does not force a discretisation at every sample), and wherever a tabled
    matrix's entry changes.
    """
    t_ns = np.asarray(t_ns, np.int64)
    u = np.asarray(u, float)
    N = t_ns.size
    if u.shape != (N, len(model.inputs)):
        raise ValidationError(f"inputs have shape {u.shape}; the model {model.name!r} needs "
                              f"({N}, {len(model.inputs)}): {[i.name for i in model.inputs]}")
    names = [v.name for v in model.schedule]
    schedule = dict(schedule or {})
    missing = sorted(set(names) - set(schedule))
    if missing:
        raise ValidationError(f"model {model.name!r} is scheduled on {missing}, which were "
                              "not given")
    P = np.column_stack([np.broadcast_to(np.asarray(schedule[k], float), (N,)) for k in names]) \
        if names else np.zeros((N, 0))
    dt = _uniform_step(t_ns)
    n = model.n_states
    x = np.empty((N, n))
    y = np.empty((N, len(model.outputs)))
    marks = []
    if not np.all(np.isfinite(P)) or not np.all(np.isfinite(u)):
        bad = [n for n, c in zip(names, P.T) if not np.all(np.isfinite(c))] + \
            [i.name for i, c in zip(model.inputs, u.T) if not np.all(np.isfinite(c))]
        raise ValidationError(f"model {model.name!r}: {bad} hold samples that are not finite "
                              "(invalid samples must be cut out or filled first)")
    tol = rel_tol * np.abs(P).max(axis=0) if names else np.zeros(0)
    # inputs with hold = "linear" (a smooth lab excitation) ramp between samples
    linear = np.array([i.hold == "linear" for i in model.inputs])
    du = np.zeros_like(u)
    if linear.any():
        du[:-1, linear] = np.diff(u[:, linear], axis=0)
    tabled = [m for m in (model.E, model.A, model.B, model.C, model.D, model.G)
              if m is not None and m.table is not None]

    def entries(p):
        return tuple(m.index(p) for m in tabled)

    ref = None
    for k in range(N):
        if ref is None or (names and np.any(np.abs(P[k] - ref) > tol)) \
                or (tabled and entries(dict(zip(names, P[k]))) != ref_entries):
            ref = P[k].copy()
            p_ref = dict(zip(names, ref))
            ref_entries = entries(p_ref)
            A, B, C, D = model.matrices(p_ref)
            if linear.any():
                Phi, Gam, Gam1 = foh(A, B, dt)
                Gam1 = Gam1 * linear
            else:
                (Phi, Gam), Gam1 = zoh(A, B, dt), None
            marks.append(k)
            if k == 0:
                x[0] = steady_state(A, B, u[0]) if x0 is None else np.asarray(x0, float)
        y[k] = C @ x[k] + D @ u[k]
        if k + 1 < N:
            x[k + 1] = Phi @ x[k] + Gam @ u[k]
            if Gam1 is not None:
                x[k + 1] += Gam1 @ du[k]
    return LinearResponse(t_ns, y, x, np.asarray(marks, np.int64))
