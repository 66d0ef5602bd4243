"""Explain benchmark: a blinded concealed-effect set through ``lco explain``.

    python benchmarks/bench_explain.py [--seeds 2] [--controls 20] [--quick]
        [--family simulator|testgen|both] [--json results.json]
    python benchmarks/bench_explain.py --long     # one 108 s recording at 1 kHz, timed
    python benchmarks/bench_explain.py --case MECHANISM SIZE SEED [--family testgen]

Every mechanism at three sizes (barely detectable, canonical, clear) with ``--seeds``
seeds each, and ``--controls`` flights with nothing missing. In every flight the truth
differs from the analyst's model by realistic random errors: stiffness +-2 % (mode
frequencies +-1 %), damping +-15 %, the static hinge moment's coefficients +-5 %,
turbulence +-20 %, sensor gains +-0.5 %, a gauge bias within +-3 N·m. The generator keeps
the truth apart: each flight is written to MCAP and the explainer reads only that file and
the model file (the nominal scenario's export, ``lco model export``).

Families:

* ``simulator`` (in-family: the simulator made the flights and, by export, the model):
  the first test point of ``ht_clearance_lco_free`` (39 s: a level stretch with a log
  sweep, then wind-up turns through zero hinge moment), a different seed per flight.
* ``testgen`` (independent: ``testgen.aeroelastic``, written apart from ``simulator/``,
  with its own model file written from the format's documentation).

Concealed: every flight is also run through the detection pipeline; the table counts the
flights where it flagged an LCO or a damping drop (should be none), and the truth's
largest surface oscillation is printed.

Printed: the confusion matrix (truth mechanism x named), the false discoveries on
controls, "ambiguous" verdicts and whether the truth was in the pair, parameter errors
against the targets, the detectability limit (smallest size found) of each mechanism, and
the time per recording beside the time to read it and take one Welch spectrum of every
channel (the reference, same process).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from collections import Counter, defaultdict
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from simulator.elements import CubicStiffness  # noqa: E402
from simulator.export import export_linear_model  # noqa: E402
from simulator.run import FlightSimulator  # noqa: E402
from simulator.scenario import load_scenario  # noqa: E402
from telemetry_tools.blocks import Block  # noqa: E402
from telemetry_tools.events import EventKind  # noqa: E402
from telemetry_tools.explain import explain, load_model, save_model  # noqa: E402
from telemetry_tools.explain._fit import STATIC  # noqa: E402
from telemetry_tools.mcap_io import write_recording  # noqa: E402
from telemetry_tools.pipeline import Pipeline  # noqa: E402
from telemetry_tools.sources import RecordingSource  # noqa: E402

#: sizes: barely detectable, canonical, clear
SIM_SIZES = {
    "freeplay": (0.004, 0.01, 0.03),  # half-width, deg
    "friction": (0.3, 1.0, 2.0),  # LuGre Coulomb level, N·m per span (static 1.5x)
    "freeplay_with_friction": ((0.004, 0.3), (0.01, 1.0), (0.03, 2.0)),
    "cubic_hardening": (60.0, 150.0, 400.0),  # k3 / K, per rad^2
    "cubic_softening": (-60.0, -150.0, -400.0),
    "gauge_bias": (12.0, 25.0, 60.0),  # N·m
    "gauge_nonlinearity": (4.0, 8.0, 20.0),  # N·m amplitude of the tanh, width 40 N·m
    # the command recorded ahead of the one the surface follows (ms): a command-path delay
    "command_delay": (1.0, 3.0, 10.0),
}
TARGETS = {"half_width_deg": 0.20, "coulomb_moment": 0.30, "bias": 0.20, "k_cubic": 0.25,
           "frequency_hz": 0.02, "delay_s": 0.001}  # (the delay's target is absolute: 1 ms)


@dataclass
class Case:
    family: str
    mechanism: str  # the truth ("none" for a control)
    size: object
    seed: int
    truth: dict  # the parameters to compare with


def _perturb(s, rng):
    """The truth: the analyst's scenario with realistic random errors."""
    st = s.structure
    st = replace(st, omega_h=st.omega_h * (1 + rng.uniform(-0.01, 0.01)),
                 omega_alpha=st.omega_alpha * (1 + rng.uniform(-0.01, 0.01)),
                 zeta_h=st.zeta_h * (1 + rng.uniform(-0.15, 0.15)),
                 zeta_alpha=st.zeta_alpha * (1 + rng.uniform(-0.15, 0.15)))
    hinge = replace(s.hinge, ch0=s.hinge.ch0 * (1 + rng.uniform(-0.05, 0.05)),
                    ch_per_cl=s.hinge.ch_per_cl * (1 + rng.uniform(-0.05, 0.05)))
    sg = replace(s.strain_gauge, gain_error=rng.uniform(-0.005, 0.005),
                 offset_nm=rng.uniform(-3.0, 3.0))
    acc = tuple(replace(a, gain_error=rng.uniform(-0.005, 0.005)) for a in s.accelerometers)
    return replace(s, structure=st, hinge=hinge, strain_gauge=sg, accelerometers=acc,
                   turbulence_sigma_mps=s.turbulence_sigma_mps * rng.uniform(0.8, 1.2))


