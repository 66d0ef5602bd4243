"""CSV and Parquet exports to and from blocks (and so to and from MCAP).

A table is a time column plus one column per channel of one channel group at one fixed
rate. Units come from, in order: a units row under the CSV header (or Arrow field
metadata ``unit`` in Parquet), a mapping file, the default channel registry. The time
column is ``t_ns`` (integer ns) or ``t_s``/``time_s`` (seconds), or any name whose unit is
given as ``ns``, ``us``, ``ms`` or ``s``.

Sample times are snapped to the fixed-rate grid ``t0 + round(i * 1e9 / rate_hz)``; a time
step of a whole number of periods starts a new block (a gap); any other irregular step,
a repeated time or a time going backwards is an error naming the row.

Mapping file (TOML), every key optional except the unit::

    [group]
    name = "strain"          # channel-group name of the imported data
    rate_hz = 2000.0         # default: inferred from the time column

    [channels.hinge_moment_nm]
    unit = "N·m"
    quantity = "hinge_moment"
    description = "HT actuator strain-gauge bridge"

    [channels.qbar]          # a column of another name
    name = "qbar_pa"         # the channel it becomes (a rename)
    unit = "Pa"
    quantity = "pressure"
    role = "q"               # what the detectors use it for (channels.ROLES)
"""

from __future__ import annotations

import io
import math
import os
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd

from ._atomic import atomic_path
from .blocks import Block
from .channels import QUANTITIES, ROLES, ChannelRegistry, ChannelSpec, default_registry
from .errors import ConfigError, TableFormatError, ValidationError
from .units import CANONICAL, UnitError, factor_to_canonical, quantities_of

__all__ = ["TableImport", "UnitMapping", "load_unit_mapping", "read_table", "write_table",
           "column_names", "TABLE_SUFFIXES"]

#: text tables (comma- or whitespace-delimited) and Parquet
TEXT_SUFFIXES = (".csv", ".txt", ".dat", ".tsv")
TABLE_SUFFIXES = (*TEXT_SUFFIXES, ".parquet", ".pq")
_TIME_UNITS = {"ns": 1, "us": 1_000, "µs": 1_000, "ms": 1_000_000, "s": 1_000_000_000,
               "sec": 1_000_000_000, "seconds": 1_000_000_000}
_NAN_TOKENS = frozenset({"", "nan", "NaN", "NAN", "-nan", "-NaN", "+nan"})
_RATE_TOL = 0.01  # fraction of a period a sample time may sit off the grid
_HELD_MIN_CHANGES = 16  # changes a column needs before it may be recognised as held


@dataclass(frozen=True)
class UnitMapping:
    """Parsed mapping file: channel specs (partial) and group settings."""

    group: str | None
    rate_hz: float | None
    channels: Mapping[str, Mapping[str, str]]


def load_unit_mapping(path: str | os.PathLike) -> UnitMapping:
    """Read a TOML mapping file (see module docstring); unknown keys are rejected.

    Raises
    ------
    ConfigError
        Naming the file and the offending key.
    """
    path = str(path)
    try:
        with open(path, "rb") as f:
            doc = tomllib.load(f)
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read the mapping file: {exc.strerror}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from exc
    extra = set(doc) - {"group", "channels"}
    if extra:
        raise ConfigError(f"{path}: unknown top-level key(s) {sorted(extra)}; allowed: "
                          "'group', 'channels'")
    grp = doc.get("group", {})
    extra = set(grp) - {"name", "rate_hz"}
    if extra:
        raise ConfigError(f"{path}: unknown key(s) {sorted(extra)} in [group]; allowed: "
                          "'name', 'rate_hz'")
    rate = grp.get("rate_hz")
    if rate is not None and not (isinstance(rate, (int, float)) and rate > 0):
        raise ConfigError(f"{path}: [group] rate_hz={rate!r} must be a number > 0")
    chans = {}
    for name, spec in doc.get("channels", {}).items():
        if not isinstance(spec, dict):
            raise ConfigError(f"{path}: [channels.{name}] must be a table with at least 'unit'")
        extra = set(spec) - {"unit", "quantity", "description", "role", "name"}
        if extra:
            raise ConfigError(f"{path}: unknown key(s) {sorted(extra)} in [channels.{name}]; "
                              "allowed: 'unit', 'quantity', 'description', 'role', 'name'")
        if spec.get("role", "") and spec["role"] not in ROLES:
            raise ConfigError(f"{path}: [channels.{name}] role={spec['role']!r} is not one of "
                              f"{sorted(ROLES)}")
        if "unit" not in spec:
            raise ConfigError(f"{path}: [channels.{name}] is missing required key 'unit'")
        if spec.get("quantity", "other") not in QUANTITIES:
            raise ConfigError(f"{path}: [channels.{name}] quantity={spec['quantity']!r} is not "
                              f"one of {sorted(QUANTITIES)}")
        chans[name] = dict(spec)
    return UnitMapping(grp.get("name"), None if rate is None else float(rate), chans)


