"""A synthetic flight: the scenario flown through the integrator and the sensors, as blocks.

:class:`FlightSimulator` is a block source (iterable over
:class:`~telemetry_tools.blocks.Block`, in time order within each group) with a channel
registry and flight metadata; the physics it used and what really happened (zero
crossings of the static hinge moment, LCO intervals) go to :attr:`FlightSimulator.truth`,
a :class:`TruthRecord` kept apart from the recording.

Time line (integer ns): a ground phase from t = 0 (static readings, the strain-gauge zero
of seed 000 section 2.4), a recording gap, then the test points flown back to back with
transitions between them.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, field
from typing import Iterator

import numpy as np

from telemetry_tools.blocks import Block
from telemetry_tools.channels import ChannelRegistry, ChannelSpec, default_registry
from telemetry_tools.metadata import FlightMetadata

from .atmosphere import FT_TO_M, KT_TO_MPS, cas_from_mach, dynamic_pressure_pa, isa, speed_of_sound_mps
from .elements import Freeplay
from .flight import DrydenGust, FlightTrack, TestPoint, fly
from .integrate import Integrator, Trajectory
from .scenario import Scenario
from .sensors import AntiAlias, flight_channel_noise, measure_accelerometers

__all__ = ["FlightSimulator", "TruthRecord", "simulate", "FAST_GROUP", "FLIGHT_GROUP"]

FAST_GROUP = "fast"
FLIGHT_GROUP = "flight"
FLIGHT_CHANNELS = ("nz_g", "mach", "cas_kt", "altitude_ft", "aoa_deg", "dynamic_pressure_pa",
                   "bank_angle_deg")
_TRUTH_RATE_HZ = 200.0


@dataclass
class TruthRecord:
    """What really happened in a synthetic flight (never written into its recording).

    ``series`` holds time histories at the flight-data rate: ``t_ns``,
    ``hinge_moment_static_nm`` (trim), ``hinge_moment_nm`` (true load in the actuator path),
    ``hinge_angle_deg``, ``nz_g``. ``zero_crossings``: static hinge moment through zero
    (time, Nz, rate). ``lco_intervals``: self-sustained oscillations of the surface outside
    excitation windows, at least 8 cycles with an envelope above half the freeplay (start,
    end, frequency, amplitude in deg and in g at each surface accelerometer).
    """

    scenario: str
    seed: int
    source: str
    parameters: dict
    description: str = ""
    series: dict = field(default_factory=dict)
    zero_crossings: list = field(default_factory=list)
    lco_intervals: list = field(default_factory=list)
    excitation_windows: list = field(default_factory=list)
    test_point_windows: list = field(default_factory=list)

    def to_json(self) -> str:
        return json.dumps(_jsonable(asdict(self)), indent=None, separators=(",", ":"))

    @classmethod
    def from_json(cls, text: str) -> "TruthRecord":
        doc = json.loads(text)
        doc["series"] = {k: np.asarray(v) for k, v in doc["series"].items()}
        return cls(**doc)


def _jsonable(obj):
    """Plain JSON types from dataclasses, numpy arrays and scalars (recursively)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, complex):
        return {"re": obj.real, "im": obj.imag}
    if hasattr(obj, "__dataclass_fields__"):
        return _jsonable(asdict(obj))
    return obj


@dataclass(frozen=True)
class _Piece:
    t0_s: float
    duration_s: float
    tp: TestPoint | None          # None: transition
    frm: TestPoint | None = None  # transition from
    to: TestPoint | None = None   # transition to


def _plan(s: Scenario) -> list[_Piece]:
    pieces, t = [], 0.0
    for i, tp in enumerate(s.test_points):
        if i > 0 and s.transition_s > 0:
            pieces.append(_Piece(t, s.transition_s, None, s.test_points[i - 1], tp))
            t += s.transition_s
        pieces.append(_Piece(t, tp.duration_s, tp))
        t += tp.duration_s
    return pieces