def simulator_case(case: Case, tmp: Path) -> tuple[Path, Path, float]:
    """Write the flight and the analyst's model; returns their paths and the truth's
    largest surface oscillation (deg)."""
    s = load_scenario("ht_clearance_lco_free")
    clean = replace(s.strain_gauge, offset_nm=0.0, nonlinearity_nm=0.0, gain_error=0.0,
                    nonlinearity_width_nm=40.0)
    s = replace(s, test_points=s.test_points[:1], strain_gauge=clean,
                elements=tuple(replace(e, enabled=False) for e in s.elements))
    model = export_linear_model(s)
    rng = np.random.default_rng([case.seed, 12])
    t = _perturb(replace(s, seed=case.seed), rng)
    K = t.structure.hinge_stiffness_nm_per_rad()
    span = t.structure.span_m
    hinge_dof = t.structure.dof_names[t.structure.hinge_dof]
    els = list(t.elements)
    m, size = case.mechanism, case.size
    fp = size[0] if m == "freeplay_with_friction" else size if m == "freeplay" else None
    fr = size[1] if m == "freeplay_with_friction" else size if m == "friction" else None
    for i, e in enumerate(els):
        if type(e).__name__ == "Freeplay" and fp is not None:
            els[i] = replace(e, half_width_rad=math.radians(fp), stiffness=K, enabled=True)
            case.truth["half_width_deg"] = fp
        if type(e).__name__ == "LuGreFriction" and fr is not None:
            els[i] = replace(e, fc=fr, fs=1.5 * fr, enabled=True)
            # the LuGre law's Coulomb (sliding) level over the span: what it holds at the
            # rates an excitation drives the surface at (its Stribeck excess, to 1.5 x at
            # rest, has decayed within a few vs = 0.01 rad/s)
            case.truth["coulomb_moment"] = fr * span
    if m.startswith("cubic"):
        els.append(CubicStiffness(hinge_dof, "command", K, size * K))
        case.truth["k_cubic_ratio"] = size
    sg = t.strain_gauge
    if m == "gauge_bias":
        sg = replace(sg, offset_nm=sg.offset_nm + size)
        case.truth["bias"] = sg.offset_nm
    if m == "gauge_nonlinearity":
        sg = replace(sg, nonlinearity_nm=size)
    t = replace(t, elements=tuple(els), strain_gauge=sg)
    # the truth's quasi-static law in explain's terms (fit.static_law): the gauge's gain and
    # the truth's stiffness over the model's, its bias
    ratio = (1 + sg.gain_error) * K / model.joints[0].stiffness * span
    case.truth["law"] = {"stiffness_ratio": ratio, "bias": sg.offset_nm,
                         "half_width_deg": fp or 0.0, "centre_deg": 0.0,
                         "amplitude": (1 + sg.gain_error) * sg.nonlinearity_nm,
                         "width": sg.nonlinearity_width_nm / (K * span)
                         * model.joints[0].stiffness,
                         "k_cubic_ratio": ratio * size if m.startswith("cubic") else 0.0}
    sim = FlightSimulator(t)
    blocks = sim.run()
    if m == "command_delay":
        blocks = _advance_command(blocks, "excitation_cmd_deg", size * 1e-3)
        case.truth["delay_s"] = size * 1e-3
    # neutral names: the model's source and the recording's path say nothing of the truth
    rec = tmp / f"case_{case.seed}.mcap"
    write_recording(rec, blocks, registry=sim.registry, metadata=sim.metadata)
    mod = save_model(model, tmp / f"case_{case.seed}.toml")
    amp = max((x["amplitude_deg"] for x in sim.truth.lco_intervals), default=0.0)
    return rec, mod, amp


