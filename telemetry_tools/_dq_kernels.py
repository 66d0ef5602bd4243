"""Compiled per-sample loops of the data-quality checks (private).

One call handles every column of a block; per-channel state lives in arrays the caller
keeps, so a block of any size (one sample, or the whole flight) gives the same masks.
"""

from __future__ import annotations

import numpy as np
from numba import njit

#: Samples before each sample whose range scales the spike test.
RANGE_N = 64
#: A flat top is saturation only on a signal that has spanned this many quanta.
RAIL_SPAN = 64.0
#: Longest hold (samples per update) recognised in a sample-and-hold (upsampled) channel.
HOLD_MAX = 64
#: Completed runs of identical values before a hold is recognised, and the share of them
#: that must be within one sample of the most common length.
HOLD_RUNS, HOLD_SHARE = 16, 0.9


def new_state(n_channels: int) -> dict:
    """Fresh per-channel state for :func:`dq_block`."""
    c = n_channels
    return {
        "ring": np.full((c, RANGE_N), np.nan),  # last RANGE_N samples (circular)
        "head": np.zeros(c, np.int64),          # index of the oldest sample in the ring
        "finite_run": np.zeros(c, np.int64),    # finite samples pushed since the last NaN/reset
        "cur_max": np.full(c, np.nan),
        "cur_min": np.full(c, np.nan),
        "run_value": np.full(c, np.nan),
        "run_len": np.zeros(c, np.int64),
        "vmax": np.full(c, -np.inf),
        "vmin": np.full(c, np.inf),
        "last": np.full(c, np.nan),
        "rail_run": np.zeros(c, np.int64),
        "quantum": np.full(c, np.inf),          # smallest non-zero step seen (the LSB)
        "hist": np.zeros((c, HOLD_MAX + 2), np.int64),  # lengths of the runs of one value
        "n_runs": np.zeros(c, np.int64),
        "mode": np.ones(c, np.int64),           # the most common run length
        "hold": np.ones(c, np.int64),           # samples per update (1: not held)
        "upd_spike": np.zeros(c, np.bool_),     # the current update was a spike
    }


@njit(cache=True)
def _ring_extrema(ring, j):
    hi = -np.inf
    lo = np.inf
    for k in range(ring.shape[1]):
        v = ring[j, k]
        if v > hi:
            hi = v
        if v < lo:
            lo = v
    return hi, lo


