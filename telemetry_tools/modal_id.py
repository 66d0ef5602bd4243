"""Modal identification functions (pure): covariance-driven stochastic subspace
identification, damped-sine fits of free decays, uncertainty laws, flutter margin.

* :func:`ssi_cov` - Peeters & De Roeck (1999): output correlations, block Toeplitz matrix,
  SVD, shift invariance of the observability matrix; poles kept where they are stable
  across model orders.
* :func:`au_uncertainty` - Au's uncertainty law for ambient identification (Au 2014, the
  leading terms): c.o.v.(zeta) ~ 1 / sqrt(2 pi zeta f T), c.o.v.(f) ~ sqrt(zeta / (2 pi f T)).
* :func:`fit_ambient_mode` - frequency-domain maximum likelihood of one mode from ambient
  response (the single-mode, single-channel Bayesian FFT of Au 2011): the FFT ordinates
  in a band around the mode are independent exponential variables whose mean is the
  modal PSD plus flat noise; it attains Au's law, which SSI-cov alone does not.
* :func:`fit_decay` - least-squares damped sine; standard deviations from the Cramer-Rao
  bound (Gauss-Newton information at the optimum, noise variance from the residual).
* :func:`flutter_margin` - Zimmerman & Weissenburger (1964) flutter margin of two coupled
  modes; it falls to zero at flutter and is close to quadratic in dynamic pressure.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import signal
from scipy.optimize import least_squares

__all__ = ["Pole", "ssi_cov", "au_uncertainty", "AmbientFit", "fit_ambient_mode", "DecayFit",
           "fit_decay", "fit_decay_modes", "flutter_margin"]


@dataclass(frozen=True)
class Pole:
    """A physical pole: frequency (Hz) and damping ratio."""

    frequency_hz: float
    damping_ratio: float


def _correlations(y: np.ndarray, n_lags: int) -> np.ndarray:
    N = y.shape[0]
    return np.array([(y[k:].T @ y[:N - k]) / (N - k) for k in range(n_lags + 1)])


def ssi_cov(y: np.ndarray, fs: float, block_rows: int = 20, orders=(8, 10, 12, 14, 16),
            f_range=(0.5, None), tol_f: float = 0.01, tol_z: float = 0.1) -> list[Pole]:
    """Poles of the output-only data ``y`` (samples x channels) sampled at ``fs``.

    A pole is kept when a pole within ``tol_f`` in frequency and ``tol_z`` (relative) in
    damping appears at the next model order too (a stabilisation diagram); the returned
    frequency and damping are the medians over the orders where it appears.
    """
    y = np.asarray(y, dtype=float)
    if y.ndim == 1:
        y = y[:, None]
    y = y - y.mean(axis=0)
    r = y.shape[1]
    i = block_rows
    R = _correlations(y, 2 * i)
    # T[a, b] = R[i + a - b] for block rows a, block columns b
    T = np.block([[R[i + a - b] for b in range(i)] for a in range(i)])
    U, S, _ = np.linalg.svd(T)
    f_hi = f_range[1] or 0.45 * fs
    per_order: list[list[Pole]] = []
    for n in orders:
        if n > len(S):
            break
        O = U[:, :n] * np.sqrt(S[:n])
        A = np.linalg.lstsq(O[:-r], O[r:], rcond=None)[0]
        lam_d = np.linalg.eigvals(A)
        poles = []
        for ld in lam_d[lam_d.imag > 0]:
            lam = np.log(ld) * fs
            f = abs(lam) / (2 * math.pi)
            z = -lam.real / abs(lam)
            if f_range[0] <= f <= f_hi and 0 < z < 0.5:
                poles.append(Pole(float(f), float(z)))
        per_order.append(poles)
    stable: list[list[Pole]] = []
    for a, b in zip(per_order[:-1], per_order[1:]):
        for p in a:
            if any(abs(q.frequency_hz / p.frequency_hz - 1) < tol_f and
                   abs(q.damping_ratio / p.damping_ratio - 1) < tol_z for q in b):
                for group in stable:
                    if abs(group[0].frequency_hz / p.frequency_hz - 1) < tol_f:
                        group.append(p)
                        break
                else:
                    stable.append([p])
    out = [Pole(float(np.median([p.frequency_hz for p in g])),
                float(np.median([p.damping_ratio for p in g]))) for g in stable]
    return sorted(out, key=lambda p: p.frequency_hz)


def au_uncertainty(frequency_hz: float, damping_ratio: float, duration_s: float
                   ) -> tuple[float, float]:
    """Standard deviations (frequency in Hz, damping ratio) that Au's uncertainty law gives
    for ambient identification from ``duration_s`` of data (leading terms, high SNR)."""
    n_cycles = 2 * math.pi * damping_ratio * frequency_hz * duration_s
    if n_cycles <= 0:
        return math.inf, math.inf
    cov_z = 1.0 / math.sqrt(n_cycles)
    cov_f = math.sqrt(damping_ratio / (2 * math.pi * frequency_hz * duration_s))
    return frequency_hz * cov_f, damping_ratio * cov_z


@dataclass(frozen=True)
class AmbientFit:
    """One mode identified from ambient response.

    ``sigma_*`` are the standard deviations of the fit (the inverse Fisher information of
    the band used, scaled by the residuals' dispersion and widened by the noise floor's
    model uncertainty; see :func:`fit_ambient_mode`); ``sigma_*_au`` are Au's uncertainty
    law, their limit for a wide band, reported for test planning.
    """

    frequency_hz: float
    damping_ratio: float
    psd_modal: float
    psd_noise: float
    sigma_frequency_hz: float
    sigma_damping_ratio: float
    sigma_frequency_au_hz: float
    sigma_damping_au: float
    duration_s: float
    band_hz: tuple[float, float]


def _modal_psd(f, f0, z, response):
    r2 = (f / f0) ** 2
    d = 1.0 / ((1 - r2) ** 2 + 4 * z * z * r2)
    return d * r2 * r2 if response == "acceleration" else d


def _whittle_mean(p, fk, response):
    # p = (f0, zeta, log S, log Se, gamma): forcing PSD ~ (f/f0)^gamma across the band
    return math.exp(p[2]) * (fk / p[0]) ** p[4] * _modal_psd(fk, p[0], p[1], response) \
        + math.exp(p[3])


def _whittle_nll(p, fk, Sk, response):
    if p[0] <= 0 or not 1e-4 < p[1] < 0.5:
        return math.inf
    E = _whittle_mean(p, fk, response)
    return float(np.sum(np.log(E) + Sk / E))


def _whittle_grad(p, fk, response, free):
    """Mean and its derivatives with respect to the parameters ``free`` (indices into p)."""
    E = _whittle_mean(p, fk, response)
    G = np.empty((5, len(fk)))
    G[3] = math.exp(p[3])
    G[2] = E - G[3]
    for i, h in ((0, 1e-6 * p[0]), (1, 1e-6 * max(p[1], 1e-3))):
        d = np.zeros(len(p))
        d[i] = h
        G[i] = (_whittle_mean(p + d, fk, response) - _whittle_mean(p - d, fk, response)) / (2 * h)
    G[4] = G[2] * np.log(fk / p[0])
    return E, G[free]


def _score(p, free, fk, Sk, response, floor):
    """Fisher scoring of the Whittle likelihood over the parameters ``free``, from ``p``;
    the noise floor (p[3]) is held at or above ``floor``. Returns (p, nll)."""
    nll = _whittle_nll(p, fk, Sk, response)
    for _it in range(60):
        E, G = _whittle_grad(p, fk, response, free)
        W = G / E
        info = W @ W.T
        grad = W @ (Sk / E - 1.0)  # d log-likelihood / d p
        step = np.linalg.lstsq(info, grad, rcond=1e-12)[0]
        # trust region: a fraction of the half-power width, a factor e^2 in the levels
        lim = np.array([0.5 * p[1] * p[0], 0.5 * p[1], 2.0, 2.0, 1.0])[free]
        step *= min(1.0, float(np.min(lim / np.maximum(np.abs(step), 1e-300))))
        lam = 1.0
        while lam > 1e-4:
            trial = p.copy()
            trial[free] += lam * step
            # a noise floor far below the data carries no information: hold it there
            trial[3] = max(trial[3], floor)
            val = _whittle_nll(trial, fk, Sk, response)
            if val <= nll:
                break
            lam *= 0.5
        else:
            break
        converged = nll - val < 1e-9 * max(abs(nll), 1.0)
        p, nll = trial, val
        if converged:
            break
    return p, nll


def fit_ambient_mode(x: np.ndarray, fs: float, f_guess: float, z_guess: float,
                     band_hz: tuple[float, float] | None = None, kappa: float = 20.0,
                     response: str = "acceleration", coloured: bool = False
                     ) -> AmbientFit | None:
    """Most probable frequency and damping of one well-separated mode in ``x``.

    The FFT ordinates in the band are independent exponential variables with mean
    ``S * D(f; f0, zeta) + Se`` (modal response to locally white forcing plus flat noise;
    with ``coloured``, ``S (f/f0)^gamma D + Se``: forcing whose PSD slopes across the band,
    as gust forcing does);
    the likelihood is maximised by Fisher scoring, whose information matrix also gives the
    standard deviations. Those are widened by the distance to a fit with no floor, as far
    as the data support that fit as well (Akaike weights): in a narrow band floor and skirt
    trade off, and the information of one model does not show it.

    Parameters
    ----------
    x : array
        Ambient response of one channel (uniformly sampled at ``fs``; no gap inside).
    f_guess, z_guess : float
        Starting values (for example a pole from :func:`ssi_cov`).
    band_hz : (float, float), optional
        Limits the fitted band (neighbouring modes must stay outside it).
    kappa : float
        Half-width of the fitted band in units of ``zeta * f``: the uncertainty approaches
        Au's law as it grows (about 1.5x the law at 8, 1.1x at 30).
    response : {"acceleration", "displacement"}
        What ``x`` measures, for the shape of the modal PSD under white forcing.
    coloured : bool
        Fit the slope ``gamma`` of the forcing PSD too. Turbulence forcing falls with
        frequency; over a wide band a white-forcing model then biases frequency and damping
        low. It costs a little variance when the forcing is white.

    Returns
    -------
    AmbientFit or None
        ``None`` when the band holds too few FFT ordinates or the fit does not converge
        inside it.
    """
    if response not in ("acceleration", "displacement"):
        raise ValueError(f"response={response!r}: use 'acceleration' or 'displacement'")
    x = np.asarray(x, dtype=float)
    n = len(x)
    T = n / fs
    F = np.fft.rfft(x - x.mean())
    S = (np.abs(F) ** 2) / (n * fs)
    f = np.fft.rfftfreq(n, 1 / fs)
    p = np.array([float(f_guess), float(np.clip(z_guess, 0.002, 0.2)), 0.0, 0.0, 0.0])
    free = [0, 1, 2, 3] + [4] * coloured
    for _ in range(2):  # the band follows the estimate once
        lo, hi = p[0] * (1 - kappa * p[1]), p[0] * (1 + kappa * p[1])
        if band_hz is not None:
            lo, hi = max(lo, band_hz[0]), min(hi, band_hz[1])
        sel = (f >= max(lo, f[1])) & (f <= hi)
        if sel.sum() < 8:
            return None
        fk, Sk = f[sel], S[sel]
        # linear start for the levels: peak height and the band's lower quantile
        shape = _modal_psd(fk, p[0], p[1], response)
        p[3] = math.log(max(float(np.quantile(Sk, 0.1)), 1e-300))
        p[2] = math.log(max(float(np.max(Sk) - np.exp(p[3])) / float(np.max(shape)), 1e-300))
        floor = math.log(max(float(np.median(Sk)), 1e-300)) - 20.0
        p, nll = _score(p, free, fk, Sk, response, floor)
        if not (np.isfinite(nll) and fk[0] <= p[0] <= fk[-1]):
            return None
    # The noise floor sits on a boundary (it cannot be negative) and, in a band only a few
    # half-power widths wide, cannot be told from the mode's skirts: where the data hold no
    # floor its estimate piles up against zero, takes some of the skirt, and the damping
    # comes out low (at zeta = 4.6 % in +-15 % of f: 9 % at 30 s, 6.5 % at 120 s; the
    # Fisher sigma of the one model does not show it); with no floor in the model the
    # damping comes out high wherever there is one. The estimate stays that of the fit
    # with the floor left free (low: the safe side for flutter). Its standard deviation
    # adds the model uncertainty, as the unconditional variance of Buckland, Burnham &
    # Augustin (1997) does, with Akaike weights (quasi-likelihood: scaled by the
    # residuals' dispersion) but centred on the estimate reported: w1 s1 + w0 sqrt(s1^2 +
    # b^2), s1 the fit's own sigma and b the part of its distance d to the fit without a
    # floor that is not sampling noise. So it is never below s1, and grows by b as far as
    # the data support that fit as well.
    E, G = _whittle_grad(p, fk, response, free)
    phi = _dispersion(Sk / E - 1.0)  # of the larger model: the quasi-likelihood scale
    W = G / E
    cov = np.linalg.pinv(W @ W.T, rcond=1e-12) * phi
    sd = np.sqrt(np.maximum(np.diag(cov)[:2], 0.0))
    free0 = [i for i in free if i != 3]
    q = p.copy()
    q[3] = floor
    q, nll_q = _score(q, free0, fk, Sk, response, floor)
    if np.isfinite(nll_q) and fk[0] <= q[0] <= fk[-1]:
        d_qaic = (2.0 * nll_q / phi + 2.0 * len(free0)) - (2.0 * nll / phi + 2.0 * len(free))
        w0 = 1.0 / (1.0 + math.exp(min(0.5 * d_qaic, 700.0)))
        E0, G0 = _whittle_grad(q, fk, response, free0)
        W0 = G0 / E0
        sd0 = np.sqrt(np.maximum(np.diag(np.linalg.pinv(W0 @ W0.T, rcond=1e-12) * phi)[:2], 0))
        # of the distance, only what stands out of the two fits' own sampling difference
        # (variance s1^2 - s0^2 when the smaller model holds, Hausman 1978) is a bias
        bias2 = np.maximum((q[:2] - p[:2]) ** 2 - np.maximum(sd * sd - sd0 * sd0, 0.0), 0.0)
        sd = (1.0 - w0) * sd + w0 * np.sqrt(sd * sd + bias2)
    sf_au, sz_au = au_uncertainty(p[0], p[1], T)
    return AmbientFit(float(p[0]), float(p[1]), float(math.exp(p[2])), float(math.exp(p[3])),
                      float(sd[0]), float(sd[1]), sf_au, sz_au, T, (float(fk[0]), float(fk[-1])))


def _dispersion(r: np.ndarray, max_lag: int = 5) -> float:
    """Quasi-likelihood dispersion of the Whittle residuals ``S/E - 1``: 1 when the FFT
    ordinates are independent exponentials, as for stationary forcing. Forcing whose
    intensity drifts within the window (patchy turbulence) spreads each ordinate's power
    into its neighbours and fattens their tail; the Fisher information then overstates the
    precision by the residuals' variance times their correlation length across bins.
    Never below 1 (the model's own value)."""
    n = len(r)
    if n < 8:
        return 1.0
    # Each factor counts only beyond one standard error of its value under the model
    # (sqrt(8 / n) for the sample variance of Exp(1) - 1, 1 / sqrt(n) for a lag
    # correlation): summing that noise inflated a stationary fit's sigma by ~25 % (the
    # test of Au's law in tests/test_modal_id.py).
    var = float(np.mean(r * r))
    if var < 1.0 + math.sqrt(8.0 / n):
        var = 1.0
    rc = r - r.mean()
    v = float(rc @ rc)
    tau = 1.0
    if v > 0:
        for k in range(1, min(max_lag, n // 4) + 1):
            rho = float(rc[k:] @ rc[:-k]) / v
            if rho <= 1.0 / math.sqrt(n):
                break
            tau += 2.0 * rho
    return max(1.0, var * tau)


@dataclass(frozen=True)
class DecayFit:
    """A damped sine fitted to a free decay, with Cramer-Rao standard deviations."""

    frequency_hz: float
    damping_ratio: float
    amplitude: float
    sigma_frequency_hz: float
    sigma_damping_ratio: float
    noise_rms: float
    #: initial amplitude over the rms of the random response in the mode's band just
    #: before the excitation, or over the fit's residual rms when larger
    ambient_ratio: float = float("nan")


def fit_decay(x: np.ndarray, fs: float, f_guess: float | None = None) -> DecayFit | None:
    """Fit ``A exp(-zeta w t) cos(w sqrt(1 - zeta^2) t + phi) + c`` to ``x``.

    Returns ``None`` when the signal has fewer than three cycles or the fit fails.
    """
    x = np.asarray(x, dtype=float)
    n = len(x)
    t = np.arange(n) / fs
    xc = x - np.mean(x[-max(n // 4, 1):])
    if f_guess is None:
        # spectral peak (zero-padded): noise in the decayed tail would fool zero crossings
        nfft = 1 << int(math.ceil(math.log2(8 * n)))
        spec = np.abs(np.fft.rfft(xc * np.hanning(n), nfft))
        freqs = np.fft.rfftfreq(nfft, 1 / fs)
        spec[freqs < 3 * fs / n] = 0  # fewer than three cycles in the record
        k = int(np.argmax(spec))
        if spec[k] == 0:
            return None
        f_guess = float(freqs[k])
    # damping guess from the decay of the cycle peaks
    per = max(int(fs / f_guess), 2)
    peaks = np.array([np.max(np.abs(xc[k:k + per])) for k in range(0, n - per, per)])
    peaks = peaks[peaks > 0]
    z_guess = 0.02
    if len(peaks) >= 3:
        slope = np.polyfit(np.arange(len(peaks)), np.log(peaks), 1)[0]
        z_guess = float(np.clip(-slope / (2 * math.pi), 1e-3, 0.3))
    A0 = float(np.max(np.abs(xc[:per]))) if n >= per else float(np.max(np.abs(xc)))

    def model(p):
        A, f, z, ph, c = p
        w = 2 * math.pi * f
        return A * np.exp(-z * w * t) * np.cos(w * math.sqrt(max(1 - z * z, 1e-12)) * t + ph) + c

    best = None
    for ph0 in (0.0, math.pi / 2, math.pi, -math.pi / 2):
        try:
            res = least_squares(lambda p: model(p) - x, [A0, f_guess, z_guess, ph0, 0.0],
                                bounds=([0, 0.5 * f_guess, 1e-5, -10, -np.inf],
                                        [np.inf, 2 * f_guess, 0.9, 10, np.inf]),
                                x_scale="jac", method="trf")
        except (ValueError, np.linalg.LinAlgError):
            continue
        if best is None or res.cost < best.cost:
            best = res
    if best is None or not best.success:
        return None
    J = best.jac
    dof = max(n - 5, 1)
    s2 = 2 * best.cost / dof
    try:
        cov = np.linalg.inv(J.T @ J) * s2
    except np.linalg.LinAlgError:
        return None
    A, f, z, _, _ = best.x
    return DecayFit(float(f), float(z), float(A), float(math.sqrt(max(cov[1, 1], 0))),
                    float(math.sqrt(max(cov[2, 2], 0))), float(math.sqrt(s2)))


def fit_decay_modes(x: np.ndarray, fs: float, guesses, bands_hz=None,
                    noise: np.ndarray | None = None,
                    min_ambient_ratio: float = 10.0) -> list[DecayFit | None]:
    """Fit damped sines, one per mode and common to every channel, to a free decay.

    Variable projection: the frequencies and damping ratios are the nonlinear unknowns;
    each channel's amplitudes, phases and offset are solved linearly inside the residual,
    so several channels (which see the modes in different proportions) sharpen the poles
    without adding unknowns to the search.

    Parameters
    ----------
    x : array, (samples,) or (samples, channels)
        The decay, uniformly sampled at ``fs``.
    guesses : sequence of (frequency_hz, damping_ratio)
        Starting values, one per mode (for example the latest ambient estimates).
    bands_hz : sequence of (float, float), optional
        Frequency limits per mode (default: 0.7-1.4 times the guess).
    noise : array, (samples, channels), optional
        Response of the same channels just before the excitation (ambient). In turbulence
        the noise under a decay is the modes' own random response, part of which the fit
        absorbs, so the residual understates it; its level near each mode is then taken
        from this record (periodograms of the decay's length, averaged), when larger.

    Returns
    -------
    list of DecayFit or None
        Per mode; ``None`` where the fit ended on a limit (the mode is not in the decay).
        Standard deviations: the Cramér–Rao bound of the projected problem, with the
        residual's spectral level near each mode as the noise level (the residual is rarely
        white: turbulence goes on exciting the modes during a decay; for white noise this
        is the residual variance), or that of ``noise`` if larger. ``amplitude`` is on the channel where the mode is largest
        (the unit of ``x``).
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    n, n_ch = x.shape
    t = np.arange(n) / fs
    m = len(guesses)
    if m == 0 or n < 6 * m + 1:
        return [None] * m
    bands = list(bands_hz) if bands_hz is not None else [(0.7 * f, 1.4 * f) for f, _ in guesses]
    scale = np.std(x, axis=0)
    scale[scale == 0] = 1.0
    X = x / scale  # every channel weighs the same

    def basis(th):
        cols = []
        for k in range(m):
            f, z = th[2 * k], th[2 * k + 1]
            w = 2 * math.pi * f
            env = np.exp(-z * w * t)
            wd = w * math.sqrt(max(1 - z * z, 1e-12))
            cols += [env * np.cos(wd * t), env * np.sin(wd * t)]
        return np.column_stack(cols + [np.ones(n)])

    def resid(th):
        B = basis(th)
        coef = np.linalg.lstsq(B, X, rcond=None)[0]
        return (X - B @ coef).ravel()

    th0, lo, hi = [], [], []
    for k, (f, z) in enumerate(guesses):
        th0 += [float(np.clip(f, bands[k][0] * 1.001, bands[k][1] * 0.999)),
                float(np.clip(z, 2e-3, 0.6))]
        lo += [bands[k][0], 1e-4]
        hi += [bands[k][1], 0.9]
    try:
        res = least_squares(resid, th0, bounds=(lo, hi), x_scale="jac", method="trf")
    except (ValueError, np.linalg.LinAlgError):
        return [None] * m
    B = basis(res.x)
    coef = np.linalg.lstsq(B, X, rcond=None)[0]
    R = X - B @ coef
    dof = max(n * n_ch - 2 * m - (2 * m + 1) * n_ch, 1)
    s2 = float(np.sum(R * R)) / dof
    cov = np.linalg.pinv(res.jac.T @ res.jac, rcond=1e-12)
    nfft = 1 << int(math.ceil(math.log2(4 * n)))
    per = np.mean(np.abs(np.fft.rfft(R - R.mean(axis=0), nfft, axis=0)) ** 2, axis=1) / n
    fr = np.fft.rfftfreq(nfft, 1 / fs)
    per_amb = None
    if noise is not None:
        z_ = np.asarray(noise, dtype=float).reshape(len(noise), -1)
        if z_.shape[1] == n_ch and len(z_) >= n:
            z_ = z_ / scale
            segs = [z_[i:i + n] - z_[i:i + n].mean(axis=0) for i in range(0, len(z_) - n + 1,
                                                                            max(n // 2, 1))]
            per_amb = np.mean([np.mean(np.abs(np.fft.rfft(g, nfft, axis=0)) ** 2, axis=1) / n
                               for g in segs], axis=0)
    band_rms = None
    if per_amb is not None:
        z_all = np.asarray(noise, dtype=float).reshape(len(noise), -1)
        band_rms = []
        for lo_k, hi_k in bands:
            hi_k = min(hi_k, 0.45 * fs)
            if not 0 < lo_k < hi_k:
                band_rms.append(None)
                continue
            sos = signal.butter(4, (lo_k, hi_k), btype="bandpass", fs=fs, output="sos")
            yb = signal.sosfiltfilt(sos, z_all - z_all.mean(axis=0), axis=0)
            band_rms.append(np.sqrt(np.mean(yb ** 2, axis=0)))
    out: list[DecayFit | None] = []
    for k in range(m):
        f, z = res.x[2 * k], res.x[2 * k + 1]
        amp = np.hypot(coef[2 * k], coef[2 * k + 1]) * scale
        on_limit = (f <= bands[k][0] * 1.0001 or f >= bands[k][1] * 0.9999 or z >= 0.89
                    or z <= 1.1e-4)
        half = max(2.0 * z * f, 2.0 * fs / n)
        near = (fr >= f - half) & (fr <= f + half)
        s2k = max(s2, float(np.mean(per[near]))) if near.any() else s2
        if per_amb is not None and near.any():
            s2k = max(s2k, float(np.mean(per_amb[near])))
        sf = math.sqrt(max(cov[2 * k, 2 * k] * s2k, 0))
        sz = math.sqrt(max(cov[2 * k + 1, 2 * k + 1] * s2k, 0))
        j = int(np.argmax(amp))
        noise_j = math.sqrt(s2) * scale[j]
        if band_rms is not None and band_rms[k] is not None and band_rms[k][j] > 0:
            noise_j = max(noise_j, float(band_rms[k][j]))
        ratio = float(amp[j] / noise_j) if noise_j > 0 else math.inf
        buried = ratio < min_ambient_ratio
        out.append(None if on_limit or not res.success or buried else
                   DecayFit(float(f), float(z), float(amp[j]), sf, sz,
                            float(math.sqrt(s2) * scale[j]), ratio))
    return out


def flutter_margin(f1_hz: float, z1: float, f2_hz: float, z2: float) -> float:
    """Zimmerman-Weissenburger flutter margin of two coupled modes, (rad/s)^4; > 0 stable.

    The two pole pairs ``-beta_i +- i omega_i`` (natural frequency ``f_i``, damping ratio
    ``z_i``) give the quartic ``s^4 + A3 s^3 + A2 s^2 + A1 s + A0``; the margin is its Routh
    stability determinant ``F = A2 (A1/A3) - (A1/A3)^2 - A0``, zero when one pair reaches the
    imaginary axis. For a binary flutter mechanism it is close to quadratic in dynamic
    pressure, which is why its trend predicts the flutter onset better than damping does.
    """
    w1, w2 = 2 * math.pi * f1_hz, 2 * math.pi * f2_hz
    b1, b2 = z1 * w1, z2 * w2
    A3 = 2 * (b1 + b2)
    if A3 <= 0:
        return -math.inf
    A2 = w1 * w1 + w2 * w2 + 4 * b1 * b2
    A1 = 2 * (b1 * w2 * w2 + b2 * w1 * w1)
    A0 = (w1 * w2) ** 2
    r = A1 / A3
    return A2 * r - r * r - A0
