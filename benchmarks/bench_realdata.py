"""``lco explain`` on public lab recordings nobody here made (issue 12, deliverable 6).

Silverbox (Wigren & Schoukens, ECC 2013): an electronic Duffing oscillator, a second-order
linear system with a cubic spring in feedback. The analyst's model is the best *linear*
one: a second-order model (input ramped between samples, a numerator zero and a direct
feedthrough, the DC offsets of both channels) fitted by output error to the multisine
part (samples 40,650-127,400) at the linear model's own parameters. The explainer sees
the recording and that model only, fits its candidate laws on the multisine part and is
scored on the arrow (samples 100-40,575, whose last part exceeds the multisine's
amplitude), the benchmark's usual split.

    python benchmarks/bench_realdata.py                 # explain, print the figures
    python benchmarks/bench_realdata.py --write-models  # fit the linear model again and
                                                        # write docs/realdata/silverbox_linear.toml

The shipped model file is this script's output; ``--write-models`` reproduces it (the
fit is deterministic). Prints the linear model's misfit, the verdict, the fitted cubic and
the held-out NRMSE before and after, and the time taken.
"""

from __future__ import annotations

import argparse
import gzip
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from telemetry_tools.convert import convert  # noqa: E402
from telemetry_tools.explain import ExplainConfig, explain, load_model  # noqa: E402
from telemetry_tools.explain._drive import drive_from_blocks  # noqa: E402
from telemetry_tools.explain._response import fly_joint, joint_system  # noqa: E402
from telemetry_tools.sources import RecordingSource  # noqa: E402

DATA = ROOT / "tests" / "data" / "realdata"
MODELS = ROOT / "docs" / "realdata"
RATE_HZ = 610.35
#: the benchmark's split (samples): the multisine part is fitted, the arrow held out
MULTISINE, ARROW = (40650, 127400), (100, 40575)


def silverbox_mcap(out_dir: Path) -> Path:
    """The Silverbox CSV (its gzip copy in tests/data) imported with its units map."""
    csv = out_dir / "silverbox_SNLS80mV.csv"
    csv.write_bytes(gzip.decompress((DATA / "silverbox_SNLS80mV.csv.gz").read_bytes()))
    mcap = out_dir / "silverbox.mcap"
    for _ in convert([csv], mcap, units=ROOT / "docs" / "import" / "silverbox.toml",
                     rate_hz=RATE_HZ):
        pass
    return mcap


def linear_model_text(wn: float, zeta: float, b: float, c_v: float, d_u: float,
                      mean_u: float, mean_y: float) -> str:
    """The model file of m x'' + c x' + k x = b (u - mean u), y = x + c_v x' + d_u (u -
    mean u) + mean y (mass 1), with the spring k as the joint."""
    wn, zeta, b, c_v, d_u, mean_u, mean_y = map(float, (wn, zeta, b, c_v, d_u, mean_u, mean_y))
    k, c = wn * wn, 2 * zeta * wn
    return f'''# The analyst's linear model of the Silverbox (Wigren & Schoukens 2013): written by
#   python benchmarks/bench_realdata.py --write-models
# an output-error fit to the multisine part (samples 40,650-127,400) of a second-order
# model with the input ramped between samples (hold = "linear": the excitation is a
# band-limited multisine), a numerator zero (c_v) and a direct feedthrough (d_u), and the
# channels' DC offsets. Units: mass 1, so the joint's "moment" is in V/s^2 per unit mass.
[model]
name = "silverbox_linear"
description = "best linear output-error model of the Silverbox, fitted on its multisine part"

[states]
names = ["x", "v"]
units = ["V", "V/s"]

[[inputs]]
name = "u"
unit = "V"
channels = ["input_v"]
hold = "linear"

[[inputs]]
name = "offset"
unit = "1"
value = 1.0

[[outputs]]
name = "y"
unit = "V"
channel = "output_v"

[matrices.A]
const = [[0.0, 1.0], [{-k!r}, {-c!r}]]

[matrices.B]
const = [[0.0, 0.0], [{b!r}, {-b * mean_u!r}]]

[matrices.C]
const = [[1.0, {c_v!r}]]

[matrices.D]
const = [[{d_u!r}, {mean_y - d_u * mean_u!r}]]

[[joints]]
name = "spring"
displacement = [1.0, 0.0]
rate = [0.0, 1.0]
feedback = [0.0, -1.0]
stiffness = {k!r}
damping = {c!r}
displacement_unit = "V"
moment_unit = "V/s^2"
'''


