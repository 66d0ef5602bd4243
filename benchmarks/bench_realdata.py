"""``lco explain`` on public lab recordings nobody here made (issue 12, deliverable 6):
the Silverbox and the F-16 ground vibration test.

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


# -- F-16 ground vibration test (Noel & Schoukens 2017) -----------------------------------

F16_RATE_HZ, F16_PERIOD = 400.0, 8192
#: the analyst's starting frequencies (Hz): the peaks of the measured FRF between 3 and 10
#: Hz, then four terms spread over the upper band that stand for the modes above it
F16_START_HZ = (3.42, 3.91, 5.13, 6.35, 7.2, 9.18, 10.3, 11.7, 13.3, 14.6)


def f16_mcap(out_dir: Path) -> Path:
    """The F-16 GVT record (its gzip copy in tests/data) imported with its units map."""
    txt = out_dir / "f16_subset.txt"
    txt.write_bytes(gzip.decompress((DATA / "f16_subset.txt.gz").read_bytes()))
    mcap = out_dir / "f16.mcap"
    for _ in convert([txt], mcap, units=ROOT / "docs" / "import" / "f16_gvt.toml",
                     rate_hz=F16_RATE_HZ, columns=["x1", "x2", "y"]):
        pass
    return mcap


def fit_f16_linear(mcap: Path) -> str:
    """The analyst's linear modal model of the F-16 GVT record: force to acceleration,
    fitted to the FRF of periods 2 and 3 (the held-out period 4 unseen; period 1 holds the
    start-up transient) over the excited lines (2-15 Hz). H(s) = sum_i (r_i s^2 + e_i s) /
    (s^2 + 2 zeta_i w_i s + w_i^2) + D: the poles by least squares, the residues by
    linear least squares at each step (variable projection). The joint is the modal
    coordinate of the mode nearest 7.3 Hz, the wing-to-payload interface mode."""
    src = RecordingSource(mcap)
    probe = load_model_text(f16_model_text(np.array([7.0]), np.array([0.02]), np.array([1.0]),
                                           np.array([0.0]), 0.0))
    drive = drive_from_blocks(probe, src, src.registry)
    x, y = drive.u[:, 0], drive.measured[:, 0]
    P = F16_PERIOD
    X = np.fft.rfft(x[P:3 * P].reshape(2, P), axis=1)
    Y = np.fft.rfft(y[P:3 * P].reshape(2, P), axis=1)
    lines = np.arange(41, 308)  # the excited DFT lines, 2.00-14.99 Hz
    f = lines * F16_RATE_HZ / P
    H = (Y / X).mean(axis=0)[lines]
    s = 2j * np.pi * f
    nm = len(F16_START_HZ)

    def solve(p):
        w, z = 2 * np.pi * p[:nm], p[nm:]
        cols = []
        for i in range(nm):
            den = s**2 + 2 * z[i] * w[i] * s + w[i] ** 2
            cols += [s**2 / den, s / den]
        M = np.column_stack(cols + [np.ones_like(s)])
        Mr, hr = np.vstack([M.real, M.imag]), np.r_[H.real, H.imag]
        c, *_ = np.linalg.lstsq(Mr, hr, rcond=None)
        return c, Mr @ c - hr

    r = least_squares(lambda p: solve(p)[1], np.r_[F16_START_HZ, np.full(nm, 0.02)],
                      bounds=(np.r_[np.full(nm, 1.5), np.full(nm, 5e-3)],
                              np.r_[np.full(nm, 16.0), np.full(nm, 0.3)]))
    c, _ = solve(r.x)
    return f16_model_text(r.x[:nm], r.x[nm:], c[0:2 * nm:2], c[1:2 * nm:2], c[-1])


def f16_model_text(f_hz, zeta, r, e, D) -> str:
    """The modal model file: states (q_i, q_i'), q_i'' + 2 zeta_i w_i q_i' + w_i^2 q_i = F,
    the acceleration sum_i r_i q_i'' (through G) + e_i q_i' + D F."""
    nm = len(f_hz)
    n = 2 * nm
    w = 2 * np.pi * np.asarray(f_hz, float)
    A, B = np.zeros((n, n)), np.zeros((n, 1))
    C, G = np.zeros((1, n)), np.zeros((1, n))
    for i in range(nm):
        A[2 * i, 2 * i + 1] = 1.0
        A[2 * i + 1, 2 * i], A[2 * i + 1, 2 * i + 1] = -w[i] ** 2, -2 * zeta[i] * w[i]
        B[2 * i + 1, 0] = 1.0
        G[0, 2 * i + 1], C[0, 2 * i + 1] = r[i], e[i]
    k = int(np.argmin(np.abs(np.asarray(f_hz) - 7.3)))
    unit = np.eye(n)

    def mat(M):
        return "[" + ", ".join("[" + ", ".join(repr(float(v)) for v in row) + "]"
                               for row in M) + "]"

    def vec(v):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"

    names = ", ".join(f'"{p}{i + 1}"' for i in range(nm) for p in ("q", "dq"))
    modes = ", ".join(f"{fi:.3f} Hz ({100 * zi:.2f} %)" for fi, zi in zip(f_hz, zeta))
    return f'''# The analyst's linear modal model of the F-16 GVT record (Noel & Schoukens 2017): written by
#   python benchmarks/bench_realdata.py --write-models
# fitted to the FRF (force to acceleration, both normalised) of periods 2-3 over the excited
# lines 2-15 Hz. Modes: {modes}.
# The joint is mode {k + 1}'s modal coordinate, the wing-to-payload interface mode.
[model]
name = "f16_gvt_linear"
description = "linear modal model of the F-16 GVT multisine, fitted on periods 2-3"

[states]
names = [{names}]

[[inputs]]
name = "force"
unit = "1"
channels = ["force_shaker_norm"]
hold = "linear"

[[outputs]]
name = "accel"
unit = "1"
channel = "accel_drive_point_norm"

[matrices.A]
const = {mat(A)}

[matrices.B]
const = {mat(B)}

[matrices.C]
const = {mat(C)}

[matrices.D]
const = [[{float(D)!r}]]

[matrices.G]
const = {mat(G)}

[[joints]]
name = "interface"
displacement = {vec(unit[2 * k])}
rate = {vec(unit[2 * k + 1])}
feedback = {vec(-unit[2 * k + 1])}
stiffness = {float(w[k] ** 2)!r}
damping = {float(2 * zeta[k] * w[k])!r}
displacement_unit = "1"
moment_unit = "1"
'''


def load_model_text(text: str):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "m.toml"
        p.write_text(text, encoding="utf-8")
        return load_model(p)


def _explain(mcap: Path, name: str):
    import tomllib

    cfg = ExplainConfig.from_dict(tomllib.loads(
        (MODELS / f"{name}_explain.toml").read_text(encoding="utf-8")))
    src = RecordingSource(mcap)
    t0 = time.perf_counter()
    r = explain(load_model(MODELS / f"{name}_linear.toml"), src, src.registry, cfg)
    return r, time.perf_counter() - t0


def _candidates(rs) -> None:
    for c in rs.candidates:
        print(f"  {c.mechanism:<18} {c.law:<18} held-out NRMSE {100 * c.test_nrmse:6.2f} %  "
              f"(fitted {100 * c.fit_nrmse:.2f} %)  "
              + ", ".join(f"{k} {v:.4g}" for k, v in c.parameters.items()))


def f16_report(mcap: Path) -> None:
    r, wall = _explain(mcap, "f16")
    rs = r.response
    print(f"\nF-16 GVT ({(r.t_range_ns[1] - r.t_range_ns[0]) / 1e9:.1f} s at {F16_RATE_HZ:g} "
          f"Hz, compared in 2-15 Hz), the linear modal model: NRMSE {100 * rs.linear_fit_nrmse:.2f} "
          f"% on periods 2-3 (fitted), {100 * rs.linear_test_nrmse:.2f} % on period 4 (held out)")
    print(f"verdict: {r.naming.verdict}, top {r.naming.top}: {r.naming.text}")
    _candidates(rs)
    f = rs.f_hz
    modes = [m for m in r.evidence.model_modes_hz if 6.5 < m < 8.0]
    print("held-out residual over the measured spectrum (rms of the ratio), the analyst's "
          f"model -> {rs.best}; the joint's mode at {', '.join(f'{m:.2f}' for m in modes)} Hz:")
    for lo, hi in ((2.0, 6.5), (6.5, 8.0), (8.0, 15.0)):
        b = (f >= lo) & (f < hi)
        print(f"  {lo:4.1f}-{hi:4.1f} Hz: {np.sqrt(np.mean(rs.residual_before[b] ** 2)):.3f} -> "
              f"{np.sqrt(np.mean(rs.residual_after[b] ** 2)):.3f}")
    print(f"explained in {wall:.1f} s")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--write-models", action="store_true",
                    help="fit the linear models again and write them to docs/realdata/")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as d:
        mcap = silverbox_mcap(Path(d))
        f16 = f16_mcap(Path(d))
        if args.write_models:
            for path, fit, rec in ((MODELS / "silverbox_linear.toml", fit_linear, mcap),
                                   (MODELS / "f16_linear.toml", fit_f16_linear, f16)):
                t0 = time.perf_counter()
                path.write_text(fit(rec), encoding="utf-8")
                print(f"wrote {path} ({time.perf_counter() - t0:.1f} s)")
        r, wall = _explain(mcap, "silverbox")
        f16_report(f16)
    rs = r.response
    print(f"\nSilverbox ({(r.t_range_ns[1] - r.t_range_ns[0]) / 1e9:.1f} s at {RATE_HZ} Hz), "
          f"the linear model: NRMSE {100 * rs.linear_fit_nrmse:.2f} % on the multisine "
          f"(fitted), {100 * rs.linear_test_nrmse:.2f} % on the arrow (held out)")
    print(f"verdict: {r.naming.verdict}, top {r.naming.top}")
    _candidates(rs)
    best = rs.candidate(r.naming.top)
    if best is not None:
        print(f"held-out (arrow) NRMSE {100 * rs.linear_test_nrmse:.2f} % -> "
              f"{100 * best.test_nrmse:.2f} % (published nonlinear models 0.4-1.1 %)")
    print(f"explained in {wall:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