def _transition_track(p: _Piece, t_rel: np.ndarray, s: Scenario) -> FlightTrack:
    """Mach (or airspeed) and altitude blend linearly from one test point to the next."""
    w = np.clip(t_rel / p.duration_s, 0, 1)
    # from where the previous point ended (it may have descended to hold Mach in the turn)
    alt_from_ft = p.frm.altitude_ft - p.frm.descent_fpm * p.frm.duration_s / 60.0
    alt_m = ((1 - w) * alt_from_ft + w * p.to.altitude_ft) * FT_TO_M
    T, _, rho = isa(alt_m)
    a = speed_of_sound_mps(T)

    def tas_of(tp, alt_ft):
        return tp.tas_mps if tp.tas_mps is not None else tp.mach * float(
            speed_of_sound_mps(isa(alt_ft * FT_TO_M)[0]))

    tas = (1 - w) * tas_of(p.frm, alt_from_ft) + w * tas_of(p.to, p.to.altitude_ft)
    mach = tas / a
    q = dynamic_pressure_pa(rho, tas)
    # The pilot unloads from the last Nz of the previous point over the first 40 % of the
    # transition (half-cosine), so the hinge moment has no step.
    nz_end = p.frm.manoeuvres[-1].nz_at(np.array([p.frm.manoeuvres[-1].duration_s]))[0]
    wu = np.clip(t_rel / (0.4 * p.duration_s), 0, 1)
    nz = 1.0 + (nz_end - 1.0) * (0.5 + 0.5 * np.cos(np.pi * wu))
    hm = ((1 - w) * p.frm.preload_nm + w * p.to.preload_nm)
    if s.hinge is not None:
        hm = hm + s.hinge.hinge_moment_nm(q, nz, s.aircraft)
    aoa = np.zeros_like(t_rel)
    if s.aircraft is not None:
        cl = nz * s.aircraft.mass_kg * 9.80665 / (q * s.aircraft.wing_area_m2)
        aoa = (cl - s.aircraft.cl0) / s.aircraft.cl_alpha_per_rad
    z = np.zeros_like(t_rel)
    bank = np.arccos(np.clip(1.0 / np.maximum(nz, 1.0), -1, 1))
    return FlightTrack(t_rel, alt_m, mach, tas, np.asarray(cas_from_mach(mach, alt_m)), rho, q,
                       nz, aoa, bank, np.broadcast_to(hm, t_rel.shape).astype(float), z, z)


def _track(s: Scenario, plan: list[_Piece], t: np.ndarray) -> FlightTrack:
    """Flight state at flight times ``t`` (s from the first test point)."""
    parts = []
    for p in plan:
        sel = (t >= p.t0_s) & (t < p.t0_s + p.duration_s)
        if p is plan[-1]:
            sel = t >= p.t0_s
        if not sel.any():
            continue
        tr = t[sel] - p.t0_s
        parts.append((sel, fly(p.tp, tr, s.aircraft, s.hinge) if p.tp is not None
                      else _transition_track(p, tr, s)))
    out = {k: np.empty(len(t)) for k in FlightTrack.__dataclass_fields__}
    for sel, tr in parts:
        for k in out:
            out[k][sel] = getattr(tr, k)
    out["t_s"] = t
    return FlightTrack(**out)


def _slice_track(tr: FlightTrack, a: int, b: int) -> FlightTrack:
    return FlightTrack(**{k: getattr(tr, k)[a:b] for k in FlightTrack.__dataclass_fields__})


