"""Compiled loop of the response path (private): a linear model with one joint whose moment
follows a nonlinear law, flown sample by sample.

The linear part is exact (the discrete matrices of a first- or zero-order hold); the
joint's moment change is ramped between samples (a first-order hold) and the value at the
next sample found by fixed-point iteration, so a smooth law is integrated to second order
at ten samples a period (a moment held over each step lags half a sample, which a cubic
spring's fit turns into a wrong stiffness).
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Moment laws: the change of the joint's moment from its nominal k d + c d'.
LAW_NONE, LAW_CUBIC, LAW_FREEPLAY, LAW_FRICTION, LAW_JENKINS = 0, 1, 2, 3, 4


@njit(cache=True)
def law_moment(law: int, p: np.ndarray, d: float, r: float) -> float:
    """The moment change at displacement ``d`` and rate ``r``: cubic ``p[0] d^3``; freeplay
    of stiffness ``p[0]``, half-width ``p[1]`` and centre ``p[2]`` (its moment less the
    nominal ``p[0] d``); friction ``p[0] tanh(r / p[1])``."""
    if law == LAW_CUBIC:
        return p[0] * d * d * d
    if law == LAW_FREEPLAY:
        s = d - p[2]
        if s > p[1]:
            return p[0] * (s - p[1]) - p[0] * d
        if s < -p[1]:
            return p[0] * (s + p[1]) - p[0] * d
        return -p[0] * d
    if law == LAW_FRICTION:
        return p[0] * np.tanh(r / p[1])
    return 0.0


@njit(cache=True)
def jenkins(p: np.ndarray, d: float, z: float) -> tuple:
    """A Jenkins element (a spring ``p[0]`` in series with a Coulomb slider of level
    ``p[1]``) at displacement ``d`` with the slider at ``z``: (moment, new slider). Stuck,
    it adds stiffness; slipping, a moment of the slider's level: friction at an interface,
    stiffer and more damped at low amplitude."""
    m = p[0] * (d - z)
    if m > p[1]:
        return p[1], d - p[1] / p[0]
    if m < -p[1]:
        return -p[1], d + p[1] / p[0]
    return m, z


@njit(cache=True)
def _dot(a, x):
    s = 0.0
    for j in range(x.size):
        s += a[j] * x[j]
    return s


@njit(cache=True)
def joint_response(Phi, w, g0, g1, drow, rrow, d_in, r_in, law, p, x0, iterations):
    """States, joint displacement, rate and moment change at every sample.

    ``x[k+1] = Phi x[k] + w[k] + g0 m[k] + g1 (m[k+1] - m[k])``: ``w`` the inputs' share
    (samples x states), ``g0``/``g1`` the hold's columns for the moment, ``d = drow . x +
    d_in``, ``r = rrow . x + r_in``, ``m`` the law's at (d, r). Written without temporary
    arrays: a lab record is a few hundred thousand samples of a few states, and a fit flies
    it a few hundred times."""
    N = w.shape[0]
    n = x0.size
    X = np.empty((N, n))
    d = np.empty(N)
    r = np.empty(N)
    m = np.empty(N)
    x = x0.copy()
    base = np.empty(n)
    xn = np.empty(n)
    dk = _dot(drow, x) + d_in[0]
    rk = _dot(rrow, x) + r_in[0]
    z = dk  # a Jenkins slider starts unstressed
    if law == LAW_JENKINS:
        mk, z = jenkins(p, dk, z)
    else:
        mk = law_moment(law, p, dk, rk)
    for i in range(N):
        for a in range(n):
            X[i, a] = x[a]
        d[i] = dk
        r[i] = rk
        m[i] = mk
        if i + 1 == N:
            break
        for a in range(n):
            s = w[i, a] + g0[a] * mk
            for b in range(n):
                s += Phi[a, b] * x[b]
            base[a] = s
            xn[a] = s
        if law != LAW_NONE:
            for _ in range(iterations):
                dn = _dot(drow, xn) + d_in[i + 1]
                if law == LAW_JENKINS:
                    mn = jenkins(p, dn, z)[0]
                else:
                    mn = law_moment(law, p, dn, _dot(rrow, xn) + r_in[i + 1])
                for a in range(n):
                    xn[a] = base[a] + g1[a] * (mn - mk)
        for a in range(n):
            x[a] = xn[a]
        dk = _dot(drow, x) + d_in[i + 1]
        rk = _dot(rrow, x) + r_in[i + 1]
        if law == LAW_JENKINS:
            mk, z = jenkins(p, dk, z)
        else:
            mk = law_moment(law, p, dk, rk)
    return X, d, r, m