@dataclass(frozen=True)
class TableImport:
    """Result of :func:`read_table`."""

    blocks: tuple[Block, ...]
    registry: ChannelRegistry
    group: str
    rate_hz: float
    n_rows: int
    max_time_error_ns: int
    #: every group imported (the table's own, and one per class of held columns) -> rate_hz
    groups: Mapping[str, float] = None  # type: ignore[assignment]
    #: what the import did beyond copying: unit conversions, held columns carried apart
    notes: tuple[str, ...] = ()

    def __post_init__(self):
        if self.groups is None:
            object.__setattr__(self, "groups", {self.group: self.rate_hz})

    @property
    def n_gaps(self) -> int:
        """Breaks in the time column (a new block after a step of several periods)."""
        own = [b for b in self.blocks if b.group == next(iter(self.groups))]
        return sum(1 for a, b in zip(own, own[1:]) if b.t0_ns - a.end_ns > 1)


def read_table(path: str | os.PathLike, *, mapping: UnitMapping | None = None,
               group: str | None = None, rate_hz: float | None = None,
               time_column: str | None = None, columns: Sequence[str] | None = None,
               registry: ChannelRegistry | None = None, block_samples: int | None = None,
               split_held: bool = True) -> TableImport:
    """Import a CSV or Parquet table as blocks of one channel group (and its held columns).

    Parameters
    ----------
    path : path-like
        ``.csv``, ``.parquet`` or ``.pq`` file. A CSV may be comma- or whitespace-delimited.
    mapping : UnitMapping, optional
        From :func:`load_unit_mapping`.
    group : str, optional
        Group name (default: mapping's, else ``"data"``).
    rate_hz : float, optional
        Sample rate. With a time column it must agree with the column's steps (within 1 %);
        a table without a time column needs it, and its first row is at t = 0. Default: the
        mapping's, else inferred from the time column.
    time_column : str, optional
        Name of the time column (default: the first column, when its name or unit says it is
        a time).
    columns : sequence of str, optional
        Column names of a CSV without a header row.
    registry : ChannelRegistry, optional
        Where units not in the file or mapping are looked up (default registry).
    block_samples : int, optional
        Samples per block (default: one second of data).
    split_held : bool
        Carry a column that only changes every H rows on a fixed phase (a slower parameter
        sampled and held in a fast export) as a channel at ``rate_hz / H`` in a group of
        its own, losing no value (default True).

    Raises
    ------
    TableFormatError
        Naming the file, row and column: missing columns or fields, unparsable cells,
        repeated or backwards time, irregular sampling, a rate the times contradict, units
        that are missing (all of them, in one error), unknown or of the wrong quantity.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in TABLE_SUFFIXES:
        raise TableFormatError(str(path), f"unsupported table type {suffix!r}; use one of "
                               f"{TABLE_SUFFIXES}")
    if not path.exists():
        raise TableFormatError(str(path), "file does not exist")
    mapping = mapping or UnitMapping(None, None, {})
    registry = registry if registry is not None else default_registry()
    given_rate = rate_hz or mapping.rate_hz
    if given_rate is not None and not (math.isfinite(given_rate) and given_rate > 0):
        raise TableFormatError(str(path), f"rate {given_rate!r} Hz must be a number > 0")
    file_group, file_rate = None, None
    if suffix in TEXT_SUFFIXES:
        names, file_units, t_raw, values, row_of = _read_csv(path, time_column, columns,
                                                             given_rate is not None)
    else:
        if columns is not None:
            raise TableFormatError(str(path), "--columns names the columns of a CSV without "
                                   "a header row; a Parquet file names its own")
        names, file_units, t_raw, values, row_of, file_group, file_rate = _read_parquet(
            path, time_column)
    time_name = names[0] if t_raw is not None else None
    chan_names = names[1:] if t_raw is not None else names
    if not chan_names:
        raise TableFormatError(str(path), "no channel columns besides the time column", row=1)
    missing = [c for c in mapping.channels if c not in chan_names]
    if missing:
        raise TableFormatError(str(path), f"column(s) {missing} named in the mapping file are "
                               f"missing; the header has {names}")
    t_ns = (_time_to_ns(path, time_name, file_units.get(time_name), t_raw, row_of)
            if t_raw is not None else None)
    specs, factors, conversions = _channel_specs(path, chan_names, file_units, mapping, registry)
    if len(values) == 0:
        raise TableFormatError(str(path), "the table has no data rows")
    for j, f in factors.items():
        values[:, j] *= f
    if t_ns is None:
        rate = float(given_rate)
        t_ns = np.round(np.arange(len(values)) * (1e9 / rate)).astype(np.int64)
    else:
        _check_monotonic(path, time_name, t_ns, row_of)
        if t_ns[0] < 0:
            raise TableFormatError(str(path), f"time {int(t_ns[0])} ns is negative: recordings "
                                   "use times >= 0 ns (shift the time column, e.g. to the start "
                                   "of the record)", row=row_of(0), column=time_name)
        if given_rate is not None and len(t_ns) >= 2:
            steps = _infer_rate(path, time_name, t_ns, row_of)
            if abs(given_rate / steps - 1.0) > _RATE_TOL:
                raise TableFormatError(str(path), f"the rate {given_rate:g} Hz given (--rate-hz "
                                       "or the mapping's [group] rate_hz) disagrees with the "
                                       f"time column, whose steps give {steps:g} Hz: drop it to "
                                       "use the time column's rate, or correct it",
                                       column=time_name)
        rate = given_rate or file_rate or _infer_rate(path, time_name, t_ns, row_of)
    values = _narrowest_exact(values)
    group = group or mapping.group or file_group or "data"
    # Validate the whole time column on the table's own grid first (irregular steps, drift).
    all_names = tuple(s.name for s in specs)
    per_block = int(block_samples or max(1, round(rate)))
    segments, err = _grid_segments(path, time_name, t_ns, rate, row_of)
    starts = [int(t_ns[a]) for a, _ in segments]
    one_segment = len(segments) == 1
    held = _held_columns(values) if split_held else {}
    notes: list[str] = []
    if held and not one_segment:
        notes.append(f"column(s) {[all_names[j] for j in held]} are held between updates but "
                     "the table has gaps, so they stay at the table's rate")
        held = {}
    rates = {s.name: float(rate) for s in specs}
    descs = {s.name: s.description for s in specs}
    groups = {group: float(rate)}
    if not held:
        blocks = _blocks(group, starts, segments, values, rate, all_names, per_block)
    else:
        classes: dict[tuple[int, int], list[int]] = {}
        for j, hp in held.items():
            classes.setdefault(hp, []).append(j)
        keep = [j for j in range(len(specs)) if j not in held]
        blocks = []
        if keep:
            blocks = _blocks(group, starts, segments, values[:, keep], rate,
                             tuple(all_names[j] for j in keep), per_block)
        else:
            del groups[group]
        for (h, phase), js in sorted(classes.items()):
            slow = rate / h
            # (group names allow no '.': 51.2 Hz is "51p2hz")
            tag = f"{slow:g}".replace(".", "p")
            name = group if not keep and len(classes) == 1 else f"{group}_{tag}hz"
            n = 2
            while name in groups:
                name, n = f"{group}_{tag}hz_{n}", n + 1
            groups[name] = slow
            sel = values[phase::h][:, js]
            if phase:
                first = [j for j in js if not (values[phase, j] == values[0, j]
                                               or np.isnan(values[phase, j])
                                               and np.isnan(values[0, j]))]
                if first:
                    notes.append(f"column(s) {[all_names[j] for j in first]}: the value of "
                                 f"the first {phase} row(s), held from before the table "
                                 "began, falls before the first update and is not carried")
            # one segment (held columns are split only from a table without gaps), on
            # the held rate's grid from the first update
            t0 = int(t_ns[0] + round(phase * 1e9 / rate))
            blocks.extend(_blocks(name, [t0], [(0, len(sel))], sel, slow,
                                  tuple(all_names[j] for j in js), max(1, round(slow))))
            for j in js:
                rates[all_names[j]] = slow
                descs[all_names[j]] = (descs[all_names[j]] + " " if descs[all_names[j]] else ""
                                       ) + f"[held in the table: a new value every {h} rows]"
            notes.append(f"column(s) {[all_names[j] for j in js]} change only every {h} rows: "
                         f"a {slow:g} Hz parameter sampled and held at {rate:g} Hz, carried as "
                         f"group {name!r} at {slow:g} Hz")
        blocks.sort(key=lambda b: (b.t0_ns, b.group))
    out_reg = ChannelRegistry(ChannelSpec(s.name, s.unit, s.quantity, rates[s.name],
                                          descs[s.name], s.role) for s in specs)
    notes[:0] = conversions
    return TableImport(tuple(blocks), out_reg, group, float(rate), len(t_ns), err,
                       groups, tuple(notes))


def write_table(path: str | os.PathLike, df: pd.DataFrame) -> None:
    """Write one group's DataFrame (as from :meth:`Recording.to_dataframe`) atomically.

    CSV: header row of names (``t_ns`` first), then a units row, then one row per sample;
    values in the shortest decimal that reads back to the same bits; NaN as ``NaN``. Parquet: ``t_ns`` int64 plus float columns, each with Arrow field metadata
    ``unit``; schema metadata ``lco.group`` and ``lco.rate_hz``.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in TABLE_SUFFIXES:
        raise ValidationError(f"{path}: unsupported table type {suffix!r}; use one of "
                              f"{TABLE_SUFFIXES}")
    units = df.attrs.get("units", {})
    missing = [c for c in df.columns if c not in units]
    if missing:
        raise ValidationError(f"{path}: no unit for column(s) {missing} (df.attrs['units'])")
    with atomic_path(path) as tmp:
        if suffix in TEXT_SUFFIXES:
            with open(tmp, "w", newline="", encoding="utf-8") as f:
                f.write(",".join(["t_ns", *df.columns]) + "\n")
                f.write(",".join(["ns", *[units[c] for c in df.columns]]) + "\n")
                # float32 values are written as the exact decimal of their float64 widening:
                # it reads back to the same bits, and tells the importer (no float64-only
                # digits) that float32 holds them exactly.
                wide = df.astype({c: np.float64 for c in df.columns if df[c].dtype == np.float32})
                wide.to_csv(f, header=False, index=True, na_rep="NaN", lineterminator="\n")
        else:
            pa, pq = _pyarrow(path)
            fields = [pa.field("t_ns", pa.int64(), metadata={"unit": "ns"})]
            arrays = [pa.array(df.index.to_numpy(np.int64))]
            for c in df.columns:
                col = df[c].to_numpy()
                fields.append(pa.field(c, pa.from_numpy_dtype(col.dtype),
                                       metadata={"unit": units[c]}))
                arrays.append(pa.array(col, from_pandas=False))
            meta = {"lco.group": str(df.attrs.get("group", "data")),
                    "lco.rate_hz": repr(float(df.attrs.get("rate_hz", math.nan)))}
            table = pa.Table.from_arrays(arrays, schema=pa.schema(fields, metadata=meta))
            pq.write_table(table, tmp)


