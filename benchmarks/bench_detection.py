"""Detection benchmark: labelled synthetic flights through the detector pipeline.

    python benchmarks/bench_detection.py [--hours 10] [--quick] [--family both]
        [--amplitude-rules] [--ind-seed-base N] [--lco KEY=VALUE ...]

1. **LCO-free set** (false alarms): scenario (a) - wind-up turns through zero hinge moment
   with log sweeps and raps, mass-balanced surface - flown again and again with new seeds
   and turbulence of 0.3 to 2.0 m/s until ``--hours`` of flight (default 10 h).
2. **LCO set** (probability of detection, delay, frequency): the Conner et al. (1997)
   section of scenario (c) with its freeplay scaled from 0.015 to 2.12 deg (LCO amplitudes
   from about 0.05 g to 3.6 g) and its time scale stretched (LCOs of 5 to 16 Hz), and the
   wind-up-turn LCOs of scenario (b) with the surface frequencies scaled by 0.55-1.3; each
   flight once as recorded and once with 2 % of the telemetry blocks lost (dropouts).
   Truth: the simulator's LCO intervals (never seen by the detectors). The reference onset
   of an LCO is when its envelope first reaches 80 % of the level it keeps (the kick that
   starts a tunnel LCO is not the LCO); delay = declaration time - reference onset.
3. **Modal set**: scenario (d) (five test points towards flutter) with six seeds: every
   ambient estimate of the bending mode against the model's eigenvalue at its test point
   (error, and error in units of the stated sigma), and, on the same 30 s windows, the
   covariance-driven SSI of the ``strid`` package (Frøseth) as the peer, for accuracy and
   speed. ``strid`` is optional (``pip install strid``); the peer is skipped without it.

4. **Independent family** (``testgen/``, no simulator code): LCO-free recordings (one to
   three modes of 1-5 % damping, one of at most 2.5 % in 6-14 Hz, patchy Dryden turbulence,
   every other one at 0.3 g band rms) for ``--hours``, and inserted LCOs at amplitude ratios
   1-6 to the band rms of the random response around them: PoD and delay against the ratio.

5. **Slow zero crossings** (``testgen.slow_windup_spec``): wind-up turns taking the static
   moment through zero at 5-15 N·m/s under a dynamic moment of 5-25 N·m rms, once with the
   dynamic part in the modes as drawn and once in a 2 Hz mode with a +-25 N·m band (the
   chatter case). Per pass: crossings found (one expected), Nz error against the truth and
   whether it lies within the stated 95 % interval, time error and its interval.

6. **Modal on the independent family**: the same LCO-free testgen recordings with the modal
   tracker configured from the recording's modes as an analyst would from a ground
   vibration test (``testgen.modal_bands``: +-15 % bands): false damping alarms
   (``damping_drop`` of any severity) per hour, and the share of ambient estimates whose
   damping error is within 2 sigma (target >= 90 %).

Targets (issue 4): zero false alarms over >= 10 h; every LCO >= 0.05 g detected; median
delay <= 1.5 s at 5-15 Hz. Issue 11: the same on the independent family.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from simulator import FlightSimulator, load_scenario
from simulator.atmosphere import FT_TO_M, isa, tas_from_mach
from simulator.elements import Freeplay
from simulator.flutter import modal_eigs
from telemetry_tools.modal_id import fit_ambient_mode, ssi_cov
from telemetry_tools.lco_detector import LcoConfig
from telemetry_tools.modal_tracker import ModalTrackerConfig
from telemetry_tools.events import Severity
from telemetry_tools.pipeline import Pipeline, PipelineConfig


def with_freeplay(sc, half_width_deg=None, stiffness_scale=1.0):
    out = []
    for e in sc.elements:
        if isinstance(e, Freeplay):
            e = replace(e, stiffness=e.stiffness * stiffness_scale,
                        half_width_rad=math.radians(half_width_deg) if half_width_deg
                        else e.half_width_rad)
        out.append(e)
    return replace(sc, elements=tuple(out))


def drop_blocks(blocks, fraction, seed):
    """Lose ``fraction`` of the fast-group blocks (telemetry dropouts), seeded."""
    rng = np.random.default_rng(seed)
    fast = max(b.rate_hz for b in blocks)
    return [b for b in blocks if b.rate_hz != fast or rng.random() >= fraction]


# -- 1. LCO-free set ------------------------------------------------------------------------

def widened_scenario(n: int, seed: int):
    """Scenario (a) widened the way issue 11 asks (the independent family's ranges): every
    other flight in patchy turbulence (log-normal intensity, 0.3-0.7 in log, patches of
    4-15 s), the bending mode at 9-13 Hz with 1-3 % structural damping, the hinge moment's
    range scaled by 0.1-1 (down to a few hundred N·m), every other flight with no ground
    run. Drawn from ``seed``; flight ``n`` cycles the turbulence level as before."""
    import re

    from simulator import parse_scenario

    rng = np.random.default_rng([seed, 11])
    text = (Path(__file__).resolve().parents[1] / "simulator" / "scenarios" /
            "ht_clearance_lco_free.toml").read_text(encoding="utf-8")
    sigma = (0.3, 0.6, 1.0, 1.5, 2.0)[n % 5]
    patchy = n % 2 == 1
    subs = {r"^damping_bending = .*$": f"damping_bending = {rng.uniform(0.01, 0.03):.4f}",
            r"^bending_hz = .*$": f"bending_hz = {rng.uniform(9.0, 13.0):.3f}",
            r"^ch_per_cl = .*$": f"ch_per_cl = {-0.15 * 10 ** rng.uniform(-1, 0):.5f}",
            r"^ground_s = .*$": f"ground_s = {5.0 if n % 4 < 2 else 0.0}",
            r"^seed = .*$": f"seed = {seed}",
            r"^sigma_mps = .*$": f"sigma_mps = {sigma}"
            + (f"\npatch_sigma_log = {rng.uniform(0.3, 0.7):.3f}\n"
               f"patch_time_s = {rng.uniform(4, 15):.2f}" if patchy else "")}
    for pat, rep in subs.items():
        text, k = re.subn(pat, rep, text, count=1, flags=re.M)
        if k != 1:
            raise RuntimeError(f"widened_scenario: {pat!r} not found in scenario (a)")
    return parse_scenario(text, f"widened:{seed}")


MODAL_A = {"modes": [{"name": "bending", "f_lo_hz": 7.0, "f_hi_hz": 15.0}],
           "channels": ["accel_surface_tip_g", "accel_surface_root_g"]}


def lco_free(hours: float, lco: LcoConfig, seed_base: int = 1000, widened: bool = False
             ) -> dict:
    base = load_scenario("ht_clearance_lco_free")
    sigmas = (0.3, 0.6, 1.0, 1.5, 2.0)
    flown_s, alarms, n, t_run, damping = 0.0, [], 0, 0.0, []
    modal = ModalTrackerConfig.from_dict(MODAL_A) if widened else None
    while flown_s < hours * 3600:
        sc = widened_scenario(n, seed_base + n) if widened else \
            replace(base, seed=seed_base + n, turbulence_sigma_mps=sigmas[n % len(sigmas)])
        sim = FlightSimulator(sc)
        blocks = sim.run()
        t0 = time.perf_counter()
        events = Pipeline(sim.registry, PipelineConfig(lco=lco, modal=modal)).run(blocks)
        t_run += time.perf_counter() - t0
        flown_s += (blocks[-1].end_ns - blocks[0].t0_ns) / 1e9
        alarms += [(n, e) for e in events if e.kind.value == "lco_onset"]
        damping += [(n, e) for e in events if e.kind.value == "damping_drop"]
        n += 1
    return {"flights": n, "hours": flown_s / 3600, "alarms": alarms, "detector_s": t_run,
            "damping": damping}


# -- 2. LCO set -----------------------------------------------------------------------------

def lco_flights(quick: bool):
    """(label, scenario) pairs."""
    c = load_scenario("conner_tunnel_sweep")
    out = []
    widths = (0.015, 0.15, 2.12) if quick else (0.015, 0.03, 0.06, 0.15, 0.5, 2.12)
    for hw in widths:
        for s in ((1.0,) if quick else (1.0, 1.5)):
            st = c.structure
            sc = replace(c, structure=replace(st, omega_h=st.omega_h * s,
                                              omega_alpha=st.omega_alpha * s,
                                              omega_beta=st.omega_beta * s),
                         test_points=tuple(replace(tp, tas_mps=tp.tas_mps * s,
                                                   kick_deg=1.5 * hw) for tp in c.test_points),
                         seed=2000 + len(out))
            out.append((f"tunnel freeplay {hw:.2f} deg, time x{1 / s:.2f}",
                        with_freeplay(sc, hw, s * s)))
    b = load_scenario("ht_clearance_lco")
    for fs in ((1.0,) if quick else (0.55, 0.8, 1.0, 1.3)):
        st = b.structure
        sc = replace(b, structure=replace(st, omega_h=st.omega_h * fs,
                                          omega_alpha=st.omega_alpha * fs),
                     seed=3000 + len(out))
        out.append((f"flight (b) surface frequencies x{fs}", with_freeplay(sc, None, fs * fs)))
    return out


def split_by_test_point(truth) -> list[dict]:
    """Truth LCO intervals cut at test-point boundaries (a tunnel LCO that carries on from
    one airspeed to the next is scored at each airspeed, at its own frequency)."""
    out = []
    for iv in truth.lco_intervals:
        cuts = [(max(iv["t_start_ns"], w["t_start_ns"]), min(iv["t_end_ns"], w["t_end_ns"]))
                for w in truth.test_point_windows
                if w["t_start_ns"] < iv["t_end_ns"] and iv["t_start_ns"] < w["t_end_ns"]]
        for a, b in cuts or [(iv["t_start_ns"], iv["t_end_ns"])]:
            if b - a > 1e9:
                out.append({**iv, "t_start_ns": a, "t_end_ns": b})
    return out


def lco_active(events, t_ns) -> bool:
    """Whether the detector had an LCO in progress (declared, not ended) at ``t_ns``.

    An ``lco_end`` closes the open episode whose onset it names (its time less its
    duration is the onset's time); two LCOs of one channel at different frequencies (a
    tunnel LCO that changes frequency at the next airspeed) are two episodes, and the end
    of the first does not end the second."""
    open_ = []  # onset times of the episodes in progress
    for e in sorted(events, key=lambda e: e.t_ns):
        if e.t_ns > t_ns:
            break
        if e.kind.value == "lco_onset":
            open_.append(e.t_ns)
        elif e.kind.value == "lco_end" and open_:
            t_on = e.t_ns - e.value("duration").value * 1e9
            k = min(range(len(open_)), key=lambda k: abs(open_[k] - t_on))
            if abs(open_[k] - t_on) < 1e6:  # 1 ms: the duration is rounded to ns in s
                open_.pop(k)
    return bool(open_)


def characterise(blocks, interval, channel):
    """From the measured channel over the truth interval (the LCOs here are far above the
    sensor noise): the reference onset (the envelope first reaches 80 % of its median), the
    local frequency over the second after it, whether the oscillation is sustained (at
    least 8 cycles within 30 % of its 90th-percentile envelope) or a burst, and its
    amplitude (99th percentile of the band-passed signal, g)."""
    from scipy import signal
    from scipy.ndimage import maximum_filter1d

    g = [b for b in blocks if channel in b.channels]
    t = np.concatenate([b.times_ns() for b in g])
    x = np.concatenate([np.asarray(b.data[:, b.channels.index(channel)], float) for b in g])
    fs = 1e9 / np.median(np.diff(t))
    y = signal.sosfiltfilt(signal.butter(2, (2.0, 40.0), btype="bandpass", fs=fs,
                                         output="sos"), x)
    sel = (t >= interval["t_start_ns"]) & (t <= interval["t_end_ns"])
    t, y = t[sel], y[sel]
    env = maximum_filter1d(np.abs(y), max(3, int(round(0.3 * fs))))
    k = int(np.argmax(env >= 0.8 * np.median(env)))
    up = np.flatnonzero((y[:-1] < 0) & (y[1:] >= 0))
    after = up[(t[up] >= t[k]) & (t[up] <= t[k] + 1e9)]
    f_local = ((len(after) - 1) / ((t[after[-1]] - t[after[0]]) / 1e9) if len(after) >= 3
               else interval["frequency_hz"])
    peaks = [np.max(np.abs(y[a:b])) for a, b in zip(up[:-1], up[1:])]
    level = np.percentile(peaks, 90) if peaks else 0.0
    sustained = sum(p >= 0.7 * level for p in peaks) >= 8
    amp = float(np.percentile(np.abs(y), 99))
    return int(t[k]), float(f_local), bool(sustained), amp


def score_lco(quick: bool, lco: LcoConfig) -> list[dict]:
    rows = []
    for label, sc in lco_flights(quick):
        sim = FlightSimulator(sc)
        blocks = sim.run()
        for dropout in (0.0, 0.02):
            run_blocks = drop_blocks(blocks, dropout, sc.seed) if dropout else blocks
            events = Pipeline(sim.registry, PipelineConfig(lco=lco)).run(run_blocks)
            onsets = [e for e in events if e.kind.value == "lco_onset"]
            for iv in split_by_test_point(sim.truth):
                ch = max(iv["amplitude_g"], key=iv["amplitude_g"].get)
                t_ref, f_local, sustained, amp = characterise(blocks, iv, ch)
                hits = [e for e in onsets if iv["t_start_ns"] - 1e9 <= e.t_ns <= iv["t_end_ns"]]
                carried = lco_active(events, iv["t_start_ns"])
                row = {"flight": label, "dropout": dropout, "amplitude_g": amp,
                       "frequency_hz": f_local, "channel": ch, "sustained": sustained,
                       "duration_s": (iv["t_end_ns"] - iv["t_start_ns"]) / 1e9,
                       "detected": bool(hits) or carried}
                if hits:
                    e = min(hits, key=lambda e: e.t_ns)
                    declared = e.t_ns + e.value("declared_after").value * 1e9
                    row["delay_s"] = (declared - t_ref) / 1e9
                    row["delay_truth_s"] = (declared - iv["t_start_ns"]) / 1e9
                    row["delay_cycles"] = row["delay_s"] * f_local
                    row["freq_error"] = e.value("frequency").value / f_local - 1
                rows.append(row)
            rows += [{"flight": label, "dropout": dropout, "false_alarm": True,
                      "t_s": e.t_ns / 1e9, "message": e.message}
                     for e in onsets if not any(iv["t_start_ns"] - 1e9 <= e.t_ns <= iv["t_end_ns"]
                                                for iv in sim.truth.lco_intervals)]
    return rows


# -- 4. The independent family (testgen/, no simulator code) -------------------------------

def independent_free(hours: float, lco: LcoConfig, seed_base: int) -> dict:
    """LCO-free recordings of the independent generator until ``hours``: every other one with
    its random response at 0.3 g band rms (a mode of at most 2.5 % damping in 6-14 Hz is in
    every draw), the rest at 0.05-0.3 g; patches reach about 3x that."""
    from testgen import draw_spec, generate

    flown, alarms, n, t_run, warnings = 0.0, [], 0, 0.0, []
    while flown < hours * 3600:
        rec = generate(draw_spec(seed_base + n, band_rms_g=0.3 if n % 2 else None))
        t0 = time.perf_counter()
        ev = Pipeline(rec.registry, PipelineConfig(lco=lco)).run(rec.blocks)
        t_run += time.perf_counter() - t0
        flown += rec.spec.duration_s
        alarms += [(seed_base + n, e) for e in ev if e.kind.value == "lco_onset"]
        warnings += [(seed_base + n, e) for e in ev if e.kind.value == "damping_drop"]
        n += 1
    return {"recordings": n, "hours": flown / 3600, "alarms": alarms, "warnings": warnings,
            "detector_s": t_run}


def independent_lco(ratios, per_ratio: int, lco: LcoConfig, seed_base: int) -> list[dict]:
    """One inserted LCO (5-15 Hz) per recording at each amplitude ratio (amplitude / band rms
    of the random response around it, as the generator's truth measures it)."""
    from testgen import draw_spec, generate

    rows = []
    for i, ratio in enumerate(ratios):
        for k in range(per_ratio):
            seed = seed_base + 1000 * i + k
            rec = generate(draw_spec(seed, lco=True, lco_ratio=ratio))
            ev = Pipeline(rec.registry, PipelineConfig(lco=lco)).run(rec.blocks)
            iv = rec.truth.lco_intervals[0]
            on = [e for e in ev if e.kind.value == "lco_onset"]
            hit = [e for e in on if iv["t_start_ns"] - 1e9 <= e.t_ns <= iv["t_end_ns"]]
            amp = max(iv["amplitude_g"].values())
            near = min(abs(f / iv["frequency_hz"] - 1) / z for f, z in rec.truth.modes)
            row = {"seed": seed, "ratio_asked": ratio, "ratio": iv["ratio"], "amplitude_g": amp,
                   "frequency_hz": iv["frequency_hz"], "detected": bool(hit),
                   "false": len(on) - len(hit), "mode_distance": near}
            if hit:
                e = min(hit, key=lambda e: e.t_ns)
                row["delay_s"] = (e.t_ns + e.value("declared_after").value * 1e9
                                  - iv["t_ref_ns"]) / 1e9
            rows.append(row)
    return rows


def print_independent(args, lco: LcoConfig) -> None:
    fa = independent_free(args.hours, lco, args.ind_seed_base)
    tuned = args.ind_seed_base < 100_000  # seeds 0-29, 500-519, 1000-1332, 50000-55007 tuned it
    print(f"4. Independent family (testgen/, seeds from {args.ind_seed_base}; "
          f"{'among the seeds the LCO evidence test was tuned on (0-29, 500-519, 1000-1332, 50000-55007, 100039)' if tuned else 'held out: the evidence test was tuned on seeds 0-29, 500-519, 1000-1332, 50000-55007 and 100039; 100000-159999 were measured before the last rules were added'}):")
    print(f"   LCO-free: {fa['recordings']} recordings, {fa['hours']:.2f} h: "
          f"{len(fa['alarms'])} false LCO alarms = {len(fa['alarms']) / fa['hours']:.3f} per hour "
          f"(target 0); detectors at {fa['hours'] * 3600 / fa['detector_s']:.0f}x real time")
    for seed, e in fa["alarms"][:6]:
        print(f"     seed {seed} at {e.t_ns / 1e9:.1f} s: {e.message}")
    ratios = (1.0, 1.5, 2.0, 3.0, 4.0, 6.0)
    rows = independent_lco(ratios, 8 if args.quick else 25, lco, args.ind_seed_base + 50_000)
    print("   inserted LCOs, probability of detection against the amplitude ratio (amplitude / "
          "band rms of the random response around it, 4-40 Hz):")
    print("     ratio   n   PoD   delay median (s)  [5-15 Hz]   false onsets")
    for r in ratios:
        sub = [x for x in rows if x["ratio_asked"] == r and x["amplitude_g"] >= 0.05]
        d = [x["delay_s"] for x in sub if x["detected"]]
        print(f"     {r:4.1f}  {len(sub):3d}  {np.mean([x['detected'] for x in sub]):.2f}   "
              f"{np.median(d) if d else float('nan'):6.2f}                    "
              f"{sum(x['false'] for x in sub)}")
    big = [x for x in rows if x["ratio"] >= 2 and x["amplitude_g"] >= 0.05]
    miss = [x for x in big if not x["detected"]]
    d = [x["delay_s"] for x in big if x["detected"]]
    print(f"   measured ratio >= 2 (and >= 0.05 g): detected {len(big) - len(miss)}/{len(big)}, "
          f"median delay {np.median(d):.2f} s (target <= 1.5 s)")
    for x in miss[:8]:
        print(f"     missed: seed {x['seed']}: ratio {x['ratio']:.2f}, {x['amplitude_g']:.3f} g at "
              f"{x['frequency_hz']:.1f} Hz, {x['mode_distance']:.1f} half-bandwidths from a mode")


# -- 5. Slow zero crossings -------------------------------------------------------------------


def score_crossings(n: int, seed_base: int, low_mode_hz: float | None) -> dict:
    from testgen import generate, slow_windup_spec
    from telemetry_tools.zero_crossing import ZeroCrossingConfig

    rows, extra, missed, n_pass = [], 0, 0, 0
    for seed in range(seed_base, seed_base + n):
        rec = generate(slow_windup_spec(seed, low_mode_hz=low_mode_hz))
        cfg = PipelineConfig(zero_crossing=(ZeroCrossingConfig(
            channel="HM_ELEV_L", **({"band_nm": 25.0} if low_mode_hz else {})),))
        ev = [e for e in Pipeline(rec.registry, cfg).run(rec.blocks)
              if e.kind.value == "zero_crossing"]
        used = set()
        for z in rec.truth.crossings:
            n_pass += 1
            near = [e for e in ev if abs(e.t_ns - z["t_ns"]) < 20e9 and id(e) not in used]
            if not near:
                missed += 1
                continue
            e = min(near, key=lambda e: abs(e.t_ns - z["t_ns"]))
            used.add(id(e))
            names = {q.name for q in e.values}
            nz_err = e.value("nz").value - z["nz_g"] if "nz" in names else math.nan
            nz_ci = e.value("nz_ci95").value if "nz_ci95" in names else math.nan
            rows.append({"nz_err": nz_err, "nz_ci": nz_ci, "t_err": (e.t_ns - z["t_ns"]) / 1e9,
                         "t_ci": e.value("t_ci95").value})
        extra += len(ev) - len(used)
    return {"passes": n_pass, "rows": rows, "extra": extra, "missed": missed, "recordings": n}


def print_crossings(args) -> None:
    print(f"5. Slow zero crossings (independent family, testgen.slow_windup_spec, seeds from "
          f"{args.ind_seed_base + 80_000}; 5-15 N·m/s, 5-25 N·m rms dynamic moment):")
    for low, label in ((None, "dynamic moment in the drawn modes, default band"),
                       (2.0, "dynamic moment in a 2 Hz mode, +-25 N·m band")):
        r = score_crossings(args.crossings, args.ind_seed_base + 80_000, low)
        x = r["rows"]
        nz = np.array([abs(q["nz_err"]) for q in x])
        ok = np.array([abs(q["nz_err"]) <= 0.05 or abs(q["nz_err"]) <= q["nz_ci"] for q in x])
        in_ci = np.array([abs(q["nz_err"]) <= q["nz_ci"] for q in x])
        t_in = np.array([abs(q["t_err"]) <= q["t_ci"] for q in x])
        print(f"   {label}: {r['recordings']} recordings, {r['passes']} passes: "
              f"{r['missed']} missed, {r['extra']} extra crossings (chatter); "
              f"|Nz error| median {np.nanmedian(nz):.3f} g, max {np.nanmax(nz):.3f} g, "
              f"<= 0.05 g in {np.mean(nz <= 0.05):.0%}; within the 95 % interval "
              f"{np.mean(in_ci):.0%}; either {np.mean(ok):.0%} (target >= 95 %); "
              f"|time error| median {np.median([abs(q['t_err']) for q in x]):.2f} s, within "
              f"its interval {np.mean(t_in):.0%}")


# -- 6. Modal on the independent family -------------------------------------------------------


def independent_modal(hours: float, seed_base: int) -> dict:
    from testgen import draw_spec, generate, modal_bands

    flown, n, alarms, within, total, t_run = 0.0, 0, [], 0, 0, 0.0
    while flown < hours * 3600:
        seed = seed_base + n
        rec = generate(draw_spec(seed, band_rms_g=0.3 if n % 2 else None))
        cfg = PipelineConfig(lco=None, modal=ModalTrackerConfig.from_dict(
            {"modes": modal_bands(rec.truth), "channels": ["AZ_ELEV_TIP", "AZ_FUS_AFT"]}))
        p = Pipeline(rec.registry, cfg)
        t0 = time.perf_counter()
        ev = p.run(rec.blocks)
        t_run += time.perf_counter() - t0
        truth = sorted(rec.truth.modes)
        for e in p.modal.history:
            if e.method == "ambient":
                # a band's second track is scored against the nearest true mode; the
                # named one against its band's (modal_bands names band k "m<k>")
                z = min(truth, key=lambda fz: abs(fz[0] - e.frequency_hz))[1] \
                    if e.second_track else truth[int(e.band[1:])][1]
                total += 1
                within += abs(e.damping_ratio - z) <= 2 * e.sigma_damping_ratio
        alarms += [(seed, e) for e in ev if e.kind.value == "damping_drop"]
        flown += rec.spec.duration_s
        n += 1
    return {"recordings": n, "hours": flown / 3600, "alarms": alarms, "within": within,
            "total": total, "detector_s": t_run}


def print_independent_modal(args) -> None:
    hours = args.modal_hours if args.modal_hours is not None else args.hours
    r = independent_modal(hours, args.ind_seed_base)
    tuned = args.ind_seed_base < 100_000
    print(f"6. Modal on the independent family (seeds from {args.ind_seed_base}; "
          f"{'among the tuning seeds (0-399: the damping sigma and alarms were tuned there)' if tuned else 'held out: the damping sigma and alarms were tuned on seeds 0-399'}): "
          f"{r['recordings']} recordings, {r['hours']:.2f} h: {len(r['alarms'])} damping alarms "
          f"(target 0); ambient damping within 2 sigma of the truth in "
          f"{r['within']}/{r['total']} = {r['within'] / max(r['total'], 1):.1%} (target >= 90 %); "
          f"tracker at {r['hours'] * 3600 / r['detector_s']:.0f}x real time")
    for seed, e in r["alarms"][:6]:
        print(f"     seed {seed} at {e.t_ns / 1e9:.1f} s: {e.message}")


# -- 3. Modal set ---------------------------------------------------------------------------

MODAL = {"modes": [{"name": "bending", "f_lo_hz": 7.0, "f_hi_hz": 13.5},
                   {"name": "rotation", "f_lo_hz": 13.5, "f_hi_hz": 30.0, "ambient": False}],
         "channels": ["accel_surface_tip_g", "accel_surface_root_g"],
         "flutter_pair": ["bending", "rotation"]}


def strid_poles(y, fs, order=12, block_rows=20):
    """Frequencies and damping ratios from strid's SSI-cov (None without strid)."""
    try:
        import strid
    except ImportError:
        return None
    ssid = strid.CovarianceDrivenStochasticSID(y.T, fs)
    A, C, _, _ = ssid.perform(order, block_rows)
    lam = np.log(np.linalg.eigvals(A)) * fs
    lam = lam[lam.imag > 0]
    return np.abs(lam) / (2 * math.pi), -lam.real / np.abs(lam)


def score_modal(n_seeds: int) -> dict:
    base = load_scenario("ht_envelope_expansion")
    truth = []
    for tp in base.test_points:
        h = tp.altitude_ft * FT_TO_M
        rho = isa(h)[2]
        ev = modal_eigs(base.structure, tas_from_mach(tp.mach, h), rho, 1.0,
                        base.aero_scale(tp.mach))
        f, z = np.abs(ev) / (2 * math.pi), -ev.real / np.abs(ev)
        i = int(np.argmin(f))
        truth.append((f[i], z[i]))
    ours, peer, t_ours, t_peer, n_win = [], [], 0.0, 0.0, 0
    decays = []
    for seed in range(n_seeds):
        sc = replace(base, seed=4000 + seed)
        sim = FlightSimulator(sc)
        blocks = sim.run()
        p = Pipeline(sim.registry, PipelineConfig(lco=None, zero_crossing=(),
                                                 modal=ModalTrackerConfig.from_dict(MODAL)))
        p.run(blocks)
        for e in p.modal.history:
            f0, z0 = truth[e.test_point - 1]
            if e.mode != "bending":
                continue
            rec = (e.frequency_hz / f0 - 1, (e.damping_ratio - z0) / e.sigma_damping_ratio,
                   (e.frequency_hz - f0) / e.sigma_frequency_hz, e.damping_ratio / z0 - 1,
                   (e.damping_ratio - z0) / e.sigma_damping_au, e.sigma_frequency_au_hz / f0)
            (ours if e.method == "ambient" else decays).append(rec)
        # the peer on the last ambient window of each test point, with our refinement timed
        fast = [b for b in blocks if "accel_surface_tip_g" in b.channels]
        t = np.concatenate([b.times_ns() for b in fast])
        idx = [fast[0].channels.index(c) for c in MODAL["channels"]]
        x = np.concatenate([np.asarray(b.data[:, idx], float) for b in fast])
        last = {}
        for e in p.modal.history:
            if e.method == "ambient" and e.mode == "bending":
                last[e.test_point] = e
        from scipy import signal

        for tp, e in last.items():
            sel = (t > e.t_ns - 30e9) & (t <= e.t_ns)
            y = signal.decimate(x[sel], 20, ftype="fir", axis=0)
            y -= y.mean(axis=0)
            f0, z0 = truth[tp - 1]
            a = time.perf_counter()
            poles = ssi_cov(y, 100.0, f_range=(7.0, 30.0))
            cand = [q for q in poles if 7.0 <= q.frequency_hz <= 13.5]
            if cand:
                q = cand[0]
                fit = fit_ambient_mode(y[:, 0], 100.0, q.frequency_hz, q.damping_ratio,
                                       band_hz=(7.0, 13.5), coloured=True)
            t_ours += time.perf_counter() - a
            a = time.perf_counter()
            sp = strid_poles(y, 100.0)
            t_peer += time.perf_counter() - a
            n_win += 1
            if sp is not None:
                fs_, zs_ = sp
                inb = (fs_ >= 7.0) & (fs_ <= 13.5)
                if inb.any():
                    k = np.flatnonzero(inb)[np.argmin(np.abs(fs_[inb] - 0.5 * (7 + 13.5)))]
                    peer.append((fs_[k] / f0 - 1, zs_[k] / z0 - 1, fit.frequency_hz / f0 - 1
                                 if cand and fit else math.nan,
                                 fit.damping_ratio / z0 - 1 if cand and fit else math.nan))
    return {"ambient": np.array(ours), "decay": np.array(decays), "peer": np.array(peer),
            "t_ours": t_ours / max(n_win, 1), "t_peer": t_peer / max(n_win, 1), "windows": n_win}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--hours", type=float, default=10.0)
    ap.add_argument("--quick", action="store_true", help="fewer LCO and modal flights")
    ap.add_argument("--relaxed-cycles", type=int, default=LcoConfig().relaxed_cycles,
                    help="LCO detector: cycles of the relaxed frequency test (trade-off study)")
    ap.add_argument("--no-modal", action="store_true", help="skip parts 3 and 6 (modal)")
    ap.add_argument("--only-free", action="store_true", help="part 1 only")
    ap.add_argument("--only-modal", action="store_true",
                    help="part 6 only (modal on the independent family)")
    ap.add_argument("--seed-base", type=int, default=1000,
                    help="first seed of the LCO-free flights (another value: a fresh set)")
    ap.add_argument("--family", choices=("simulator", "independent", "both"), default="both",
                    help="simulator/ flights (parts 1-3), the independent generator (part 4)")
    ap.add_argument("--ind-seed-base", type=int, default=100_000,
                    help="first seed of the independent family (< 100000: seeds used in tuning)")
    ap.add_argument("--amplitude-rules", action="store_true",
                    help="the LCO detector without its evidence test (issue 4's amplitude "
                         "rules: coherence_times = 0, no bank), for comparison")
    ap.add_argument("--widened-hours", type=float, default=0.0,
                    help="hours of part 1w (scenario (a) widened as issue 11 asks; 0: skip)")
    ap.add_argument("--modal-hours", type=float, default=None,
                    help="hours of part 6 (modal on the independent family; default --hours)")
    ap.add_argument("--crossings", type=int, default=40,
                    help="recordings of part 5 (slow zero crossings), each way; 0: skip")
    ap.add_argument("--lco", action="append", default=[], metavar="KEY=VALUE",
                    help="an LCO detector setting (an operating point: --lco coherence_times=8); "
                         "repeatable")
    args = ap.parse_args(argv)
    extra = {}
    for item in args.lco:
        key, sep, value = item.partition("=")
        if not sep or key not in LcoConfig.__dataclass_fields__:
            ap.error(f"--lco {item!r}: expected KEY=VALUE with KEY a field of LcoConfig")
        extra[key] = json.loads(value)
    lco = LcoConfig(relaxed_cycles=args.relaxed_cycles,
                    **(dict(bank_per_octave=0, coherence_times=0.0) if args.amplitude_rules
                       else {}), **extra)
    t_all = time.perf_counter()
    if args.only_modal:
        print_independent_modal(args)
        print(f"total {time.perf_counter() - t_all:.0f} s")
        return
    if args.family in ("independent", "both"):
        if args.crossings:
            print_crossings(args)
        if not args.no_modal:
            print_independent_modal(args)
        print_independent(args, lco)
        if args.family == "independent":
            print(f"total {time.perf_counter() - t_all:.0f} s")
            return

    fa = lco_free(args.hours, lco, args.seed_base)
    print(f"1. LCO-free: {fa['flights']} flights, {fa['hours']:.2f} h (scenario (a), turbulence "
          f"0.3-2.0 m/s, sweeps and raps): {len(fa['alarms'])} false LCO alarms = "
          f"{len(fa['alarms']) / fa['hours']:.3f} per flight hour (target 0); detectors ran at "
          f"{fa['hours'] * 3600 / fa['detector_s']:.0f}x real time")
    for n, e in fa["alarms"][:5]:
        print(f"     flight {n}: {e.message}")
    if args.widened_hours:
        fw = lco_free(args.widened_hours, lco, args.seed_base + 50_000, widened=True)
        print(f"1w. LCO-free, scenario (a) widened (patchy turbulence on every other flight, "
              f"bending 9-13 Hz at 1-3 % structural damping, hinge-moment range x0.1-1, no "
              f"ground run on half; modal tracker on the bending mode): {fw['flights']} "
              f"flights, {fw['hours']:.2f} h: {len(fw['alarms'])} false LCO alarms = "
              f"{len(fw['alarms']) / fw['hours']:.3f} per hour; damping: "
              f"{sum(e.severity == Severity.WARNING for _, e in fw['damping'])} minimum-damping "
              f"WARNINGs (target 0), "
              f"{sum(e.severity != Severity.WARNING for _, e in fw['damping'])} drop CAUTIONs "
              f"(against the first test point: scenario (a)'s three points differ in Mach and "
              f"altitude, so its aerodynamic damping does too; not scored as false)")
        for n, e in (fw["alarms"][:4] + fw["damping"][:4]):
            print(f"     flight {n}: {e.message}")

    if args.only_free:
        print(f"total {time.perf_counter() - t_all:.0f} s")
        return
    rows = score_lco(args.quick, lco)
    real = [r for r in rows if not r.get("false_alarm")]
    big = [r for r in real if r["amplitude_g"] >= 0.05 and r["sustained"]]
    bursts = [r for r in real if not r["sustained"]]
    det = [r for r in big if r["detected"]]
    print(f"2. LCO set: {len(real)} truth intervals in "
          f"{len({(r['flight'], r['dropout']) for r in rows})} flights: {len(big)} sustained "
          f"LCOs of >= 0.05 g (amplitudes {min(r['amplitude_g'] for r in big):.3f}-"
          f"{max(r['amplitude_g'] for r in big):.2f} g, "
          f"{min(r['frequency_hz'] for r in big):.1f}-{max(r['frequency_hz'] for r in big):.1f} Hz)"
          f", {len(bursts)} bursts (fewer than 8 cycles at a steady level)")
    for dropout in (0.0, 0.02):
        sub = [r for r in big if r["dropout"] == dropout]
        d = [r for r in sub if r["detected"]]
        new = [r for r in d if "delay_s" in r]  # not an LCO carried on from the last point
        delays = np.array([r["delay_s"] for r in new])
        cyc = np.array([r["delay_cycles"] for r in new])
        ferr = np.array([abs(r["freq_error"]) for r in new])
        label = "no dropouts" if dropout == 0 else "2 % of blocks lost"
        if len(new):
            print(f"   {label}: detected {len(d)}/{len(sub)} (PoD {len(d) / len(sub):.2f}; "
                  f"{len(d) - len(new)} carried on from the previous test point); delay median {np.median(delays):.2f} s = {np.median(cyc):.1f} cycles "
                  f"(max {delays.max():.2f} s); from the truth interval's start "
                  f"{np.median([r['delay_truth_s'] for r in new]):.2f} s; frequency error median "
                  f"{100 * np.median(ferr):.2f} % (max {100 * ferr.max():.2f} %)")
        for r in sub:
            if not r["detected"]:
                print(f"     missed: {r['flight']}: {r['amplitude_g']:.3f} g, "
                      f"{r['frequency_hz']:.1f} Hz, {r['duration_s']:.1f} s on {r['channel']}")
    if bursts:
        print(f"   bursts detected (as LCO or divergent oscillation): "
              f"{sum(r['detected'] for r in bursts)}/{len(bursts)}")
    in_band = [r for r in det if 5 <= r["frequency_hz"] <= 15 and "delay_s" in r]
    if in_band:
        print(f"   5-15 Hz: median delay {np.median([r['delay_s'] for r in in_band]):.2f} s "
              f"(target <= 1.5 s) over {len(in_band)} detections")
    fal = [r for r in rows if r.get("false_alarm")]
    print(f"   onsets outside every truth interval: {len(fal)}")
    for r in fal:
        print(f"     {r['flight']} (dropout {r['dropout']:.0%}) at {r['t_s']:.1f} s: {r['message']}")

    if args.no_modal:
        print(f"total {time.perf_counter() - t_all:.0f} s")
        return
    m = score_modal(2 if args.quick else 6)
    amb, dec, peer = m["ambient"], m["decay"], m["peer"]
    print("3. Modal (scenario (d), bending mode, truth = model eigenvalues):")
    if len(amb):
        print(f"   ambient, {len(amb)} estimates: |f error| median {100 * np.median(np.abs(amb[:, 0])):.2f} % "
              f"(95th pct {100 * np.percentile(np.abs(amb[:, 0]), 95):.2f} %); damping error / "
              f"stated sigma: rms {np.sqrt(np.mean(amb[:, 1] ** 2)):.2f}, within 2 sigma "
              f"{np.mean(np.abs(amb[:, 1]) <= 2):.2f}; frequency error / sigma rms "
              f"{np.sqrt(np.mean(amb[:, 2] ** 2)):.2f}; damping within 2 sigma of Au's law "
              f"{np.mean(np.abs(amb[:, 4]) <= 2):.2f}; |f error| <= 0.5 %: "
              f"{np.mean(np.abs(amb[:, 0]) <= 0.005):.2f} (Au's law gives sigma_f "
              f"{100 * np.min(amb[:, 5]):.2f}-{100 * np.max(amb[:, 5]):.2f} %; where it is <= "
              f"0.25 %: {np.mean(np.abs(amb[amb[:, 5] <= 0.0025, 0]) <= 0.005):.2f} of "
              f"{int(np.sum(amb[:, 5] <= 0.0025))})")
    if len(dec):
        print(f"   decays, {len(dec)} estimates: |f error| median {100 * np.median(np.abs(dec[:, 0])):.2f} %; "
              f"damping error / sigma rms {np.sqrt(np.mean(dec[:, 1] ** 2)):.2f}, within 2 sigma "
              f"{np.mean(np.abs(dec[:, 1]) <= 2):.2f}; |f error| <= 0.5 %: "
              f"{np.mean(np.abs(dec[:, 0]) <= 0.005):.2f}")
    if len(peer):
        print(f"   peer strid SSI-cov on the same {len(peer)} windows: |f error| median "
              f"{100 * np.nanmedian(np.abs(peer[:, 0])):.2f} %, |damping error| median "
              f"{100 * np.nanmedian(np.abs(peer[:, 1])):.0f} %; ours (SSI + likelihood) "
              f"{100 * np.nanmedian(np.abs(peer[:, 2])):.2f} % and "
              f"{100 * np.nanmedian(np.abs(peer[:, 3])):.0f} %; time per window ours "
              f"{1e3 * m['t_ours']:.1f} ms, strid {1e3 * m['t_peer']:.1f} ms")
    else:
        print("   peer: strid not installed (pip install strid) - skipped")
    print(f"total {time.perf_counter() - t_all:.0f} s")


if __name__ == "__main__":
    main()
