"""Compiled per-sample loop of the zero-hinge-moment detector (private).

The loop keeps the near-zero band state and a ring of recent smoothed samples for the rate;
crossings themselves come from the pass fits of :mod:`._zc_pass`. The caller keeps the
state (scalars in two small arrays and the ring), so any cutting of the stream into blocks
gives the same records.
"""

from __future__ import annotations

import numpy as np
from numba import njit

ENTER, EXIT = 2, 3

# integer state slots
I_HAS_PREV, I_PREV_T, I_IN_BAND, I_BAND_T0, I_R_HEAD, I_R_N = range(6)
# float state slots
F_PREV_Y = 0


def new_state(rate_window_n: int) -> dict:
    return {"si": np.zeros(6, np.int64), "sf": np.zeros(1),
            "rt": np.zeros(rate_window_n + 2, np.int64), "ry": np.zeros(rate_window_n + 2)}


@njit(cache=True)
def ring_rate(rt, ry, head, count):
    """(y_last - y_first) / (t_last - t_first) over the rate ring (N·m/s); NaN if < 2."""
    if count < 2:
        return np.nan
    cap = rt.shape[0]
    first = (head - count) % cap
    last = (head - 1) % cap
    dt = rt[last] - rt[first]
    return (ry[last] - ry[first]) / (dt / 1e9) if dt > 0 else np.nan


@njit(cache=True)
def zc_block(t, y, good, band, hyst, win_ns, si, sf, rt, ry):
    """Band records (int: kind, t_ns, band_t0; float: y, rate) of one block of smoothed
    moment: entering the band at ``|y| < band``, leaving it at ``|y| > band + hyst``."""
    n = t.shape[0]
    ri = np.zeros((n // 4 + 16, 3), np.int64)
    rf = np.zeros((n // 4 + 16, 2))
    nr = 0
    rcap = rt.shape[0]
    for i in range(n):
        if not good[i]:
            continue
        ti = t[i]
        yi = y[i]
        h = si[I_R_HEAD]
        rt[h], ry[h] = ti, yi
        si[I_R_HEAD] = (h + 1) % rcap
        si[I_R_N] = min(si[I_R_N] + 1, rcap)
        while si[I_R_N] > 0 and rt[(si[I_R_HEAD] - si[I_R_N]) % rcap] < ti - win_ns:
            si[I_R_N] -= 1
        if not si[I_IN_BAND] and abs(yi) < band:
            si[I_IN_BAND] = 1
            si[I_BAND_T0] = ti
            ri[nr, 0], ri[nr, 1], ri[nr, 2] = ENTER, ti, ti
            rf[nr, 0], rf[nr, 1] = yi, ring_rate(rt, ry, si[I_R_HEAD], si[I_R_N])
            nr += 1
        elif si[I_IN_BAND] and abs(yi) > band + hyst:
            si[I_IN_BAND] = 0
            ri[nr, 0], ri[nr, 1], ri[nr, 2] = EXIT, ti, si[I_BAND_T0]
            rf[nr, 0], rf[nr, 1] = yi, ring_rate(rt, ry, si[I_R_HEAD], si[I_R_N])
            nr += 1
        si[I_HAS_PREV] = 1
        si[I_PREV_T] = ti
        sf[F_PREV_Y] = yi
        if nr >= ri.shape[0] - 4:  # more records than expected: grow
            ri2 = np.zeros((2 * ri.shape[0], 3), np.int64)
            rf2 = np.zeros((2 * ri.shape[0], 2))
            ri2[:nr] = ri[:nr]
            rf2[:nr] = rf[:nr]
            ri, rf = ri2, rf2
    return ri[:nr], rf[:nr]
