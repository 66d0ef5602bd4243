"""Conversion between table exports (CSV, Parquet) and MCAP recordings."""

from __future__ import annotations

import dataclasses
import os
from pathlib import Path
from typing import Sequence

from .blocks import Block
from .channels import ChannelRegistry
from .errors import TableFormatError, ValidationError
from .mcap_io import open_recording, write_recording
from .metadata import FlightMetadata
from .tabular import TABLE_SUFFIXES, column_names, load_unit_mapping, read_table, write_table

__all__ = ["convert"]


def convert(src: str | os.PathLike | Sequence[str | os.PathLike], dst: str | os.PathLike, *,
            units: str | None = None, group: str | None = None, rate_hz: float | None = None,
            time_column: str | None = None, columns: Sequence[str] | None = None,
            flight_id: str | None = None, split_held: bool = True) -> list[str]:
    """Convert ``src`` to ``dst``; the direction follows the suffixes.

    Tables to MCAP: ``src`` may be several tables (for example a 2 kHz strain export and a
    50 Hz flight-parameter export of one flight, on one time base); each becomes a channel
    group of its own (named after its file, or ``group`` for a single table). Units come
    from the file, the ``units`` mapping file or the default registry, converted to each
    quantity's canonical unit. Columns held between updates inside a fast table are carried
    at their own rate (see :func:`read_table`). MCAP to table: one file per group (``dst``
    itself when there is one group or ``group`` is given, else ``<stem>.<group><suffix>``).
    Outputs are written atomically: an error leaves no partial file.

    Returns
    -------
    list of str
        One line per file written and per note, for the user.
    """
    srcs = [Path(p) for p in ([src] if isinstance(src, (str, os.PathLike)) else src)]
    if not srcs:
        raise ValidationError("convert: no input file given")
    dst = Path(dst)
    s_out = dst.suffix.lower()
    if len(srcs) > 1 or (srcs[0].suffix.lower() in TABLE_SUFFIXES and s_out == ".mcap"):
        bad = [p.name for p in srcs if p.suffix.lower() not in TABLE_SUFFIXES]
        if bad or s_out != ".mcap":
            raise ValidationError(f"cannot convert {', '.join(p.name for p in srcs)} to "
                                  f"{dst.name}: several inputs must all be tables "
                                  f"({', '.join(TABLE_SUFFIXES)}) and the output an .mcap")
        return _tables_to_mcap(srcs, dst, units=units, group=group, rate_hz=rate_hz,
                               time_column=time_column, columns=columns, flight_id=flight_id,
                               split_held=split_held)
    src = srcs[0]
    s_in = src.suffix.lower()
    if s_in == ".mcap" and s_out in TABLE_SUFFIXES:
        if units or rate_hz or time_column or columns or not split_held or flight_id:
            raise ValidationError("--units, --rate-hz, --time-column, --columns, --keep-held "
                                  "and --flight-id apply to table import only; an MCAP "
                                  "carries its own units, rates and flight id")
        out = []
        with open_recording(src) as rec:
            names = [group] if group else list(rec.groups)
            if not names:
                raise ValidationError(f"{src}: the recording has no channel groups to export")
            # Read every group before writing any file, so a damaged chunk in one group
            # leaves no export of the others behind.
            frames = {g: rec.to_dataframe(g) for g in names}
            integrity = rec.integrity
        written: list[Path] = []
        try:
            for g, df in frames.items():
                path = dst if len(names) == 1 else dst.with_name(f"{dst.stem}.{g}{dst.suffix}")
                write_table(path, df)
                written.append(path)
                out.append(f"wrote {path}: group {g}, {len(df)} rows x {df.shape[1]} channels")
        except BaseException:
            for path in written:
                path.unlink(missing_ok=True)
            raise
        if not integrity.complete:
            out.append(f"note: {src} is incomplete ({integrity.reason}); exported what is "
                       "readable")
        return out
    raise ValidationError(f"cannot convert {src.name} to {dst.name}: convert a table "
                          f"({', '.join(TABLE_SUFFIXES)}) to .mcap or an .mcap to a table")