# -- CSV ---------------------------------------------------------------------------------


def _split_header(line: str) -> list[str]:
    return [c.strip().strip('"').strip() for c in line.rstrip("\r\n").split(",")]


def _whitespace_delimited(raw: bytes) -> bool:
    """Whether a table's first line is delimited by whitespace (no comma, fields apart)."""
    nl = raw.find(b"\n")
    first = raw[: nl if nl >= 0 else len(raw)]
    return b"," not in first and re.search(rb"\S[ \t]+\S", first) is not None


def _header_fields(line: str) -> tuple[list[str], bool]:
    """The fields of a (comma-separated) first line, and whether it ended in a comma: a
    trailing comma on every line (common in exports) gives an empty last field."""
    fields = _split_header(line)
    trailing = len(fields) > 1 and fields[-1] == ""
    return (fields[:-1] if trailing else fields), trailing


def column_names(path: Path, columns: Sequence[str] | None = None) -> list[str]:
    """The column names of a table, read from its header as :func:`read_table` reads it
    (or ``columns``, the names of a table without one), without reading the whole file."""
    if columns:
        return [str(c).strip() for c in columns]
    path = Path(path)
    if path.suffix.lower() in (".parquet", ".pq"):
        _, pq = _pyarrow(path)
        return list(pq.read_schema(path).names)
    with open(path, "rb") as f:
        raw = f.read(65536)
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    if b"\n" not in raw and b"\r" in raw:
        raw = raw.replace(b"\r", b"\n")
    if _whitespace_delimited(raw):
        raw = _whitespace_to_commas(raw)
    lines = raw.decode("utf-8", errors="replace").splitlines()
    return _header_fields(lines[0])[0] if lines else []


