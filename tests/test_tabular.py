"""CSV / Parquet <-> MCAP: round trips and every bad-table error."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from telemetry_tools import Block, ConfigError, TableFormatError
from telemetry_tools.convert import convert
from telemetry_tools.mcap_io import open_recording, write_recording
from telemetry_tools.tabular import load_unit_mapping, read_table

from conftest import make_blocks


def test_mcap_csv_mcap_round_trip_is_bit_exact(tmp_path):
    blocks = make_blocks(seed=7)
    src = tmp_path / "flight.mcap"
    write_recording(src, blocks)
    lines = convert(src, tmp_path / "flight.csv")
    assert len(lines) == 2  # one CSV per group
    fast_csv = tmp_path / "flight.fast.csv"
    head = fast_csv.read_text().splitlines()[:2]
    assert head == ["t_ns,hinge_moment_nm,accel_surface_tip_g,accel_pilot_seat_g", "ns,N·m,g,g"]
    convert(fast_csv, tmp_path / "back.mcap", group="fast")
    with open_recording(src) as a, open_recording(tmp_path / "back.mcap") as b:
        da, db = a.to_dataframe("fast"), b.to_dataframe("fast")
        assert np.array_equal(da.index, db.index)  # including the 0.25 s gap
        assert da.to_numpy().dtype == db.to_numpy().dtype == np.float32
        assert da.to_numpy().tobytes() == db.to_numpy().tobytes()  # NaN included
        assert db.attrs["units"] == da.attrs["units"]
        assert b.groups["fast"].rate_hz == 2000.0
        assert b.metadata.flight_id == "flight.fast"


def test_float64_csv_keeps_float64(tmp_path):
    b = Block("slow", 0, 0, 50.0, ("altitude_ft",), np.array([[15000.1], [15000.2], [np.nan]]))
    write_recording(tmp_path / "a.mcap", [b])
    convert(tmp_path / "a.mcap", tmp_path / "a.csv")
    convert(tmp_path / "a.csv", tmp_path / "b.mcap", group="slow")
    with open_recording(tmp_path / "b.mcap") as rec:
        (got,) = rec.read_blocks()
    assert got.data.dtype == np.float64 and got.data.tobytes() == b.data.tobytes()


def test_parquet_round_trip_with_units_in_field_metadata(tmp_path):
    blocks = [b for b in make_blocks(seed=8) if b.group == "fast"]
    write_recording(tmp_path / "a.mcap", blocks)
    convert(tmp_path / "a.mcap", tmp_path / "a.parquet")
    schema = pq.read_schema(tmp_path / "a.parquet")
    assert schema.field("hinge_moment_nm").metadata[b"unit"] == "N·m".encode()
    convert(tmp_path / "a.parquet", tmp_path / "b.mcap", group="fast")
    with open_recording(tmp_path / "a.mcap") as a, open_recording(tmp_path / "b.mcap") as b:
        da, db = a.to_dataframe("fast"), b.to_dataframe("fast")
    assert np.array_equal(da.index, db.index)
    assert da.to_numpy().tobytes() == db.to_numpy().tobytes()


def test_seconds_time_column_mapping_file_and_rate_inference(tmp_path):
    rate = 610.35  # Silverbox: 10 MHz / 2**14, a period that is not a whole number of ns
    t = np.arange(2000) / rate
    v = np.sin(2 * np.pi * 5 * t)
    csv = tmp_path / "sb.csv"
    pd.DataFrame({"time_s": np.round(t, 9), "v_out": v}).to_csv(csv, index=False)
    mp = tmp_path / "map.toml"
    mp.write_text('[group]\nname = "silverbox"\nrate_hz = 610.35\n\n'
                  '[channels.v_out]\nunit = "V"\nquantity = "voltage"\n')
    imp = read_table(csv, mapping=load_unit_mapping(mp))
    assert imp.group == "silverbox" and imp.rate_hz == 610.35
    assert imp.registry.unit("v_out") == "V" and imp.max_time_error_ns <= 1
    times = np.concatenate([b.times_ns() for b in imp.blocks])
    assert np.abs(times - np.round(t * 1e9)).max() <= 1
    # Without the mapping's rate, it is inferred from the times.
    imp2 = read_table(csv, mapping=load_unit_mapping(mp).__class__(None, None,
                                                                  {"v_out": {"unit": "V"}}))
    assert abs(imp2.rate_hz - rate) / rate < 1e-9


def write(tmp_path, text, name="bad.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


GOOD_HEAD = "t_ns,hinge_moment_nm,nz_g\nns,N·m,g\n"


@pytest.mark.parametrize("body, row, column, match", [
    ("0,1.0,1.0\n500000,2.0\n", 4, None, "2 fields, expected 3"),
    ("0,1.0,1.0\n500000,2.0,1.0,9\n", 4, None, "4 fields, expected 3"),
    ("0,1.0,1.0\n500000,abc,1.0\n", 4, "hinge_moment_nm", "cannot parse 'abc'"),
    ("0,1.0,1.0\n500000,1.0,1.0\n500000,1.0,1.0\n", 5, "t_ns", "repeats the previous time"),
    ("0,1.0,1.0\n500000,1.0,1.0\n400000,1.0,1.0\n", 5, "t_ns", "goes backwards"),
    ("0,1,1\n500000,1,1\n1000000,1,1\n1200000,1,1\n", 6, "t_ns", "irregular sampling"),
    ("0,1,1\n500000,1,1\n\n1000000,1,1\n", 5, None, "blank line"),
    ("0,1,1\n1.5,1,1\n", 4, "t_ns", "not an integer number of ns"),
])
def test_bad_csv_errors_name_row_and_column(tmp_path, body, row, column, match):
    p = write(tmp_path, GOOD_HEAD + body)
    with pytest.raises(TableFormatError, match=match) as err:
        read_table(p)
    assert err.value.row == row and err.value.column == column
    assert str(p) in str(err.value)


def test_missing_units_and_columns(tmp_path):
    p = write(tmp_path, "t_ns,mystery\n0,1\n500000,2\n")
    with pytest.raises(TableFormatError, match="no unit for this column") as err:
        read_table(p)
    assert err.value.column == "mystery"
    p = write(tmp_path, "when,nz_g\n0,1\n1,2\n")
    with pytest.raises(TableFormatError, match="cannot tell the unit of the time column"):
        read_table(p)
    mp = tmp_path / "m.toml"
    mp.write_text('[channels.hinge_moment_nm]\nunit = "N·m"\n[channels.gone_g]\nunit = "g"\n')
    p = write(tmp_path, "t_ns,hinge_moment_nm\n0,1\n500000,2\n")
    with pytest.raises(TableFormatError, match=r"column\(s\) \['gone_g'\] .* are missing"):
        read_table(p, mapping=load_unit_mapping(mp))
    p = write(tmp_path, "t_ns,nz_g\nns,m/s^2\n0,1\n500000,2\n")
    with pytest.raises(TableFormatError, match="'m/s\\^2' is not a unit of load_factor"):
        read_table(p)


def test_mapping_file_rejects_unknown_keys(tmp_path):
    mp = tmp_path / "m.toml"
    mp.write_text('[channels.nz_g]\nunit = "g"\ncolour = "red"\n')
    with pytest.raises(ConfigError, match=r"unknown key\(s\) \['colour'\] in \[channels.nz_g\]"):
        load_unit_mapping(mp)
    mp.write_text('[grup]\nname = "x"\n')
    with pytest.raises(ConfigError, match=r"unknown top-level key\(s\) \['grup'\]"):
        load_unit_mapping(mp)


def test_no_partial_output_on_error(tmp_path):
    p = write(tmp_path, GOOD_HEAD + "0,1,1\n500000,x,1\n")
    with pytest.raises(TableFormatError):
        convert(p, tmp_path / "out.mcap")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["bad.csv"]


def test_trailing_comma_export_is_accepted(tmp_path):
    """Exports with a trailing comma on every row (e.g. the Silverbox CSV) import."""
    p = write(tmp_path, "t_ns,nz_g,\nns,g,\n0,1.0,\n20000000,1.5,\n")
    imp = read_table(p)
    assert imp.blocks[0].data[:, 0].tolist() == [1.0, 1.5] and imp.rate_hz == 50.0


def test_parquet_errors(tmp_path):
    p = tmp_path / "x.parquet"
    pq.write_table(pa.table({"t_ns": [0, 10, 10], "nz_g": [1.0, 2.0, 3.0]}), p)
    with pytest.raises(TableFormatError, match="repeats the previous time") as err:
        read_table(p)
    assert err.value.row == 2
    p.write_bytes(b"not parquet")
    with pytest.raises(TableFormatError, match="not a readable Parquet file"):
        read_table(p)


@pytest.mark.parametrize("text, row, match", [
    ("t_ns,nz_g\nns,g\n-20000000,1\n0,2\n", 3, "is negative"),
    ("t_ns,nz_g\nabc,1\n20000000,2\n", 2, "cannot parse 'abc' as a time"),
])
def test_time_column_errors(tmp_path, text, row, match):
    p = write(tmp_path, text)
    with pytest.raises(TableFormatError, match=match) as err:
        read_table(p)
    assert err.value.row == row and err.value.column == "t_ns"


def test_wrong_rate_is_caught_by_grid_drift(tmp_path):
    t = np.round(np.arange(400) * 1e9 / 2001.0).astype(np.int64)
    p = tmp_path / "drift.csv"
    pd.DataFrame({"t_ns": t, "nz_g": np.ones(400)}).to_csv(p, index=False)
    with pytest.raises(TableFormatError, match="drift .* off the 2000 Hz grid") as err:
        read_table(p, rate_hz=2000.0)
    assert err.value.row > 3
    assert read_table(p).rate_hz == pytest.approx(2001.0, rel=1e-9)


def test_line_endings_and_trailing_blank_lines(tmp_path):
    for name, text in (("cr.csv", "t_ns,nz_g\rns,g\r0,1\r20000000,2\r"),
                       ("crlf.csv", "t_ns,nz_g\r\nns,g\r\n0,1\r\n20000000,2\r\n\r\n"),
                       ("blank.csv", "t_ns,nz_g\nns,g\n0,1\n20000000,2\n\n\n")):
        imp = read_table(write(tmp_path, text, name))
        assert imp.blocks[0].data[:, 0].tolist() == [1.0, 2.0], name


def test_export_of_a_damaged_recording_leaves_no_partial_files(tmp_path):
    blocks = make_blocks(seed=2, n_fast=60)
    src = tmp_path / "f.mcap"
    write_recording(src, blocks, chunk_size_bytes=4096, compression="none")
    with open_recording(src) as rec:
        last = rec._chunks[-1]
    raw = bytearray(src.read_bytes())
    raw[last.offset + last.length - 50] ^= 0x10
    src.write_bytes(bytes(raw))
    with pytest.raises(TableFormatError.__mro__[-3]):  # LcoError
        convert(src, tmp_path / "out.csv")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["f.mcap"]


@pytest.mark.parametrize("name, scale", [("Time_S", 1e9), ("TIME_MS", 1e6), ("t_US", 1e3)])
def test_time_column_unit_suffix_is_read_whatever_its_case(tmp_path, name, scale):
    """Exports capitalise their headers: ``Time_S`` is a time in seconds as ``time_s`` is
    (it was read as a data column, and the table refused for want of a time)."""
    csv = tmp_path / "caps.csv"
    pd.DataFrame({name: np.arange(5) * 2, "v_out": np.ones(5)}).to_csv(csv, index=False)
    mp = tmp_path / "map.toml"
    mp.write_text('[channels.v_out]\nunit = "V"\nquantity = "voltage"\n')
    imp = read_table(csv, mapping=load_unit_mapping(mp))
    times = np.concatenate([b.times_ns() for b in imp.blocks])
    assert np.array_equal(times, np.arange(5) * 2 * int(scale))
    assert [c.name for c in imp.registry] == ["v_out"]  # the time is not a data channel
