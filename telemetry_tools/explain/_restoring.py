"""The static restoring-force line of a joint: slow averages of the moment it carries
against its relative displacement, both as measured.

The analyst's model says the joint's moment is ``K d`` (a straight line through the
origin). A freeplay of half-width delta makes it ``K (d -+ delta)`` on the two loaded
sides, so the loaded lines stand apart by ``2 K delta`` (the negative side's intercept
above the positive side's) with the slope K kept, and between them the surface crosses the
band with little moment: a central slope well below K. A strain-gauge bias moves both
intercepts together; a gauge's near-zero calibration nonlinearity
(``HM + a tanh(HM / w)``) parts them the other way (by ``-2 a``) and steepens the centre;
a cubic spring bends the loaded lines (a slope that grows with the load). This is the
restoring-force surface method of Masri & Caughey (1979) reduced to its quasi-static
line, as Kerschen et al. (2006, MSSP 20, 505-592, section 4) describe its use for
detecting and characterising a nonlinearity.

Pure numpy: the displacement and the moment come in as arrays.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ValidationError

__all__ = ["LineFit", "RestoringLine", "restoring_line", "LoadLine", "load_line"]


@dataclass(frozen=True)
class LineFit:
    """One stretch of the line: ``moment = intercept + slope d`` (+ ``cubic d^3`` on the
    loaded sides), over slow averages whose moment lies in ``moment_range``; the standard
    errors allow for the averages' serial correlation."""

    side: str  # "negative", "central", "positive"
    moment_range: tuple[float, float]
    n_averages: int
    slope: float
    slope_se: float
    intercept: float
    intercept_se: float


@dataclass(frozen=True, eq=False)
class RestoringLine:
    """The joint's measured static line against its nominal ``K d``.

    ``split`` is the negative side's intercept minus the positive side's (``2 K delta``
    for a freeplay, ``-2 a`` for a gauge's near-zero nonlinearity, 0 for a linear joint);
    ``offset`` their mean (a gauge bias, or minus K times a freeplay's centre);
    ``slope_ratio`` the loaded sides' common slope over K; ``central_slope_ratio`` the
    slope across the unloaded band over K; ``cubic_ratio`` the cubic term over K, per
    displacement unit squared, fitted with the loaded slope (0 for a linear joint).
    ``vibration`` is the moment's rms within an average (the dither that sets the
    loaded margin). Each ``*_se`` is a standard error. ``d``, ``m``: the averages (for the
    report's plot).
    """

    nominal_stiffness: float
    average_s: float
    vibration: float
    negative: LineFit | None
    central: LineFit | None
    positive: LineFit | None
    split: float
    split_se: float
    offset: float
    offset_se: float
    slope_ratio: float
    slope_ratio_se: float
    cubic_ratio: float
    cubic_ratio_se: float
    central_slope_ratio: float
    central_slope_ratio_se: float
    d: np.ndarray
    m: np.ndarray
    t_s: np.ndarray | None = None  # each average's start, s from the first sample
    band_centre: float = 0.0  # the moment where the surface floats between the lines


def _inflation(residual: np.ndarray) -> float:
    """Variance inflation of a mean of serially correlated residuals, (1 + r) / (1 - r)
    with r their lag-one correlation (an AR(1) reading; at least 1)."""
    if residual.size < 4:
        return 1.0
    r0 = residual[:-1] - residual[:-1].mean()
    r1 = residual[1:] - residual[1:].mean()
    den = np.sqrt(np.sum(r0 * r0) * np.sum(r1 * r1))
    r = float(np.sum(r0 * r1) / den) if den > 0 else 0.0
    r = min(max(r, 0.0), 0.95)
    return (1 + r) / (1 - r)