#: A time column's name ends in its unit (``t_ns``, ``Time_S``): exports capitalise freely.
_TIME_SUFFIX = re.compile(r"(?:^|_)(ns|us|ms|s)$", re.IGNORECASE)


def _is_time_name(name: str) -> bool:
    return bool(_TIME_SUFFIX.search(name)) or name.lower() in ("time", "t")


def _whitespace_to_commas(raw: bytes) -> bytes:
    """A whitespace-delimited table (spaces or tabs, any number) as a comma-separated one."""
    raw = raw.replace(b"\r\n", b"\n")
    raw = re.sub(rb"(?m)^[ \t]+|[ \t]+$", b"", raw)
    return re.sub(rb"[ \t]+", b",", raw)


def _read_csv(path: Path, time_column: str | None, columns: Sequence[str] | None,
              rate_known: bool):
    raw = path.read_bytes()
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]
    if b"\n" not in raw and b"\r" in raw:  # classic Mac line endings
        raw = raw.replace(b"\r", b"\n")
    if _whitespace_delimited(raw):
        raw = _whitespace_to_commas(raw)
    text_head = raw[:65536].decode("utf-8", errors="replace").splitlines()
    if not text_head:
        raise TableFormatError(str(path), "file is empty", row=1)
    fields, trailing = _header_fields(text_head[0])
    headerless = all(f != "" and _is_number(f) for f in fields)
    if columns is not None:
        if not headerless:
            raise TableFormatError(str(path), f"row 1 is a header ({fields}): --columns names "
                                   "the columns of a table without one; drop --columns (rename "
                                   "a column with the mapping file's 'name' key)", row=1)
        names = [str(c).strip() for c in columns]
        if len(names) != len(fields):
            raise TableFormatError(str(path), f"--columns gives {len(names)} name(s) {names} "
                                   f"for rows of {len(fields)} fields", row=1)
        n_header = 0
    elif headerless:
        raise TableFormatError(str(path), f"row 1 holds numbers, not column names: the table "
                               f"has no header row; name its {len(fields)} columns with "
                               "--columns NAME,NAME,...", row=1)
    else:
        names, n_header = fields, 1
    empty = [i + 1 for i, n in enumerate(names) if not n]
    if empty:
        raise TableFormatError(str(path), f"header has empty column name(s) at position(s) "
                               f"{empty}", row=1)
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise TableFormatError(str(path), f"duplicated column name(s) {dup}", row=1)
    file_units: dict[str, str] = {}
    if n_header == 1 and len(text_head) > 1:
        second = _split_header(text_head[1])
        if trailing and second and second[-1] == "":
            second = second[:-1]
        if second and not _is_number(second[0]):
            if len(second) != len(names):
                raise TableFormatError(str(path), f"units row has {len(second)} fields, the "
                                       f"header has {len(names)}", row=2)
            file_units = {n: u for n, u in zip(names, second) if u}
            n_header = 2
    # Locate the start of the data part (after the header lines) in bytes.
    pos = 0
    for _ in range(n_header):
        nl = raw.find(b"\n", pos)
        pos = len(raw) if nl < 0 else nl + 1
    data = raw[pos:].rstrip(b"\r\n")  # blank lines at the very end are not rows
    n_fields = len(names) + (1 if trailing else 0)
    _check_field_counts(path, data, n_fields, n_header)
    try:
        df = pd.read_csv(io.BytesIO(data), header=None, dtype=str, keep_default_na=False,
                         na_filter=False, names=names + ([""] if trailing else []),
                         index_col=False, engine="c", skip_blank_lines=False)
    except pd.errors.ParserError as exc:
        m = re.search(r"line (\d+)", str(exc))
        row = n_header + int(m.group(1)) if m else None
        raise TableFormatError(str(path), f"cannot parse: {exc}", row=row) from None
    except pd.errors.EmptyDataError:
        df = pd.DataFrame({n: pd.Series([], dtype=str) for n in names})
    if trailing:
        df = df.iloc[:, : len(names)]
    if time_column is not None:
        if time_column not in names:
            raise TableFormatError(str(path), f"time column {time_column!r} is missing; the "
                                   f"header has {names}", row=1)
        names = [time_column] + [n for n in names if n != time_column]
        has_time = True
    else:
        has_time = _is_time_name(names[0]) or file_units.get(names[0]) in _TIME_UNITS
    if has_time:
        unit = file_units.get(names[0])
        if unit is not None and unit not in _TIME_UNITS:
            raise TableFormatError(str(path), f"cannot parse {unit!r} as a time (a units row "
                                   "under the header starts with the time unit: one of "
                                   f"{sorted(_TIME_UNITS)})", row=2, column=names[0])
    elif not rate_known:
        raise TableFormatError(str(path), f"cannot tell the unit of the time column "
                               f"{names[0]!r}: name it t_ns or t_s, or give ns, us, ms or s in "
                               "the units row; a table without a time column needs --rate-hz "
                               "(its first row is then at t = 0)", column=names[0])
    cols = names[1:] if has_time else names
    values = np.empty((len(df), len(cols)), dtype=np.float64)
    for j, c in enumerate(cols):
        values[:, j] = _parse_column(path, c, df[c], n_header)
    row_of = lambda i: n_header + 1 + int(i)  # noqa: E731 - 1-based line number of data row i
    return names, file_units, (df[names[0]] if has_time else None), values, row_of