def _command(plan: list[_Piece], t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """FCS excitation command (rad) and rate at flight times ``t``."""
    from .flight import excitation_command

    cmd = np.zeros_like(t)
    rate = np.zeros_like(t)
    for p in plan:
        if p.tp is None or not p.tp.excitations:
            continue
        # Only where an excitation window overlaps these times.
        if not any(t[0] <= p.t0_s + e.start_s + e.duration_s and p.t0_s + e.start_s <= t[-1]
                   for e in p.tp.excitations):
            continue
        sel = (t >= p.t0_s) & (t < p.t0_s + p.duration_s)
        if sel.any():
            c, r = excitation_command(p.tp, t[sel] - p.t0_s)
            cmd[sel], rate[sel] = c, r
    return cmd, rate


class FlightSimulator:
    """The scenario as a block source.

    Parameters
    ----------
    scenario : Scenario
        What to fly.
    duration_s : float, optional
        Stop after this much flight time (test points), e.g. for a short demo.
    """

    def __init__(self, scenario: Scenario, duration_s: float | None = None):
        self.scenario = s = scenario
        self._plan = _plan(s)
        total = self._plan[-1].t0_s + self._plan[-1].duration_s
        self.flight_duration_s = total if duration_s is None else min(total, duration_s)
        self.registry = self._build_registry()
        self.fast_channels = tuple([s.strain_gauge.name] + [a.name for a in s.accelerometers]
                                   + [s.position.name, "excitation_cmd_deg"])
        self.metadata = FlightMetadata(
            s.flight_id or s.name, aircraft=s.doc.get("aircraft", {}).get("name", ""),
            test_point="; ".join(self._tp_line(tp) for tp in s.test_points),
            # Neither the scenario's name nor its description: they may say what the flight
            # was built to show. Those stay in the truth record.
            description="synthetic flight", source="simulator",
            scenario=json.dumps(self._flight_card(), separators=(",", ":")))
        self.truth = TruthRecord(s.name, s.seed, s.source, self._truth_parameters(),
                                 s.description.strip())
        self.t_flight0_ns = int(round((s.ground_s + s.gap_s) * 1e9))

    # -- public -----------------------------------------------------------------------

    def __iter__(self) -> Iterator[Block]:
        yield from self._ground_blocks()
        yield from self._flight_blocks()

    def run(self) -> list[Block]:
        """All blocks of the flight (fills :attr:`truth`)."""
        return list(self)

    # -- descriptions -------------------------------------------------------------------

    @staticmethod
    def _tp_line(tp: TestPoint) -> str:
        speed = f"{tp.tas_mps:g} m/s" if tp.tas_mps is not None else f"M{tp.mach:.2f}"
        mans = ", ".join(m.kind for m in tp.manoeuvres)
        return f"{tp.name} {speed} {tp.altitude_ft:.0f} ft ({mans})"

    def _flight_card(self) -> dict:
        """The flight plan as the test team knows it: points, manoeuvres, excitations. No
        physics parameters (those are in the truth record)."""
        card = []
        for p in self._plan:
            if p.tp is None:
                continue
            tp = p.tp
            card.append({
                "name": tp.name, "start_s": self.scenario.ground_s + self.scenario.gap_s + p.t0_s,
                "mach": tp.mach, "altitude_ft": tp.altitude_ft,
                "manoeuvres": [asdict(m) for m in tp.manoeuvres],
                "excitations": [asdict(e) for e in tp.excitations]})
        return {"test_points": card}

    def _truth_parameters(self) -> dict:
        s = self.scenario

        def el(e):
            d = asdict(e)
            d["type"] = type(e).__name__
            return d

        st = s.structure
        if hasattr(st, "rfa"):  # a modal model: matrices, Roger fit summary
            structure = {"kind": "modal", "modes": list(st.modes), "M": st.M, "C": st.C,
                         "K": st.K, "reference_length_m": st.reference_length_m,
                         "hinge_mode": st.hinge_mode, "reference_mach": st.reference_mach,
                         "roger_lags": st.rfa.lags, "roger_max_term_error": st.rfa.max_error}
        else:
            structure = asdict(st)
        return {"structure": structure,
                "elements": [el(e) for e in s.elements],
                "actuator": asdict(s.actuator) if s.actuator else None,
                "strain_gauge": asdict(s.strain_gauge),
                "accelerometers": [asdict(a) for a in s.accelerometers],
                "hinge_moment": asdict(s.hinge) if s.hinge else None,
                "turbulence": {"sigma_mps": s.turbulence_sigma_mps,
                               "length_m": s.turbulence_length_m,
                               # (only when on: plain-gust truth records are unchanged)
                               **({"patch_sigma_log": s.turbulence_patch_sigma_log,
                                   "patch_time_s": s.turbulence_patch_time_s}
                                  if s.turbulence_patch_sigma_log > 0 else {})},
                "compressibility": s.compressibility,
                "aircraft": asdict(s.aircraft) if s.aircraft else None,
                "position_sensor": asdict(s.position),
                "test_points": [{"name": tp.name, "preload_nm": tp.preload_nm,
                                 "kick_deg": tp.kick_deg} for tp in s.test_points]}

    def _build_registry(self) -> ChannelRegistry:
        s = self.scenario
        std = default_registry()
        reg = ChannelRegistry()
        fast = s.output_rate_hz

        def add(name, unit, quantity, rate, desc):
            if name in std:
                spec = std.get(name)
                reg.register(ChannelSpec(name, spec.unit, spec.quantity, rate, spec.description))
            else:
                reg.register(ChannelSpec(name, unit, quantity, rate, desc))

        add(s.strain_gauge.name, "N·m", "hinge_moment", fast, "hinge moment (strain gauge)")
        for a in s.accelerometers:
            add(a.name, "g", "acceleration", fast, f"accelerometer ({a.location})")
        add(s.position.name, "deg", "angle", fast, "surface rotation")
        add("excitation_cmd_deg", "deg", "angle", fast, "FCS excitation command")
        for c in FLIGHT_CHANNELS:
            add(c, "1", "other", s.flight_rate_hz, c)
        return reg

    # -- ground phase -----------------------------------------------------------------------

    def _ground_blocks(self) -> Iterator[Block]:
        s = self.scenario
        rng = np.random.default_rng([s.seed, 1])
        n_blk = int(round(s.block_s * s.output_rate_hz))
        n_total = int(round(s.ground_s * s.output_rate_hz)) // n_blk * n_blk
        step = 1e9 / s.output_rate_hz
        hm = np.full(n_blk, s.ground_hinge_moment_nm)
        for k, i0 in enumerate(range(0, n_total, n_blk)):
            cols = [s.strain_gauge.measure(hm, rng)]
            cols += [a.measure(np.ones(n_blk), rng) for a in s.accelerometers]
            cols += [s.position.measure(np.zeros(n_blk), rng), np.zeros(n_blk)]
            yield Block(FAST_GROUP, k, int(round(i0 * step)), s.output_rate_hz,
                        self.fast_channels, np.column_stack(cols).astype(np.float32))
        self._fast_seq = n_total // n_blk
        n_fl = int(round(s.ground_s * s.flight_rate_hz))
        if n_fl:
            T, p, rho = isa(0.0)
            vals = {"nz_g": 1.0, "mach": 0.0, "cas_kt": 0.0, "altitude_ft": 0.0, "aoa_deg": 0.0,
                    "dynamic_pressure_pa": 0.0, "bank_angle_deg": 0.0}
            cols = [flight_channel_noise(c, np.full(n_fl, vals[c]), rng) for c in FLIGHT_CHANNELS]
            yield Block(FLIGHT_GROUP, 0, 0, s.flight_rate_hz, FLIGHT_CHANNELS,
                        np.column_stack(cols).astype(np.float32))
        self._flight_seq = 1 if n_fl else 0

    # -- flight ---------------------------------------------------------------------------

    def _flight_blocks(self) -> Iterator[Block]:
        s = self.scenario
        fs_out, os_ = s.output_rate_hz, s.oversampling
        fs_int = fs_out * os_
        h = 1.0 / fs_int
        n_blk = int(round(s.block_s * fs_out))
        # Segment: whole blocks and whole flight-data samples.
        k = 1
        while abs(k * s.block_s * s.flight_rate_hz - round(k * s.block_s * s.flight_rate_hz)) > 1e-9:
            k += 1
        # One-second segments amortise the per-segment work (flight state, filters).
        seg_out = n_blk * max(k, int(round(1.0 / s.block_s)) // k * k or k)
        seg_int = seg_out * os_
        fl_every = int(round(fs_int / s.flight_rate_hz))
        n_segments = int(self.flight_duration_s * fs_out) // seg_out
        model = s.model
        # Re-discretise when airspeed or density moved by 1 % (the aerodynamic matrices by
        # about 2 %); a crossing is located to h / 2**18 (1 ns at 4 kHz).
        it = Integrator(model, h, rel_tol=1e-2, levels=18)
        # (a fourth stream for the turbulence patches: the first three are as they were)
        seeds = np.random.SeedSequence([s.seed, 2]).spawn(4)
        rng_turb, rng_sens, rng_fl, rng_patch = (np.random.default_rng(x) for x in seeds)
        gust = DrydenGust(s.turbulence_sigma_mps, s.turbulence_length_m, h, rng_turb,
                          s.turbulence_patch_sigma_log, s.turbulence_patch_time_s, rng_patch)
        n_fast = len(self.fast_channels)
        # Every fast channel, the FCS command included, passes the same anti-alias filter:
        # command-to-response transfer functions then carry no relative filter delay.
        aa = AntiAlias(n_fast, fs_int, os_)
        step_out_ns = 1e9 / fs_out
        truth_every = max(1, int(round(fs_int / _TRUTH_RATE_HZ)))
        hinge_name = s.structure.dof_names[s.structure.hinge_dof]
        flap_x = getattr(s.structure, "flap_hinge_x_m", None)
        if flap_x is None:
            flap_x = (s.structure.c - s.structure.a) * s.structure.b_m if getattr(
                s.structure, "c", None) is not None else 0.0
        for a in s.accelerometers:
            if a.mode_shape is not None and len(a.mode_shape) != s.structure.n_dof:
                raise ValueError(f"accelerometer {a.name}: mode_shape has {len(a.mode_shape)} "
                                 f"values, the structure has {s.structure.n_dof} modes")
        truth_fine: dict[str, list] = {"t_ns": [], "angle": [], "cmd": []}
        truth_fine.update({a.name: [] for a in s.accelerometers})
        truth_slow: dict[str, list] = {k2: [] for k2 in ("t_ns", "hinge_moment_static_nm",
                                                         "hinge_moment_nm", "hinge_angle_deg",
                                                         "nz_g")}
        # Kicks land on the exact step where their test point starts.
        kick_steps = {int(round(p.t0_s / h)): math.radians(p.tp.kick_deg) for p in self._plan
                      if p.tp is not None and p.tp.kick_deg}
        # The flight plan does not depend on the response: its state at the flight-data rate
        # is computed once for the whole flight.
        n_fl_total = n_segments * (seg_int // fl_every) + 1
        track = _track(s, self._plan, np.arange(n_fl_total) * (fl_every * h))
        for seg in range(n_segments):
            i0 = seg * seg_int
            t = (i0 + np.arange(seg_int)) * h
            # The flight state is smooth: evaluate it at the flight-data rate (plus the end
            # point) and interpolate; the excitation command is evaluated at every step.
            j0 = seg * (seg_int // fl_every)
            t_fl = (i0 + np.arange(0, seg_int + 1, fl_every)) * h
            tr = _slice_track(track, j0, j0 + len(t_fl))
            cmd, cmd_rate = _command(self._plan, t)
            mid = len(t_fl) // 2
            if it.asm is None:
                it.set_condition(float(tr.tas_mps[0]), float(tr.rho_kgm3[0]),
                                 s.aero_scale(float(tr.mach[0])))
            asm = it.asm
            hm_static = np.interp(t, t_fl, tr.hinge_moment_static_nm)
            nz_int = np.interp(t, t_fl, tr.nz)
            U = np.zeros((seg_int, asm.m))
            U[:, asm.i_one] = 1.0
            U[:, s.structure.hinge_dof] = hm_static / s.structure.span_m
            U[:, asm.i_gust] = gust.sample(seg_int, float(tr.tas_mps[mid]))
            U[:, asm.i_cmd] = cmd
            U[:, asm.i_cmd_rate] = cmd_rate
            if it.state is None:
                it.reset(self._equilibrium(asm, U[0]), U[0])
            traj = self._advance_segment(it, U, t, t_fl, tr, kick_steps, i0, s)
            asm = it.asm
            qdd = {name: traj.acc[:, i] for i, name in enumerate(s.structure.dof_names)}
            angle = traj.x[:, asm.pos_index[s.structure.hinge_dof]]
            hm_true = asm.hinge_load(traj.x, U, traj.f_smooth, hinge_name) * s.structure.span_m
            true = np.empty((seg_int, n_fast))
            true[:, 0] = hm_true
            for j, a in enumerate(s.accelerometers):
                true[:, 1 + j] = a.true_g(nz_int, qdd, flap_x)
            true[:, -2] = angle
            true[:, -1] = cmd
            filt = aa(true)
            cmd_out = np.degrees(filt[:, -1])
            data = np.empty((seg_out, n_fast), np.float32)
            data[:, 0] = s.strain_gauge.measure(filt[:, 0], rng_sens)
            data[:, 1:1 + len(s.accelerometers)] = measure_accelerometers(
                s.accelerometers, filt[:, 1:1 + len(s.accelerometers)], rng_sens)
            data[:, -2] = s.position.measure(filt[:, -2], rng_sens)
            data[:, -1] = cmd_out
            data.flags.writeable = False  # blocks share it without copies
            t0_ns_seg = self.t_flight0_ns + int(round(seg * seg_out * step_out_ns))
            for b0 in range(0, seg_out, n_blk):
                t0 = self.t_flight0_ns + int(round((seg * seg_out + b0) * step_out_ns))
                # The simulator guarantees the block invariants (checked once by the test
                # suite against the validating constructor).
                yield Block.trusted(FAST_GROUP, self._fast_seq, t0, fs_out, self.fast_channels,
                                    data[b0:b0 + n_blk])
                self._fast_seq += 1
            sl = slice(0, seg_int, fl_every)
            fs_ = slice(0, len(t_fl) - 1)  # the flight samples of this segment
            fl = {"nz_g": tr.nz[fs_], "mach": tr.mach[fs_],
                  "cas_kt": tr.cas_mps[fs_] / KT_TO_MPS,
                  "altitude_ft": tr.altitude_m[fs_] / FT_TO_M,
                  "aoa_deg": np.degrees(tr.aoa_rad[fs_]), "dynamic_pressure_pa": tr.q_pa[fs_],
                  "bank_angle_deg": np.degrees(tr.bank_rad[fs_])}
            fcols = [flight_channel_noise(c, fl[c], rng_fl) for c in FLIGHT_CHANNELS]
            yield Block(FLIGHT_GROUP, self._flight_seq, t0_ns_seg, s.flight_rate_hz,
                        FLIGHT_CHANNELS, np.column_stack(fcols).astype(np.float32))
            self._flight_seq += 1
            # truth
            t_ns_int = self.t_flight0_ns + np.round(t * 1e9).astype(np.int64)
            tsl = slice(0, seg_int, truth_every)
            truth_fine["t_ns"].append(t_ns_int[tsl])
            truth_fine["angle"].append(angle[tsl])
            truth_fine["cmd"].append(cmd[tsl])
            for j, a in enumerate(s.accelerometers):
                truth_fine[a.name].append(true[tsl, 1 + j])
            truth_slow["t_ns"].append(t_ns_int[sl])
            truth_slow["hinge_moment_static_nm"].append(tr.hinge_moment_static_nm[fs_])
            truth_slow["hinge_moment_nm"].append(hm_true[sl])
            truth_slow["hinge_angle_deg"].append(np.degrees(angle[sl]))
            truth_slow["nz_g"].append(tr.nz[fs_])
        self._finish_truth(truth_fine, truth_slow)

    def _equilibrium(self, asm, u) -> np.ndarray:
        """Static equilibrium under the first inputs (the surface resting where the static
        hinge moment holds it), found region by region."""
        n = asm.n
        best = np.zeros(n)
        for r in range(asm.n_regions):
            A, B = asm.region_matrices(r)
            try:
                x = np.linalg.lstsq(A, -(B @ u), rcond=None)[0]
            except np.linalg.LinAlgError:
                continue
            if np.allclose(A @ x + B @ u, 0, atol=1e-9 * (1 + np.abs(B @ u).max())) and \
                    asm.region_of(x, u) == r:
                return x
        return best

    def _advance_segment(self, it, U, t, t_fl, tr, kick_steps: dict, i0: int, s):
        """Propagate one segment in sub-steps of 0.1 s, each at the flight condition of its
        middle (re-discretising when it moved more than the integrator's tolerance), and
        apply any kick at its exact step."""
        n = len(U)
        sub = max(1, int(round(0.1 * s.internal_rate_hz)))
        kicks = {k - i0 for k in kick_steps if i0 <= k < i0 + n}
        grid = sorted({0, n, *range(0, n, sub), *kicks})

        # The flight condition at the middle of each 0.1 s piece ...
        tm = t[[(a + b - 1) // 2 for a, b in zip(grid[:-1], grid[1:])]]
        tas = np.interp(tm, t_fl, tr.tas_mps)
        rho = np.interp(tm, t_fl, tr.rho_kgm3)
        mach = np.interp(tm, t_fl, tr.mach)
        conds = [(float(u), float(r), s.aero_scale(float(m))) for u, r, m in zip(tas, rho, mach)]
        # ... and pieces merged while it stays within the integrator's tolerance of the first
        # one (one kernel call per segment in steady flight); a kick always starts a piece.
        pieces = []  # (start, end, condition)
        for j, (a, b) in enumerate(zip(grid[:-1], grid[1:])):
            if pieces and a not in kicks and it.same_condition(*pieces[-1][2], *conds[j]):
                pieces[-1] = (pieces[-1][0], b, pieces[-1][2])
            else:
                pieces.append((a, b, conds[j]))
        parts = []
        for a, b, cond in pieces:
            if a + i0 in kick_steps:
                x = it.state.x.copy()
                x[it.asm.pos_index[s.structure.hinge_dof]] += kick_steps[a + i0]
                it.reset(x, U[a], it.state.z)
            it.set_condition(*cond)
            parts.append(it.advance(U[a:b]))
        if len(parts) == 1:
            return parts[0]
        return Trajectory(np.concatenate([p.x for p in parts]),
                          np.concatenate([p.region for p in parts]),
                          np.concatenate([p.f_smooth for p in parts]), U,
                          sum(p.crossings for p in parts),
                          np.concatenate([p.acc for p in parts]))

    def _finish_truth(self, fine: dict, slow: dict) -> None:
        s = self.scenario
        if not slow["t_ns"]:
            return
        ser = {k: np.concatenate(v) for k, v in slow.items()}
        self.truth.series = ser
        # zero crossings of the static (trim) hinge moment
        hm, t_ns, nz = ser["hinge_moment_static_nm"], ser["t_ns"], ser["nz_g"]
        sgn = np.sign(hm)
        for i in np.flatnonzero(sgn[:-1] * sgn[1:] < 0):
            w = hm[i] / (hm[i] - hm[i + 1])
            dt = (t_ns[i + 1] - t_ns[i]) / 1e9
            self.truth.zero_crossings.append({
                "t_ns": int(t_ns[i] + w * (t_ns[i + 1] - t_ns[i])),
                "nz_g": float(nz[i] + w * (nz[i + 1] - nz[i])),
                "rate_nm_per_s": float((hm[i + 1] - hm[i]) / dt)})
        for p in self._plan:
            if p.tp is None:
                continue
            t0 = self.t_flight0_ns + int(p.t0_s * 1e9)
            self.truth.test_point_windows.append({"name": p.tp.name, "t_start_ns": t0,
                                                  "t_end_ns": t0 + int(p.duration_s * 1e9)})
            for e in p.tp.excitations:
                a = t0 + int(e.start_s * 1e9)
                self.truth.excitation_windows.append({"kind": e.kind, "t_start_ns": a,
                                                      "t_end_ns": a + int(e.duration_s * 1e9)})
        self.truth.lco_intervals = _lco_intervals(
            np.concatenate(fine["t_ns"]), np.concatenate(fine["angle"]),
            np.concatenate(fine["cmd"]),
            {a.name: np.concatenate(fine[a.name]) for a in s.accelerometers
             if a.location == "surface"},
            self._freeplay_half_width(), hm_static=(t_ns, hm))

    def _freeplay_half_width(self) -> float:
        """Scale of the truth's LCO amplitude criterion: the freeplay; friction alone
        sustains oscillations of the order of 0.05 deg; with no nonlinear element the
        system is linear and only a divergent oscillation (beyond 1 deg) counts."""
        for e in self.scenario.elements:
            if isinstance(e, Freeplay) and e.enabled:
                return e.half_width_rad
        if not any(e.enabled for e in self.scenario.elements):
            return math.radians(2.0)
        return math.radians(0.05)


def _lco_intervals(t_ns, angle, cmd, accels: dict, half_width: float, hm_static) -> list:
    """Self-sustained surface oscillation, away from excitation: envelope of the rotation
    about its 0.5 s moving mean above half the freeplay for at least 8 cycles."""
    if len(t_ns) < 10:
        return []
    fs = 1e9 / np.median(np.diff(t_ns))
    w = max(3, int(round(0.5 * fs)))
    kernel = np.ones(w) / w
    mean = np.convolve(angle, kernel, mode="same")
    osc = angle - mean
    env_w = max(3, int(round(0.3 * fs)))
    from scipy.ndimage import maximum_filter1d

    env = maximum_filter1d(np.abs(osc), env_w)
    forced = maximum_filter1d((np.abs(cmd) > 0).astype(np.uint8), int(round(1.0 * fs))) > 0
    on = (env > 0.5 * half_width) & ~forced
    out = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(np.int8), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        seg = osc[a:b]
        zc = np.flatnonzero((seg[:-1] < 0) & (seg[1:] >= 0))
        if len(zc) < 9:  # at least 8 full cycles make a sustained oscillation
            continue
        freq = (len(zc) - 1) / ((zc[-1] - zc[0]) / fs)
        amp_g = {k: float(np.percentile(np.abs(v[a:b] - np.mean(v[a:b])), 99))
                 for k, v in accels.items()}
        th, hm = hm_static
        j = int(np.searchsorted(th, t_ns[a]))
        out.append({"t_start_ns": int(t_ns[a]), "t_end_ns": int(t_ns[b - 1]),
                    "frequency_hz": float(freq),
                    "amplitude_deg": float(np.degrees(np.percentile(np.abs(seg), 99))),
                    "amplitude_g": amp_g,
                    "hinge_moment_static_nm_at_onset": float(hm[min(j, len(hm) - 1)])})
    return out


def simulate(scenario: Scenario, duration_s: float | None = None
             ) -> tuple[list[Block], TruthRecord, FlightSimulator]:
    """Fly the whole scenario: blocks, truth record, and the simulator (registry, metadata)."""
    sim = FlightSimulator(scenario, duration_s)
    blocks = sim.run()
    return blocks, sim.truth, sim