def _lstsq(X: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Coefficients and their standard errors (residual scatter, inflated for the
    residuals' serial correlation)."""
    coef, *_ = np.linalg.lstsq(X, y, rcond=None)
    res = y - X @ coef
    dof = max(len(y) - X.shape[1], 1)
    s2 = float(res @ res) / dof * _inflation(res)
    try:
        cov = s2 * np.linalg.inv(X.T @ X)
    except np.linalg.LinAlgError:
        cov = np.full((X.shape[1], X.shape[1]), np.inf)
    return coef, np.sqrt(np.clip(np.diag(cov), 0, None))


def restoring_line(d: np.ndarray, m: np.ndarray, nominal_stiffness: float, rate_hz: float,
                   *, quiet: np.ndarray | None = None, average_s: float = 0.1,
                   margin: float = 3.0, min_averages: int = 8) -> RestoringLine:
    """Fit the static line of a joint from its measured relative displacement ``d`` and
    moment ``m`` (same samples, at ``rate_hz``).

    Parameters
    ----------
    quiet : bool array, optional
        Samples usable for a static reading (no excitation moving the command); an average
        is kept only when all its samples are.
    average_s : float
        Length of each slow average.
    margin : float
        An average is on a loaded side when its moment is more than ``margin`` times the
        vibration rms (within an average) away from the central band; central within one.
    min_averages : int
        Fewest averages for a side's line to be fitted.
    """
    d = np.asarray(d, float)
    m = np.asarray(m, float)
    if d.shape != m.shape or d.ndim != 1:
        raise ValidationError(f"restoring line: displacement {d.shape} and moment {m.shape} "
                              "must be 1-D arrays of the same samples")
    if not nominal_stiffness > 0:
        raise ValidationError(f"restoring line: nominal stiffness {nominal_stiffness!r} must "
                              "be > 0")
    n = max(int(round(average_s * rate_hz)), 1)
    k = d.size // n
    ok = np.ones(d.size, bool) if quiet is None else np.asarray(quiet, bool)
    keep = ok[:k * n].reshape(k, n).all(axis=1)
    D = d[:k * n].reshape(k, n)[keep]
    M = m[:k * n].reshape(k, n)[keep]
    d_avg, m_avg = D.mean(axis=1), M.mean(axis=1)
    t_avg = np.flatnonzero(keep) * n / rate_hz
    vib = float(np.median(M.std(axis=1))) if len(M) else 0.0
    K = float(nominal_stiffness)
    nan = float("nan")
    empty = RestoringLine(K, average_s, vib, None, None, None, nan, nan, nan, nan, nan, nan,
                          nan, nan, nan, nan, d_avg, m_avg, t_avg)
    if len(d_avg) < min_averages:
        return empty
    centre = 0.0
    fits = None
    for _ in range(3):
        loaded_pos = m_avg > centre + margin * vib
        loaded_neg = m_avg < centre - margin * vib
        if loaded_pos.sum() < min_averages or loaded_neg.sum() < min_averages:
            break
        sel = loaded_pos | loaded_neg
        # moment = c- [neg] + c+ [pos] + K' d + K3 d^3: one slope for both sides
        X = np.column_stack([loaded_neg[sel], loaded_pos[sel], d_avg[sel],
                             d_avg[sel] ** 3]).astype(float)
        scale3 = float(np.max(np.abs(d_avg[sel]))) ** 2 or 1.0
        X[:, 3] /= scale3
        coef, se = _lstsq(X, m_avg[sel])
        coef[3] /= scale3
        se[3] /= scale3
        fits = (coef, se, sel, loaded_pos, loaded_neg)
        # The band's centre in moment is where the surface floats between the two loaded
        # lines (the gauge then reads its own bias), not the lines' mean intercept (which
        # is the bias less K times a freeplay's centre).
        k_fit = coef[2] if coef[2] > 0 else K
        da, db = sorted((-coef[0] / k_fit, -coef[1] / k_fit))
        inside = (d_avg >= da) & (d_avg <= db)
        new = float(np.median(m_avg[inside])) if inside.sum() >= 3 \
            else 0.5 * (coef[0] + coef[1])
        done = abs(new - centre) <= 0.1 * vib
        centre = new
        if done:
            break
    negative = positive = central = None
    split = split_se = offset = offset_se = nan
    slope = slope_se = cubic = cubic_se = nan
    if fits is not None:
        coef, se, sel, loaded_pos, loaded_neg = fits
        c_neg, c_pos, slope, cubic = coef
        split, offset = c_neg - c_pos, 0.5 * (c_neg + c_pos)
        # the two intercepts share the slope's error: their difference is nearly free of it
        X = np.column_stack([loaded_neg[sel], loaded_pos[sel], d_avg[sel],
                             d_avg[sel] ** 3]).astype(float)
        res = m_avg[sel] - X @ coef
        s2 = float(res @ res) / max(sel.sum() - 4, 1) * _inflation(res)
        scale3 = float(np.max(np.abs(d_avg[sel]))) ** 2 or 1.0
        X[:, 3] /= scale3
        cov = s2 * np.linalg.pinv(X.T @ X)
        split_se = float(np.sqrt(max(cov[0, 0] + cov[1, 1] - 2 * cov[0, 1], 0.0)))
        offset_se = float(0.5 * np.sqrt(max(cov[0, 0] + cov[1, 1] + 2 * cov[0, 1], 0.0)))
        slope_se, cubic_se = se[2], se[3]
        for side, mask, c, cse in (("negative", loaded_neg, c_neg, se[0]),
                                   ("positive", loaded_pos, c_pos, se[1])):
            mm = m_avg[mask]
            fit = LineFit(side, (float(mm.min()), float(mm.max())), int(mask.sum()),
                          float(slope), float(slope_se), float(c), float(cse))
            if side == "negative":
                negative = fit
            else:
                positive = fit
    cen = np.abs(m_avg - centre) <= vib
    c_ratio = c_se = nan
    if cen.sum() >= min_averages and np.ptp(d_avg[cen]) > 0:
        X = np.column_stack([np.ones(cen.sum()), d_avg[cen]])
        coef, se = _lstsq(X, m_avg[cen])
        mm = m_avg[cen]
        central = LineFit("central", (float(mm.min()), float(mm.max())), int(cen.sum()),
                          float(coef[1]), float(se[1]), float(coef[0]), float(se[0]))
        c_ratio, c_se = coef[1] / K, se[1] / K
    return RestoringLine(K, average_s, vib, negative, central, positive, float(split),
                         float(split_se), float(offset), float(offset_se), float(slope / K),
                         float(slope_se / K), float(cubic / K), float(cubic_se / K),
                         float(c_ratio), float(c_se), d_avg, m_avg, t_avg, float(centre))


@dataclass(frozen=True)
class LoadLine:
    """A measured quantity against the model's predicted static joint moment, over the
    slow averages of quiet flight: ``y = intercept + slope x + cubic x^3`` (x the
    prediction), each term with its standard error. ``x``, ``y``: the averages."""

    what: str
    slope: float
    slope_se: float
    intercept: float
    intercept_se: float
    cubic: float
    cubic_se: float
    x_max: float
    x: np.ndarray
    y: np.ndarray

    @property
    def bend(self) -> float:
        """The relative change of slope the cubic term makes at the largest load flown."""
        return 3 * self.cubic * self.x_max**2 / self.slope if self.slope else float("nan")

    @property
    def bend_se(self) -> float:
        return 3 * self.cubic_se * self.x_max**2 / abs(self.slope) if self.slope else \
            float("nan")


def load_line(what: str, x: np.ndarray, y: np.ndarray) -> LoadLine | None:
    """Fit :class:`LoadLine` to slow averages ``x`` (predicted static moment) and ``y``
    (what was measured); None with fewer than 8 averages or no spread in ``x``."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x.size < 8 or np.ptp(x) <= 0:
        return None
    xm = float(np.max(np.abs(x)))
    X = np.column_stack([np.ones(x.size), x / xm, (x / xm) ** 3])
    coef, se = _lstsq(X, y)
    return LoadLine(what, float(coef[1] / xm), float(se[1] / xm), float(coef[0]),
                    float(se[0]), float(coef[2] / xm**3), float(se[2] / xm**3), xm, x, y)
