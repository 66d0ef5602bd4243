"""``lco explain``'s response path on a blinded lab-rig set (testgen/lab.py).

Every law at three sizes (barely detectable to clear), several seeds each, and controls
with nothing missing; the analyst's model carries realistic random errors (stiffness +-2
%, damping +-15 %, input gain +-0.5 %). The records are integrated by scipy's DOP853 from
the laws' textbook forms (Dahl's friction for the stick-slip case, a law the explainer
does not have); the explainer sees only the recording and the model file. Prints the
confusion matrix, false discoveries on the controls, parameter errors, the held-out
misfit closed ((analyst - fitted) / (analyst - true)), the smallest size always found and
the time per recording beside one linear simulation of the same record (a ratio).

    python benchmarks/bench_explain_lab.py [--seeds 3] [--controls 20]

This family is made in this repository (an independent integrator and independent
laws, but the same team): an in-house figure, not a third party's.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from telemetry_tools.explain import explain, load_model, simulate_linear  # noqa: E402
from telemetry_tools.explain._drive import drive_from_blocks  # noqa: E402
from telemetry_tools.explain._response import ResponseConfig, _split  # noqa: E402
from telemetry_tools.sources import RecordingSource  # noqa: E402
from testgen.lab import LAB_SIZES, write_lab_case  # noqa: E402

NAMED = {"cubic_hardening": "cubic_hardening", "cubic_softening": "cubic_softening",
         "freeplay": "freeplay", "friction": "friction", "stick_slip": "friction",
         "none": "none"}
PARAM = {"cubic_hardening": "cubic_stiffness", "cubic_softening": "cubic_stiffness",
         "freeplay": "half_width", "friction": "friction_level", "stick_slip": "slip_level"}
#: the targets of issue 12 where it has one for the law
TARGET = {"cubic_stiffness": 0.25, "half_width": 0.20, "friction_level": 0.30,
          "slip_level": 0.30}


def run(law: str, size: float, seed: int, tmp: Path) -> dict:
    rec, mod, truth = write_lab_case(law, size, seed, tmp)
    src = RecordingSource(rec)
    model = load_model(mod)
    t0 = time.perf_counter()
    r = explain(model, src, src.registry)
    wall = time.perf_counter() - t0
    drive = drive_from_blocks(model, src, src.registry)
    t1 = time.perf_counter()
    simulate_linear(model, drive.t_ns, drive.u)
    ref = time.perf_counter() - t1
    rs = r.response
    _, test, _, _ = _split(drive.t_ns / 1e9, ResponseConfig())
    y = truth["y"]
    m_true = float(np.sqrt(np.mean((truth["x_true"] - y)[test] ** 2) / np.mean(y[test] ** 2)))
    out = {"law": law, "size": size, "seed": seed, "named": r.naming.top,
           "verdict": r.naming.verdict, "time_s": wall, "ref_s": ref,
           "before": rs.linear_test_nrmse, "true": m_true}
    c = rs.candidate(r.naming.top) if r.naming.verdict != "none" else None
    if c is not None:
        out["after"] = c.test_nrmse
        out["law_fitted"] = c.law
        name = PARAM.get(law)
        if name and name in c.parameters and NAMED[law] == r.naming.top:
            out["error"] = (name, c.parameters[name] / truth[name] - 1.0)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--controls", type=int, default=20)
    args = ap.parse_args(argv)
    cases = [(law, s, 1000 * i + 10 * j + k) for i, (law, sizes) in enumerate(LAB_SIZES.items())
             for j, s in enumerate(sizes) for k in range(args.seeds)]
    cases += [("none", 0.0, 900000 + k) for k in range(args.controls)]
    rows = []
    t_all = time.perf_counter()
    with tempfile.TemporaryDirectory() as d:
        for n, (law, size, seed) in enumerate(cases, 1):
            row = run(law, size, seed, Path(d))
            rows.append(row)
            print(f"[{n}/{len(cases)}] {law} {size} seed {seed}: {row['verdict']} "
                  f"{row['named']} ({row.get('law_fitted', '-')}) {row['time_s']:.1f} s",
                  flush=True)
    names = sorted(set(NAMED.values()) | {r["named"] for r in rows})
    print("\nconfusion (rows truth, columns named; friction's two laws are one mechanism):")
    print(" " * 18 + "".join(f"{x[:12]:>13}" for x in names))
    for law in list(LAB_SIZES) + ["none"]:
        cnt = Counter(r["named"] for r in rows if r["law"] == law)
        print(f"{law:<18}" + "".join(f"{cnt.get(x, 0):>13}" for x in names))
    ctrl = [r for r in rows if r["law"] == "none"]
    fd = sum(r["named"] not in ("none", "linear_parameters") for r in ctrl)
    print(f"false discoveries on controls: {fd} of {len(ctrl)} (the null, linear_parameters, "
          f"named in {sum(r['named'] == 'linear_parameters' for r in ctrl)})")
    canon = [r for r in rows if r["law"] != "none" and r["size"] != LAB_SIZES[r["law"]][0]]
    ok = sum(NAMED[r["law"]] == r["named"] for r in canon)
    print(f"canonical and clear sizes: {ok}/{len(canon)} correct top mechanism "
          f"({100 * ok / max(len(canon), 1):.0f} %)")
    print("by law and size: correct / n, smallest size always found")
    for law, sizes in LAB_SIZES.items():
        parts, smallest = [], None
        for s in sizes:
            rr = [r for r in rows if r["law"] == law and r["size"] == s]
            good = sum(NAMED[law] == r["named"] for r in rr)
            parts.append(f"{s:g}: {good}/{len(rr)}")
            if good == len(rr) and smallest is None:
                smallest = s
        print(f"  {law:<18} " + "; ".join(parts) + f"   smallest always found: {smallest}")
    errs: dict = {}
    for r in canon:
        if "error" in r:
            errs.setdefault(r["error"][0], []).append(abs(r["error"][1]))
    for name, e in errs.items():
        e = np.asarray(e)
        print(f"parameter {name}: |error| median {100 * np.median(e):.1f} %, max "
              f"{100 * e.max():.1f} % over {e.size} (target {100 * TARGET[name]:.0f} %), "
              f"within {int(np.sum(e <= TARGET[name]))}/{e.size}")
    closed = [(r["before"] - r["after"]) / max(r["before"] - r["true"], 1e-12)
              for r in canon if "after" in r and NAMED[r["law"]] == r["named"]]
    if closed:
        print(f"held-out misfit closed ((analyst - fitted) / (analyst - true), target >= 70 "
              f"%): median {100 * np.median(closed):.0f} %, min {100 * min(closed):.0f} % over "
              f"{len(closed)}")
    tt = np.array([r["time_s"] for r in rows])
    ratio = np.median([r["time_s"] / r["ref_s"] for r in rows])
    print(f"time per recording: median {np.median(tt):.2f} s for {16:.0f} s at 200 Hz (max "
          f"{tt.max():.2f} s); one linear simulation of it {np.median([r['ref_s'] for r in rows]):.3f}"
          f" s: ratio {ratio:.0f}")
    print(f"({time.perf_counter() - t_all:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
