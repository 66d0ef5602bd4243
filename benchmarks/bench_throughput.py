"""Detector throughput: 32 channels at 2 kHz through the full detector set, as a multiple of
real time on one core, beside a bare band-pass filter of the same samples.

    python benchmarks/bench_throughput.py [--block-s 0.05 0.2] [--seconds 144] [--cpu 0]

The stream is built from scenario (b) (the wind-up turns with an LCO): its 2 kHz group is
widened to 32 channels (4 hinge-moment gauges, 20 accelerometers, 4 surface positions, the
excitation command and 3 spare strain channels), each copy with its own seeded noise, plus
the 50 Hz flight-data group. The pipeline runs data quality on every channel, the
zero-hinge-moment detector on the 4 gauges, the LCO detector on the 20 accelerometers and
the modal tracker on 4 reference accelerometers (two modes). Target (issue 4): >= 50x real
time. The reference is ``scipy.signal.sosfilt`` band-passing all 32 channels block by block,
the floor under any detector that filters its input.
"""

from __future__ import annotations

import argparse
import os
import time

# one core: no BLAS or numba worker threads (set before numpy is imported), and the process
# pinned to one CPU in main()
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from scipy import signal  # noqa: E402

from simulator import FlightSimulator, load_scenario  # noqa: E402
from telemetry_tools import Block, ChannelRegistry, ChannelSpec, concat_blocks  # noqa: E402
from telemetry_tools.modal_tracker import ModalTrackerConfig  # noqa: E402
from telemetry_tools.pipeline import Pipeline, PipelineConfig  # noqa: E402

MODAL = {"modes": [{"name": "bending", "f_lo_hz": 7.0, "f_hi_hz": 13.5},
                   {"name": "rotation", "f_lo_hz": 20.0, "f_hi_hz": 32.0}],
         "channels": ["accel_surface_tip_g", "accel_surface_root_g", "accel_01_g", "accel_02_g"]}


def wide_stream(seconds: float, block_s: float, seed: int = 4):
    """(registry, blocks, duration_s) of the 32-channel stream."""
    sim = FlightSimulator(load_scenario("ht_clearance_lco"), duration_s=seconds)
    blocks = sim.run()
    rng = np.random.default_rng(seed)
    fast_in = [b for b in blocks if b.rate_hz == 2000.0]
    names0 = fast_in[0].channels
    accel = [c for c in names0 if c.startswith("accel_")]
    specs = [ChannelSpec("hinge_moment_nm", "N·m", "hinge_moment", 2000.0)]
    specs += [ChannelSpec(f"hinge_moment_{k}_nm", "N·m", "hinge_moment", 2000.0)
              for k in range(1, 4)]
    specs += [ChannelSpec(c, "g", "acceleration", 2000.0) for c in accel]
    specs += [ChannelSpec(f"accel_{k + 1:02d}_g", "g", "acceleration", 2000.0)
              for k in range(20 - len(accel))]
    specs += [ChannelSpec("surface_position_deg", "deg", "angle", 2000.0)]
    specs += [ChannelSpec(f"surface_position_{k}_deg", "deg", "angle", 2000.0)
              for k in range(1, 4)]
    specs += [ChannelSpec("excitation_cmd_deg", "deg", "angle", 2000.0)]
    specs += [ChannelSpec(f"strain_{k + 1}", "1", "other", 2000.0) for k in range(3)]
    assert len(specs) == 32
    names = tuple(s.name for s in specs)

    def widen(b):
        col = {ch: b.data[:, i].astype(float) for i, ch in enumerate(b.channels)}
        m = b.n_samples
        hm = col["hinge_moment_nm"]
        cols = [hm] + [hm * (1 + 0.01 * k) + 4.0 * rng.standard_normal(m) for k in range(1, 4)]
        cols += [col[c] for c in accel]
        cols += [col[accel[k % len(accel)]] + 0.01 * rng.standard_normal(m)
                 for k in range(20 - len(accel))]
        pos = col["surface_position_deg"]
        cols += [pos] + [pos + 0.005 * rng.standard_normal(m) for _ in range(3)]
        cols += [col["excitation_cmd_deg"]] + [50 * rng.standard_normal(m) for _ in range(3)]
        return Block(b.group, b.seq, b.t0_ns, b.rate_hz, names,
                     np.column_stack(cols).astype(np.float32))

    wide = [widen(b) if b.rate_hz == 2000.0 else b for b in blocks]
    per = max(1, int(round(block_s / 0.05)))  # the simulator's blocks are 50 ms
    out = []
    for g in sorted({b.group for b in wide}):
        gb = [b for b in wide if b.group == g]
        run_ = []
        for b in gb:
            if run_ and (len(run_) == per or b.t0_ns != run_[-1].end_ns):
                out.append(concat_blocks(run_))
                run_ = []
            run_.append(b)
        out.append(concat_blocks(run_))
    out.sort(key=lambda b: (b.t0_ns, b.group))
    reg = ChannelRegistry(specs + [s for s in sim.registry if s.rate_hz != 2000.0])
    return reg, out, sum(b.n_samples for b in fast_in) / 2000.0


def run(reg, blocks) -> tuple[float, int]:
    cfg = PipelineConfig(modal=ModalTrackerConfig.from_dict(MODAL))
    p = Pipeline(reg, cfg)
    t0 = time.perf_counter()
    ev = p.run(blocks)
    return time.perf_counter() - t0, len(ev)


def reference(blocks) -> float:
    sos = signal.butter(2, (4.0, 40.0), btype="bandpass", fs=2000.0, output="sos")
    zi = None
    t0 = time.perf_counter()
    for b in blocks:
        if b.rate_hz != 2000.0:
            continue
        x = np.asarray(b.data, dtype=float)
        if zi is None:
            zi = np.zeros((sos.shape[0], 2, x.shape[1]))
        _, zi = signal.sosfilt(sos, x, axis=0, zi=zi)
    return time.perf_counter() - t0


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=144.0)
    ap.add_argument("--block-s", type=float, nargs="+", default=[0.05, 0.2])
    ap.add_argument("--cpu", type=int, default=None,
                    help="CPU to pin the process to (default: the first it may run on)")
    ap.add_argument("--rounds", type=int, default=5, help="alternating detector/reference runs")
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        cpu = args.cpu if args.cpu is not None else min(os.sched_getaffinity(0))
        os.sched_setaffinity(0, {cpu})
    warm_reg, warm_blocks, _ = wide_stream(20.0, 0.05)
    run(warm_reg, warm_blocks)  # compile the kernels, warm the caches
    print("32 channels at 2 kHz, full detector set, one process on one core")
    for bs in args.block_s:
        reg, blocks, dur = wide_stream(args.seconds, bs)
        # alternate detector and reference runs: this machine's speed drifts by 2x over
        # minutes, and the ratio of runs made side by side is what is comparable
        times, refs = [], []
        for _ in range(args.rounds):
            times.append(run(reg, blocks)[0])
            refs.append(min(reference(blocks) for _ in range(2)))
        best, ref = min(times), min(refs)
        print(f"  blocks of {bs * 1000:.0f} ms: {dur:.0f} s of flight in {best:.2f} s = "
              f"{dur / best:.0f}x real time (target >= 50x); bare band-pass of the same "
              f"samples {dur / ref:.0f}x; the detectors cost {best / ref:.1f}x the filter "
              f"(median of {args.rounds} rounds: {dur / np.median(times):.0f}x real time, "
              f"{np.median(np.array(times) / np.array(refs)):.1f}x the filter)")


if __name__ == "__main__":
    main()
