"""International Standard Atmosphere (ISO 2533, to 20 km) and airspeed conversions.

All functions are pure and vectorised; units are in the argument names.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "G0_MPS2", "R_AIR", "GAMMA_AIR", "T0_K", "P0_PA", "RHO0_KGM3", "A0_MPS",
    "KT_TO_MPS", "FT_TO_M",
    "isa", "speed_of_sound_mps", "dynamic_pressure_pa", "tas_from_mach", "mach_from_tas",
    "eas_from_tas", "tas_from_eas", "cas_from_mach", "mach_from_cas",
]

G0_MPS2 = 9.80665
R_AIR = 287.05287  # J/(kg K)
GAMMA_AIR = 1.4
T0_K = 288.15
P0_PA = 101325.0
RHO0_KGM3 = P0_PA / (R_AIR * T0_K)  # 1.225 kg/m^3
A0_MPS = float(np.sqrt(GAMMA_AIR * R_AIR * T0_K))  # 340.294 m/s
KT_TO_MPS = 1852.0 / 3600.0
FT_TO_M = 0.3048
_H_TROP_M = 11000.0
_H_TOP_M = 20000.0
_LAPSE_KPM = -0.0065


def isa(altitude_m):
    """Temperature (K), pressure (Pa) and density (kg/m^3) at geopotential altitude.

    Parameters
    ----------
    altitude_m : float or array
        Geopotential altitude, -1000 m to 20000 m.

    Returns
    -------
    tuple of arrays
        ``(temperature_k, pressure_pa, density_kgm3)``.

    Raises
    ------
    ValueError
        Outside -1000 .. 20000 m.
    """
    h = np.asarray(altitude_m, dtype=float)
    if np.any(h < -1000.0) or np.any(h > _H_TOP_M):
        raise ValueError(f"altitude_m={altitude_m!r} is outside the ISA range -1000 .. 20000 m")
    t_trop = T0_K + _LAPSE_KPM * np.minimum(h, _H_TROP_M)
    p_trop = P0_PA * (t_trop / T0_K) ** (-G0_MPS2 / (_LAPSE_KPM * R_AIR))
    t11 = T0_K + _LAPSE_KPM * _H_TROP_M
    p11 = P0_PA * (t11 / T0_K) ** (-G0_MPS2 / (_LAPSE_KPM * R_AIR))
    above = h > _H_TROP_M
    p = np.where(above, p11 * np.exp(-G0_MPS2 * (h - _H_TROP_M) / (R_AIR * t11)), p_trop)
    t = np.where(above, t11, t_trop)
    rho = p / (R_AIR * t)
    if np.ndim(altitude_m) == 0:
        return float(t), float(p), float(rho)
    return t, p, rho


def speed_of_sound_mps(temperature_k):
    """Speed of sound in air."""
    return np.sqrt(GAMMA_AIR * R_AIR * np.asarray(temperature_k, dtype=float))


def dynamic_pressure_pa(density_kgm3, tas_mps):
    """q = rho V^2 / 2."""
    return 0.5 * np.asarray(density_kgm3) * np.asarray(tas_mps) ** 2


def tas_from_mach(mach, altitude_m):
    t, _, _ = isa(altitude_m)
    return np.asarray(mach) * speed_of_sound_mps(t)


def mach_from_tas(tas_mps, altitude_m):
    t, _, _ = isa(altitude_m)
    return np.asarray(tas_mps) / speed_of_sound_mps(t)


def eas_from_tas(tas_mps, altitude_m):
    _, _, rho = isa(altitude_m)
    return np.asarray(tas_mps) * np.sqrt(rho / RHO0_KGM3)


def tas_from_eas(eas_mps, altitude_m):
    _, _, rho = isa(altitude_m)
    return np.asarray(eas_mps) / np.sqrt(rho / RHO0_KGM3)


def _qc_over_p(mach):
    """Impact pressure ratio (subsonic, isentropic); supersonic uses the Rayleigh pitot law."""
    m = np.asarray(mach, dtype=float)
    out = (1 + 0.2 * m**2) ** 3.5 - 1
    hi = m > 1
    if np.any(hi):
        mh = m[hi] if m.ndim else m
        sup = (166.92158 * mh**7) / (7 * mh**2 - 1) ** 2.5 - 1
        if m.ndim:
            out[hi] = sup
        else:
            out = sup
    return out


def cas_from_mach(mach, altitude_m):
    """Calibrated airspeed (m/s) from Mach and pressure altitude."""
    _, p, _ = isa(altitude_m)
    qc = _qc_over_p(mach) * p
    r = qc / P0_PA
    cas_sub = A0_MPS * np.sqrt(5 * ((r + 1) ** (2 / 7) - 1))
    out = np.asarray(cas_sub, dtype=float)
    if np.any(out > A0_MPS):  # above sea-level sonic speed: Rayleigh formula, solved
        out = np.where(out > A0_MPS, _cas_supersonic(r), out)
    return out if np.ndim(out) else float(out)


def _cas_supersonic(r):
    # Solve qc/p0 = 166.92158 x^7/(7x^2-1)^2.5 - 1 for x = CAS/a0 by Newton.
    r = np.asarray(r, dtype=float)
    x = np.full_like(r, 1.2)
    for _ in range(50):
        f = 166.92158 * x**7 / (7 * x**2 - 1) ** 2.5 - 1 - r
        df = 166.92158 * (7 * x**6 / (7 * x**2 - 1) ** 2.5 - 35 * x**8 / (7 * x**2 - 1) ** 3.5)
        x = x - f / df
    return x * A0_MPS


def mach_from_cas(cas_mps, altitude_m):
    """Mach from calibrated airspeed and pressure altitude (subsonic and supersonic)."""
    _, p, _ = isa(altitude_m)
    c = np.atleast_1d(np.asarray(cas_mps, dtype=float))
    x = c / A0_MPS
    qc = P0_PA * ((1 + 0.2 * x**2) ** 3.5 - 1)
    hi = x > 1  # above sea-level sonic speed: Rayleigh pitot formula
    qc[hi] = P0_PA * (166.92158 * x[hi] ** 7 / (7 * x[hi] ** 2 - 1) ** 2.5 - 1)
    if np.ndim(cas_mps) == 0:
        qc = qc[0]
    r = qc / p
    m = np.sqrt(5 * ((r + 1) ** (2 / 7) - 1))
    if np.any(m > 1):
        mm = np.where(m > 1, m, 1.2)
        for _ in range(50):
            f = 166.92158 * mm**7 / (7 * mm**2 - 1) ** 2.5 - 1 - r
            df = 166.92158 * (7 * mm**6 / (7 * mm**2 - 1) ** 2.5
                              - 35 * mm**8 / (7 * mm**2 - 1) ** 3.5)
            mm = mm - f / df
        m = np.where(m > 1, mm, m)
    return m if np.ndim(m) else float(m)