def _check_field_counts(path: Path, data: bytes, n_fields: int, n_header: int) -> None:
    """Every data line must have ``n_fields`` fields (pandas silently pads short rows)."""
    if not data:
        return
    buf = np.frombuffer(data, dtype=np.uint8)
    if (buf == ord('"')).any():
        lines = data.decode("utf-8", errors="replace").splitlines()
        import csv

        for i, fields in enumerate(csv.reader(lines)):
            if len(fields) != n_fields and not (len(fields) == 0 and i == len(lines) - 1):
                raise TableFormatError(str(path), f"{len(fields)} fields, expected {n_fields} "
                                       "(missing or extra column)", row=n_header + 1 + i)
        return
    nl = np.flatnonzero(buf == ord("\n"))
    ends = np.append(nl, len(buf)) if (len(nl) == 0 or nl[-1] != len(buf) - 1) else nl
    starts = np.concatenate([[0], ends[:-1] + 1])
    commas = np.concatenate([[0], np.cumsum(buf == ord(","))])
    counts = commas[ends] - commas[starts] + 1
    lengths = ends - starts
    blank = lengths - (buf[np.maximum(ends - 1, 0)] == ord("\r")) * (lengths > 0) == 0
    bad = np.flatnonzero((counts != n_fields) | blank)
    if len(bad):
        i = int(bad[0])
        what = "blank line" if blank[i] else f"{int(counts[i])} fields, expected {n_fields}"
        raise TableFormatError(str(path), f"{what} (missing or extra column)",
                               row=n_header + 1 + i)


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


