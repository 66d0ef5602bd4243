"""A recording's measured inputs, flight condition and outputs on a model's terms.

From telemetry blocks (any source: replayed, imported, simulated) and the analyst's
:class:`~telemetry_tools.explain.LinearModel`: every channel the model names, found by name
or by role (``role:q``), held from sample to sample onto one uniform grid (the way a
recorder holds a 50 Hz parameter in a fast table), in the model's units; the schedule
variables from the flight quantities (airspeed and density through the ISA from Mach and
pressure altitude); and a check that the model is stable where the recording flew it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np

from .. import atmosphere as atm
from ..blocks import Block
from ..channels import ChannelRegistry, resolve_roles
from ..errors import UnknownChannelError, ValidationError
from ..units import factor_to_canonical
from ._model import LinearModel

__all__ = ["ModelDrive", "BindingReport", "drive_from_blocks", "check_stable", "check_binding"]

#: flight quantity -> the roles it is computed from
_ROLES_OF = {"dynamic_pressure_pa": {"q"}, "mach": {"mach"}, "nz_g": {"nz"},
             "prandtl_glauert": {"mach"}, "true_airspeed_mps": {"mach", "altitude"},
             "density_kgpm3": {"altitude"}}


@dataclass(frozen=True)
class ModelDrive:
    """A recording on a model's terms, on the uniform grid ``t_ns``: inputs ``u`` (samples
    x inputs, model units; constants at their value; unmeasured inputs are 0 here, their
    spectrum is the model's),
    ``measured`` (samples x outputs: each output's channel over its scale, model units),
    the schedule variables, and which channel played each of the model's names."""

    t_ns: np.ndarray
    u: np.ndarray
    measured: np.ndarray
    schedule: Mapping[str, np.ndarray]
    bound: Mapping[str, str]
    left_out_ns: tuple[tuple[int, int], ...] = ()  # unbroken stretches not used (gaps)


def _series(blocks: list[Block], channel: str) -> tuple[np.ndarray, np.ndarray]:
    t, x = [], []
    for b in blocks:
        if channel in b.channels:
            t.append(b.times_ns())
            x.append(np.asarray(b.column(channel), float))
    return np.concatenate(t), np.concatenate(x)


def _held(t_src: np.ndarray, x_src: np.ndarray, t: np.ndarray) -> np.ndarray:
    """The latest sample at or before each grid time (sample and hold)."""
    k = np.searchsorted(t_src, t, side="right") - 1
    return x_src[np.clip(k, 0, None)]


def drive_from_blocks(model: LinearModel, blocks: Iterable[Block], registry: ChannelRegistry,
                      rate_hz: float | None = None,
                      t_range_ns: tuple[int, int] | None = None) -> ModelDrive:
    """Bind ``model`` to a recording.

    The grid is the fastest named channel's own samples (or, with ``rate_hz``, an even grid
    at that rate) over the stretch where every channel the model names has data, within
    ``t_range_ns`` if given. Where the fastest channel has gaps (a ground run and the
    flight recorded apart, a dropout) the longest unbroken stretch is used and the others
    are listed in :attr:`ModelDrive.left_out_ns`.

    Raises
    ------
    UnknownChannelError
        A channel or role the model names is not in the recording (the message lists every
        one that is missing and what the recording has).
    ValidationError
        A schedule quantity needs a role the recording lacks (Mach and pressure altitude for
        airspeed and density).
    """
    blocks = list(blocks)
    roles = resolve_roles(registry)
    names = [s.name for s in registry]
    missing: list[str] = []

    def channel(ref: str, who: str) -> str | None:
        if ref.startswith("role:"):
            ch = roles.get(ref[5:])
            if ch is None:
                missing.append(f"{who}: {ref} (no channel plays role {ref[5:]!r})")
            return ch
        if ref not in registry:
            missing.append(f"{who}: {ref}")
            return None
        return ref

    bound: dict[str, str] = {}
    want: dict[str, list[str | None]] = {}
    for i in model.inputs:
        want[f"input {i.name}"] = [channel(c, f"input {i.name!r}") for c in i.channels]
    for o in model.outputs:
        want[f"output {o.name}"] = [channel(o.channel, f"output {o.name!r}")]
    needs = {q for v in model.schedule for q in v.powers}
    flight_roles = set().union(*(_ROLES_OF[q] for q in needs))
    for r in sorted(flight_roles):
        want[f"schedule {r}"] = [channel(f"role:{r}", f"the schedule ({sorted(needs)})")]
    if missing:
        raise UnknownChannelError(
            f"model {model.name!r} ({model.source}) names what the recording does not have: "
            f"{'; '.join(missing)}. The recording has {names}; bind by name, or by role "
            f"with 'role:NAME' (roles found: "
            f"{ {k: v for k, v in roles.channels.items() if v} })")

    used = sorted({c for cs in want.values() for c in cs if c})
    series = {c: _series(blocks, c) for c in used}
    empty = [c for c, (t, _) in series.items() if t.size == 0]
    if empty:
        raise ValidationError(f"channels {empty} are registered but the recording holds no "
                              f"sample of them; model {model.name!r} needs them")
    t0 = max(t[0] for t, _ in series.values())
    t1 = min(t[-1] for t, _ in series.values())
    if t_range_ns is not None:
        t0, t1 = max(t0, int(t_range_ns[0])), min(t1, int(t_range_ns[1]))
    if t1 <= t0:
        raise ValidationError(f"the channels {used} do not overlap in time"
                              + ("" if t_range_ns is None else
                                 f" within {t_range_ns[0] / 1e9:.3f}-{t_range_ns[1] / 1e9:.3f} s"))
    left_out: list[tuple[int, int]] = []
    if rate_hz is None:
        # on the fastest channel's own samples: its values are then exact, not held
        fastest = max(used, key=lambda c: registry.get(c).rate_hz)
        rate_hz = registry.get(fastest).rate_hz
        ts = series[fastest][0]
        t = ts[(ts >= t0) & (ts <= t1)]
        step = np.diff(t)
        if t.size > 2 and np.any(step > 1.5 * np.median(step)):
            # A gap (ground run to flight, a telemetry dropout): the model is flown on one
            # unbroken stretch, the longest; the others are reported, not lost silently.
            # (timestamps rounded to the ns jitter by a few ns: a gap is a missing sample)
            cuts = np.flatnonzero(step > 1.5 * np.median(step)) + 1
            pieces = np.split(t, cuts)
            longest = max(range(len(pieces)), key=lambda k: pieces[k].size)
            left_out = [(int(p[0]), int(p[-1])) for k, p in enumerate(pieces) if k != longest]
            t = pieces[longest]
    else:
        n = int(np.floor((t1 - t0) * rate_hz / 1e9)) + 1
        t = t0 + np.round(np.arange(n) * 1e9 / rate_hz).astype(np.int64)
    for c, (tc, x) in series.items():
        # the samples the grid holds: from the one at or before its start to its end
        a = max(int(np.searchsorted(tc, t[0], side="right")) - 1, 0)
        b = int(np.searchsorted(tc, t[-1], side="right"))
        bad = int(np.count_nonzero(~np.isfinite(x[a:b])))
        if bad:
            raise ValidationError(f"channel {c!r} holds {bad} invalid (not finite) samples "
                                  f"between {t[0] / 1e9:.3f} and {t[-1] / 1e9:.3f} s; model "
                                  f"{model.name!r} needs it whole there: cut the stretch out "
                                  "of the recording first (or bind another with t_range_ns)")
    n = t.size

    def on_grid(c: str) -> np.ndarray:
        spec = registry.get(c)
        return _held(*series[c], t) * factor_to_canonical(spec.quantity, spec.unit, c)

    u = np.zeros((n, len(model.inputs)))
    for k, i in enumerate(model.inputs):
        chans = want[f"input {i.name}"]
        if i.value is not None:
            u[:, k] = i.value
            bound[i.name] = f"constant {i.value:g}"
        elif chans:
            v = np.ones(n)
            for c in chans:
                v = v * on_grid(c)
            u[:, k] = i.scale * v
            bound[i.name] = " x ".join(chans)
    y = np.empty((n, len(model.outputs)))
    for k, o in enumerate(model.outputs):
        (c,) = want[f"output {o.name}"]
        y[:, k] = on_grid(c) / o.scale
        bound[o.name] = c
    quantities: dict[str, np.ndarray] = {}
    if "q" in flight_roles:
        quantities["dynamic_pressure_pa"] = on_grid(want["schedule q"][0])  # canonical Pa
    if "nz" in flight_roles:
        quantities["nz_g"] = on_grid(want["schedule nz"][0])
    if "mach" in flight_roles:
        mach = on_grid(want["schedule mach"][0])
        quantities["mach"] = mach
        quantities["prandtl_glauert"] = 1.0 / np.sqrt(1.0 - np.clip(mach, 0.0, 0.99) ** 2)
    if "altitude" in flight_roles:
        c_alt = want["schedule altitude"][0]
        alt_m = on_grid(c_alt) * atm.FT_TO_M  # canonical ft
        try:
            temp_k, _, rho = atm.isa(alt_m)
        except ValueError as e:
            raise ValidationError(f"channel {c_alt!r} (pressure altitude): {e}") from None
        quantities["density_kgpm3"] = np.asarray(rho, float)
        if "mach" in flight_roles:
            # (a Mach channel's noise on the ground reads below zero: no airspeed is)
            quantities["true_airspeed_mps"] = (np.clip(quantities["mach"], 0.0, None)
                                               * atm.speed_of_sound_mps(temp_k))
    return ModelDrive(t, u, y, model.schedule_values(quantities), bound,
                      tuple(left_out))


def check_stable(model: LinearModel, schedule: Mapping[str, np.ndarray],
                 max_points: int = 50) -> None:
    """Raise :class:`ValidationError` if the model has an eigenvalue in the right half
    plane at a flight condition of ``schedule`` (up to ``max_points`` distinct ones, spread
    over the recording): an unstable model cannot be compared with a flight, and the message
    names the condition and the eigenvalue."""
    names = [v.name for v in model.schedule]
    if not names:
        points = [{}]
    else:
        P = np.column_stack([np.broadcast_to(np.asarray(schedule[k], float), (1,))
                             if np.ndim(schedule[k]) == 0 else np.asarray(schedule[k], float)
                             for k in names])
        uniq = np.unique(P, axis=0)
        pick = uniq[np.linspace(0, len(uniq) - 1, min(max_points, len(uniq))).astype(int)]
        points = [dict(zip(names, row)) for row in pick]
    for p in points:
        A = model.matrices(p)[0]
        ev = np.linalg.eigvals(A)
        worst = ev[np.argmax(ev.real)]
        # rounding leaves a free (rigid-body, integrator) mode at +-1e-16: not unstable
        if worst.real > 1e-9 * max(1.0, float(np.abs(A).max())):
            raise ValidationError(
                f"model {model.name!r} ({model.source}) is unstable at "
                f"{ {k: round(float(v), 6) for k, v in p.items()} }: eigenvalue "
                f"{worst.real:.4g}{worst.imag:+.4g}j (growth {worst.real:.3g} 1/s); check the "
                "signs of its stiffness and damping terms")


@dataclass(frozen=True)
class BindingReport:
    """What a model found in a recording: the channel behind each input and output, the
    grid it would be flown on, the range of each schedule variable, and the inputs left to
    the model's noise spectra. The model was also found stable over that range."""

    model: str
    bound: Mapping[str, str]
    rate_hz: float
    n_samples: int
    schedule_range: Mapping[str, tuple[float, float]]
    unmeasured: tuple[str, ...]
    t_range_ns: tuple[int, int] = (0, 0)  # the stretch bound (first and last sample)
    left_out_ns: tuple[tuple[int, int], ...] = ()  # stretches beyond a gap, not bound

    def to_dict(self) -> dict:
        return {"model": self.model, "bound": dict(self.bound), "rate_hz": self.rate_hz,
                "n_samples": self.n_samples,
                "schedule_range": {k: list(v) for k, v in self.schedule_range.items()},
                "unmeasured": list(self.unmeasured), "t_range_ns": list(self.t_range_ns),
                "left_out_ns": [list(x) for x in self.left_out_ns]}

    def __str__(self) -> str:
        a, b = self.t_range_ns
        lines = [f"model {self.model!r}: {self.n_samples} samples at {self.rate_hz:g} Hz, "
                 f"{a / 1e9:.3f}-{b / 1e9:.3f} s"]
        lines += [f"  left out beyond a gap: {x / 1e9:.3f}-{y / 1e9:.3f} s"
                  for x, y in self.left_out_ns]
        lines += [f"  {name:<24} <- {ch}" for name, ch in self.bound.items()]
        lines += [f"  {name:<24} unmeasured (its [[noise]] spectrum)" for name in self.unmeasured]
        lines += [f"  schedule {k:<15} {lo:.6g} .. {hi:.6g}"
                  for k, (lo, hi) in self.schedule_range.items()]
        lines.append("  stable over that range")
        return "\n".join(lines)


def check_binding(model: LinearModel, blocks: Iterable[Block],
                  registry: ChannelRegistry) -> BindingReport:
    """Bind ``model`` to a recording and check it is stable where the recording flew
    (:func:`drive_from_blocks`, :func:`check_stable`); the errors are theirs."""
    d = drive_from_blocks(model, blocks, registry)
    check_stable(model, d.schedule)
    rate = 1e9 / float(np.mean(np.diff(d.t_ns))) if d.t_ns.size > 1 else float("nan")
    ranges = {k: (float(np.min(v)), float(np.max(v))) for k, v in d.schedule.items()}
    return BindingReport(model.name, dict(d.bound), rate, int(d.t_ns.size), ranges,
                         tuple(i.name for i in model.inputs if not i.measured),
                         (int(d.t_ns[0]), int(d.t_ns[-1])), d.left_out_ns)
