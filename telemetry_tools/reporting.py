"""Human- and machine-readable descriptions of recordings."""

from __future__ import annotations

import os
from collections import Counter

import numpy as np

from .mcap_io import Recording

__all__ = ["describe_recording"]


def describe_recording(rec: Recording, *, stats: bool = True, as_dict: bool = False):
    """What ``rec`` holds: flight metadata, integrity, groups and channels with units, events.

    Parameters
    ----------
    rec : Recording
        An open recording.
    stats : bool
        Also read the samples for per-channel minimum, maximum and NaN count.
    as_dict : bool
        Return a JSON-ready dict instead of text.
    """
    integ = rec.integrity
    groups = rec.groups
    events = rec.events
    d: dict = {
        "path": rec.path,
        "size_bytes": os.path.getsize(rec.path),
        "complete": integ.complete,
        "integrity": integ.reason,
        "flight": rec.metadata.to_dict() if rec.metadata else None,
        "groups": {},
        "events": dict(Counter(e.kind.value for e in events)),
    }
    for name, g in groups.items():
        gd = {"rate_hz": g.rate_hz, "n_blocks": g.n_blocks, "n_samples": g.n_samples,
              "t_start_ns": g.t_start_ns, "t_end_ns": g.t_end_ns, "channels": {}}
        frame = rec.to_dataframe(name) if stats else None
        for spec in g.channels:
            cd = {"unit": spec.unit, "quantity": spec.quantity}
            if frame is not None:
                col = frame[spec.name].to_numpy()
                ok = col[~np.isnan(col)]
                cd.update(min=float(ok.min()) if ok.size else None,
                          max=float(ok.max()) if ok.size else None,
                          n_nan=int(col.size - ok.size))
            gd["channels"][spec.name] = cd
        expected = g.duration_s * g.rate_hz
        gd["n_missing_samples"] = max(0, int(round(expected)) - g.n_samples)
        d["groups"][name] = gd
    if as_dict:
        return d
    lines = [f"recording {rec.path} ({d['size_bytes'] / 1e6:.2f} MB): "
             + ("complete" if integ.complete else f"INCOMPLETE: {integ.reason}")]
    if rec.metadata:
        m = rec.metadata
        lines.append(f"  flight {m.flight_id}" + (f", aircraft {m.aircraft}" if m.aircraft else "")
                     + (f", test point: {m.test_point}" if m.test_point else "")
                     + (f", source {m.source}" if m.source else ""))
        if m.description:
            lines.append(f"  {m.description}")
    lines.append("  " + _time_of_day(rec))
    for name, gd in d["groups"].items():
        g = groups[name]
        lines.append(f"  group {name}: {g.rate_hz:g} Hz, {len(g.channels)} channels, "
                     f"{g.n_samples} samples in {g.n_blocks} blocks, t = {g.t_start_ns / 1e9:.3f}"
                     f" .. {g.t_end_ns / 1e9:.3f} s ({g.duration_s:.3f} s)"
                     + (f", {gd['n_missing_samples']} samples missing in gaps"
                        if gd["n_missing_samples"] else ""))
        for cname, cd in gd["channels"].items():
            line = f"    {cname:<26} [{cd['unit']}] {cd['quantity']}"
            if "min" in cd:
                if cd["min"] is None:
                    line += "  all NaN"
                else:
                    line += f"  min {cd['min']:.6g}  max {cd['max']:.6g}"
                if cd["n_nan"]:
                    line += f"  NaN {cd['n_nan']}"
            lines.append(line)
    n_ev = sum(d["events"].values())
    lines.append(f"  events: {n_ev}" + (" (" + ", ".join(f"{k} {v}" for k, v in
                                                      sorted(d["events"].items())) + ")"
                                       if n_ev else ""))
    return "\n".join(lines)


def _time_of_day(rec) -> str:
    """The UTC span of the recording where it has a start time, else why not."""
    from .metadata import format_utc

    groups = rec.groups.values()
    if rec.metadata is None or not rec.metadata.start_utc:
        return "time of day: not in the recording (no start_utc: data times only)"
    t0 = min((g.t_start_ns for g in groups), default=0)
    t1 = max((g.t_end_ns for g in groups), default=0)
    a, b = rec.metadata.utc_at(t0), rec.metadata.utc_at(t1)
    return (f"time of day: UTC {format_utc(a)} .. {b.strftime('%H:%M:%S.%f')[:-3]} "
            f"(start_utc {rec.metadata.start_utc} is t = 0)")