@njit(cache=True)
def dq_block(x, checked, zero_ok, full_scale, n_stuck, spike_factor, rail_k,
             ring, head, finite_run, cur_max, cur_min, run_value, run_len,
             vmax, vmin, last, rail_run, quantum, hist, n_runs, mode, hold, upd_spike):
    """Masks (invalid, spike, stuck, saturated), each samples x channels, and per channel
    the sample of this block at which it was first recognised as held (-1: not here).

    Held (sample-and-hold) data: a parameter updated every H samples (50 Hz in a 1 kHz
    table) repeats each value H times. When at least ``HOLD_SHARE`` of the last runs of
    identical values are H +- 1 samples long (H >= 2), the channel is checked per update:
    the spike ring holds updates (the median of the 4 updates before, the range of the 64
    before), a repeated sample inherits its update's spike flag, and saturation needs the
    same run of updates (``rail_k + 1`` of them) at the extreme, not of samples.

    ``checked[j]`` False: NaN check only. ``zero_ok[j]``: a run at exactly 0 is not stuck
    (air data clamped at zero on the ground). ``full_scale[j]`` NaN: saturation is a flat top at
    the extremes seen so far (of a signal that has spanned at least ``RAIL_SPAN`` quanta: a
    quantised sensor at rest toggling between two codes is not clipped), else
    ``|x| >= full_scale``. Causal: a sample is judged on the
    samples before it (and the run it ends).
    """
    n, c = x.shape
    held_at = np.full(c, -1, np.int64)
    m_nan = np.zeros((n, c), np.bool_)
    m_spike = np.zeros((n, c), np.bool_)
    m_stuck = np.zeros((n, c), np.bool_)
    m_sat = np.zeros((n, c), np.bool_)
    N = ring.shape[1]
    for j in range(c):
        chk = checked[j]
        fs = full_scale[j]
        for i in range(n):
            v = x[i, j]
            finite = np.isfinite(v)
            new_update = True
            if not finite:
                m_nan[i, j] = True
            if chk:
                # stuck: the n_stuck-th identical value in a row
                ends_stuck = v != run_value[j] and run_len[j] >= n_stuck
                if v == run_value[j]:
                    run_len[j] += 1
                else:
                    if run_len[j] > 0 and finite:
                        # a run of one value ended: how long runs are says whether the
                        # channel is held (the most common length kept exactly, O(1))
                        L = min(run_len[j], HOLD_MAX + 1)
                        hist[j, L] += 1
                        n_runs[j] += 1
                        if hist[j, L] > hist[j, mode[j]]:
                            mode[j] = L
                        m = mode[j]
                        near = hist[j, m] + hist[j, m - 1] + (hist[j, m + 1] if m <= HOLD_MAX else 0)
                        h_new = m if (2 <= m <= HOLD_MAX and n_runs[j] >= HOLD_RUNS
                                      and near >= HOLD_SHARE * n_runs[j]) else 1
                        if h_new > 1 and hold[j] == 1 and held_at[j] < 0:
                            held_at[j] = i
                        hold[j] = h_new
                    run_value[j] = v
                    run_len[j] = 1
                stuck = run_len[j] >= n_stuck and not (zero_ok[j] and v == 0.0)
                m_stuck[i, j] = stuck
                # a held channel is judged once per update (a new value)
                new_update = hold[j] == 1 or not (v == last[j])
                if not new_update:
                    m_spike[i, j] = upd_spike[j]
                # a channel is judged once it is known whether it is held: until then (its
                # first HOLD_RUNS changes of value) no spike and no flat top is called
                known = n_runs[j] >= HOLD_RUNS
                # spike: against the median of the last 4 and the range of the last N
                if known and new_update and finite and finite_run[j] >= N:
                    h = head[j] + N
                    a0 = ring[j, (h - 1) % N]
                    a1 = ring[j, (h - 2) % N]
                    a2 = ring[j, (h - 3) % N]
                    a3 = ring[j, (h - 4) % N]
                    # median of four: the mean of the two middle values
                    md = 0.5 * (a0 + a1 + a2 + a3 - max(max(a0, a1), max(a2, a3))
                                - min(min(a0, a1), min(a2, a3)))
                    rng = cur_max[j] - cur_min[j]
                    # on a quantised sensor the range is at least 4 codes (a signal moving
                    # by one code at rest is not a scale for its first real movement); the
                    # end of a stuck run is the sensor coming back, not a spike
                    scale = max(rng, 4.0 * quantum[j])
                    if abs(v - md) > spike_factor * scale and scale < np.inf \
                            and not stuck and not ends_stuck:
                        m_spike[i, j] = True
                # saturation
                if np.isnan(fs):
                    at_rail = (finite and v == last[j] and (v >= vmax[j] or v <= vmin[j])
                               and vmax[j] - vmin[j] >= RAIL_SPAN * quantum[j])
                    if at_rail:
                        rail_run[j] += 1
                    else:
                        rail_run[j] = 0
                    # held: rail_k + 1 updates at the extreme, not rail_k + 1 samples
                    sat = known and rail_run[j] >= (rail_k + 1) * hold[j] - 1
                else:
                    sat = finite and abs(v) >= fs * (1 - 1e-6)
                m_sat[i, j] = sat and not stuck
                if new_update:
                    upd_spike[j] = m_spike[i, j]
                if finite and not m_spike[i, j]:  # a spike says nothing of the range
                    step = abs(v - last[j])
                    if 0.0 < step < quantum[j]:
                        quantum[j] = step
                    if v > vmax[j]:
                        vmax[j] = v
                    if v < vmin[j]:
                        vmin[j] = v
                last[j] = v
            # push the sample into the ring (spikes too: they are what was measured); a held
            # channel's ring holds its updates, not the repeats
            if chk and hold[j] > 1 and not new_update:
                continue
            h = head[j]
            old = ring[j, h]
            ring[j, h] = v
            head[j] = (h + 1) % N
            if finite:
                finite_run[j] += 1
                if finite_run[j] == N:
                    cur_max[j], cur_min[j] = _ring_extrema(ring, j)
                elif finite_run[j] > N:
                    if v >= cur_max[j]:
                        cur_max[j] = v
                    elif old == cur_max[j]:
                        cur_max[j], _ = _ring_extrema(ring, j)
                    if v <= cur_min[j]:
                        cur_min[j] = v
                    elif old == cur_min[j]:
                        _, cur_min[j] = _ring_extrema(ring, j)
            else:
                finite_run[j] = 0
    return m_nan, m_spike, m_stuck, m_sat, held_at
