"""Shared fixtures: seeded synthetic blocks."""

from __future__ import annotations

import signal

import numpy as np
import pytest

from telemetry_tools import Block

FAST = ("hinge_moment_nm", "accel_surface_tip_g", "accel_pilot_seat_g")
SLOW = ("nz_g", "mach", "cas_kt", "altitude_ft")


def make_blocks(seed: int = 0, n_fast: int = 40, per_fast: int = 100, n_slow: int = 8,
                dtype=np.float32, with_nan: bool = True) -> list[Block]:
    """Interleaved fast (2 kHz) and slow (50 Hz) blocks, with NaN samples and a gap."""
    rng = np.random.default_rng(seed)
    out = []
    t = 0
    for k in range(n_fast):
        d = rng.standard_normal((per_fast, len(FAST))).astype(dtype)
        if with_nan and k % 7 == 3:
            d[k % per_fast, k % len(FAST)] = np.nan
        if k == n_fast // 2:
            t += 250_000_000  # a 0.25 s dropout
        out.append(Block("fast", k, t, 2000.0, FAST, d))
        t += per_fast * 500_000
        if k % (n_fast // n_slow) == 0:
            j = k // (n_fast // n_slow)
            s = rng.standard_normal((10, len(SLOW))).astype(dtype)
            out.append(Block("slow", j, j * 200_000_000, 50.0, SLOW, s))
    return out


@pytest.fixture
def blocks():
    return make_blocks()


@pytest.fixture(autouse=True)
def _keep_sigpipe():
    """`lco` commands called in-process set SIGPIPE to its default (quit quietly on a
    closed pipe); restore it so that a later test's server thread writing to a browser
    that has gone gets EPIPE instead of killing the test process."""
    if not hasattr(signal, "SIGPIPE"):
        yield
        return
    old = signal.getsignal(signal.SIGPIPE)
    yield
    signal.signal(signal.SIGPIPE, old)
