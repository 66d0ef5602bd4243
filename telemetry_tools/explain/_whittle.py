"""Windowed spectral likelihood fits of the model to a recording's random response.

In a window of quiet flight (no excitation) the outputs respond to the unmeasured
turbulence; the model says their cross-spectral matrix is

    S(f) = g^2 H(f) S_w(f) H(f)^H + diag(n_i^2 noise_i^2 / (fs / 2))

with H the transfer from the process-noise inputs, S_w their spectra, ``g`` a turbulence
scale and ``n_i`` the measurement-noise scales (both nuisance). The joint's stiffness and
damping are left free, ``K -> psi K`` and ``c -> c + eta K / omega_j`` (``eta`` a loss
factor at the joint's own mode), and fitted by the Whittle likelihood of the window's
Welch cross-spectra (Whittle 1953; Pintelon & Schoukens 2012, ch. 7, for its use with
averaged spectra). A stiffness that dips near zero load is a freeplay; stiffer and more
damped at low amplitude, a friction (Kerschen et al. 2006, section 3).

Pure numpy and scipy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np
from scipy import optimize, signal

from ..errors import ValidationError
from ._model import Joint, LinearModel
from ._spectra import input_psd

__all__ = ["joint_matrices", "transfer", "auto_spectra", "WindowFit", "fit_window",
           "joint_mode_hz", "joint_mode"]


def joint_matrices(model: LinearModel, p: Mapping[str, float],
                   changes: Mapping[str, tuple[float, float]] | None = None
                   ) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of the explicit form at schedule ``p``, each joint named in
    ``changes`` given ``(dk, dc)`` more stiffness and damping than nominal: its moment
    ``(K + dk) d + (c + dc) d'`` fed back through the joint (to the states' E x' and to
    the outputs that measure it, G x' seeing the new x')."""
    A, B = model.A.at(p), model.B.at(p)
    C, D = model.C.at(p), model.D.at(p)
    m = B.shape[1]
    for j in model.joints:
        dk, dc = (changes or {}).get(j.name, (0.0, 0.0))
        if dk == 0 and dc == 0:
            continue
        row = dk * j.displacement + dc * j.rate
        row_u = np.zeros(m)
        if j.displacement_input is not None:
            row_u = row_u + dk * j.displacement_input
        if j.rate_input is not None:
            row_u = row_u + dc * j.rate_input
        A = A + np.outer(j.feedback, row)
        B = B + np.outer(j.feedback, row_u)
        C = C + np.outer(j.output_feedback, row)
        D = D + np.outer(j.output_feedback, row_u)
    if model.E is not None:
        E = model.E.at(p)
        A, B = np.linalg.solve(E, A), np.linalg.solve(E, B)
    if model.G is not None:
        G = model.G.at(p)
        C, D = C + G @ A, D + G @ B
    return A, B, C, D


def transfer(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray,
             f_hz: np.ndarray) -> np.ndarray:
    """H(j 2 pi f) = C (j w I - A)^-1 B + D at every frequency: (frequencies, outputs,
    inputs)."""
    n = A.shape[0]
    s = 2j * np.pi * np.asarray(f_hz, float)
    M = s[:, None, None] * np.eye(n)[None] - A[None]
    X = np.linalg.solve(M, np.broadcast_to(B, (s.size,) + B.shape))
    return np.einsum("ij,fjk->fik", C, X) + D[None]


