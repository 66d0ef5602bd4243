"""The set-up compiles every numba kernel once (issue 10 row 1: a first `make demo` sat 90 s
compiling while the dashboard said "waiting for data", and a second kernel compiled later
stalled the stream 20 s). After `lco warmup`, the monitor's data path loads every kernel
from the cache: none compiles again. (That `lco warmup` compiles from an empty cache is
what a fresh clone's set-up does before the tests run; this file is named to run first, so
that no other test has compiled a kernel the warm-up missed.)"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

# What the demo does, in a new process: the simulator's flight through the packet format
# (float32) into every detector, the LCO detector on the fast group among them.
_DEMO_PATH = r"""
import json
import numpy as np
from simulator import load_scenario
from telemetry_tools._warmup import kernel_dispatchers
from telemetry_tools.blocks import Block
from telemetry_tools.modal_tracker import ModalTrackerConfig
from telemetry_tools.packets import decode_packet, encode_data, split_block
from telemetry_tools.pipeline import Pipeline, PipelineConfig
from telemetry_tools.sources import SimulatorSource

src = SimulatorSource(load_scenario("ht_clearance_lco"), duration_s=55.0)
modal = ModalTrackerConfig.from_dict({"modes": [{"name": "bending", "f_lo_hz": 7.0,
                                               "f_hi_hz": 13.5}]})
pipe = Pipeline(src.registry, PipelineConfig(modal=modal))
n_onsets = 0
for b in src:
    for piece in split_block(b):
        p = decode_packet(encode_data(1, 0, piece.t0_ns, piece.rate_hz, piece.data))
        blk = Block(b.group, 0, p.t0_ns, p.rate_hz, b.channels, p.samples)
        n_onsets += sum(e.kind.value == "lco_onset" for e in pipe.process(blk))
pipe.finish()
stats = {name: [sum(d.stats.cache_hits.values()), sum(d.stats.cache_misses.values())]
         for name, d in kernel_dispatchers().items()}
print(json.dumps({"stats": stats, "onsets": n_onsets}))
"""


def test_after_warmup_no_run_compiles_a_kernel_again():
    """`lco warmup` (which the README's set-up runs before the tests, from a fresh cache in
    a fresh clone) leaves every kernel cached: a new process on the monitor's data path
    loads each from the cache and compiles none."""
    r = subprocess.run([sys.executable, "-m", "telemetry_tools.cli", "warmup"],
                       capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "all cached already" in r.stdout or "compiled and cached in" in r.stdout
    check = subprocess.run([sys.executable, "-c", "from telemetry_tools._warmup import "
                            "uncached_kernels; print(len(uncached_kernels()))"],
                           capture_output=True, text=True, cwd=ROOT)
    assert int(check.stdout) == 0, check.stderr
    again = subprocess.run([sys.executable, "-m", "telemetry_tools.cli", "warmup"],
                           capture_output=True, text=True, cwd=ROOT)
    assert "all cached already" in again.stdout
    run = subprocess.run([sys.executable, "-c", _DEMO_PATH], capture_output=True, text=True,
                         cwd=ROOT, timeout=600)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.splitlines()[-1])
    assert out["onsets"] >= 1  # the flight's first LCO went through the LCO kernel
    missed = {k: v for k, v in out["stats"].items() if v[1]}
    assert not missed, missed  # not one kernel compiled again
    hit = {k for k, v in out["stats"].items() if v[0]}
    assert {"simulator._kernel.run", "telemetry_tools._lco_kernels.lco_block",
            "telemetry_tools._zc_kernels.zc_block", "telemetry_tools._dq_kernels.dq_block",
            "telemetry_tools._filters.sosfilt_cols"} <= hit


def test_a_fresh_cache_lists_every_kernel_as_not_compiled(tmp_path):
    """What `lco warmup` and the demo look at to say that a first run compiles."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    r = subprocess.run([sys.executable, "-c", "from telemetry_tools._warmup import "
                        "uncached_kernels, kernel_dispatchers; "
                        "print(len(uncached_kernels()), len(kernel_dispatchers()))"],
                       env=env, capture_output=True, text=True, cwd=ROOT)
    n_uncached, n_all = map(int, r.stdout.split())
    assert n_uncached == n_all >= 20, r.stderr