def fit_linear(mcap: Path) -> str:
    """Fit the linear model's five parameters by output error on the multisine part."""
    src = RecordingSource(mcap)
    probe = load_model_text(linear_model_text(440.0, 0.05, 2e5, 0.0, 0.0, 0.0, 0.0))
    drive = drive_from_blocks(probe, src, src.registry)
    u, y = drive.u[:, 0], drive.measured[:, 0]
    mean_u, mean_y = float(np.mean(u)), float(np.mean(y))
    fit = slice(*MULTISINE)
    dt = 1.0 / RATE_HZ

    def model_of(q):
        return load_model_text(linear_model_text(q[0], q[1], q[2], q[3] * 1e-4, q[4] * 1e-2,
                                                 mean_u, mean_y))

    def res(q):
        m = model_of(q)
        out = fly_joint(joint_system(m, m.joints[0], {}), drive.u, dt)[0][:, 0]
        return (out - y)[fit]

    # the resonance from a coarse scan, then all five together
    best = None
    for f in np.arange(50.0, 90.0, 2.0):
        w = 2 * np.pi * f
        r = least_squares(lambda q: res([w, q[0], q[1], 0.0, 0.0]), [0.05, w * w],
                          x_scale=[0.01, w * w])
        if best is None or r.cost < best[0]:
            best = (r.cost, w, r.x)
    _, w, (z, b) = best
    r = least_squares(res, [w, z, b, 0.0, 0.0], x_scale=[10.0, 0.01, b, 1.0, 1.0])
    q = r.x
    return linear_model_text(q[0], q[1], q[2], q[3] * 1e-4, q[4] * 1e-2, mean_u, mean_y)


def load_model_text(text: str):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "m.toml"
        p.write_text(text, encoding="utf-8")
        return load_model(p)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--write-models", action="store_true",
                    help="fit the linear model again and write it to docs/realdata/")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        mcap = silverbox_mcap(Path(d))
        path = MODELS / "silverbox_linear.toml"
        if args.write_models:
            t0 = time.perf_counter()
            path.write_text(fit_linear(mcap), encoding="utf-8")
            print(f"wrote {path} ({time.perf_counter() - t0:.1f} s)")
        model = load_model(path)
        import tomllib

        cfg = ExplainConfig.from_dict(tomllib.loads(
            (MODELS / "silverbox_explain.toml").read_text(encoding="utf-8")))
        src = RecordingSource(mcap)
        t0 = time.perf_counter()
        r = explain(model, src, src.registry, cfg)
        wall = time.perf_counter() - t0
    rs = r.response
    print(f"Silverbox ({(r.t_range_ns[1] - r.t_range_ns[0]) / 1e9:.1f} s at {RATE_HZ} Hz), "
          f"the linear model: NRMSE {100 * rs.linear_fit_nrmse:.2f} % on the multisine "
          f"(fitted), {100 * rs.linear_test_nrmse:.2f} % on the arrow (held out)")
    print(f"verdict: {r.naming.verdict}, top {r.naming.top}")
    for c in rs.candidates:
        print(f"  {c.mechanism:<18} arrow NRMSE {100 * c.test_nrmse:6.2f} %  (multisine "
              f"{100 * c.fit_nrmse:.2f} %)  "
              + ", ".join(f"{k} {v:.4g}" for k, v in c.parameters.items()))
    best = rs.candidate(r.naming.top)
    if best is not None:
        print(f"held-out (arrow) NRMSE {100 * rs.linear_test_nrmse:.2f} % -> "
              f"{100 * best.test_nrmse:.2f} % (published nonlinear models 0.4-1.1 %)")
    print(f"explained in {wall:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
