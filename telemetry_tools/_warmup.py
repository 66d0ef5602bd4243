"""Compile and cache every numba kernel before a first run needs it (private).

The simulator's integrator and the detectors' inner loops are numba kernels cached on disk
(``cache=True``). Compiling them takes about 40 s of one core; a first demo that compiles
them while the dashboard waits for data looks dead. ``lco warmup`` (run by the README's set
up) compiles them in two processes at once, on the data paths the monitor uses, so that a
later run loads every kernel from the cache (tests check that none compiles again).
"""

from __future__ import annotations

import importlib
import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

__all__ = ["KERNEL_MODULES", "warm_up", "uncached_kernels", "kernel_dispatchers",
           "WarmupReport"]

#: Modules holding numba kernels.
KERNEL_MODULES = ("simulator._kernel", "telemetry_tools._lco_kernels",
                  "telemetry_tools._zc_kernels", "telemetry_tools._dq_kernels",
                  "telemetry_tools._filters", "telemetry_tools.explain._kernels")


@dataclass(frozen=True)
class WarmupReport:
    """Wall seconds of the whole warm-up and of each part (in its own process)."""

    wall_s: float
    parts_s: dict

    def __str__(self) -> str:
        parts = ", ".join(f"{k} {v:.1f} s" for k, v in self.parts_s.items())
        return f"numba kernels compiled and cached in {self.wall_s:.1f} s ({parts})"


def kernel_dispatchers() -> dict:
    """``"module.function"`` -> numba dispatcher, for every kernel of KERNEL_MODULES."""
    from numba.core.registry import CPUDispatcher

    out = {}
    for name in KERNEL_MODULES:
        mod = importlib.import_module(name)
        for attr, obj in vars(mod).items():
            if isinstance(obj, CPUDispatcher):
                out[f"{name}.{attr}"] = obj
    return out


def uncached_kernels() -> list[str]:
    """Kernels with no fresh cache index on disk (they would compile at their first call):
    none yet, or one written for an older version of their source file (numba keeps it,
    but loads nothing from it). Reads numba's cache locator; an unknown layout counts as
    not cached."""
    missing = []
    for name, disp in kernel_dispatchers().items():
        try:
            fresh = bool(disp._cache._cache_file._load_index())  # numba's FunctionCache layout
        except AttributeError:
            fresh = False
        if not fresh:
            missing.append(name)
    return missing


def _lco_part() -> float:
    """The LCO detector's kernel, on a synthetic oscillation in a 2 kHz group, and the
    explainer's response-path kernel."""
    from .blocks import Block
    from .detector_base import FlightContext
    from .lco_detector import LcoConfig, LcoDetector

    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    rate, n = 2000.0, 4000
    t = np.arange(n) / rate
    data = np.column_stack([np.sin(2 * np.pi * 10 * t) + 0.01 * rng.standard_normal(n),
                            0.01 * rng.standard_normal(n)]).astype(np.float32)
    chans = ("accel_surface_tip_g", "excitation_cmd_deg")
    det = LcoDetector(LcoConfig(), FlightContext(), chans[:1])
    for k in range(0, n, 200):
        det.process(Block("fast", k, int(k * 1e9 / rate), rate, chans, data[k:k + 200]))
    det.finish()
    # the explainer's response path (a joint's moment law flown sample by sample), on the
    # array types fly_joint passes
    from .explain import _kernels as ek

    n = 2
    p = np.array([1.0, 0.1, 0.0])
    ek.law_moment(ek.LAW_CUBIC, p, 0.1, 0.2)
    ek.jenkins(p, 0.1, 0.0)
    ek._dot(np.ones(n), np.ones(n))
    ek.joint_response(np.eye(n), np.zeros((8, n)), np.zeros(n), np.zeros(n), np.ones(n),
                      np.ones(n), np.zeros(8), np.zeros(8), ek.LAW_CUBIC, p, np.zeros(n), 2)
    return time.perf_counter() - t0


def _flight_part() -> float:
    """The simulator, data quality, zero crossing and the modal tracker's filters, on the
    demo's own flight sent through the packet format (float32, as the monitor sees it)."""
    from simulator import load_scenario

    from .blocks import Block
    from .modal_tracker import ModalTrackerConfig
    from .pipeline import Pipeline, PipelineConfig
    from .sources import SimulatorSource

    t0 = time.perf_counter()
    src = SimulatorSource(load_scenario("ht_clearance_lco"), duration_s=60.0)
    modal = ModalTrackerConfig.from_dict({"modes": [{"name": "bending", "f_lo_hz": 7.0,
                                                   "f_hi_hz": 13.5}]})
    pipe = Pipeline(src.registry, PipelineConfig(lco=None, modal=modal))
    for b in src:
        pipe.process(Block(b.group, b.seq, b.t0_ns, b.rate_hz, b.channels,
                           b.data.astype(np.float32)))
    pipe.finish()
    # the smooth-element load (cubic springs, LuGre friction), which scenario (b) has not:
    # C-contiguous float64 arrays, as the simulator's assembly builds them
    from simulator import _kernel

    n, m = 4, 2
    _kernel.smooth_at(np.zeros(n), np.zeros(m), np.zeros(1, np.int64), np.zeros((1, n)),
                      np.zeros((1, n)), np.zeros((1, m)), np.zeros((1, m)), np.zeros((1, 6)),
                      np.zeros(1))
    return time.perf_counter() - t0


_PARTS = {"lco detector": _lco_part, "simulator and other detectors": _flight_part}


def _run_part(name: str) -> tuple[str, float]:
    return name, _PARTS[name]()


def warm_up(processes: int = 2) -> WarmupReport:
    """Compile every kernel (on the paths the monitor and the simulator take) and cache it
    on disk, ``processes`` parts at a time. Returns the wall times."""
    t0 = time.perf_counter()
    if processes <= 1:
        parts = dict(_run_part(name) for name in _PARTS)
    else:
        with ProcessPoolExecutor(max_workers=min(processes, len(_PARTS))) as pool:
            parts = dict(pool.map(_run_part, list(_PARTS)))
    return WarmupReport(time.perf_counter() - t0, parts)