def auto_spectra(y: np.ndarray, fs: float, nperseg: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Welch auto-spectra (one-sided, per Hz) of the columns of ``y``: (f, P[f, column],
    number of segments), Hann segments overlapping by half, each detrended (the static
    load drifting through a wind-up turn is not a random response)."""
    y = np.asarray(y, float)
    nperseg = min(int(nperseg), y.shape[0])
    f, P = signal.welch(y, fs=fs, window="hann", nperseg=nperseg, noverlap=nperseg // 2,
                        detrend="linear", axis=0)
    return f, P, 1 + (y.shape[0] - nperseg) // (nperseg - nperseg // 2)


def joint_mode_hz(model: LinearModel, p: Mapping[str, float], joint: Joint) -> float:
    """The frequency of the mode that moves the joint most (its displacement per unit
    modal amplitude, over the mode's own scale): the mode a change of the joint's
    stiffness moves first."""
    A = joint_matrices(model, p)[0]
    w, V = np.linalg.eig(A)
    osc = w.imag > 1e-6
    if not np.any(osc):
        raise ValidationError(f"model {model.name!r}: no oscillatory mode at {dict(p)}")
    part = np.abs(joint.displacement @ V[:, osc]) / np.linalg.norm(V[:, osc], axis=0)
    return float(w[osc][np.argmax(part)].imag / (2 * np.pi))


def joint_mode(model: LinearModel, p: Mapping[str, float], joint: Joint, psi: float = 1.0,
               eta: float = 0.0) -> tuple[float, float]:
    """Frequency (Hz) and damping ratio of the mode that moves ``joint`` most, with the
    joint's stiffness ``psi`` times nominal and an added loss factor ``eta`` at the nominal
    joint mode (the change :func:`fit_window` fits): the modal frequency and damping a
    window's fit implies, against the model's (psi 1, eta 0). NaN where the changed model
    has no oscillatory mode or the change is not finite."""
    if not (math.isfinite(psi) and math.isfinite(eta) and psi > 0):
        return float("nan"), float("nan")
    w_j = 2 * np.pi * joint_mode_hz(model, p, joint)
    K = joint.stiffness
    A = joint_matrices(model, p, {joint.name: ((psi - 1.0) * K, eta * K / w_j)})[0]
    w, V = np.linalg.eig(A)
    osc = w.imag > 1e-6
    if not np.any(osc):
        return float("nan"), float("nan")
    part = np.abs(joint.displacement @ V[:, osc]) / np.linalg.norm(V[:, osc], axis=0)
    lam = w[osc][np.argmax(part)]
    # the damped frequency (where the spectrum peaks) and the damping ratio
    return float(lam.imag / (2 * np.pi)), float(-lam.real / abs(lam))


@dataclass(frozen=True, eq=False)  # holds arrays
class WindowFit:
    """The Whittle fit of one window: the joint's stiffness ratio ``psi`` (fitted over
    nominal) and added loss factor ``eta``, each with a standard error from the
    likelihood's curvature; the nuisance turbulence scale and noise scales; the negative
    log-likelihoods at the fit and with the joint nominal (``nll_nominal``, turbulence and
    noise scales refitted), so ``2 (nll_nominal - nll)`` is the likelihood-ratio statistic
    of a changed joint."""

    t_start_ns: int
    t_end_ns: int
    psi: float
    psi_se: float
    eta: float
    eta_se: float
    gust_scale: float
    noise_scale: tuple[float, ...]
    nll: float
    nll_nominal: float
    n_segments: int
    n_frequencies: int
    joint_mode_hz: float
    f_hz: np.ndarray | None = None  # the fitted frequencies
    ratio: np.ndarray | None = None  # (f, outputs fitted): measured over fitted spectrum


def fit_window(model: LinearModel, p: Mapping[str, float], y: np.ndarray, fs: float,
               joint: str, band_hz: tuple[float, float], outputs: Sequence[int],
               *, nperseg: int, t_range_ns: tuple[int, int] = (0, 0),
               fit_joint: bool = True, at: tuple[float, float] | None = None) -> WindowFit:
    """Fit one window ``y`` (samples x all the model's outputs, model units) at schedule
    ``p``: the joint's stiffness ratio and loss factor free, with the turbulence and
    measurement-noise scales (see the module docstring); with ``at = (psi, eta)`` the
    joint is held there instead (a fitted law's linearisation) and only the scales are
    refitted.

    The likelihood is that of each output's auto-spectrum, summed (a composite
    likelihood). The full cross-spectral one is nearly singular where one gust drives every
    output: a relative phase between channels a fraction of a sample wrong (a recorder's
    sample-and-hold, a sensor's own filter) then outweighs any change of the joint. The
    standard errors treat the outputs as independent and are too small by up to the
    square root of their number; the decisions are calibrated on controls."""
    j = next((x for x in model.joints if x.name == joint), None)
    if j is None:
        raise ValidationError(f"model {model.name!r} has no joint {joint!r}; its joints are "
                              f"{[x.name for x in model.joints]}")
    if not model.noise:
        raise ValidationError(f"model {model.name!r} has no [[noise]]: a random response "
                              "cannot be compared without the spectrum that drives it")
    outs = list(outputs)
    f, pa, nseg = auto_spectra(y[:, outs], fs, nperseg)
    band = (f >= band_hz[0]) & (f <= band_hz[1])
    f, pa = f[band], pa[band]
    idx = [model.input_index(w.input) for w in model.noise]
    # A Welch estimate is the spectrum seen through its taper's window (a lightly damped
    # mode's peak is widened and lowered by it): the model's spectrum is put through the
    # same window before it is compared (the debiased Whittle likelihood of Sykulski et
    # al. 2019, Biometrika 106, 251-266).
    kern, nu = _taper_kernel(f, fs, min(int(nperseg), y.shape[0]))
    Sw = np.column_stack([input_psd(w, nu, p) for w in model.noise])
    noise = np.array([model.outputs[k].noise_rms / model.outputs[k].scale for k in outs])
    floor = noise**2 / (fs / 2)
    # a floor for an output the model says is noiseless: a millionth of its own spectrum
    floor = np.where(floor > 0, floor, 1e-6 * pa.mean(0) + 1e-300)
    f_j = joint_mode_hz(model, p, j)
    K = j.stiffness
    w_j = 2 * np.pi * f_j

    cache: dict = {}

    def response(log_psi: float, eta: float):
        """Each output's auto-spectrum under unit turbulence, seen through the taper, for
        the joint at (psi, eta); None where the model is unstable. Cached: the curvature
        and the nuisance refits come back to the same points."""
        key = (float(log_psi), float(eta))
        if key not in cache:
            dk = (np.exp(log_psi) - 1.0) * K
            dc = eta * K / w_j
            A, B, C, D = joint_matrices(model, p, {j.name: (dk, dc)})
            if np.max(np.linalg.eigvals(A).real) >= 0:
                cache[key] = None
            else:
                H = transfer(A, B[:, idx], C[outs], D[outs][:, idx], nu)  # (nu, o, k)
                cache[key] = kern @ np.einsum("fik,fk->fi", np.abs(H) ** 2, Sw)
            if len(cache) > 256:
                cache.pop(next(iter(cache)))
        return cache[key]

    n_out = len(outs)

    def nuisance(R: np.ndarray) -> tuple[float, np.ndarray]:
        """The best turbulence and noise scales for response spectra ``R``: the noise
        scale of each output is a one-dimensional problem once the turbulence scale is
        set, so both are found by bounded scalar searches (well conditioned, unlike a
        joint quasi-Newton step on this sharply peaked likelihood)."""
        def per_output(log_g: float, i: int) -> tuple[float, float]:
            Ri, Fi, Pi = R[:, i] * np.exp(2 * log_g), floor[i], pa[:, i]

            def f(log_n):
                Si = Ri + Fi * np.exp(2 * log_n)
                return float(np.sum(np.log(Si) + Pi / Si))

            r = optimize.minimize_scalar(f, bounds=(-5, 8), method="bounded",
                                         options={"xatol": 1e-4})
            return float(r.fun), float(r.x)

        def total(log_g: float) -> float:
            return sum(per_output(log_g, i)[0] for i in range(n_out))

        rg = optimize.minimize_scalar(total, bounds=(-3, 3), method="bounded",
                                      options={"xatol": 1e-4})
        log_g = float(rg.x)
        log_n = [per_output(log_g, i)[1] for i in range(n_out)]
        return nseg * float(rg.fun), np.concatenate([[log_g], log_n])

    held: dict = {}

    def profile(lp_eta) -> float:
        """The likelihood at the joint's (log psi, eta), the turbulence scale refitted and
        the noise scales held at the nominal joint's (the noise floors hardly depend on
        the joint; all of them are refitted at the optimum)."""
        lp, eta = float(lp_eta[0]), float(lp_eta[1])
        if not (-6 <= lp <= 1.5 and -0.2 <= eta <= 2.0):
            return 1e300
        R = response(lp, eta)
        if R is None:
            return 1e300
        N = floor * np.exp(2 * held["log_n"])

        def f(log_g):
            S = R * np.exp(2 * log_g) + N
            return float(np.sum(np.log(S) + pa / S))

        r = optimize.minimize_scalar(f, bounds=(-3, 3), method="bounded",
                                     options={"xatol": 1e-5})
        return nseg * float(r.fun)

    nominal_fun, nominal_nuis = nuisance(response(0.0, 0.0))
    held["log_n"] = nominal_nuis[1:]
    if at is not None:
        # the joint held at (psi, eta) (a fitted law's linearisation): only the nuisance
        # scales refitted, and nll is the likelihood there
        lp_eta = np.array([math.log(max(float(at[0]), 1e-6)), float(at[1])])
        R_at = response(*lp_eta)
        if R_at is None:
            return WindowFit(int(t_range_ns[0]), int(t_range_ns[1]), float(at[0]),
                             float("inf"), float(at[1]), float("inf"), float("nan"), (),
                             float("inf"), nominal_fun, nseg, int(f.size), f_j)
        fun, nuis = nuisance(R_at)
        se = np.array([np.inf, np.inf])
    elif fit_joint:
        # A freeplay can take most of the stiffness: the profile is scanned along the
        # stiffness first, and walked from its best point by Nelder-Mead (the likelihood
        # is so sharply peaked that a quasi-Newton first step overshoots into instability)
        scan = [(profile((lp, eta)), lp, eta)
                for lp in np.log([0.03, 0.1, 0.2, 0.35, 0.5, 0.7, 0.85, 1.0, 1.2, 1.5])
                for eta in (0.0, 0.3)]
        _, lp, eta = min(scan)
        simplex = np.array([[lp, eta], [lp + 0.05, eta], [lp, eta + 0.03]])
        best = optimize.minimize(profile, np.array([lp, eta]), method="Nelder-Mead",
                                 options={"initial_simplex": simplex, "xatol": 1e-4,
                                          "fatol": 1e-3, "maxfev": 400})
        lp_eta = best.x
        fun, nuis = nuisance(response(*lp_eta))
        if fun > nominal_fun:  # never worse than the nominal joint
            lp_eta, fun, nuis = np.zeros(2), nominal_fun, nominal_nuis
        se = _curvature_se(profile, lp_eta, (0, 1))
    else:
        lp_eta, fun, nuis = np.zeros(2), nominal_fun, nominal_nuis
        se = np.array([np.inf, np.inf])
    theta = np.concatenate([lp_eta, nuis])
    psi = float(np.exp(theta[0]))
    R = response(theta[0], theta[1])
    S = R * np.exp(2 * theta[2]) + floor * np.exp(2 * theta[3:])
    return WindowFit(int(t_range_ns[0]), int(t_range_ns[1]), psi, float(psi * se[0]),
                     float(theta[1]), float(se[1]), float(np.exp(theta[2])),
                     tuple(float(x) for x in np.exp(theta[3:])), fun, nominal_fun, nseg,
                     int(f.size), f_j, f, pa / S)


def _taper_kernel(f: np.ndarray, fs: float, nperseg: int, oversample: int = 2,
                  reach_bins: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(kernel[k, j], nu[j]): the expected Welch estimate at ``f[k]`` is sum_j kernel[k, j]
    S(nu[j]) for a smooth one-sided spectrum S, the Hann taper's spectral window
    |W(f - nu)|^2 / (fs sum w^2) on a grid ``oversample`` times finer than the bins,
    ``reach_bins`` bins either side (rows normalised to 1 for the truncated tails)."""
    df = fs / nperseg
    step = df / oversample
    # the fine grid on multiples of the step, so every offset f - nu is one too
    j0 = max(int(np.floor((float(f.min()) - reach_bins * df) / step)), 1)
    j1 = int(np.ceil((float(f.max()) + reach_bins * df) / step))
    nu = np.arange(j0, j1 + 1) * step
    w = signal.get_window("hann", nperseg)
    Wsq = np.abs(np.fft.fft(w, nperseg * oversample)) ** 2  # at offsets m * step
    off = np.rint((f[:, None] - nu[None, :]) / step).astype(np.int64)
    kern = np.where(np.abs(off) <= reach_bins * oversample, Wsq[off % Wsq.size], 0.0)
    kern /= kern.sum(axis=1, keepdims=True)
    return kern, nu


def _curvature_se(fun, theta: np.ndarray, which: Sequence[int]) -> np.ndarray:
    """Standard errors of ``theta[which]`` from the inverse of the negative
    log-likelihood's numerical Hessian (central differences)."""
    k = len(theta)
    h = np.full(k, 1e-3)
    Hm = np.zeros((k, k))
    f0 = fun(theta)
    for a in range(k):
        for b in range(a, k):
            ea, eb = np.eye(k)[a] * h[a], np.eye(k)[b] * h[b]
            if a == b:
                v = (fun(theta + ea) - 2 * f0 + fun(theta - ea)) / h[a] ** 2
            else:
                v = (fun(theta + ea + eb) - fun(theta + ea - eb) - fun(theta - ea + eb)
                     + fun(theta - ea - eb)) / (4 * h[a] * h[b])
            Hm[a, b] = Hm[b, a] = v
    try:
        cov = np.linalg.inv(Hm)
        d = np.diag(cov)
    except np.linalg.LinAlgError:
        d = np.full(k, np.inf)
    d = np.where(d > 0, d, np.inf)
    return np.sqrt(d[list(which)])
