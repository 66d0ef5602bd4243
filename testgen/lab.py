"""An independent laboratory-rig generator for ``lco explain``'s response path.

A single-degree-of-freedom rig on a shaker (a surface on its actuator spring, say, in a
ground test): x'' + c x' + k x + m_law(x, x') = u(t), u a random-phase multisine, the
displacement measured with white noise. The record is integrated by scipy's DOP853, which
shares nothing with the explainer's kernel, and the mechanisms are written here from
their textbook laws:

* ``cubic_hardening`` / ``cubic_softening``: k3 x^3 (a Duffing spring);
* ``freeplay``: the spring acts only outside a gap of half-width delta;
* ``friction``: Coulomb friction beside the spring, F tanh(x' / v_s) with v_s small;
* ``stick_slip``: Dahl's friction (Dahl 1968), f' = sigma x' (1 - sign(x') f / F): stiff
  at low amplitude, saturating at F (the explainer's own law is a Jenkins element, a
  sharper corner);
* ``none``: the control.

The analyst's model file (docs/model_format.md) carries the nominal linear rig with
realistic random errors (stiffness +-2 %, damping +-15 %, input gain +-0.5 %). The truth
stays in the returned dictionary; the explainer sees only the recording and the model.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

from telemetry_tools.blocks import Block
from telemetry_tools.channels import ChannelRegistry, ChannelSpec

__all__ = ["LAB_SIZES", "RATE_HZ", "F_HZ", "ZETA", "write_lab_case", "lab_record", "multisine",
           "integrate", "model_text"]

RATE_HZ = 200.0
F_HZ, ZETA = 8.0, 0.03
DURATION_S = 16.0
#: Three sizes each, from barely detectable to clear, in units of the linear response:
#: the cubic's stiffness at the displacement rms over k (k3 sigma^2 / k), a gap's
#: half-width over sigma, a friction level over k sigma.
LAB_SIZES = {
    "cubic_hardening": (0.005, 0.02, 0.08),
    "cubic_softening": (-0.003, -0.008, -0.02),
    "freeplay": (0.03, 0.1, 0.3),
    "friction": (0.005, 0.015, 0.05),
    "stick_slip": (0.005, 0.015, 0.05),
}


def multisine(n: int, rng: np.random.Generator) -> np.ndarray:
    """A random-phase multisine, 1-20 Hz, unit rms, on n samples at RATE_HZ, faded in over
    1 s (the rig, and every simulator of it, starts at rest at zero)."""
    t = np.arange(n) / RATE_HZ
    f = np.arange(1.0, 20.0, 0.25)
    u = np.sin(2 * np.pi * f[:, None] * t[None] + rng.uniform(0, 2 * np.pi, f.size)[:, None])
    u = u.sum(axis=0) * np.clip(t, 0.0, 1.0) ** 2
    return u / np.sqrt(np.mean(u**2))


def integrate(u: np.ndarray, restoring, damping, dahl: tuple[float, float] | None = None
              ) -> np.ndarray:
    """x'' + damping(x') + restoring(x) + f = u(t), u linear between samples at RATE_HZ, by
    DOP853; f = 0, or with ``dahl = (sigma, F)`` Dahl's friction f' = sigma x' (1 -
    sign(x') f / F). The laws are plain-float callables (the integration's cost is its
    Python calls)."""
    n = u.size
    t = np.arange(n) / RATE_HZ
    uu, du = u.tolist(), np.diff(u, append=u[-1]).tolist()

    def rhs(tt, s):
        i = min(int(tt * RATE_HZ), n - 1)
        x, v, f = float(s[0]), float(s[1]), float(s[2])
        df = 0.0 if dahl is None else dahl[0] * v * (1.0 - math.copysign(1.0, v) * f / dahl[1])
        return [v, uu[i] + (tt * RATE_HZ - i) * du[i] - damping(v) - restoring(x) - f, df]

    sol = solve_ivp(rhs, (0.0, t[-1]), [0.0, 0.0, 0.0], method="DOP853", t_eval=t,
                    rtol=1e-8, atol=1e-11, max_step=0.5 / RATE_HZ)
    return sol.y[0]


def _truth_record(u: np.ndarray, k: float, c: float, law: str, p: float, sigma: float):
    """The rig with ``law`` of size ``p`` (LAB_SIZES' units) integrated."""
    if law.startswith("cubic"):
        k3 = p * k / sigma**2
        return integrate(u, lambda x: k * x + k3 * x * x * x, lambda v: c * v)
    if law == "freeplay":
        gap = p * sigma
        return integrate(u, lambda x: k * (x - max(-gap, min(gap, x))), lambda v: c * v)
    if law == "friction":
        F, v_s = p * k * sigma, 0.005 * sigma * 2 * math.pi * F_HZ
        return integrate(u, lambda x: k * x, lambda v: c * v + F * math.tanh(v / v_s))
    if law == "stick_slip":
        return integrate(u, lambda x: k * x, lambda v: c * v, dahl=(0.3 * k, p * k * sigma))
    return integrate(u, lambda x: k * x, lambda v: c * v)


def lab_record(law: str, size: float, seed: int, duration_s: float = DURATION_S) -> dict:
    """The rig's input, the noiseless true displacement, the measured one and the truth."""
    rng = np.random.default_rng([seed, 17])
    k, c = (2 * math.pi * F_HZ) ** 2, 2 * ZETA * 2 * math.pi * F_HZ
    n = int(duration_s * RATE_HZ)
    u = multisine(n, rng)
    # sizes are in units of the linear response (its rms over the first quarter)
    sigma = float(np.std(_truth_record(u[: n // 4], k, c, "none", 0.0, 1.0)))
    x = _truth_record(u, k, c, law, size, sigma)
    y = x + 0.005 * sigma * rng.standard_normal(n)
    truth: dict = {"mechanism": law, "size": size}
    if law.startswith("cubic"):
        truth["cubic_stiffness"] = size * k / sigma**2
    elif law == "freeplay":
        truth["half_width"] = size * sigma
    elif law in ("friction", "stick_slip"):
        truth["slip_level" if law == "stick_slip" else "friction_level"] = size * k * sigma
    errors = {"stiffness": 1 + 0.02 * rng.uniform(-1, 1), "damping": 1 + 0.15 * rng.uniform(-1, 1),
              "gain": 1 + 0.005 * rng.uniform(-1, 1)}
    return {"u": u, "x": x, "y": y, "k": k, "c": c, "truth": truth, "errors": errors}


def model_text(k: float, c: float, gain: float = 1.0, hold: str = "linear") -> str:
    """The analyst's model file: x'' + c x' + k x = gain u, y = x; the spring the joint."""
    return f'''# the analyst's model of the lab rig (testgen/lab.py)
[model]
name = "lab_rig"
[states]
names = ["x", "v"]
units = ["m", "m/s"]
[[inputs]]
name = "force"
unit = "N"
channels = ["shaker_force"]
hold = "{hold}"
[[outputs]]
name = "displacement"
unit = "m"
channel = "rig_displacement"
[matrices.A]
const = [[0.0, 1.0], [{-k!r}, {-c!r}]]
[matrices.B]
const = [[0.0], [{gain!r}]]
[matrices.C]
const = [[1.0, 0.0]]
[[joints]]
name = "spring"
displacement = [1.0, 0.0]
rate = [0.0, 1.0]
feedback = [0.0, -1.0]
stiffness = {k!r}
damping = {c!r}
displacement_unit = "m"
moment_unit = "N"
'''


def write_lab_case(law: str, size: float, seed: int, directory) -> tuple[Path, Path, dict]:
    """Write the record (MCAP) and the analyst's model (TOML) under neutral names; return
    their paths and the truth (with the noiseless record's held-out misfit left to the
    caller, who knows the split)."""
    from telemetry_tools.mcap_io import write_recording

    r = lab_record(law, size, seed)
    reg = ChannelRegistry()
    reg.register(ChannelSpec("shaker_force", "N", "other", RATE_HZ, "lab testgen shaker force"))
    reg.register(ChannelSpec("rig_displacement", "m", "other", RATE_HZ,
                             "lab testgen displacement"))
    data = np.column_stack([r["u"], r["y"]])
    step = int(RATE_HZ)
    blocks = [Block("rig", j, int(round(i * 1e9 / RATE_HZ)), RATE_HZ,
                    ("shaker_force", "rig_displacement"), np.ascontiguousarray(data[i:i + step]))
              for j, i in enumerate(range(0, data.shape[0], step))]
    d = Path(directory)
    rec, mod = d / f"lab_{seed}.mcap", d / f"lab_{seed}.toml"
    write_recording(rec, blocks, registry=reg)
    e = r["errors"]
    mod.write_text(model_text(r["k"] * e["stiffness"], r["c"] * e["damping"], e["gain"]),
                   encoding="utf-8")
    truth = dict(r["truth"], x_true=r["x"], y=r["y"])
    return rec, mod, truth