def _tables_to_mcap(srcs: list[Path], dst: Path, *, units, group, rate_hz, time_column,
                    columns, flight_id, split_held) -> list[str]:
    mapping = load_unit_mapping(units) if units else None
    if len(srcs) > 1 and (group or (mapping is not None and mapping.group)):
        raise ValidationError("a group name (--group or the mapping's [group] name) applies "
                              "to one table; several tables are named after their files")
    if len(srcs) > 1 and (rate_hz or time_column or columns
                          or (mapping is not None and mapping.rate_hz)):
        raise ValidationError("--rate-hz, --time-column, --columns and the mapping's [group] "
                              "rate_hz apply to one table; with several, each table needs its "
                              "own time column (convert a header-less or time-less table "
                              "alone first)")
    names = [p.stem for p in srcs] if len(srcs) > 1 else [None]
    dup = sorted({n for n in names if n is not None and names.count(n) > 1})
    if dup:
        raise ValidationError(f"tables {[str(p) for p in srcs]} share the file name(s) {dup}: "
                              "their groups would have one name; rename a file")
    if mapping is not None and len(srcs) > 1:
        headers = {p: set(column_names(p, columns)) for p in srcs}
        unused = [c for c in mapping.channels if not any(c in h for h in headers.values())]
        if unused:
            raise TableFormatError(str(units), f"column(s) {unused} named in the mapping file "
                                   f"are in none of the tables {[str(p) for p in srcs]}")
    imports = []
    for p, g in zip(srcs, names):
        # One mapping file may list the columns of every table; each table uses its own.
        m = mapping
        if m is not None and len(srcs) > 1:
            m = dataclasses.replace(m, channels={c: v for c, v in m.channels.items()
                                                 if c in headers[p]})
        imports.append(read_table(p, mapping=m, group=group or g, rate_hz=rate_hz,
                                  time_column=time_column, columns=columns,
                                  split_held=split_held))
    owner: dict[str, Path] = {}
    gowner: dict[str, Path] = {}
    for p, imp in zip(srcs, imports):
        for spec in imp.registry:
            if spec.name in owner:
                raise TableFormatError(str(p), f"channel {spec.name!r} is also in "
                                       f"{owner[spec.name]}: a channel belongs to one table "
                                       "(rename one with the mapping file's 'name' key)",
                                       column=spec.name)
            owner[spec.name] = p
        for g in imp.groups:
            if g in gowner:
                raise TableFormatError(str(p), f"group {g!r} is also made from "
                                       f"{gowner[g]}; rename a file")
            gowner[g] = p
    registry = ChannelRegistry(spec for imp in imports for spec in imp.registry)
    blocks: list[Block] = sorted((b for imp in imports for b in imp.blocks),
                                 key=lambda b: (b.t0_ns, b.group))
    label = flight_id or (srcs[0].stem if len(srcs) == 1 else dst.stem)
    meta = FlightMetadata(label, source="table:" + ",".join(p.name for p in srcs))
    write_recording(dst, blocks, registry=registry, metadata=meta)
    out = [] if len(srcs) == 1 else [f"wrote {dst}: {len(srcs)} tables, "
                                     f"{sum(len(i.groups) for i in imports)} groups"]
    for p, imp in zip(srcs, imports):
        own = [b for b in imp.blocks if b.group == imp.group]
        n_chan = len({c for b in own for c in b.channels})
        head = f"wrote {dst}: " if len(srcs) == 1 else f"  {p.name}: "
        out.append(f"{head}group {imp.group}, {sum(b.n_samples for b in own)} rows x {n_chan} "
                   f"channels at {imp.groups.get(imp.group, imp.rate_hz):g} Hz in {len(own)} "
                   f"blocks, {imp.n_gaps} gap(s), times snapped to the rate grid by at most "
                   f"{imp.max_time_error_ns} ns")
        out.extend(f"  note: {n}" for n in imp.notes)
    if len(imports) > 1:
        spans = [(min(b.t0_ns for b in i.blocks), max(b.end_ns for b in i.blocks))
                 for i in imports]
        if max(a for a, _ in spans) >= min(b for _, b in spans):
            out.append("  note: the tables' time spans do not overlap: check that they share "
                       "one time base")
    return out