def _parse_column(path: Path, name: str, col: pd.Series, n_header: int) -> np.ndarray:
    s = col.str.strip()
    num = pd.to_numeric(s, errors="coerce").to_numpy(dtype=np.float64)
    bad = np.isnan(num) & ~s.isin(_NAN_TOKENS).to_numpy()
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise TableFormatError(str(path), f"cannot parse {col.iloc[i]!r} as a number (NaN or "
                               "an empty cell mark an invalid sample)", row=n_header + 1 + i,
                               column=name)
    return num


# -- Parquet -----------------------------------------------------------------------------


def _pyarrow(path):
    """pyarrow and its Parquet module, or a clear error (an optional dependency: the demo
    and the monitor do without its 170 MB)."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        raise TableFormatError(str(path), "Parquet needs pyarrow: pip install "
                               "'lco-toolkit[parquet]' (or use CSV)") from None
    return pa, pq


def _read_parquet(path: Path, time_column: str | None):
    pa, pq = _pyarrow(path)

    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise TableFormatError(str(path), f"not a readable Parquet file: {exc}") from None
    names = list(table.column_names)
    if not names:
        raise TableFormatError(str(path), "table has no columns")
    if time_column is not None:
        if time_column not in names:
            raise TableFormatError(str(path), f"time column {time_column!r} is missing; "
                                   f"columns are {names}")
        names = [time_column] + [n for n in names if n != time_column]
    file_units = {}
    for f in table.schema:
        if f.metadata and b"unit" in f.metadata:
            file_units[f.name] = f.metadata[b"unit"].decode()
    tcol = table.column(names[0])
    if pa.types.is_timestamp(tcol.type) or pa.types.is_duration(tcol.type):
        t = tcol.cast(pa.int64()) if tcol.type.unit == "ns" else tcol.cast(
            pa.timestamp("ns") if pa.types.is_timestamp(tcol.type) else pa.duration("ns")
        ).cast(pa.int64())
        file_units[names[0]] = "ns"
        t_raw = pd.Series(t.to_numpy(zero_copy_only=False))
    else:
        t_raw = pd.Series(tcol.to_numpy(zero_copy_only=False))
    cols = names[1:]
    values = np.empty((table.num_rows, len(cols)), dtype=np.float64)
    for j, c in enumerate(cols):
        col = table.column(c)
        if not (pa.types.is_floating(col.type) or pa.types.is_integer(col.type)):
            raise TableFormatError(str(path), f"type {col.type} is not numeric", column=c)
        arr = col.to_numpy(zero_copy_only=False)
        values[:, j] = arr
    meta = table.schema.metadata or {}
    file_group = meta.get(b"lco.group", b"").decode() or None
    try:
        file_rate = float(meta.get(b"lco.rate_hz", b"nan"))
    except ValueError:
        file_rate = math.nan
    file_rate = file_rate if math.isfinite(file_rate) and file_rate > 0 else None
    return names, file_units, t_raw, values, (lambda i: int(i)), file_group, file_rate


# -- common ------------------------------------------------------------------------------


def _time_to_ns(path: Path, name: str, unit: str | None, t_raw: pd.Series, row_of) -> np.ndarray:
    if unit is None:
        m = _TIME_SUFFIX.search(name)
        if m:
            unit = m.group(1).lower()
        elif name.lower() in ("time", "t"):
            unit = "s"
    if unit not in _TIME_UNITS:
        raise TableFormatError(str(path), f"cannot tell the unit of the time column {name!r} "
                               f"(got {unit!r}): name it t_ns or t_s, or give ns, us, ms or s in "
                               "the units row", column=name)
    scale = _TIME_UNITS[unit]
    if t_raw.dtype.kind in "iu":
        return t_raw.to_numpy(np.int64) * scale
    s = t_raw.astype(str).str.strip()
    if scale == 1:
        as_num = pd.to_numeric(s, errors="coerce")
        if as_num.dtype.kind in "iu":
            return as_num.to_numpy(np.int64)
        v = as_num.to_numpy(np.float64)
        # Float-typed ns are exact only below 2**53.
        bad = ~np.isfinite(v) | (v % 1 != 0) | (np.abs(v) >= 2.0**53)
        if bad.any():
            i = int(np.flatnonzero(bad)[0])
            raise TableFormatError(str(path), f"time {s.iloc[i]!r} is not an integer number of "
                                   "ns", row=row_of(i), column=name)
        return v.astype(np.int64)
    num = pd.to_numeric(s, errors="coerce").to_numpy(np.float64)
    bad = ~np.isfinite(num)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise TableFormatError(str(path), f"time {s.iloc[i]!r} is not a finite number",
                               row=row_of(i), column=name)
    return np.round(num * scale).astype(np.int64)


def _channel_specs(path: Path, names, file_units, mapping: UnitMapping,
                   registry: ChannelRegistry):
    """Channel specs in canonical units, the factors that convert each column to them, and
    a note per converted column. Every column that cannot be imported is named in one
    error."""
    specs, factors, notes = [], {}, []
    problems: list[tuple[str, str]] = []
    no_unit: list[str] = []
    for j, c in enumerate(names):
        m = mapping.channels.get(c, {})
        known = registry.get(c) if c in registry else None
        unit = file_units.get(c) or m.get("unit") or (known.unit if known else None)
        if not unit:
            no_unit.append(c)
            continue
        if file_units.get(c) and m.get("unit") and file_units[c] != m["unit"]:
            problems.append((c, f"unit {file_units[c]!r} in the units row disagrees with "
                                f"{m['unit']!r} in the mapping file"))
            continue
        quantity = m.get("quantity") or (known.quantity if known else None)
        if quantity is None:
            quantity = _guess_quantity(m.get("name", c), unit, m.get("role", ""))
        try:
            factor = factor_to_canonical(quantity, unit)
        except UnitError as exc:
            problems.append((c, exc.args[0] + (f" (channel {c!r} of the registry is "
                                               f"{known.quantity} in {known.unit!r})"
                                               if known else "")))
            continue
        canon = CANONICAL.get(quantity, unit)
        if known and quantity not in CANONICAL and unit != known.unit:
            problems.append((c, f"unit {unit!r} disagrees with {known.unit!r} in the channel "
                                "registry"))
            continue
        desc = m.get("description") or (known.description if known else "")
        if factor != 1.0:
            factors[j] = factor
            notes.append(f"column {c!r}: {unit} converted to {canon} (x {factor:.10g})")
        try:
            specs.append(ChannelSpec(m.get("name", c), canon, quantity, 0.0, desc,
                                     m.get("role", "")))
        except ValidationError as exc:
            problems.append((c, str(exc)))
    if no_unit:
        problems.insert(0, (no_unit[0], "no unit for this column: add a units row under the "
                                        "header or list it in a mapping file (--units)"
                            if len(no_unit) == 1 and not problems else
                            f"no unit for column(s) {no_unit}: add a units row under the "
                            "header or list them in a mapping file (--units)"))
    if len(problems) == 1:
        raise TableFormatError(str(path), problems[0][1], column=problems[0][0])
    if problems:
        raise TableFormatError(str(path), f"{len(problems)} problems with the columns: "
                               + "; ".join(f"[{i + 1}] {why}" if why.startswith("no unit")
                                           else f"[{i + 1}] column {c!r}: {why}"
                                           for i, (c, why) in enumerate(problems)),
                               column=problems[0][0])
    seen = {}
    for c, s in zip(names, specs):
        if s.name in seen:
            raise TableFormatError(str(path), f"columns {seen[s.name]!r} and {c!r} would both "
                                   f"be channel {s.name!r}: rename one in the mapping file",
                                   column=c)
        seen[s.name] = c
    return specs, factors, notes


def _guess_quantity(name: str, unit: str, role: str) -> str:
    """The quantity of a column that names none: the one its unit belongs to, or, for a unit
    of several (``g``: acceleration or load factor; ``1``: load factor or Mach), the one its
    role or name says (``NZ_CG`` in g is a load factor, ``AZ_TIP`` in g an acceleration)."""
    found = quantities_of(unit)
    if len(found) <= 1:
        return found[0] if found else "other"
    for r, (q, _, pattern) in ROLES.items():
        if q in found and (role == r or (not role and re.search(pattern, name, re.I))):
            return q
    return "acceleration" if "acceleration" in found else "other"


def _held_columns(values: np.ndarray) -> dict[int, tuple[int, int]]:
    """Columns whose every change falls on rows ``phase + k*H`` (H >= 2): a parameter sampled
    and held in a faster table. Decimating them by H on that phase loses no value.

    Needs at least ``_HELD_MIN_CHANGES`` changes, so a rarely switching discrete does not
    pass by chance (16 changes on a common phase of 2 at random: p = 2**-15).
    """
    out = {}
    for j in range(values.shape[1]):
        x = values[:, j]
        same = (x[1:] == x[:-1]) | (np.isnan(x[1:]) & np.isnan(x[:-1]))
        idx = np.flatnonzero(~same) + 1
        if len(idx) < _HELD_MIN_CHANGES:
            continue
        h = int(np.gcd.reduce(np.diff(idx)))
        if 2 <= h <= len(x) // _HELD_MIN_CHANGES:
            out[j] = (h, int(idx[0] % h))
    return out


def _narrowest_exact(values: np.ndarray) -> np.ndarray:
    """float32 when every value survives float32 exactly (e.g. a float32 export), else float64.

    Keeps MCAP -> table -> MCAP bit-exact and never rounds genuine float64 data.
    """
    if values.dtype == np.float32:
        return values
    with np.errstate(over="ignore", invalid="ignore"):
        narrow = values.astype(np.float32)
    back = narrow.astype(np.float64)
    same = (back == values) | (np.isnan(back) & np.isnan(values))
    return narrow if same.all() else values


def _check_monotonic(path: Path, name: str, t_ns: np.ndarray, row_of) -> None:
    d = np.diff(t_ns)
    bad = np.flatnonzero(d <= 0)
    if len(bad):
        i = int(bad[0]) + 1
        what = "repeats the previous time" if d[i - 1] == 0 else "goes backwards"
        raise TableFormatError(str(path), f"time {int(t_ns[i])} ns {what} ({int(t_ns[i - 1])} ns "
                               "on the row before): times must increase", row=row_of(i),
                               column=name)


def _infer_rate(path: Path, name: str, t_ns: np.ndarray, row_of) -> float:
    if len(t_ns) < 2:
        raise TableFormatError(str(path), "one row is not enough to infer the sample rate: give "
                               "--rate-hz", column=name)
    d = np.diff(t_ns)
    med = float(np.median(d[: 100_000]))
    # Refine over the first contiguous run, so 1/rate is not limited to whole ns.
    on_grid = np.abs(d - med) <= _RATE_TOL * med
    stop = int(np.argmin(on_grid)) if not on_grid.all() else len(d)
    if stop >= 1:
        med = (t_ns[stop] - t_ns[0]) / stop
    rate = 1e9 / med
    # Prefer a round rate when it explains the times as well (e.g. 2000.0, not 1999.9999).
    for digits in (0, 1, 2, 3):
        r = round(rate, digits)
        if r > 0 and abs(1e9 / r - med) * max(stop, 1) < 0.5:
            return float(r)
    return float(rate)


def _grid_segments(path: Path, name: str, t_ns: np.ndarray, rate: float, row_of
                   ) -> tuple[list[tuple[int, int]], int]:
    """The table's stretches of samples on the ``rate`` grid (rows ``[a, b)``, split at
    gaps of whole periods) and the largest time error against that grid; irregular steps
    and drift are errors naming the row."""
    period = 1e9 / rate
    d = np.diff(t_ns)
    k = np.round(d / period)
    off = np.abs(d - k * period)
    bad = np.flatnonzero((k < 1) | (off > _RATE_TOL * period))
    if len(bad):
        i = int(bad[0]) + 1
        raise TableFormatError(str(path), f"time step {int(d[i - 1])} ns is not a whole number of "
                               f"periods of {period:.1f} ns ({rate:g} Hz): irregular sampling; "
                               "give --rate-hz if the inferred rate is wrong", row=row_of(i),
                               column=name)
    breaks = np.flatnonzero(k > 1) + 1
    segments = list(zip(np.concatenate([[0], breaks]).tolist(),
                        np.concatenate([breaks, [len(t_ns)]]).tolist()))
    max_err = 0
    for a, b in segments:
        grid = t_ns[a] + np.round(np.arange(b - a) * period).astype(np.int64)
        dev = np.abs(t_ns[a:b] - grid)
        worst = int(np.argmax(dev))
        if dev[worst] > _RATE_TOL * period:
            raise TableFormatError(str(path), f"times drift {int(dev[worst])} ns off the "
                                   f"{rate:g} Hz grid (more than {_RATE_TOL:.0%} of a period): "
                                   "the sample rate is not that; give the right --rate-hz",
                                   row=row_of(a + worst), column=name)
        max_err = max(max_err, int(dev[worst]))
    return segments, max_err


def _blocks(group: str, t0_ns: list[int], segments: list[tuple[int, int]],
            values: np.ndarray, rate: float, channels: tuple[str, ...], per_block: int
            ) -> list[Block]:
    """Blocks of ``per_block`` samples of each segment, its times snapped to the grid from
    the segment's first time ``t0_ns``."""
    period = 1e9 / rate
    blocks = []
    for t_first, (a, b) in zip(t0_ns, segments):
        for s in range(a, b, per_block):
            blocks.append(Block(group, len(blocks), int(t_first + round((s - a) * period)),
                                rate, channels, values[s:min(s + per_block, b)]))
    return blocks

