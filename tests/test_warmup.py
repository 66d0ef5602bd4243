"""The set-up compiles every numba kernel once (issue 10 row 1: a first `make demo` sat 90 s
compiling while the dashboard said "waiting for data", and a second kernel compiled later
stalled the stream 20 s). After `lco warmup`, the monitor's data path loads every kernel
from the cache: none compiles again."""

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


def test_warmup_compiles_every_kernel_so_that_no_run_compiles_again(tmp_path):
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    check = [sys.executable, "-c", "from telemetry_tools._warmup import uncached_kernels; "
             "print(len(uncached_kernels()))"]
    before = subprocess.run(check, env=env, capture_output=True, text=True, cwd=ROOT)
    assert int(before.stdout) >= 10, before.stderr  # a fresh cache: nothing compiled
    r = subprocess.run([sys.executable, "-m", "telemetry_tools.cli", "warmup"], env=env,
                       capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "compiling" in r.stdout and "compiled and cached in" in r.stdout
    after = subprocess.run(check, env=env, capture_output=True, text=True, cwd=ROOT)
    assert int(after.stdout) == 0, after.stderr
    again = subprocess.run([sys.executable, "-m", "telemetry_tools.cli", "warmup"], env=env,
                           capture_output=True, text=True, cwd=ROOT)
    assert "all cached already" in again.stdout
    run = subprocess.run([sys.executable, "-c", _DEMO_PATH], env=env, capture_output=True,
                         text=True, cwd=ROOT, timeout=600)
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout.splitlines()[-1])
    assert out["onsets"] >= 1  # the flight's first LCO went through the LCO kernel
    missed = {k: v for k, v in out["stats"].items() if v[1]}
    assert not missed, missed  # not one kernel compiled again
    hit = {k for k, v in out["stats"].items() if v[0]}
    assert {"simulator._kernel.run", "telemetry_tools._lco_kernels.lco_block",
            "telemetry_tools._zc_kernels.zc_block", "telemetry_tools._dq_kernels.dq_block",
            "telemetry_tools._filters.sosfilt_cols"} <= hit
