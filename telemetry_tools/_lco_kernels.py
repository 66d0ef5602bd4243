"""Compiled per-sample loop of the LCO detector (private).

One call runs every track (channel x band) of a block: band-pass filter, background level,
upward zero crossings, cycles, and the onset / growth / end state machine. The caller keeps
the per-track state arrays, so any cutting of the stream into blocks gives the same records.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

# record kinds
ONSET, GROWTH, END = 1, 2, 3
# end reasons
STOPPED, GAP, INVALID, END_OF_DATA = 0, 1, 2, 3
#: Seconds before a run that are kept out of the background of the line test: the LCO's
#: build-up (testgen's rise times are 0.3-1 s) must not raise the bar it is judged against.
LINE_BUILD_UP_S = 1.0
#: A revival of the band's envelope autocorrelation magnitude by this much above its least
#: value so far, to at least BEAT_LEVEL, is a beat of two modes (the estimate's own noise,
#: about 1 / sqrt(300) per lag over the default memory, seldom rises that far).
BEAT_RISE, BEAT_LEVEL = 0.15, 0.25


def new_state(n_tracks: int, n_sections: int, n_cycles: int, n_background: int,
              lag_max: int = 1, lag_delay: int = 0, level_delay: int = 1) -> dict:
    T, K = n_tracks, n_cycles
    Z = lag_max + lag_delay + 1
    return {
        "zi": np.zeros((T, n_sections, 2)),
        "seg_sum": np.zeros(T),                  # sum of squares of the current 1 s segment
        "seg_n": np.zeros(T, np.int64),
        "bg_ring": np.full((T, n_background), np.nan),  # rms of the last segments
        "bg_head": np.zeros(T, np.int64),
        "bg_cur": np.full(T, np.nan),            # background: the quietest recent segment
        "has_prev": np.zeros(T, np.bool_),
        "prev_t": np.zeros(T, np.int64),
        "prev_y": np.zeros(T),
        "prev_bg": np.zeros(T),
        "has_up": np.zeros(T, np.bool_),
        "last_up": np.zeros(T, np.int64),
        "peak": np.zeros(T),
        "bg_at_up": np.full(T, np.nan),
        "cyc_t0": np.zeros((T, K), np.int64),
        "cyc_t1": np.zeros((T, K), np.int64),
        "cyc_peak": np.zeros((T, K)),
        "cyc_bg": np.zeros((T, K)),
        "cyc_n": np.zeros(T, np.int64),
        "cyc_head": np.zeros(T, np.int64),
        "in_lco": np.zeros(T, np.bool_),
        "lco_onset": np.zeros(T, np.int64),
        "lco_f": np.zeros(T),
        "lco_amp": np.zeros(T),
        "lco_bg": np.zeros(T),
        "lco_peak": np.zeros(T),
        "lco_growth": np.ones(T),
        "lco_quiet": np.zeros(T, np.int64),
        "in_bad": np.zeros(T, np.bool_),        # inside a run of invalid samples
        "bad_t0": np.zeros(T, np.int64),        # its first sample
        "settle": np.zeros(T, np.int64),        # cycles starting before this: filter settling
        "restart": np.ones(T, np.bool_),        # start the filter at the next good sample
        "lco_gain": np.ones(T),                 # |H(f)| of the band-pass at the LCO frequency
        # coherence of the band's own random response: the complex envelope once a cycle
        # (peak x exp(-i w_c t) at each upward crossing) and its exponentially weighted
        # lagged products, fed ``lag_delay`` cycles late (a run being judged is not yet in)
        "z_re": np.zeros((T, Z)),
        "z_im": np.zeros((T, Z)),
        "z_head": np.zeros(T, np.int64),
        "z_skip": np.zeros((T, Z), np.bool_),   # taken in an LCO or an excitation: not background
        "z_n": np.zeros(T, np.int64),
        "s_re": np.zeros((T, lag_max + 1)),
        "s_im": np.zeros((T, lag_max + 1)),
        "s_w": np.zeros(T),                     # sum of |z|^4 (the effective sample count)
        "s_e": np.zeros((T, lag_max + 1)),      # sum of |z|^2 over the pairs at each lag
        "s_n": np.zeros(T),                     # weight of the samples in the sums
        # the band's power now: |z|^2 exponentially weighted over about a second, at once
        # (not late, and during an LCO too): with the background power it says whether
        # the turbulence (every band) or this band alone has risen
        "sh_p": np.zeros(T),
        "sh_ok": np.zeros(T, np.bool_),
        "lp_ring": np.zeros((T, level_delay + 1)),
        "lp_skip": np.zeros((T, level_delay + 1), np.bool_),
        "lp_head": np.zeros(T, np.int64),
        "lp_n": np.zeros(T, np.int64),
        "lg_p": np.zeros(T),
        "lg_w": np.zeros(T),
        # the band's output demodulated at its centre frequency fc, averaged over each
        # 1/fc segment of absolute time (segment boundaries do not depend on the blocking)
        "acc_re": np.zeros(T),
        "acc_im": np.zeros(T),
        "acc_n": np.zeros(T, np.int64),
        "acc_seg": np.full(T, -1, np.int64),
        "acc_syn": np.zeros(T, np.bool_),       # the segment holds predicted samples
        "rot_re": np.ones(T),                   # exp(-i 2 pi fc t) at the current sample
        "rot_im": np.zeros(T),
    }


STATE_KEYS = tuple(new_state(1, 1, 1, 1))


@njit(cache=True)
def _excited(exc, ring_ns, t0, t1):
    for k in range(exc.shape[0]):
        if exc[k, 0] <= t1 and t0 <= exc[k, 1] + ring_ns:
            return True
    return False


@njit(cache=True)
def _gain(sos, tr, f, fs):
    """|H(f)| of the cascaded biquads of track ``tr``."""
    z1 = np.exp(-2j * np.pi * f / fs)
    z2 = z1 * z1
    h = 1.0 + 0.0j
    for s in range(sos.shape[1]):
        h *= (sos[tr, s, 0] + sos[tr, s, 1] * z1 + sos[tr, s, 2] * z2) / \
            (sos[tr, s, 3] + sos[tr, s, 4] * z1 + sos[tr, s, 5] * z2)
    return abs(h)


@njit(cache=True)
def _push_z(tr, zr, zi, z_re, z_im, z_head, z_skip, z_n, s_re, s_im, s_w, s_e, s_n, lam,
            delay, skip, frozen):
    """One sample of the complex envelope into the ring; the one ``delay`` samples older
    enters the lagged products, unless it was taken during an LCO or an excitation
    (``skip``: a forced or self-sustained oscillation is not the random response) or the
    track is in an LCO now (``frozen``)."""
    Z = z_re.shape[1]
    L = s_re.shape[1] - 1
    h = z_head[tr]
    z_re[tr, h], z_im[tr, h] = zr, zi
    z_skip[tr, h] = skip
    z_head[tr] = (h + 1) % Z
    z_n[tr] += 1
    if frozen or z_n[tr] <= delay:
        return
    q = (h - delay) % Z  # the sample entering the background
    if z_skip[tr, q]:
        return
    ar, ai = z_re[tr, q], z_im[tr, q]
    avail = min(L, z_n[tr] - delay - 1)
    e2 = ar * ar + ai * ai
    for k in range(L + 1):
        s_re[tr, k] *= lam
        s_im[tr, k] *= lam
        s_e[tr, k] *= lam
    for k in range(avail + 1):
        b = (q - k) % Z
        br, bi = z_re[tr, b], z_im[tr, b]
        # a z_{n} conj(z_{n-k}); each lag normalised by the energy of its own pairs, so
        # that a short history does not bias the long lags low
        s_re[tr, k] += ar * br + ai * bi
        s_im[tr, k] += ai * br - ar * bi
        s_e[tr, k] += math.sqrt(e2 * (br * br + bi * bi))
    s_w[tr] = lam * s_w[tr] + e2 * e2  # sum |z|^4: with sum |z|^2, the effective count
    s_n[tr] = lam * s_n[tr] + 1.0


@njit(cache=True)
def _push_level(tr, zr, zi, skip, sh_p, sh_ok, lp_ring, lp_skip, lp_head, lp_n, lg_p, lg_w,
                lam_sh, lam_lg, delay):
    """The band's power now (``sh_p``, over about a second, at once) and its background
    power (``lg_p / lg_w``, a weighted mean over ``line_background_s``, each sample entering
    ``delay`` cycles, i.e. ``line_delay_s``, late and none taken in an LCO or an
    excitation). Both memories are in seconds, so every band of the bank sees the same
    stretch of flight."""
    p_now = zr * zr + zi * zi
    if sh_ok[tr]:
        sh_p[tr] = lam_sh * sh_p[tr] + (1.0 - lam_sh) * p_now
    else:
        sh_p[tr] = p_now
        sh_ok[tr] = True
    D = lp_ring.shape[1]
    h = lp_head[tr]
    lp_ring[tr, h] = p_now
    lp_skip[tr, h] = skip
    lp_head[tr] = (h + 1) % D
    lp_n[tr] += 1
    if lp_n[tr] <= delay:
        return
    q = (h - delay) % D
    lg_w[tr] = lam_lg * lg_w[tr] + (0.0 if lp_skip[tr, q] else 1.0)
    lg_p[tr] = lam_lg * lg_p[tr] + (0.0 if lp_skip[tr, q] else lp_ring[tr, q])


@njit(cache=True)
def _background(t2, keep, lp_ring, lp_skip, lp_head, lp_n, lg_p, lg_w, delay):
    """(power sum, weight) of track ``t2``'s background: the samples already in it (older
    than its delay) and those of the delay ring that are older than the newest ``keep``
    (the run being judged and its build-up are never their own background)."""
    D = lp_ring.shape[1]
    p, w = lg_p[t2], lg_w[t2]
    n_ring = min(delay, lp_n[t2])
    for k in range(keep, n_ring):
        q = (lp_head[t2] - 1 - k) % D
        if not lp_skip[t2, q]:
            p += lp_ring[t2, q]
            w += 1.0
    return p, w


@njit(cache=True)
def _other_rises(tr, f, a_true, run_s, col, band_idx, fcs, own_coh, lg_p, lg_w, ready_w, sh_p,
                 sh_ok, sos, fs, lp_ring, lp_skip, lp_head, lp_n, lp_delay, h_max, rises, dens):
    """How far the channel's other bands have risen above their backgrounds while a line at
    ``f`` (``a_true`` g before any band's gain) ran on bank track ``tr``: fills ``rises``
    (rms over the last second against the background, the line's own leakage taken out)
    and ``dens`` (the background power per Hz of centre) and returns how many it filled.

    The bands used are those of the same channel two or more steps from ``tr`` whose
    background is ready (over the same stretch as the line's own: the run and its build-up
    left out) and that pass none of the line's harmonics 2..``h_max`` at half gain or more
    (a freeplay's impacts raise those bands), nor hold the line's leakage for more than
    half of their power (they cannot show what the turbulence did)."""
    m = 0
    for t2 in range(col.shape[0]):
        if (t2 == tr or col[t2] != col[tr] or not own_coh[t2] or not sh_ok[t2]
                or abs(band_idx[t2] - band_idx[tr]) < 2):
            continue
        p2, w2 = _background(t2, int(math.ceil(run_s * fcs[t2])), lp_ring, lp_skip, lp_head,
                             lp_n, lg_p, lg_w, lp_delay[t2])
        if w2 < ready_w[t2] or p2 <= 0:
            continue
        bg = p2 / w2
        harm = False
        for h in range(2, h_max + 1):
            harm = harm or _gain(sos, t2, h * f, fs) >= 0.5
        if harm:
            continue
        # the line's own leakage into this band, as its complex envelope sees it (the mean
        # over one 1/fc segment of a tone off the centre by df: sinc(df / fc))
        x = math.pi * (f - fcs[t2]) / fcs[t2]
        sinc = math.sin(x) / x if x != 0 else 1.0
        leak = 0.5 * a_true * _gain(sos, t2, f, fs) * abs(sinc)
        if leak * leak > 0.5 * sh_p[t2]:
            continue
        rises[m] = math.sqrt((sh_p[t2] - leak * leak) / bg)
        dens[m] = bg / fcs[t2]
        m += 1
    return m


@njit(cache=True)
def _alone_verdict(tr, f, amp, run_s, col, band_idx, band_lo, band_hi, fcs, own_coh, lg_p,
                   lg_w, ready_w, sh_p, sh_ok, sos, fs, excess_min, regime_max, lp_ring,
                   lp_skip, lp_head, lp_n, lp_delay, floor_ratio, own_informs):
    """1 if an oscillation at ``f`` of peak ``amp`` (band output) on bank track ``tr``
    is a line standing alone (docs/detectors.md), 0 if it is not, -1 if the other bands
    cannot say (fewer than two usable) or its own background is not ready, -2 if the
    bands that could say sat at the sensor's noise floor (a ground run, calm air: no
    background says how the turbulence drives them; see ``own_informs``). A line standing
    alone: its band above ``excess_min`` times its
    own background level (the rms envelope of its random response) times the common rise
    of the channel's other bands, none of which has risen more than ``regime_max``.

    The other bands are those two or more steps away whose background is ready and that
    do not pass the line's 2nd or 3rd harmonic at half gain or more; their power over the
    last second has the line's own leakage (its gain in their band) taken out (a band
    that the leakage holds more than half of is not used), and their
    rise is the square root of that against their background power. At least two must
    remain; the common rise is their median. One turbulence drives every band: for one
    band alone to rise ``excess_min`` times, its mode's damping must have fallen
    ``excess_min`` squared times. A rise of every band (take-off, a patch) is another
    regime, judged by coherence.

    ``own_informs``: whether the line's own band standing above the sensor's floor is
    enough to judge by (the line rule), or at least two of the other bands must (a
    divergent run: in a channel of one mode, the other bands hold little but the sensor's
    noise and under-read a rise of the turbulence, as after take-off).
    """
    p0, w0 = _background(tr, int(math.ceil(run_s * fcs[tr])), lp_ring, lp_skip, lp_head, lp_n,
                         lg_p, lg_w, lp_delay[tr])
    if w0 < ready_w[tr] or p0 <= 0:
        return -1
    own = 2.0 * math.sqrt(p0 / w0)
    excess = amp / own
    if excess <= excess_min:
        return 0
    # The sensor's noise floor (white: power in proportion to the band's width, so the
    # least background power per Hz of centre among the channel's bands). A band whose
    # background sat at the floor (the ground run, calm air) says nothing of how the
    # turbulence drives it: the line's band must stand above it, or at least two of the
    # other bands judged must (they then show that the turbulence is there and steady).
    floor = p0 / w0 / fcs[tr]
    if floor_ratio > 0:
        for t2 in range(col.shape[0]):
            if t2 != tr and col[t2] == col[tr] and own_coh[t2]:
                p2, w2 = _background(t2, int(math.ceil(run_s * fcs[t2])), lp_ring, lp_skip,
                                     lp_head, lp_n, lg_p, lg_w, lp_delay[t2])
                if w2 >= ready_w[t2] and p2 > 0:
                    floor = min(floor, p2 / w2 / fcs[t2])
    f2 = floor_ratio * floor_ratio
    own_informed = floor_ratio <= 0 or p0 / w0 >= f2 * floor * fcs[tr]
    rises = np.empty(col.shape[0])
    dens = np.empty(col.shape[0])
    m = _other_rises(tr, f, amp / max(_gain(sos, tr, f, fs), 1e-6), run_s, col, band_idx, fcs,
                     own_coh, lg_p, lg_w, ready_w, sh_p, sh_ok, sos, fs, lp_ring, lp_skip,
                     lp_head, lp_n, lp_delay, 3, rises, dens)
    informed = 0
    for k in range(m):
        if dens[k] >= f2 * floor:
            informed += 1
    if m < 2:
        return -1
    if not ((own_informs and own_informed) or informed >= 2):
        return -2  # the bands that could say sat at the sensor's floor
    # every other band within the regime; the line's excess against their common rise
    return 1 if rises[:m].max() <= regime_max and \
        excess > excess_min * max(np.median(rises[:m]), 1.0) else 0


@njit(cache=True)
def _grows_alone(tr, f, amp_g, run_s, col, band_idx, band_lo, band_hi, fcs, own_coh, lg_p,
                 lg_w, ready_w, sh_p, sh_ok, sos, fs, excess_min, regime_max, lp_ring, lp_skip,
                 lp_head, lp_n, lp_delay, floor_ratio):
    """Whether a divergent oscillation (wide track ``tr``, ``amp_g`` g at ``f`` after growing
    at every cycle) has grown out of the random response: in the bank band of its channel
    that passes ``f`` best, it stands ``excess_min`` times above that band's background level
    relative to the common rise of the other bands (:func:`_alone_verdict`), or, where the
    other bands cannot say (sensor noise, the line's own leakage), ``excess_min`` x
    ``regime_max`` times above it. The envelope of a lightly damped mode's random response
    rises steadily out of each fade for a fraction of its coherence time, by 1.5 times or
    more; it seldom reaches twice its rms level.

    Returns 1 (grown out), 0 (not), or 2 when fewer than two of the other bands stand above
    the sensor's noise floor: then no background says what the random response is (a
    mode rising with the turbulence just after take-off grows at every cycle out of its
    first fade; independent seed 900212, 2.9 times over 8 cycles to 0.15 g, 2 s after a
    ground run), and the growth must outlast the coherence of a 1 % mode instead (the
    caller's test). 1 when the channel has no bank."""
    best, g_best = -1, 0.0
    for t2 in range(col.shape[0]):
        if col[t2] == col[tr] and own_coh[t2]:
            g2 = _gain(sos, t2, f, fs)
            if g2 > g_best:
                best, g_best = t2, g2
    if best < 0:
        return 1
    amp = amp_g * g_best
    v = _alone_verdict(best, f, amp, run_s, col, band_idx, band_lo, band_hi, fcs, own_coh,
                       lg_p, lg_w, ready_w, sh_p, sh_ok, sos, fs, excess_min, regime_max,
                       lp_ring, lp_skip, lp_head, lp_n, lp_delay, floor_ratio, False)
    if v >= 0:
        return v  # judged against the other bands (a patch that raised them: no)
    if v == -2:
        return 2
    p0, w0 = _background(best, int(math.ceil(run_s * fcs[best])), lp_ring, lp_skip, lp_head,
                         lp_n, lg_p, lg_w, lp_delay[best])
    if w0 < ready_w[best] or p0 <= 0:
        return 1  # no background yet: the amplitude rules decide, as before the bank
    return 1 if amp > excess_min * regime_max * 2.0 * math.sqrt(p0 / w0) else 0


@njit(cache=True)
def _locked_harmonic(tr, f, amp, t_run0, run_s, col, own_coh, cyc_t0, cyc_t1, cyc_peak, cyc_n,
                     cyc_head, sos, fs, fcs, lg_p, lg_w, ready_w, lp_ring, lp_skip, lp_head,
                     lp_n, lp_delay, lock_tol, cv_max, excess_min, m2, phase_r, band_idx,
                     sh_p, sh_ok):
    """Whether an oscillation at ``f`` (its run began at ``t_run0``, peak
    ``amp`` on bank track ``tr``) carries a phase-locked harmonic: another bank track of
    the channel whose band passes 2f or 3f (gain >= 0.7) ran through the same stretch at
    exactly h x f (mean frequency within ``lock_tol``, cycle peaks' coefficient of variation
    at most ``cv_max``, at least h x ``m2`` - 2 cycles, each starting at the same phase of
    the fundamental: the mean resultant of h x the fundamental's phase at their starts at
    least ``phase_r``), more than
    ``excess_min`` times its own background level, while the fundamental also stands that
    far above its own; both relative to the common rise of the channel's other bands
    (the median of :func:`_other_rises`, those passing none of the line's first seven
    harmonics; 1 when fewer than two can say). A rise of every band (take-off, a patch)
    leaves the backgrounds stale, and a chance lock of a few coherence times then stands
    far above them (independent seed 610157, with a quarter-octave bank: a 13.9 Hz mode's
    skirt in the 30 Hz band 4.7 s after take-off, R = 0.91 over 19 cycles, 4.0 times the
    ground run's noise). Such an oscillation is judged by coherence.

    A linear mode's random response has no harmonics, and two modes would have to sit at
    a ratio of 2 or 3 to within ``lock_tol`` and keep their phases together; the harmonics
    of a nonlinear (freeplay) LCO fill the bank, so that such a line never stands alone.
    The harmonic's band also passes the neighbouring harmonics (a freeplay's 5th, 7th), so
    its single periods are not steady; the phase test is what holds it to h x f.
    """
    p0, w0 = _background(tr, int(math.ceil(run_s * fcs[tr])), lp_ring, lp_skip, lp_head, lp_n,
                         lg_p, lg_w, lp_delay[tr])
    if w0 < ready_w[tr] or p0 <= 0 or amp <= excess_min * 2.0 * math.sqrt(p0 / w0):
        return False
    rises = np.empty(col.shape[0])
    dens = np.empty(col.shape[0])
    m = _other_rises(tr, f, amp / max(_gain(sos, tr, f, fs), 1e-6), run_s, col, band_idx, fcs,
                     own_coh, lg_p, lg_w, ready_w, sh_p, sh_ok, sos, fs, lp_ring, lp_skip,
                     lp_head, lp_n, lp_delay, 7, rises, dens)
    rise = max(np.median(rises[:m]), 1.0) if m >= 2 else 1.0
    if amp <= excess_min * rise * 2.0 * math.sqrt(p0 / w0):
        return False
    K = cyc_t0.shape[1]
    for h in range(2, 4):
        for t2 in range(col.shape[0]):
            if t2 == tr or col[t2] != col[tr] or not own_coh[t2] or \
                    _gain(sos, t2, h * f, fs) < 0.7:
                continue
            c = 0
            while c < cyc_n[t2] and cyc_t0[t2, (cyc_head[t2] - 1 - c) % K] >= t_run0:
                c += 1
            if c < max(3, h * m2 - 2):
                continue
            q_first = (cyc_head[t2] - c) % K
            # the mean frequency of its cycles (a bridged hole's settling leaves some out)
            span = 0
            for k in range(c):
                q = (q_first + k) % K
                span += cyc_t1[t2, q] - cyc_t0[t2, q]
            if span <= 0 or abs(c * 1e9 / span / (h * f) - 1.0) > lock_tol:
                continue
            pk = np.empty(c)
            for k in range(c):
                pk[k] = cyc_peak[t2, (q_first + k) % K]
            a2 = pk.mean()
            if a2 <= 0 or pk.std() / a2 > cv_max:
                continue
            # phase lock: each harmonic cycle starts at the same phase of the fundamental's
            # (h x its fractional cycle count, from the fundamental's own crossings); two
            # modes' random responses drift apart within a coherence time
            cr, ci = 0.0, 0.0
            j = 0
            for k in range(c):
                tk = cyc_t0[t2, (q_first + k) % K]
                while j < m2 - 1 and cyc_t1[tr, (cyc_head[tr] - m2 + j) % K] <= tk:
                    j += 1
                q = (cyc_head[tr] - m2 + j) % K
                a, b = cyc_t0[tr, q], cyc_t1[tr, q]
                ph = 2.0 * math.pi * h * (j + (tk - a) / max(b - a, 1))
                cr += math.cos(ph)
                ci += math.sin(ph)
            if math.sqrt(cr * cr + ci * ci) / c < phase_r:
                continue
            p2, w2 = _background(t2, int(math.ceil(run_s * fcs[t2])), lp_ring, lp_skip,
                                 lp_head, lp_n, lg_p, lg_w, lp_delay[t2])
            if w2 >= ready_w[t2] and p2 > 0 and \
                    a2 > excess_min * rise * 2.0 * math.sqrt(p2 / w2):
                return True
    return False


@njit(cache=True)
def coherence_cycles(tr, s_re, s_im, s_w, s_e, s_n, ready, default, amp, max_ratio):
    """Cycles over which the band's random response stays coherent: the longest lag at
    which the magnitude of its complex envelope's autocorrelation is still above 1/e
    (interpolated; the longest, not the first: two modes in a band beat, and the null must
    be the more coherent one), and at least ``default`` when the magnitude revives by
    BEAT_RISE to BEAT_LEVEL after a null (a beat that need not climb back to 1/e).
    ``default`` until the background holds ``ready`` effective
    samples, and when the oscillation judged (peak ``amp``) is more than ``max_ratio``
    times the background's level: a background of another regime (the ground run, before
    the turbulence) says nothing of the random response now."""
    if s_re[tr, 0] <= 0 or s_re[tr, 0] ** 2 < ready * s_w[tr] or s_n[tr] <= 0:
        return default
    if amp > max_ratio * 2.0 * math.sqrt(s_re[tr, 0] / s_n[tr]):
        return default
    L = s_re.shape[1] - 1
    e = math.exp(-1.0)
    last = 0.0
    prev = 1.0
    run = 1  # consecutive lags above 1/e (lag 0 is)
    low = 1.0  # the least |r| so far
    beat = False
    for k in range(1, L + 1):
        if s_e[tr, k] <= 0:
            break
        r = math.sqrt(s_re[tr, k] ** 2 + s_im[tr, k] ** 2) / s_e[tr, k]
        low = min(low, r)
        # a beat: two modes share the band, and the drop to the first null says nothing
        # of the more coherent one, which may hold a third of the power without climbing
        # back to 1/e (independent seed 1092: 2.8 cycles measured in a band holding modes
        # of 4.3 and 12.7); then at least the default, as in a wide band
        beat = beat or (r >= BEAT_LEVEL and r - low >= BEAT_RISE)
        if r >= e:
            run += 1
        else:
            # the end of a stretch above 1/e: the first one, or a revival (a beat) of at
            # least 3 lags; one lag above the estimate's noise floor is not a revival
            if prev >= e and (run == k or run >= 3):
                last = (k - 1) + (prev - e) / (prev - r)
            run = 0
        prev = r
    if run >= 3 or run == L + 1:
        last = float(L)
    return max(last, default) if beat else max(last, 1.0)


@njit(cache=True)
def _harmonic(tr, f, amp, n_run, col, cyc_t0, cyc_t1, cyc_peak, cyc_n, cyc_head, ptol, sos,
              fs, in_lco, lco_f):
    """Whether an oscillation at ``f`` (``amp`` g, a run of ``n_run`` cycles) on track ``tr``
    is a harmonic: another track of the same channel is in an LCO at f / h (h = 2..5), or
    runs steadily there over half the time (n_run / 2h cycles, at least 3, each period
    within ``ptol`` of their median: its band-pass settles more slowly) with at least half
    the amplitude (a freeplay LCO's acceleration carries strong odd harmonics, and their
    short cycles would win the race; the alarm is the fundamental's)."""
    K = cyc_t0.shape[1]
    per = np.empty(K)
    for h in range(2, 6):
        n2 = max(3, n_run // (2 * h))
        for t2 in range(col.shape[0]):
            if t2 == tr or col[t2] != col[tr]:
                continue
            if in_lco[t2] and abs(f / (h * lco_f[t2]) - 1.0) < 0.05:
                return True
            if cyc_n[t2] < n2:
                continue
            pk = 0.0
            for k in range(n2):
                q = (cyc_head[t2] - n2 + k) % K
                per[k] = (cyc_t1[t2, q] - cyc_t0[t2, q]) / 1e9
                pk += cyc_peak[t2, q]
            srt = np.sort(per[:n2])
            med = srt[n2 // 2]
            if med <= 0 or abs(f * med / h - 1.0) >= 0.05:
                continue
            steady = True
            for k in range(n2):
                if abs(per[k] / med - 1.0) > ptol:
                    steady = False
                    break
            if steady and pk / n2 / _gain(sos, t2, 1.0 / med, fs) >= 0.5 * amp:
                return True
    return False


@njit(cache=True)
def _grow(ri, rf, nr):
    """Room for more records (a whole flight in one block can hold many)."""
    ri2 = np.zeros((2 * ri.shape[0], ri.shape[1]), np.int64)
    rf2 = np.zeros((2 * rf.shape[0], rf.shape[1]))
    ri2[:nr] = ri[:nr]
    rf2[:nr] = rf[:nr]
    return ri2, rf2


@njit(cache=True)
def _reset(ri, rf, nr, cap, tr, t_ns, why, in_lco, lco_onset, lco_f, lco_peak, restart,
           has_prev, has_up, cyc_n):
    """Break the cycles of a track (gap, invalid samples); an LCO in progress ends there.
    The background is kept: it does not change because telemetry was lost."""
    if in_lco[tr] and nr < cap:
        ri[nr, 0], ri[nr, 1], ri[nr, 2], ri[nr, 3], ri[nr, 4] = END, tr, t_ns, why, lco_onset[tr]
        rf[nr, 0], rf[nr, 1] = lco_f[tr], lco_peak[tr]
        nr += 1
    in_lco[tr] = False
    restart[tr] = True
    has_prev[tr] = False
    has_up[tr] = False
    cyc_n[tr] = 0
    return nr


@njit(cache=True)
def _qualify(periods, peaks, ptol, tol, band_lo, band_hi, growth_factor, allow_divergent,
             background, k_sigma, abs_limit, min_amp, env_cv, sos, tr, fs, n_coherent):
    """(ok, frequency, amplitude, background, sigma_f, sigma_a, divergent, gain) of a run of
    cycles (oldest first). Amplitudes are corrected for the band-pass gain at the
    frequency (0.7 at the band edges); the k-sigma test compares filtered with filtered."""
    n = periods.shape[0]
    srt = np.sort(periods)
    med = srt[n // 2] if n % 2 else 0.5 * (srt[n // 2 - 1] + srt[n // 2])
    f = 1.0 / med
    fail = (False, f, 0.0, background, 0.0, 0.0, False, 1.0)
    if not band_lo <= f <= band_hi:
        return fail
    for k in range(n):
        if abs(periods[k] / med - 1.0) > ptol:
            return fail
    h = n // 2
    if abs(periods[:h].sum() / periods[n - h:].sum() - 1.0) > tol:
        return fail
    amp = peaks.mean()
    cv = peaks.std() / amp if amp > 0 else np.inf
    divergent = allow_divergent and peaks[n - 1] >= growth_factor * peaks[0]
    if divergent:
        for k in range(n - 1):
            if peaks[k + 1] <= peaks[k]:
                divergent = False
                break
    legacy = n_coherent <= 0  # the coherence test off: the amplitude rules of issue 4
    if allow_divergent and not divergent and not legacy:
        return fail
    if divergent:
        amp = peaks[n - 1]
    g = _gain(sos, tr, f, fs)
    above = np.isfinite(background) and amp > k_sigma * background
    # an LCO on evidence that it is self-sustained: steady for as many cycles as the band's
    # random response stays coherent, times the configured factor (n_coherent); no
    # amplitude alone declares one. A divergent oscillation alarms at once.
    if divergent or legacy:
        ok = ((cv <= env_cv or divergent) and (amp / g > abs_limit or above)
              and amp / g >= min_amp)
    else:
        ok = cv <= env_cv and n >= n_coherent and above and amp / g >= min_amp
    if not ok:
        return fail
    inv = 1.0 / periods
    return (True, f, amp / g, background, inv.std() / math.sqrt(n),
            peaks.std() / math.sqrt(n) / g, divergent, g)


@njit(cache=True)
def _qualify_last(n_use, tr, cyc_t0, cyc_t1, cyc_peak, cyc_bg, cyc_head, periods, peaks, ptol,
                  tol, band_lo, band_hi, growth_factor, div, k_sigma, abs_limit, min_amp,
                  env_cv, sos, fs, n_coh):
    """:func:`_qualify` of track ``tr``'s last ``n_use`` cycles (``periods`` and ``peaks``
    are the caller's scratch), and the ring index of the oldest of them."""
    K = cyc_t0.shape[1]
    for k in range(n_use):
        q = (cyc_head[tr] - n_use + k) % K
        periods[k] = (cyc_t1[tr, q] - cyc_t0[tr, q]) / 1e9
        peaks[k] = cyc_peak[tr, q]
    q0 = (cyc_head[tr] - n_use) % K  # oldest cycle used
    return _qualify(periods[:n_use], peaks[:n_use], ptol, tol, band_lo[tr], band_hi[tr],
                    growth_factor, div, cyc_bg[tr, q0], k_sigma, abs_limit, min_amp, env_cv,
                    sos, tr, fs, n_coh), q0


@njit(cache=True)
def lco_block(x, bad, t, gap_ns, t_gap, n_fill, col, sos, zi0, band_lo, band_hi, par, exc, ring_ns,
              zi, seg_sum, seg_n, bg_ring, bg_head, bg_cur, has_prev, prev_t, prev_y, prev_bg, has_up, last_up, peak, bg_at_up,
              cyc_t0, cyc_t1, cyc_peak, cyc_bg, cyc_n, cyc_head,
              in_lco, lco_onset, lco_f, lco_amp, lco_bg, lco_peak, lco_growth, lco_quiet,
              in_bad, bad_t0, settle, restart, lco_gain,
              z_re, z_im, z_head, z_skip, z_n, s_re, s_im, s_w, s_e, s_n, sh_p, sh_ok,
              lp_ring, lp_skip, lp_head, lp_n, lg_p, lg_w, acc_re, acc_im, acc_n, acc_seg, acc_syn,
              rot_re, rot_im, div_track, own_coh, band_idx, settle_ns):
    """Records (int part: kind, track, t_ns, aux; float part: 6 values) of one block.

    ``par``: samples per background segment, k_sigma, abs_limit_g, min_amplitude_g,
    freq_tolerance, envelope_cv, end_cycles, end_fraction, growth_factor, period_tolerance,
    min_cycles, gap_bridge (ns), relaxed_cycles, rate_hz. ``zi0``: the filter state at rest
    for a unit input (``sosfilt_zi``); after a hole the filter starts from that state times
    the first good sample, so a 1 g offset does not ring through as a step. ``t_gap``: the
    time the data stopped, before a gap of ``gap_ns``. ``n_fill``: the block's first rows
    are a prediction across a bridged hole (``_gap_fill``), not data: the filters run on
    them (no restart, no settling), but no cycle, envelope or background sample is taken
    from them, and the cycle around them is lost. The background is
    the rms of the quietest of the last segments (a minimum tracker: an oscillation that has
    been going on for a while does not raise its own bar). ONSET floats: frequency,
    amplitude, background, sigma_f, sigma_a, divergent (1: the envelope grows every cycle);
    aux = declared time. GROWTH floats: amplitude, frequency.
    END floats: frequency, peak amplitude; aux = reason, t of the onset in the second int.
    """
    n = x.shape[0]
    T = col.shape[0]
    K = cyc_t0.shape[1]
    S = sos.shape[1]
    seg_len = int(par[0])
    R = bg_ring.shape[1]
    k_sigma, abs_limit, min_amp, tol, env_cv = par[1], par[2], par[3], par[4], par[5]
    end_cycles, end_fraction, growth_factor = int(par[6]), par[7], par[8]
    period_tol = par[9]
    M = int(par[10])  # min_cycles
    M2 = int(par[12])  # relaxed_cycles (the cycle ring holds max(M, M2))
    bridge_ns = par[11]  # holes up to this long keep the run of cycles
    fs = par[13]
    coh_times, lam, coh_delay = par[14], par[15], int(par[16])
    coh_ready, coh_default, max_run = par[17], par[18], int(par[19])
    coh_ratio = par[20]
    excess_min, regime_max, short_s = par[21], par[22], par[23]
    line_delay_s, line_bg_s, line_ready_s = par[24], par[25], par[26]
    floor_ratio = par[27]
    lock_tol, harm_excess, div_excess, harm_r = par[28], par[29], par[30], par[31]
    cap = T * (n // 300 + 32)
    ri = np.zeros((cap, 5), np.int64)
    rf = np.zeros((cap, 6))
    nr = 0
    periods = np.empty(K)
    peaks = np.empty(K)
    # per track, once a block: the band centre and the rotator's step per sample
    fcs = np.sqrt(band_lo * band_hi)
    rot_c = np.cos(2 * math.pi * fcs / fs)
    rot_s = -np.sin(2 * math.pi * fcs / fs)
    lam_sh = np.exp(-1.0 / (fcs * short_s))  # one envelope sample a cycle
    lam_lg = np.exp(-1.0 / (fcs * line_bg_s))
    lp_delay = np.minimum(np.ceil(fcs * line_delay_s), lp_ring.shape[1] - 1).astype(np.int64)
    # enough background: line_ready_s of samples (the weight's limit is fc x line_bg_s)
    ready_w = (1.0 - np.exp(-line_ready_s / line_bg_s)) / (1.0 - lam_lg)
    for tr in range(T):
        if gap_ns > 0:
            # a hole in the data: the filter restarts and the cycle around it is lost; a
            # short one (a dropped packet) keeps the run of cycles and an LCO in progress
            if nr + 4 > ri.shape[0]:
                ri, rf = _grow(ri, rf, nr)
            if gap_ns > bridge_ns:
                nr = _reset(ri, rf, nr, ri.shape[0], tr, t_gap, GAP, in_lco, lco_onset, lco_f,
                            lco_peak, restart, has_prev, has_up, cyc_n)
            else:
                restart[tr] = True
                has_prev[tr] = False
                has_up[tr] = False
    # samples outer, tracks inner: a track may look at the others of its channel at the
    # same sample (a harmonic's track at its fundamental's), whatever the blocking
    for i in range(n):
        for tr in range(T):
            j = col[tr]
            if nr + 4 > ri.shape[0]:
                ri, rf = _grow(ri, rf, nr)
            cap = ri.shape[0]
            fill = i < n_fill
            if bad[i, j] and not fill:
                # invalid samples: a hole, as above; longer than the bridge, it breaks the
                # cycles (an LCO ends at its first sample)
                if not in_bad[tr]:
                    in_bad[tr] = True
                    bad_t0[tr] = t[i]
                    restart[tr] = True
                    has_prev[tr] = False
                    has_up[tr] = False
                if t[i] - bad_t0[tr] > bridge_ns and (in_lco[tr] or cyc_n[tr] > 0):
                    nr = _reset(ri, rf, nr, cap, tr, bad_t0[tr], INVALID, in_lco, lco_onset,
                                lco_f, lco_peak, restart, has_prev, has_up, cyc_n)
                continue
            ti = t[i]
            if in_bad[tr] and not fill:
                in_bad[tr] = False
                if ti - bad_t0[tr] > bridge_ns and (in_lco[tr] or cyc_n[tr] > 0):
                    nr = _reset(ri, rf, nr, cap, tr, bad_t0[tr], INVALID, in_lco, lco_onset,
                                lco_f, lco_peak, restart, has_prev, has_up, cyc_n)
            # band-pass: cascaded biquads, transposed direct form II
            v = x[i, j]
            if restart[tr]:
                # from rest at this sample; the cycles of the next settle_ns (the slowest
                # pole's transient down to 1 %, at least 1/band_lo) are not used
                restart[tr] = False
                settle[tr] = ti + settle_ns[tr]
                for s in range(S):
                    zi[tr, s, 0] = zi0[tr, s, 0] * v
                    zi[tr, s, 1] = zi0[tr, s, 1] * v
            for s in range(S):
                b0, b1, b2 = sos[tr, s, 0], sos[tr, s, 1], sos[tr, s, 2]
                a1, a2 = sos[tr, s, 4], sos[tr, s, 5]
                out = b0 * v + zi[tr, s, 0]
                zi[tr, s, 0] = b1 * v - a1 * out + zi[tr, s, 1]
                zi[tr, s, 1] = b2 * v - a2 * out
                v = out
            y = v
            # the complex envelope at the band's centre: one sample per 1/fc of time
            if own_coh[tr]:
                fc = fcs[tr]
                sg = np.int64(math.floor(fc * (ti / 1e9)))
                if sg != acc_seg[tr]:
                    # a segment holding predicted samples is not pushed at all (its z
                    # would be a coherent partner of later lags, and the band's power now):
                    # as at a gap, the ring goes on with the next segment
                    if acc_n[tr] > 0 and sg == acc_seg[tr] + 1 and not acc_syn[tr]:
                        zr, zim = acc_re[tr] / acc_n[tr], acc_im[tr] / acc_n[tr]
                        skip = in_lco[tr] or _excited(exc, ring_ns, ti, ti)
                        _push_z(tr, zr, zim, z_re, z_im, z_head, z_skip, z_n, s_re, s_im, s_w,
                                s_e, s_n, lam, coh_delay, skip, in_lco[tr])
                        _push_level(tr, zr, zim, skip, sh_p, sh_ok, lp_ring, lp_skip, lp_head,
                                    lp_n, lg_p, lg_w, lam_sh[tr], lam_lg[tr], lp_delay[tr])
                    acc_re[tr] = acc_im[tr] = 0.0
                    acc_n[tr] = 0
                    acc_seg[tr] = sg
                    acc_syn[tr] = False
                    cyc = fc * (ti / 1e9)
                    ph = 2.0 * math.pi * (cyc - math.floor(cyc))
                    rot_re[tr], rot_im[tr] = math.cos(ph), -math.sin(ph)
                acc_re[tr] += y * rot_re[tr]
                acc_im[tr] += y * rot_im[tr]
                acc_n[tr] += 1
                acc_syn[tr] = acc_syn[tr] or fill
                # the next sample's rotator (exact again at each segment start)
                c1, s1 = rot_c[tr], rot_s[tr]
                rr = rot_re[tr] * c1 - rot_im[tr] * s1
                rot_im[tr] = rot_re[tr] * s1 + rot_im[tr] * c1
                rot_re[tr] = rr
            if fill:
                # a predicted sample: the filter carries on, nothing else is taken from it
                has_prev[tr] = False
                has_up[tr] = False
                continue
            seg_sum[tr] += y * y
            seg_n[tr] += 1
            if seg_n[tr] == seg_len and in_lco[tr]:
                # the background is frozen during an LCO: it is what the LCO is judged
                # against when it is declared again (after a gap or a change of frequency)
                seg_sum[tr] = 0.0
                seg_n[tr] = 0
            elif seg_n[tr] == seg_len:
                h = bg_head[tr]
                bg_ring[tr, h] = math.sqrt(seg_sum[tr] / seg_len)
                bg_head[tr] = (h + 1) % R
                lo = np.inf
                for k in range(R):
                    if bg_ring[tr, k] < lo:
                        lo = bg_ring[tr, k]
                bg_cur[tr] = lo
                seg_sum[tr] = 0.0
                seg_n[tr] = 0
            bg = bg_cur[tr]
            if has_prev[tr] and prev_y[tr] < 0.0 and y >= 0.0:
                w = -prev_y[tr] / (y - prev_y[tr])
                tc = prev_t[tr] + np.int64(w * (ti - prev_t[tr]))
                if has_up[tr] and last_up[tr] < settle[tr]:
                    pass  # the filter settling after a hole
                elif has_up[tr]:
                    # a cycle [last_up, tc]
                    t0c = last_up[tr]
                    pk = peak[tr]
                    h = cyc_head[tr]
                    cyc_t0[tr, h], cyc_t1[tr, h] = t0c, tc
                    cyc_peak[tr, h], cyc_bg[tr, h] = pk, bg_at_up[tr]
                    cyc_head[tr] = (h + 1) % K
                    if cyc_n[tr] < K:
                        cyc_n[tr] += 1
                    period = (tc - t0c) / 1e9
                    if in_lco[tr]:
                        f = 1.0 / period if period > 0 else np.inf
                        off_freq = abs(f / lco_f[tr] - 1.0) > max(3.0 * tol, period_tol)
                        if not off_freq:
                            # follow a frequency that drifts (airspeed, load): a slow mean
                            lco_f[tr] += 0.2 * (f - lco_f[tr])
                        pkc = pk / lco_gain[tr]  # in g at the LCO frequency
                        quiet = pkc < end_fraction * lco_amp[tr] or pk < k_sigma * 0.5 * lco_bg[tr]
                        if quiet or off_freq:
                            lco_quiet[tr] += 1
                        else:
                            lco_quiet[tr] = 0
                        if lco_quiet[tr] >= end_cycles:
                            if nr < cap:
                                ri[nr, 0], ri[nr, 1], ri[nr, 2], ri[nr, 3], ri[nr, 4] = \
                                    END, tr, tc, STOPPED, lco_onset[tr]
                                rf[nr, 0], rf[nr, 1] = lco_f[tr], lco_peak[tr]
                                nr += 1
                            in_lco[tr] = False
                            cyc_n[tr] = 0
                        else:
                            if pkc > lco_peak[tr]:
                                lco_peak[tr] = pkc
                            if pkc > lco_amp[tr] * growth_factor * lco_growth[tr]:
                                lco_growth[tr] *= growth_factor
                                if nr < cap:
                                    ri[nr, 0], ri[nr, 1], ri[nr, 2] = GROWTH, tr, tc
                                    rf[nr, 0], rf[nr, 1] = pkc, f
                                    nr += 1
                    elif cyc_n[tr] >= M:
                        # strict: the last M cycles, every period within tol (a divergent
                        # oscillation, or an LCO where the band's random response is short-
                        # lived); relaxed: every period within period_tol over as many
                        # cycles as the coherence test asks (at least M2)
                        # in a wide band several modes share the crossings: the coherence
                        # at the oscillation's frequency is not measurable there, and the
                        # conservative default is used
                        # the latest cycles' mean peak (never ring entries from before a reset)
                        n_a = min(M2, cyc_n[tr])
                        a_now = 0.0
                        for k in range(n_a):
                            a_now += cyc_peak[tr, (cyc_head[tr] - 1 - k) % K]
                        a_now /= n_a
                        line = False
                        if coh_times > 0 and own_coh[tr] and cyc_n[tr] >= M2:
                            t_run0 = cyc_t0[tr, (cyc_head[tr] - M2) % K]
                            for k in range(M2):
                                q = (cyc_head[tr] - M2 + k) % K
                                periods[k] = (cyc_t1[tr, q] - cyc_t0[tr, q]) / 1e9
                            # the mean frequency of the cycles (a hole's settling leaves
                            # some out, so the run's span would read it low)
                            f_run = M2 / periods[:M2].sum()
                            # the run and its build-up stay out of the background it is
                            # judged against
                            run_s = (ti - t_run0) / 1e9 + LINE_BUILD_UP_S
                            if excess_min > 0:
                                line = _alone_verdict(
                                    tr, f_run, a_now, run_s, col, band_idx, band_lo, band_hi,
                                    fcs, own_coh, lg_p, lg_w, ready_w, sh_p, sh_ok, sos, fs,
                                    excess_min, regime_max, lp_ring, lp_skip, lp_head, lp_n,
                                    lp_delay, floor_ratio, True) == 1
                            if not line:
                                # the oscillation already declared on another track (another
                                # channel, a neighbouring band): the evidence was the
                                # oscillation's, and this track sees the same one
                                for t2 in range(T):
                                    if t2 != tr and in_lco[t2] and \
                                            abs(f_run / lco_f[t2] - 1.0) < 0.05:
                                        line = True
                                        break
                            if not line and lock_tol > 0:
                                line = _locked_harmonic(
                                    tr, f_run, a_now, t_run0, run_s, col, own_coh, cyc_t0,
                                    cyc_t1, cyc_peak, cyc_n, cyc_head, sos, fs, fcs, lg_p,
                                    lg_w, ready_w, lp_ring, lp_skip, lp_head, lp_n, lp_delay,
                                    lock_tol, 2.0 * env_cv, harm_excess, M2, harm_r,
                                    band_idx, sh_p, sh_ok)
                        if line:
                            # a line standing alone: no run of coherence times is needed
                            n_coh = 1e-9  # > 0: still the evidence test, not the legacy rules
                        else:
                            n_coh = coh_times * (coherence_cycles(tr, s_re, s_im, s_w, s_e, s_n,
                                                                  coh_ready, coh_default, a_now,
                                                                  coh_ratio)
                                                 if own_coh[tr] else coh_default)
                        n_req = min(max_run, max(M2, int(math.ceil(n_coh))))
                        # divergence (growth at every cycle) is watched in the wide band
                        # only: narrow-band random response rises steadily out of each fade
                        n_div = M if (div_track[tr] or coh_times <= 0) else max_run + 1
                        for n_use, ptol, div in ((n_div, tol, True),
                                                 (n_req, period_tol, False)):
                            if cyc_n[tr] < n_use:
                                continue
                            res, q0 = _qualify_last(n_use, tr, cyc_t0, cyc_t1, cyc_peak,
                                                    cyc_bg, cyc_head, periods, peaks, ptol,
                                                    tol, band_lo, band_hi, growth_factor,
                                                    div, k_sigma, abs_limit, min_amp,
                                                    env_cv, sos, fs, n_coh)
                            if res[0] and own_coh[tr] and _harmonic(
                                    tr, res[1], res[2], n_use, col, cyc_t0, cyc_t1, cyc_peak,
                                    cyc_n, cyc_head, period_tol, sos, fs, in_lco, lco_f):
                                continue  # the fundamental's track declares it
                            if res[0] and res[6] and coh_times > 0 and div_excess > 0:
                                grown = _grows_alone(tr, res[1], res[2],
                                                     (ti - cyc_t0[tr, q0]) / 1e9
                                                     + LINE_BUILD_UP_S, col, band_idx,
                                                     band_lo, band_hi, fcs, own_coh, lg_p,
                                                     lg_w, ready_w, sh_p, sh_ok, sos, fs,
                                                     div_excess, regime_max, lp_ring,
                                                     lp_skip, lp_head, lp_n, lp_delay,
                                                     floor_ratio)
                                if grown == 0:
                                    continue  # random response rising out of a fade
                                # (at most the ring: cyc_n never counts more)
                                n_long = min(int(math.ceil(coh_default)), K)
                                if grown == 2 and n_long > n_use:
                                    # out of the sensor's floor: the growth must outlast
                                    # the coherence of a 1 % mode's random response
                                    if cyc_n[tr] < n_long:
                                        continue
                                    res, q0 = _qualify_last(
                                        n_long, tr, cyc_t0, cyc_t1, cyc_peak, cyc_bg,
                                        cyc_head, periods, peaks, ptol, tol, band_lo,
                                        band_hi, growth_factor, True, k_sigma, abs_limit,
                                        min_amp, env_cv, sos, fs, n_coh)
                                    if not (res[0] and res[6]):
                                        continue
                            if res[0] and not _excited(exc, ring_ns, cyc_t0[tr, q0], tc):
                                _, f, amp, background, sf, sa, divergent, gn = res
                                lco_gain[tr] = gn
                                onset = cyc_t0[tr, q0]
                                in_lco[tr] = True
                                lco_onset[tr] = onset
                                lco_f[tr], lco_amp[tr], lco_bg[tr] = f, amp, background
                                lco_peak[tr] = amp
                                lco_growth[tr] = 1.0
                                lco_quiet[tr] = 0
                                if nr < cap:
                                    ri[nr, 0], ri[nr, 1], ri[nr, 2], ri[nr, 3] = \
                                        ONSET, tr, onset, tc
                                    rf[nr, 0], rf[nr, 1], rf[nr, 2] = f, amp, background
                                    rf[nr, 3], rf[nr, 4] = sf, sa
                                    rf[nr, 5] = 1.0 if divergent else 0.0
                                    nr += 1
                                break
                last_up[tr] = tc
                has_up[tr] = True
                peak[tr] = 0.0
                bg_at_up[tr] = prev_bg[tr]
            ay = abs(y)
            if ay > peak[tr]:
                peak[tr] = ay
            has_prev[tr] = True
            prev_t[tr] = ti
            prev_y[tr] = y
            prev_bg[tr] = bg
    return ri[:nr], rf[:nr]
