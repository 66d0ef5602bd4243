"""Linear prediction across a short hole in a channel (private).

A band-pass that restarts from rest after a lost telemetry packet must settle before its
cycles can be used again: 1.5 s in a third-octave band at 5 Hz, longer than the packet
by thirty times, and an LCO's run of steady cycles is then cut into pieces too short to
judge. The LCO detector instead carries its filters across a short hole on a prediction
of the missing samples, and uses no cycle, envelope or background sample taken from it.
An oscillation (a sum of lines) is predicted well for a fraction of a second; random
response is predicted for about its coherence time and then decays to the mean, which is
what the filters would have coasted on anyway.
"""

from __future__ import annotations

import numpy as np
from scipy import signal

__all__ = []


def ar_coefficients(history: np.ndarray, order: int) -> np.ndarray | None:
    """Forward-backward linear-prediction coefficients of one channel, by the principal
    components of the data matrix (Tufts & Kumaresan 1982: the singular values above
    three times their median are the lines; the rest, the noise, would scatter the model's
    poles, most of all at low frequency where they crowd towards z = 1).

    ``history`` is the channel's last samples (mean removed inside). Returns ``a`` with
    ``x[n] ~ a @ x[n-1::-1][:order]``, no root outside the unit circle (an undamped line's
    put back on it, others reflected, or all pulled in radially when round-off defeats
    that) so that a prediction never grows; None when the history is too short or
    constant, or the roots cannot be brought inside."""
    h = np.asarray(history, dtype=float)
    h = h - h.mean()
    n = len(h)
    if order < 1 or n < 4 * order or not np.any(h):
        return None
    # rows [x[k+p-1], ..., x[k]] predict x[k+p] (forward) and, reversed, x[k-1] (backward)
    win = np.lib.stride_tricks.sliding_window_view(h, order + 1)
    fwd, bwd = win[:, :-1][:, ::-1], win[:, 1:]
    A = np.vstack([fwd, bwd])
    y = np.concatenate([win[:, -1], win[:, 0]])
    U, sv, Vt = np.linalg.svd(A, full_matrices=False)
    if sv[0] <= 0:
        return None
    # round-off is not a component: on a clean signal the noise's singular values are
    # ~1e-13 and their median would let several of them through
    r = max(2, int(np.sum(sv > max(3.0 * np.median(sv), 1e-10 * sv[0]))))
    a = Vt[:r].T @ ((U[:, :r].T @ y) / sv[:r])
    roots = np.roots(np.concatenate([[1.0], -a]))
    big = np.abs(roots) > 1.0
    if np.any(big):
        # a root outside the unit circle would make the prediction grow. An undamped line
        # (an LCO) lies on the circle, and round-off puts it just outside: put it back on
        # (it keeps its amplitude); one farther out is reflected (same frequency, decaying).
        # One root at a time, by deflation (divide out z - r, multiply in z - r'): the
        # others stay where they were, as a rebuild from all 64 roots would not.
        c = np.concatenate([[1.0], -a]).astype(complex)
        for root in roots[big]:
            new = root / abs(root) if abs(root) <= 1.001 else 1.0 / np.conj(root)
            c = np.polymul(np.polydiv(c, np.array([1.0, -root]))[0], np.array([1.0, -new]))
        a = -np.real(c[1:])
        # if round-off still leaves a root outside, pull them all in radially (a_k c^k
        # has roots c r), and give up if even that fails
        R = float(np.max(np.abs(np.roots(np.concatenate([[1.0], -a])))))
        if R > 1.0 + 1e-9:
            a = a * (1.0 / R) ** np.arange(1, order + 1)
            if np.max(np.abs(np.roots(np.concatenate([[1.0], -a])))) > 1.0 + 1e-9:
                return None
    return a


def predict(history: np.ndarray, n: int, order: int) -> np.ndarray | None:
    """The next ``n`` samples of each column of ``history`` (samples x channels) by linear
    prediction of ``order``, or None when a column cannot be modelled (too short,
    non-finite). The model runs free from the last ``order`` samples (``lfilter`` of zeros
    from the initial state those give)."""
    hist = np.asarray(history, dtype=float)
    if hist.ndim != 2 or n <= 0 or not np.all(np.isfinite(hist)):
        return None
    out = np.empty((n, hist.shape[1]))
    for j in range(hist.shape[1]):
        col = hist[:, j]
        mu = float(col.mean())
        a = ar_coefficients(col, order)
        if a is None:
            if np.ptp(col) == 0:
                out[:, j] = mu  # a constant channel stays constant
                continue
            return None
        den = np.concatenate([[1.0], -a])
        zi = signal.lfiltic([1.0], den, (col[-order:] - mu)[::-1])
        out[:, j] = signal.lfilter([1.0], den, np.zeros(n), zi=zi)[0] + mu
    return out