def _advance_command(blocks, channel: str, delay_s: float):
    """The recording with ``channel`` written ``delay_s`` ahead of what the surface
    followed: to the model, the command path holds a delay of ``delay_s``."""
    fast = [b for b in blocks if channel in b.channels]
    col = fast[0].channels.index(channel)
    x = np.concatenate([np.asarray(b.column(channel)) for b in fast])
    n = int(round(delay_s * fast[0].rate_hz))
    x = np.concatenate([x[n:], np.repeat(x[-1:], n)])
    out, i = [], 0
    for b in blocks:
        if b in fast:
            data = np.array(b.data)
            data[:, col] = x[i:i + len(data)]
            i += len(data)
            b = Block(b.group, b.seq, b.t0_ns, b.rate_hz, b.channels, data)
        out.append(b)
    return out


def _cases(family: str, seeds: int, controls: int, quick: bool) -> list[Case]:
    out = []
    base = {"simulator": 120000, "testgen": 130000}[family]
    sizes = SIM_SIZES if family == "simulator" else None
    if family == "testgen":
        from testgen.aeroelastic import SIZES as sizes
    k = 0
    for mech, ss in sizes.items():
        for size in (ss[1:2] if quick else ss):
            for _ in range(1 if quick else seeds):
                out.append(Case(family, mech, size, base + k, {}))
                k += 1
    for _ in range(max(4, controls // 4) if quick else controls):
        out.append(Case(family, "none", 0.0, base + k, {}))
        k += 1
    return out


def _reference_time(rec: Path) -> float:
    """Read the recording and take one Welch spectrum of every channel."""
    from scipy import signal

    t0 = time.perf_counter()
    src = RecordingSource(rec)
    cols = defaultdict(list)
    for b in src:
        for c in b.channels:
            cols[(c, b.rate_hz)].append(np.asarray(b.column(c), float))
    for (c, rate), xs in cols.items():
        x = np.concatenate(xs)
        if x.size > 256:
            signal.welch(x, fs=rate, nperseg=min(4096, x.size))
    return time.perf_counter() - t0


def _flagged(rec: Path) -> int:
    src = RecordingSource(rec)
    events = Pipeline(src.registry).run(src)
    bad = {EventKind.LCO_ONSET, EventKind.LCO_GROWTH, EventKind.DAMPING_DROP}
    return sum(e.kind in bad for e in events)


def run_case(case: Case, tmp: Path) -> dict:
    if case.family == "simulator":
        rec, mod, amp = simulator_case(case, tmp)
    else:
        from testgen.aeroelastic import write_case

        rec, mod, amp, truth = write_case(case.mechanism, case.size, case.seed, tmp)
        case.truth.update(truth)
    src = RecordingSource(rec)
    model = load_model(mod)
    t0 = time.perf_counter()
    r = explain(model, src, src.registry)
    wall = time.perf_counter() - t0
    ref = _reference_time(rec)
    top = r.naming.hypotheses[0] if r.naming.verdict != "none" and r.naming.hypotheses else None
    closure = {}
    law = case.truth.pop("law", None)
    if r.fits and law is not None and r.evidence.line is not None and \
            r.fits[0].mechanism == case.mechanism and case.mechanism in STATIC:
        from telemetry_tools.explain._fit import held_out_split, static_law

        f0, line = r.fits[0], r.evidence.line
        hold = ~held_out_split(line.t_s)
        true = static_law(case.mechanism, law, line.d[hold], line.nominal_stiffness)
        m_true = float(np.sqrt(np.mean((line.m[hold] - true) ** 2)))
        closure = {"before": f0.misfit_before, "after": f0.misfit_after, "true": m_true,
                   "closed": (f0.misfit_before - f0.misfit_after)
                   / max(f0.misfit_before - m_true, 1e-12)}
    elif r.fits and r.fits[0].mechanism == case.mechanism == "friction" and \
            r.evidence.friction is not None:
        # the friction's held-out check: the gauge beyond K d on the fast samples, with the
        # level at the fit and at the truth (the other terms refitted on the fitting half)
        f0 = r.fits[0]
        m_true = r.evidence.friction.held_out_rms(case.truth["coulomb_moment"])
        # (undefined when the truth itself does not beat the analyst's K d held out: a
        # level below what the held-out half can show)
        gain = f0.misfit_before - m_true
        closure = {"before": f0.misfit_before, "after": f0.misfit_after, "true": m_true,
                   "closed": (f0.misfit_before - f0.misfit_after) / gain
                   if gain > 0.01 * f0.misfit_before else float("nan")}
    return {"family": case.family, "truth": case.mechanism, "size": case.size,
            "seed": case.seed, "verdict": r.naming.verdict, "named": r.naming.top,
            "pair": list(r.naming.pair), "parameters": dict(top.parameters) if top else {},
            "truth_parameters": dict(case.truth), "time_s": wall, "reference_s": ref,
            "duration_s": (r.t_range_ns[1] - r.t_range_ns[0]) / 1e9,
            "truth_max_oscillation_deg": amp, "flagged": _flagged(rec),
            "closure": closure,
            "fits": [f.to_dict() for f in r.fits],
            "spectral_share": r.spectral_share}


def _param_errors(rows: list[dict]) -> dict:
    errs = defaultdict(list)
    for r in rows:
        p, t = r["parameters"], r["truth_parameters"]
        if r["named"] not in (r["truth"],) and r["truth"] not in r["pair"]:
            continue
        if "half_width_deg" in t and "half_width_deg" in p:
            errs["half_width_deg"].append(p["half_width_deg"] / t["half_width_deg"] - 1)
        if "coulomb_moment" in t and "coulomb_moment" in p:
            errs["coulomb_moment"].append(p["coulomb_moment"] / t["coulomb_moment"] - 1)
        if "bias" in t and "bias" in p:
            errs["bias"].append(p["bias"] / t["bias"] - 1)
        if "k_cubic_ratio" in t and "k_cubic_ratio" in p:
            errs["k_cubic"].append(p["k_cubic_ratio"] / t["k_cubic_ratio"] - 1)
        if "frequency_hz" in t and "frequency_hz" in p:
            errs["frequency_hz"].append(p["frequency_hz"] / t["frequency_hz"] - 1)
        if "delay_s" in t and "delay_s" in p:
            errs["delay_s"].append(p["delay_s"] - t["delay_s"])
    return errs


def report(rows: list[dict], family: str) -> None:
    print(f"\n== family: {family} ({'in-family' if family == 'simulator' else 'independent'})"
          f", {len(rows)} recordings")
    names = sorted({r["truth"] for r in rows} | {r["named"] for r in rows})
    conf = Counter((r["truth"], r["named"]) for r in rows)
    w = max(len(n) for n in names) + 1
    print("confusion (rows truth, columns named):")
    print(" " * w + " ".join(f"{n[:10]:>10}" for n in names))
    for t in sorted({r["truth"] for r in rows}):
        print(f"{t:<{w}}" + " ".join(f"{conf[(t, n)]:>10}" for n in names))
    sizes = defaultdict(list)
    for r in rows:
        sizes[r["truth"]].append(r)
    print("by mechanism and size: correct top / n  (ambiguous with the truth in the pair)")
    for mech, rs in sorted(sizes.items()):
        by = defaultdict(list)
        for r in rs:
            by[json.dumps(r["size"])].append(r)
        parts = []
        found = []
        for sz, rr in by.items():
            ok = sum(r["named"] == mech for r in rr)
            amb = sum(r["verdict"] == "ambiguous" and mech in r["pair"] for r in rr)
            parts.append(f"{sz}: {ok}/{len(rr)}" + (f" (+{amb} amb)" if amb else ""))
            if ok == len(rr):
                found.append(json.loads(sz))
        lim = min(found, key=lambda x: abs(x[0] if isinstance(x, list) else x)) \
            if found and mech != "none" else None
        print(f"  {mech:<24} " + "; ".join(parts)
              + (f"   smallest size always found: {lim}" if lim is not None else ""))
    ctl = [r for r in rows if r["truth"] == "none"]
    fd = sum(r["verdict"] != "none" for r in ctl)
    print(f"false discoveries on controls: {fd} of {len(ctl)}")
    amb = [r for r in rows if r["verdict"] == "ambiguous"]
    print(f"ambiguous verdicts: {len(amb)}, truth in the pair: "
          f"{sum(r['truth'] in r['pair'] for r in amb)}")
    canon = [r for r in rows if r["truth"] != "none" and _is_canonical(r, family)]
    if canon:
        ok = sum(r["named"] == r["truth"] for r in canon)
        print(f"canonical and clear sizes: {ok}/{len(canon)} correct top mechanism "
              f"({100 * ok / len(canon):.0f} %)")
    for k, v in _param_errors(rows).items():
        v = np.abs(v)
        if k == "delay_s":
            print(f"parameter delay: |error| median {1e3 * np.median(v):.2f} ms, max "
                  f"{1e3 * v.max():.2f} ms over {v.size} (target 1 ms), within target "
                  f"{int(np.sum(v <= TARGETS[k]))}/{v.size}")
            continue
        print(f"parameter {k}: |error| median {100 * np.median(v):.1f} %, max "
              f"{100 * v.max():.1f} % over {v.size} (target {100 * TARGETS[k]:.0f} %), within "
              f"target {int(np.sum(v <= TARGETS[k]))}/{v.size}")
    for what, pick in (("static laws", lambda r: r["truth"] != "friction"),
                       ("friction, gauge against the rate", lambda r: r["truth"] == "friction")):
        cl = [r["closure"] for r in rows if r.get("closure") and pick(r)]
        c = np.array([x["closed"] for x in cl])
        undefined = int(np.sum(~np.isfinite(c)))
        c = c[np.isfinite(c)]
        if c.size:
            print(f"held-out misfit closed ({what}: (analyst - fitted) / (analyst - true), "
                  f"target >= 70 %): median {100 * np.median(c):.0f} %, min "
                  f"{100 * c.min():.0f} % over {c.size}; >= 70 % in {int(np.sum(c >= 0.7))}"
                  + (f"; undefined in {undefined} (the truth no better than the analyst's "
                     "model held out)" if undefined else ""))
    # every fit of the mechanism named rightly: its held-out improvement, and whether its
    # 95 % interval holds the truth
    held, cover = defaultdict(list), defaultdict(lambda: [0, 0])
    truth_key = {"half_width_deg": "half_width_deg", "coulomb_moment": "coulomb_moment",
                 "bias": "bias", "frequency_hz": "frequency_hz", "delay_s": "delay_s"}
    for r in rows:
        for f in r.get("fits", []):
            if f["mechanism"] != r["truth"]:
                continue
            if f["improvement"] is not None and np.isfinite(f["improvement"]):
                held[f["mechanism"]].append(f["improvement"])
            for k, (lo, hi) in f["intervals"].items():
                t = r["truth_parameters"].get(truth_key.get(k, ""))
                if t is not None:
                    cover[k][0] += int(lo <= t <= hi)
                    cover[k][1] += 1
    for mech, v in sorted(held.items()):
        print(f"held-out improvement of the {mech} fit ({len(v)}): median "
              f"{100 * np.median(v):.0f} %, min {100 * np.min(v):.0f} %")
    for k, (hit, n) in sorted(cover.items()):
        print(f"95 % interval of {k} holds the truth: {hit}/{n}")
    # the fitted joint law linearised per window against the spectra (not fitted on them)
    share = defaultdict(list)
    for r in rows:
        v = r.get("spectral_share")
        if r["named"] == r["truth"] and v is not None and np.isfinite(v):
            share[r["truth"]].append(v)
    for mech, v in sorted(share.items()):
        print(f"spectral share of the fitted {mech} (of a free joint's likelihood gain, "
              f"{len(v)} flights): median {100 * np.median(v):.0f} %, min "
              f"{100 * np.min(v):.0f} %")
    flagged = sum(r["flagged"] > 0 for r in rows)
    print(f"flagged by the detectors (LCO or damping drop): {flagged} of {len(rows)}; truth's "
          f"largest surface oscillation {max(r['truth_max_oscillation_deg'] for r in rows):.3f} "
          "deg")
    t = np.array([r["time_s"] for r in rows])
    ref = np.array([r["reference_s"] for r in rows])
    d = np.array([r["duration_s"] for r in rows])
    print(f"time per recording: median {np.median(t):.1f} s for {np.median(d):.0f} s of flight "
          f"(max {t.max():.1f} s); read + one Welch per channel {np.median(ref):.2f} s: ratio "
          f"{np.median(t / ref):.0f}")


def _is_canonical(r: dict, family: str) -> bool:
    sizes = SIM_SIZES if family == "simulator" else __import__(
        "testgen.aeroelastic", fromlist=["SIZES"]).SIZES
    ss = sizes.get(r["truth"])
    return ss is not None and json.dumps(r["size"]) in (json.dumps(ss[1]), json.dumps(ss[2]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--controls", type=int, default=20)
    ap.add_argument("--quick", action="store_true", help="canonical sizes, one seed each")
    ap.add_argument("--family", default="simulator", choices=("simulator", "testgen", "both"))
    ap.add_argument("--json", metavar="FILE", help="write every row")
    ap.add_argument("--case", nargs=3, metavar=("MECHANISM", "SIZE", "SEED"),
                    help="one flight of --family, with the explainer's whole summary")
    ap.add_argument("--long", action="store_true",
                    help="only the speed figure: one 108 s recording at 1 kHz (testgen, a "
                    "canonical freeplay), read and explained")
    args = ap.parse_args(argv)
    if args.long:
        from testgen.aeroelastic import FlightPlan, write_case

        plan = replace(FlightPlan(), duration_s=108.0, windup=(10.0, 80.0, 1.0, 3.0))
        with tempfile.TemporaryDirectory() as d:
            rec, mod, _, truth = write_case("freeplay", 0.01, 131000, Path(d), plan)
            t0 = time.perf_counter()
            src = RecordingSource(rec)
            r = explain(load_model(mod), src, src.registry)
            wall = time.perf_counter() - t0
            ref = _reference_time(rec)
            print(f"108 s at 1 kHz (testgen freeplay +-0.01 deg): read and explained in "
                  f"{wall:.1f} s (target 60 s); named {r.naming.top} "
                  f"{ {k: round(v, 4) for k, v in r.naming.hypotheses[0].parameters.items()} }; "
                  f"read + one Welch per channel {ref:.2f} s: ratio {wall / ref:.0f}")
        return 0
    if args.case:
        mech, size, seed = args.case[0], json.loads(args.case[1]), int(args.case[2])
        fam = "testgen" if args.family == "testgen" else "simulator"
        with tempfile.TemporaryDirectory() as d:
            c = Case(fam, mech, size, seed, {})
            if fam == "simulator":
                rec, mod, _ = simulator_case(c, Path(d))
            else:
                from testgen.aeroelastic import write_case

                rec, mod, _, truth = write_case(mech, size, seed, Path(d))
                c.truth.update(truth)
            src = RecordingSource(rec)
            r = explain(load_model(mod), src, src.registry)
            print(r.summary())
            print("truth:", c.truth)
            for f in r.evidence.findings:
                print(f"  {'*' if f.significant else ' '} {f.source}.{f.quantity}: {f.value:.4g}"
                      f" +- {f.se:.3g} (z {f.z:+.1f}) {f.where}")
        return 0
    fams = ("simulator", "testgen") if args.family == "both" else (args.family,)
    all_rows = []
    with tempfile.TemporaryDirectory() as d:
        for fam in fams:
            cases = _cases(fam, args.seeds, args.controls, args.quick)
            rows = []
            t0 = time.perf_counter()
            for i, c in enumerate(cases):
                rows.append(run_case(c, Path(d)))
                r = rows[-1]
                print(f"[{i + 1}/{len(cases)}] {fam} {c.mechanism} {c.size} seed {c.seed}: "
                      f"{r['verdict']} {r['named']} {r['pair'] if r['verdict'] == 'ambiguous' else ''}"
                      f" {json.dumps({k: round(v, 4) for k, v in r['parameters'].items()})}"
                      f" ({r['time_s']:.1f} s)", flush=True)
                for p in Path(d).iterdir():
                    p.unlink()
            report(rows, fam)
            print(f"({time.perf_counter() - t0:.0f} s)")
            all_rows += rows
    if args.json:
        Path(args.json).write_text(json.dumps(all_rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
