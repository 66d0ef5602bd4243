"""Test helpers for streams (not a test module)."""

from __future__ import annotations

from telemetry_tools import Block, concat_blocks


def rechunk(blocks, size, lag_s=None):
    """The same samples cut into blocks of ``size`` (per group; None: one block per
    contiguous run), merged in time order; ``lag_s`` {group: s} delivers a group that much
    later (another interleaving of the groups, as a slow telemetry link gives)."""
    out = []
    for group in sorted({b.group for b in blocks}):
        gb = [b for b in blocks if b.group == group]
        runs, cur = [], [gb[0]]
        for b in gb[1:]:
            if abs(b.t0_ns - cur[-1].end_ns) <= 1:
                cur.append(b)
            else:
                runs.append(cur)
                cur = [b]
        runs.append(cur)
        seq = 0
        for run in runs:
            whole = concat_blocks(run)
            n = whole.n_samples if size is None else size
            for i in range(0, whole.n_samples, n):
                piece = whole.slice_samples(i, min(i + n, whole.n_samples))
                out.append(Block(group, seq, piece.t0_ns, piece.rate_hz, piece.channels,
                                 piece.data))
                seq += 1
    lag = {g: int(v * 1e9) for g, v in (lag_s or {}).items()}
    return sorted(out, key=lambda b: (b.t0_ns + lag.get(b.group, 0), b.group))
