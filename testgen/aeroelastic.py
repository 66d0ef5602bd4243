"""A second aeroelastic flight generator for ``lco explain``'s blinded set (issue 12).

Written apart from ``simulator/`` and sharing none of its code (nor ``explain``'s model
reader and writer): a control surface on an actuator spring (the joint) with a bending
mode of the tail, aerodynamics proportional to the dynamic pressure with one lag state
(not Theodorsen's), a static hinge moment linear in Nz, a Dryden vertical gust, and the
usual sensors (a strain gauge in the actuator path, a surface position transducer, a
surface and an airframe accelerometer). Its own integrator: the linear part exactly (zero
order hold at 8 kHz), the joint's nonlinearity held over each step.

:func:`analyst_model_document` writes the analyst's model (the nominal parameters, no
mechanism) straight from ``docs/model_format.md``: it is the format's test by a writer
that is not the reader's. :func:`write_case` draws the truth (the analyst's values with
realistic random errors, plus one concealed mechanism), flies it, and writes the MCAP
recording and the model file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from scipy import signal
from scipy.linalg import expm

from telemetry_tools.blocks import Block
from telemetry_tools.channels import ChannelRegistry, ChannelSpec

__all__ = ["Airframe", "Mechanism", "SIZES", "fly", "analyst_model_document", "write_case"]

G = 9.80665
DEG = math.pi / 180

#: mechanism -> sizes: barely detectable, canonical, clear
SIZES = {
    "freeplay": (0.004, 0.01, 0.03),  # half-width, deg
    "friction": (1.0, 4.0, 10.0),  # Coulomb moment, N·m
    "freeplay_with_friction": ((0.004, 1.0), (0.01, 4.0), (0.03, 10.0)),
    "cubic_hardening": (60.0, 150.0, 400.0),  # k3 / K, per rad^2
    "cubic_softening": (-60.0, -150.0, -400.0),
    "gauge_bias": (12.0, 25.0, 60.0),  # N·m
    "gauge_nonlinearity": (4.0, 8.0, 20.0),  # N·m, tanh of width 40 N·m
    "missing_mode": (0.3, 0.6, 1.0),  # the extra mode's share of the surface response
    "command_delay": (1.0, 3.0, 10.0),  # ms between the recorded and the applied command
}


@dataclass(frozen=True)
class Airframe:
    """The tail and its surface (SI units; the joint between the surface and the
    actuator's commanded position)."""

    bending_mass_kg: float = 60.0
    bending_hz: float = 9.0
    bending_damping: float = 0.02
    inertia_kgm2: float = 3.0
    coupling_kgm: float = 0.5  # mass unbalance coupling bending and rotation
    joint_stiffness: float = 1.2e5  # N·m/rad, the actuator spring
    rotation_damping: float = 0.03  # of the surface on its spring, in vacuo
    area_m2: float = 2.5
    chord_m: float = 0.8
    lift_slope: float = 3.5  # per rad
    surface_effectiveness: float = 0.5  # lift per surface rotation, of the lift slope
    ch_alpha: float = -0.25  # hinge moment per rad of effective incidence
    ch_rate: float = -1.0  # hinge moment per (theta' c / 2 U)
    lag_rate: float = 0.3  # the lag state's rate, in 2 U / c
    ch0: float = 0.0  # set by the flight: the static moment's zero at nz_zero_g
    hm_per_g: float = 600.0  # static hinge moment per g
    accel_x_m: float = 0.5  # surface accelerometer aft of the hinge
    transmissibility: float = 0.1  # bending acceleration seen at the airframe sensor
    # the truth's sensors
    gauge_gain: float = 1.0
    gauge_bias_nm: float = 0.0
    gauge_nl_nm: float = 0.0
    gauge_nl_width_nm: float = 40.0
    accel_gain: float = 1.0
    gauge_noise_nm: float = 2.0
    position_noise_deg: float = 0.004
    accel_noise_g: float = 0.005
    gust_sigma_mps: float = 1.0
    gust_length_m: float = 762.0


@dataclass(frozen=True)
class Mechanism:
    """The truth's concealed mechanism (all off: a control)."""

    freeplay_deg: float = 0.0
    friction_nm: float = 0.0
    friction_speed_rps: float = 2e-3  # the tanh regularisation of the Coulomb law
    cubic_ratio: float = 0.0  # k3 / K, per rad^2
    extra_mode_hz: float = 17.0
    extra_mode_share: float = 0.0
    command_delay_s: float = 0.0  # the actuator follows the recorded command this late


def _atmosphere(alt_ft: float) -> tuple[float, float]:
    """Density and speed of sound of the standard troposphere."""
    h = alt_ft * 0.3048
    T = 288.15 - 0.0065 * h
    p = 101325.0 * (T / 288.15) ** 5.255877
    return p / (287.05287 * T), math.sqrt(1.4 * 287.05287 * T)


@dataclass(frozen=True)
class FlightPlan:
    mach: float = 0.65
    altitude_ft: float = 15000.0
    duration_s: float = 40.0
    nz_zero_g: float = 2.1
    sweep: tuple[float, float, float, float, float] = (1.0, 6.0, 3.0, 40.0, 0.05)  # t0, T, f0, f1, deg
    windup: tuple[float, float, float, float] = (8.0, 26.0, 1.0, 3.0)  # t0, T, nz0, nz1


def _matrices(a: Airframe, q: float, rho: float, U: float, mech: Mechanism):
    """The truth's linear part, explicit: states [h', th', e', h, th, e, x_lag, g1, g2]
    (e the extra mode, g the gust filter's), inputs [static moment, command, white noise],
    the joint's linear stiffness inside. Returns A, B and the joint row helpers."""
    wb = 2 * math.pi * a.bending_hz
    kb = a.bending_mass_kg * wb**2
    cb = 2 * a.bending_damping * a.bending_mass_kg * wb
    K, J = a.joint_stiffness, a.inertia_kgm2
    cth = 2 * a.rotation_damping * math.sqrt(K * J)
    S, c = a.area_m2, a.chord_m
    kl = a.lag_rate * 2 * U / c
    # the extra mode: a tail torsion of unit modal mass, forced by the gust and seen by the
    # surface (its share sets how much of the surface's response it carries)
    we = 2 * math.pi * mech.extra_mode_hz
    # Dryden vertical gust: (1 + sqrt(3) L s / U) / (1 + L s / U)^2 times sigma sqrt(L / U)
    # for white noise of unit two-sided PSD per Hz
    Tg = a.gust_length_m / U
    n = 9
    M = np.eye(n)
    M[:2, :2] = [[a.bending_mass_kg, a.coupling_kgm], [a.coupling_kgm, J]]
    F = np.zeros((n, n))
    Bm = np.zeros((n, 3))
    # gust w = k (g1 + sqrt(3) Tg g1'), g1'' = (u - 2 Tg g1' - g1) / Tg^2, states g1, g2=g1'
    kg = a.gust_sigma_mps * math.sqrt(Tg)
    gust_row = np.zeros(n)
    gust_row[7] = kg
    gust_row[8] = kg * math.sqrt(3) * Tg
    # effective incidence: half instantaneous, half lagged
    alpha_qs = np.zeros(n)
    alpha_qs[4] = a.surface_effectiveness
    alpha_qs[0] = 1.0 / U
    alpha_qs += gust_row / U
    eff = 0.5 * alpha_qs
    eff[6] += 0.5
    # bending: m h'' + S th'' = -cb h' - kb h - q S a_L eff   (h up, lift up)
    F[0, 0] -= cb
    F[0, 3] -= kb
    F[0] -= q * S * a.lift_slope * eff
    # rotation: S h'' + J th'' = -cth th' - K th + q S c (ch_a eff + ch_q c th' / 2U) + HM + K cmd
    F[1, 1] -= cth
    F[1, 4] -= K
    F[1] += q * S * c * a.ch_alpha * eff
    F[1, 1] += q * S * c * a.ch_rate * c / (2 * U)
    Bm[1, 0] = 1.0
    Bm[1, 1] = K
    # the extra mode: e'' = -2 z we e' - we^2 e + (its gust force)
    F[2, 2] = -2 * 0.02 * we
    F[2, 5] = -we**2
    F[2] += mech.extra_mode_share * q * S * a.lift_slope / a.bending_mass_kg * gust_row / U
    # kinematics
    F[3, 0] = F[4, 1] = F[5, 2] = 1.0
    # lag: x' = kl (alpha_qs - x)
    F[6] += kl * alpha_qs
    F[6, 6] -= kl
    # gust filter
    F[7, 8] = 1.0
    F[8, 7] = -1.0 / Tg**2
    F[8, 8] = -2.0 / Tg
    Bm[8, 2] = 1.0 / Tg**2
    Minv = np.linalg.inv(M)
    return Minv @ F, Minv @ Bm, Minv, gust_row


def fly(a: Airframe, mech: Mechanism, plan: FlightPlan, seed: int, rate_hz: float = 1000.0,
        oversample: int = 8) -> dict:
    """Fly the plan; returns the recorded channels (at ``rate_hz``) and the truth."""
    rng = np.random.default_rng([seed, 77])
    rho, a_s = _atmosphere(plan.altitude_ft)
    U = plan.mach * a_s
    q = 0.5 * rho * U**2
    fs = rate_hz * oversample
    h = 1 / fs
    N = int(round(plan.duration_s * fs))
    t = np.arange(N) * h
    A, B, Minv, gust_row = _matrices(a, q, rho, U, mech)
    n, m = B.shape
    aug = np.zeros((n + m, n + m))
    aug[:n, :n], aug[:n, n:] = A, B
    E = expm(aug * h)
    Phi, Gam = E[:n, :n], E[:n, n:]
    # the joint moment's departure from K d enters the rotation row through M^-1
    b_joint = Minv[:, 1]
    aug2 = np.zeros((n + 1, n + 1))
    aug2[:n, :n], aug2[:n, n] = A, b_joint
    Gj = expm(aug2 * h)[:n, n]
    # inputs
    t0, T, f0, f1, amp = plan.sweep
    tau = np.clip(t - t0, 0, None)
    on = (t >= t0) & (t < t0 + T)
    k = math.log(f1 / f0) / T
    cmd_deg = np.where(on, amp * np.sin(2 * math.pi * f0 * (np.exp(k * tau) - 1) / k)
                       * np.sin(math.pi * np.clip(tau / T, 0, 1)) ** 0.5, 0.0)
    w0, wT, nz0, nz1 = plan.windup
    s = np.clip((t - w0) / wT, 0, 1)
    nz = nz0 + (nz1 - nz0) * (0.5 - 0.5 * np.cos(math.pi * s))
    hm_static = q * a.area_m2 * a.chord_m * a.ch0 + a.hm_per_g * nz
    white = rng.standard_normal(N) * math.sqrt(fs)
    lag = int(round(mech.command_delay_s * fs))
    applied = np.concatenate([np.zeros(lag), cmd_deg[:N - lag]]) if lag else cmd_deg
    U_in = np.column_stack([hm_static, applied * DEG, white])
    # start at rest under the first static moment and command (the gust's driving noise
    # is no steady input)
    x = np.linalg.lstsq(A, -(B @ (U_in[0] * [1.0, 1.0, 0.0])), rcond=None)[0]
    K = a.joint_stiffness
    dgap = mech.freeplay_deg * DEG
    out_x = np.empty((N, n))
    dm = np.empty(N)
    xd = np.empty((N, n))
    for i in range(N):
        d = x[4] - U_in[i, 1]
        dd = x[1]
        # the joint moment's departure from the spring K d
        extra = 0.0
        if dgap:
            extra -= K * min(max(d, -dgap), dgap)
        if mech.cubic_ratio:
            extra += mech.cubic_ratio * K * d**3
        if mech.friction_nm:
            extra += mech.friction_nm * math.tanh(dd / mech.friction_speed_rps)
        dm[i] = extra
        out_x[i] = x
        # the derivative (for the accelerometers): the joint's extra moment acts against
        # the surface
        xd[i] = A @ x + B @ U_in[i] - b_joint * extra
        x = Phi @ x + Gam @ U_in[i] - Gj * extra
    theta = out_x[:, 4]
    moment = K * (theta - U_in[:, 1]) + dm
    hdd, thdd, edd = xd[:, 0], xd[:, 1], xd[:, 2]
    # the extra mode (a tail torsion the analyst's model lacks) shakes the hinge line: the
    # surface accelerometer sees its acceleration, the gauge the surface's inertial load
    surf_g = nz - (hdd + a.accel_x_m * thdd + edd) / G
    moment = moment + a.inertia_kgm2 * edd / a.accel_x_m
    air_g = nz - a.transmissibility * hdd / G
    true = {"hinge": moment, "position": np.degrees(theta), "surface": surf_g,
            "airframe": air_g, "command": cmd_deg, "gust": out_x[:, 7:9] @ gust_row[7:9]}
    # the recorder: a linear-phase FIR anti-alias filter on every fast channel, then every
    # oversample-th sample
    fir = signal.firwin(8 * oversample + 1, 0.8 / oversample)
    rec = {k2: signal.lfilter(fir, 1.0, v)[::oversample] for k2, v in true.items()}
    rng_s = np.random.default_rng([seed, 78])
    nrec = rec["hinge"].size
    gauge = a.gauge_gain * (rec["hinge"] + a.gauge_nl_nm * np.tanh(rec["hinge"]
                                                                   / a.gauge_nl_width_nm)) \
        + a.gauge_bias_nm + a.gauge_noise_nm * rng_s.standard_normal(nrec)
    fast = {"hinge": gauge,
            "position": rec["position"] + a.position_noise_deg * rng_s.standard_normal(nrec),
            "surface": a.accel_gain * rec["surface"] + a.accel_noise_g
            * rng_s.standard_normal(nrec),
            "airframe": a.accel_gain * rec["airframe"] + a.accel_noise_g
            * rng_s.standard_normal(nrec),
            "command": rec["command"]}
    return {"fast": fast, "rate_hz": rate_hz, "q": q, "rho": rho, "U": U, "nz": nz[::oversample],
            # the surface's oscillation: its rotation above 2 Hz (the wind-up's slow
            # deflection is not one)
            "max_oscillation_deg": float(np.percentile(np.abs(signal.sosfiltfilt(
                signal.butter(2, 2.0, "highpass", fs=fs, output="sos"),
                np.degrees(theta))[int(2 * fs):]), 99.9)),
            "true": true, "t_s": t, "inputs": U_in, "states": out_x}


NAMES = {"hinge": ("HM_ELEV_R", "N·m", "hinge_moment"), "surface": ("AZ_ELEV_R", "g", "acceleration"),
         "airframe": ("AZ_TAIL_CONE", "g", "acceleration"), "position": ("ELEV_R_POS", "deg", "angle"),
         "command": ("FCS_EXC_CMD", "deg", "angle"), "nz": ("NZ_CG", "g", "load_factor"),
         "q": ("qbar_Pa", "Pa", "pressure"), "mach": ("MACH_NO", "1", "mach"),
         "altitude": ("ALT_PRESS", "ft", "altitude")}


def blocks_of(flight: dict, plan: FlightPlan, seed: int) -> tuple[ChannelRegistry, list]:
    """The recording's registry and blocks: the fast table at its rate, the flight
    parameters at 50 Hz with their own noise."""
    rng = np.random.default_rng([seed, 79])
    fs = flight["rate_hz"]
    reg = ChannelRegistry()
    fast_roles = ("hinge", "surface", "airframe", "position", "command")
    slow_roles = ("nz", "q", "mach", "altitude")
    for r in fast_roles:
        nm, unit, qty = NAMES[r]
        reg.register(ChannelSpec(nm, unit, qty, fs, f"aeroelastic testgen {r}"))
    for r in slow_roles:
        nm, unit, qty = NAMES[r]
        reg.register(ChannelSpec(nm, unit, qty, 50.0, f"aeroelastic testgen {r}"))
    data = np.column_stack([flight["fast"][r] for r in fast_roles]).astype(np.float32)
    n = data.shape[0]
    step = int(round(0.25 * fs))
    blocks = [Block("fast", k, int(round(i * 1e9 / fs)), fs,
                    tuple(NAMES[r][0] for r in fast_roles), np.ascontiguousarray(data[i:i + step]))
              for k, i in enumerate(range(0, n, step))]
    nf = int(n / fs * 50)
    idx = np.minimum((np.arange(nf) / 50 * fs).astype(int), n - 1)
    slow = np.column_stack([
        flight["nz"][idx] + 0.002 * rng.standard_normal(nf),
        np.full(nf, flight["q"]) + 5.0 * rng.standard_normal(nf),
        np.full(nf, plan.mach) + 2e-4 * rng.standard_normal(nf),
        np.full(nf, plan.altitude_ft) + 2.0 * rng.standard_normal(nf)]).astype(np.float32)
    blocks += [Block("flight", k, int(round(i * 1e9 / 50)), 50.0,
                     tuple(NAMES[r][0] for r in slow_roles), np.ascontiguousarray(slow[i:i + 12]))
               for k, i in enumerate(range(0, nf, 12))]
    blocks.sort(key=lambda b: (b.end_ns, b.group))
    return reg, blocks


def analyst_model_document(a: Airframe, plan: FlightPlan) -> dict:
    """The analyst's model file (docs/model_format.md) of airframe ``a``: states [h', th',
    h, th, x_lag]; the aerodynamics scheduled on q, rho U and U; the joint at the hinge."""
    K, J = a.joint_stiffness, a.inertia_kgm2
    wb = 2 * math.pi * a.bending_hz
    kb = a.bending_mass_kg * wb**2
    cb = 2 * a.bending_damping * a.bending_mass_kg * wb
    cth = 2 * a.rotation_damping * math.sqrt(K * J)
    S, c = a.area_m2, a.chord_m
    E = np.eye(5)
    E[:2, :2] = [[a.bending_mass_kg, a.coupling_kgm], [a.coupling_kgm, J]]
    A0 = np.zeros((5, 5))
    Aq = np.zeros((5, 5))
    Arhou = np.zeros((5, 5))
    Au = np.zeros((5, 5))
    A0[0, 0], A0[0, 2] = -cb, -kb
    A0[1, 1], A0[1, 3] = -cth, -K
    A0[2, 0] = A0[3, 1] = 1.0
    se, aL, cha = a.surface_effectiveness, a.lift_slope, a.ch_alpha
    # eff = 0.5 (se th + h'/U + w/U) + 0.5 x; q / U = rho U / 2
    Aq[0, 3] = -S * aL * 0.5 * se
    Aq[0, 4] = -S * aL * 0.5
    Arhou[0, 0] = -S * aL * 0.5 * 0.5
    Aq[1, 3] = S * c * cha * 0.5 * se
    Aq[1, 4] = S * c * cha * 0.5
    Arhou[1, 0] = S * c * cha * 0.5 * 0.5
    Arhou[1, 1] = S * c * a.ch_rate * c / 4
    kl = a.lag_rate * 2 / c  # times U
    Au[4, 3] = kl * se
    A0[4, 0] = kl
    Au[4, 4] = -kl
    # inputs: q, nz, command (rad), gust (m/s)
    B0 = np.zeros((5, 4))
    Brhou = np.zeros((5, 4))
    B0[1, 0] = S * c * a.ch0
    B0[1, 1] = a.hm_per_g
    B0[1, 2] = K
    Brhou[0, 3] = -S * aL * 0.5 * 0.5
    Brhou[1, 3] = S * c * cha * 0.5 * 0.5
    B0[4, 3] = kl  # the lag's gust term: kl U w / U
    C = np.zeros((4, 5))
    D = np.zeros((4, 4))
    Gm = np.zeros((4, 5))
    C[0, 3], D[0, 2] = K, -K  # the gauge: K (th - command)
    C[1, 3] = 1.0  # position
    Gm[2, 0], Gm[2, 1], D[2, 1] = -1 / G, -a.accel_x_m / G, 1.0
    Gm[3, 0], D[3, 1] = -a.transmissibility / G, 1.0
    L = lambda M: M.tolist()  # noqa: E731
    return {
        "model": {"name": "tail with a surface on its actuator spring (aeroelastic testgen)",
                  "format_version": 1,
                  "description": "bending + surface rotation, q-proportional aerodynamics "
                                 "with one lag state, static hinge moment linear in Nz"},
        "states": {"names": ["h_dot", "theta_dot", "h", "theta", "x_lag"],
                   "units": ["m/s", "rad/s", "m", "rad", "rad"]},
        "schedule": {"q": {"dynamic_pressure_pa": 1}, "rho_u": {"density_kgpm3": 1,
                                                                 "true_airspeed_mps": 1},
                     "u": {"true_airspeed_mps": 1}},
        "inputs": [
            {"name": "q_static", "unit": "Pa", "channels": ["role:q"]},
            {"name": "nz", "unit": "g", "channels": ["role:nz"]},
            {"name": "command", "unit": "rad", "channels": ["role:excitation"],
             "scale": DEG},
            {"name": "gust", "unit": "m/s"}],
        "outputs": [
            {"name": "hinge_moment", "unit": "N·m", "channel": NAMES["hinge"][0],
             "noise_rms": a.gauge_noise_nm},
            {"name": "surface_angle", "unit": "rad", "channel": NAMES["position"][0],
             "scale": 1 / DEG, "noise_rms": a.position_noise_deg},
            {"name": "surface_accel", "unit": "g", "channel": NAMES["surface"][0],
             "noise_rms": a.accel_noise_g},
            {"name": "tail_cone_accel", "unit": "g", "channel": NAMES["airframe"][0],
             "noise_rms": a.accel_noise_g}],
        "matrices": {
            "E": {"const": L(E)},
            "A": {"const": L(A0), "terms": {"q": L(Aq), "rho_u": L(Arhou), "u": L(Au)}},
            "B": {"const": L(B0), "terms": {"rho_u": L(Brhou)}},
            "C": {"const": L(C)}, "D": {"const": L(D)}, "G": {"const": L(Gm)}},
        "noise": [{"input": "gust", "spectrum": "dryden", "sigma": a.gust_sigma_mps,
                   "length_m": a.gust_length_m, "airspeed": "u"}],
        "joints": [{"name": "actuator_spring", "displacement": [0, 0, 0, 1, 0],
                    "displacement_input": [0, 0, -1, 0], "rate": [0, 1, 0, 0, 0],
                    "feedback": [0, -1, 0, 0, 0], "output_feedback": {"hinge_moment": 1.0},
                    "stiffness": K}],
    }


def _truth(a: Airframe, rng: np.random.Generator) -> Airframe:
    """The analyst's airframe with realistic random errors."""
    u = rng.uniform
    return replace(a, bending_hz=a.bending_hz * (1 + u(-0.01, 0.01)),
                   joint_stiffness=a.joint_stiffness * (1 + u(-0.02, 0.02)),
                   bending_damping=a.bending_damping * (1 + u(-0.15, 0.15)),
                   rotation_damping=a.rotation_damping * (1 + u(-0.15, 0.15)),
                   ch0=a.ch0 * (1 + u(-0.05, 0.05)), hm_per_g=a.hm_per_g * (1 + u(-0.05, 0.05)),
                   gust_sigma_mps=a.gust_sigma_mps * u(0.8, 1.2),
                   gauge_gain=1 + u(-0.005, 0.005), accel_gain=1 + u(-0.005, 0.005),
                   gauge_bias_nm=u(-3.0, 3.0))


def write_case(mechanism: str, size, seed: int, directory: Path,
               plan: FlightPlan | None = None):
    """Fly one blinded case and write ``<dir>/case_<seed>.mcap`` and its model
    file; returns (recording, model file, truth's largest surface oscillation in deg, the
    truth's parameters to compare with)."""
    import tomli_w

    from telemetry_tools.mcap_io import write_recording

    plan = plan or FlightPlan()
    rho, a_s = _atmosphere(plan.altitude_ft)
    U = plan.mach * a_s
    q = 0.5 * rho * U**2
    nominal = Airframe()
    # the static moment crosses zero at nz_zero_g: q S c ch0 + hm_per_g nz0 = 0
    nominal = replace(nominal, ch0=-nominal.hm_per_g * plan.nz_zero_g
                      / (q * nominal.area_m2 * nominal.chord_m))
    rng = np.random.default_rng([seed, 76])
    a = _truth(nominal, rng)
    mech = Mechanism()
    truth: dict = {}
    if mechanism in ("freeplay", "freeplay_with_friction"):
        fp = size[0] if mechanism == "freeplay_with_friction" else size
        mech = replace(mech, freeplay_deg=fp)
        truth["half_width_deg"] = fp
    if mechanism in ("friction", "freeplay_with_friction"):
        fr = size[1] if mechanism == "freeplay_with_friction" else size
        mech = replace(mech, friction_nm=fr)
        truth["coulomb_moment"] = fr
    if mechanism.startswith("cubic"):
        mech = replace(mech, cubic_ratio=size)
        truth["k_cubic_ratio"] = size
    if mechanism == "gauge_bias":
        a = replace(a, gauge_bias_nm=a.gauge_bias_nm + size)
        truth["bias"] = a.gauge_bias_nm
    if mechanism == "gauge_nonlinearity":
        a = replace(a, gauge_nl_nm=size)
    if mechanism == "command_delay":
        mech = replace(mech, command_delay_s=size * 1e-3)
        truth["delay_s"] = size * 1e-3
    if mechanism == "missing_mode":
        # off the 1 Hz bins of a 1 s Welch segment, by seed: the frequency is read between
        # bins, which a mode on a bin would not show
        mech = replace(mech, extra_mode_share=size, extra_mode_hz=16.2 + 0.37 * (seed % 5))
        truth["frequency_hz"] = mech.extra_mode_hz
    # the truth's quasi-static law in explain's terms: the gauge's gain and the truth's
    # stiffness over the model's, its bias (the fit's static_law)
    ratio = a.gauge_gain * a.joint_stiffness / nominal.joint_stiffness
    truth["law"] = {"stiffness_ratio": ratio, "bias": a.gauge_bias_nm,
                    "half_width_deg": mech.freeplay_deg, "centre_deg": 0.0,
                    "amplitude": a.gauge_gain * a.gauge_nl_nm,
                    "width": a.gauge_nl_width_nm * nominal.joint_stiffness / a.joint_stiffness,
                    "k_cubic_ratio": ratio * mech.cubic_ratio}
    flight = fly(a, mech, plan, seed)
    reg, blocks = blocks_of(flight, plan, seed)
    directory = Path(directory)
    rec = directory / f"case_{seed}.mcap"  # neutral: the path says nothing of the truth
    write_recording(rec, blocks, registry=reg)
    mod = directory / f"case_{seed}.toml"
    mod.write_text(tomli_w.dumps(analyst_model_document(nominal, plan)), encoding="utf-8")
    return rec, mod, flight["max_oscillation_deg"], truth
