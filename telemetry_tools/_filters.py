"""Compiled cascaded-biquad filter over the columns of a block (private).

``scipy.signal.sosfilt`` costs tens of microseconds per call in axis handling alone; a
detector calls it once per block and channel, which at 50 ms blocks is a large share of the
budget. Same arithmetic (transposed direct form II), state in scipy's ``zi`` layout.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def sosfilt_cols(sos, x, zi):
    """Filter the columns of ``x`` (samples x channels) with ``sos`` (sections x 6); ``zi``
    (sections x 2 x channels) is updated in place. Returns the output."""
    n, c = x.shape
    S = sos.shape[0]
    y = np.empty((n, c))
    for j in range(c):
        for i in range(n):
            v = x[i, j]
            for s in range(S):
                out = sos[s, 0] * v + zi[s, 0, j]
                zi[s, 0, j] = sos[s, 1] * v - sos[s, 4] * out + zi[s, 1, j]
                zi[s, 1, j] = sos[s, 2] * v - sos[s, 5] * out
                v = out
            y[i, j] = v
    return y
