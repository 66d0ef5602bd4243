"""Real exports import in one command, or fail once with every problem listed (issue 11,
row 6): tables without a time column or header, whitespace tables, unit conversion within a
quantity and refusal across quantities, a rate the times contradict, several tables of one
flight into one recording, and parameters sampled and held inside a fast table."""

from __future__ import annotations

import gzip
import hashlib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from telemetry_tools import TableFormatError
from telemetry_tools.errors import ValidationError
from telemetry_tools.cli import main
from telemetry_tools.convert import convert
from telemetry_tools.events import EventKind
from telemetry_tools.mcap_io import open_recording
from telemetry_tools.pipeline import Pipeline
from telemetry_tools.tabular import column_names, load_unit_mapping, read_table
from telemetry_tools.units import factor_to_canonical

ROOT = Path(__file__).resolve().parents[1]
REAL = Path(__file__).resolve().parent / "data" / "realdata"
SHA = {"f16_subset.txt": "a61a7a971569eec2d034c7c243d5f2a999a536813082b5cccd06d81608085cbc",
       "silverbox_SNLS80mV.csv":
           "ae62d5a91230c10f76e6dd02c8a4fac3c9d4d8a95fbf50e87cb0c4885003e0f1"}


def real_file(tmp_path: Path, name: str) -> Path:
    """The public file, byte for byte as published (checked by its documented sha256)."""
    raw = gzip.decompress((REAL / f"{name}.gz").read_bytes())
    assert hashlib.sha256(raw).hexdigest() == SHA[name]
    out = tmp_path / name
    out.write_bytes(raw)
    return out


def write(tmp_path, text, name="t.csv"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return p


# -- time from --rate-hz; header-less and whitespace tables ---------------------------------


def test_a_table_without_a_time_column_takes_its_times_from_the_rate(tmp_path):
    p = write(tmp_path, "V1,V2\nV,V\n0.5,1.5\n0.25,1.0\n-0.5,2.0\n")
    with pytest.raises(TableFormatError, match="without a time column needs --rate-hz") as err:
        read_table(p)
    assert err.value.column == "V1"
    imp = read_table(p, rate_hz=610.35)
    t = imp.blocks[0].times_ns()
    assert t.tolist() == [0, round(1e9 / 610.35), round(2e9 / 610.35)]
    assert imp.blocks[0].data[:, 0].tolist() == [0.5, 0.25, -0.5]
    assert imp.rate_hz == 610.35 and imp.registry.unit("V2") == "V"


@pytest.mark.parametrize("sep", [",", " ", "\t", "   "])
def test_header_less_tables_are_named_by_columns(tmp_path, sep):
    rows = [[0.1, -2.0, 3.5], [0.2, -2.5, 3.25], [0.3, -3.0, 3.0]]
    text = "\n".join(("  " if sep.isspace() else "") + sep.join(f"{v:g}" for v in r) for r in rows)
    p = write(tmp_path, text + "\n", "f16.txt")
    with pytest.raises(TableFormatError, match=r"no header row; name its 3 columns with "
                       r"--columns") as err:
        read_table(p, rate_hz=400.0)
    assert err.value.row == 1
    mp = tmp_path / "m.toml"
    mp.write_text("".join(f'[channels.{c}]\nunit = "1"\n' for c in ("x1", "x2", "y")))
    imp = read_table(p, rate_hz=400.0, columns=["x1", "x2", "y"], mapping=load_unit_mapping(mp))
    assert np.array_equal(imp.blocks[0].data, np.array(rows, dtype=imp.blocks[0].data.dtype))
    assert imp.blocks[0].times_ns().tolist() == [0, 2_500_000, 5_000_000]
    with pytest.raises(TableFormatError, match=r"--columns gives 2 name\(s\)"):
        read_table(p, rate_hz=400.0, columns=["x1", "x2"], mapping=load_unit_mapping(mp))


def test_columns_on_a_table_with_a_header_is_refused(tmp_path):
    p = write(tmp_path, "t_s,nz_g\n0,1\n0.02,1\n")
    with pytest.raises(TableFormatError, match="row 1 is a header"):
        read_table(p, columns=["a", "b"])


def test_a_whitespace_table_with_a_header_and_units_row(tmp_path):
    p = write(tmp_path, "time   nz_g\ts_deg\n s  g  deg\n0.00  1.0 2\n0.02   1.5  3\n")
    imp = read_table(p)
    assert imp.rate_hz == 50.0 and imp.blocks[0].data.tolist() == [[1.0, 2.0], [1.5, 3.0]]


# -- units: converted within a quantity, refused across quantities -------------------------


@pytest.mark.parametrize("unit, quantity, canon, factor", [
    ("kN·m", "hinge_moment", "N·m", 1000.0),
    ("lbf·in", "hinge_moment", "N·m", 0.1129848290276167),
    ("mg", "acceleration", "g", 1e-3),
    ("m/s²", "acceleration", "g", 1 / 9.80665),
    ("kt", "airspeed", "kt", 1.0),
    ("m/s", "airspeed", "kt", 3600 / 1852),
    ("m", "altitude", "ft", 1 / 0.3048),
    ("psf", "pressure", "Pa", 47.88025898033584),
])
def test_units_are_converted_to_the_quantitys_canonical_unit(tmp_path, unit, quantity, canon,
                                                             factor):
    """Factors against their definitions (1 lbf = 4.4482216152605 N, 1 in = 0.0254 m,
    g0 = 9.80665 m/s^2, 1 kt = 1852 m/h, 1 ft = 0.3048 m)."""
    p = write(tmp_path, f"t_s,X\ns,{unit}\n0,2.0\n0.001,-3.0\n")
    mp = tmp_path / "m.toml"
    mp.write_text(f'[channels.X]\nunit = "{unit}"\nquantity = "{quantity}"\n')
    imp = read_table(p, mapping=load_unit_mapping(mp))
    assert imp.registry.unit("X") == canon
    assert imp.blocks[0].data[:, 0] == pytest.approx([2.0 * factor, -3.0 * factor], rel=1e-12)
    assert factor_to_canonical(quantity, unit) == pytest.approx(factor, rel=1e-12)
    if factor != 1.0:
        assert any(f"{unit} converted to {canon}" in n for n in imp.notes)


def test_a_registered_channel_in_another_unit_of_its_quantity_is_converted(tmp_path):
    """hinge_moment_nm is N·m in the registry; a kN·m export is scaled, never read as N·m."""
    p = write(tmp_path, "t_s,hinge_moment_nm\ns,kN·m\n0,1.5\n0.0005,-0.25\n")
    imp = read_table(p)
    assert imp.registry.unit("hinge_moment_nm") == "N·m"
    assert imp.blocks[0].data[:, 0].tolist() == [1500.0, -250.0]


@pytest.mark.parametrize("header, unit, match", [
    ("accel_surface_tip_g", "1", "'1' is not a unit of acceleration"),
    ("hinge_moment_nm", "deg", "'deg' is not a unit of hinge_moment .*'deg' is a unit of angle"),
    ("nz_g", "m/s^2", "'m/s\\^2' is not a unit of load_factor"),
    ("hinge_moment_nm", "furlong", "'furlong' is not a unit of hinge_moment; accepted: N·m"),
])
def test_a_unit_of_the_wrong_quantity_is_refused(tmp_path, header, unit, match):
    p = write(tmp_path, f"t_s,{header}\ns,{unit}\n0,1\n0.0005,2\n")
    with pytest.raises(TableFormatError, match=match) as err:
        read_table(p)
    assert err.value.column == header


def test_every_missing_or_wrong_unit_is_listed_in_one_error(tmp_path):
    p = write(tmp_path, "t_s,a,b,accel_surface_tip_g,c\n0,1,2,3,4\n0.001,1,2,3,4\n")
    with pytest.raises(TableFormatError) as err:
        read_table(p)
    text = str(err.value)
    assert "no unit for column(s) ['a', 'b', 'c']" in text
    p = write(tmp_path, "t_s,a,accel_surface_tip_g,hinge_moment_nm\ns,,1,V\n0,1,2,3\n"
              "0.001,1,2,3\n")
    with pytest.raises(TableFormatError) as err:
        read_table(p)
    text = str(err.value)
    assert "3 problems" in text and "['a']" in text
    assert "'accel_surface_tip_g'" in text and "'hinge_moment_nm'" in text


def test_quantity_is_taken_from_an_unambiguous_unit_or_from_the_name(tmp_path):
    p = write(tmp_path, "t_s,qbar_Pa,NZ_CG,AZ_TIP,MACH_NO,HM\ns,Pa,g,g,1,kN·m\n"
              "0,1,1,1,1,1\n0.02,1,1,1,1,1\n")
    reg = read_table(p).registry
    assert [reg.get(c).quantity for c in ("qbar_Pa", "NZ_CG", "AZ_TIP", "MACH_NO", "HM")] == [
        "pressure", "load_factor", "acceleration", "mach", "hinge_moment"]


# -- the rate against the time column ----------------------------------------------------


def test_a_rate_that_disagrees_with_the_time_column_is_refused(tmp_path):
    t = np.arange(1000) * 1_000_000  # 1 kHz
    p = tmp_path / "k.csv"
    pd.DataFrame({"t_ns": t, "nz_g": np.ones(1000)}).to_csv(p, index=False)
    with pytest.raises(TableFormatError, match=r"2000 Hz given .* steps give 1000 Hz"):
        read_table(p, rate_hz=2000.0)
    out = tmp_path / "k.mcap"
    assert main(["convert", str(p), str(out), "--rate-hz", "2000"]) == 2
    assert not out.exists()
    assert read_table(p, rate_hz=1000.0).n_gaps == 0


# -- several tables, one recording ---------------------------------------------------------


def _two_tables(tmp_path):
    rng = np.random.default_rng(11)
    t_fast = np.arange(4000) * 500_000  # 2 kHz, 2 s
    fast = pd.DataFrame({"t_ns": t_fast, "hinge_moment_nm": rng.normal(0, 50, 4000),
                         "accel_surface_tip_g": rng.normal(0, 0.1, 4000)})
    t_slow = np.arange(100) * 20_000_000  # 50 Hz
    slow = pd.DataFrame({"t_ns": t_slow, "NZ_CG": 1 + 0.01 * np.arange(100),
                         "qbar": rng.normal(2e4, 10, 100)})
    pf, ps = tmp_path / "fast.csv", tmp_path / "flight.csv"
    fast.to_csv(pf, index=False)
    slow.to_csv(ps, index=False)
    mp = tmp_path / "units.toml"
    mp.write_text('[channels.NZ_CG]\nunit = "g"\n[channels.qbar]\nunit = "psf"\n')
    return pf, ps, mp, fast, slow


def test_several_tables_of_different_rates_become_one_recording(tmp_path):
    pf, ps, mp, fast, slow = _two_tables(tmp_path)
    out = tmp_path / "flight.mcap"
    assert main(["convert", str(pf), str(ps), "-o", str(out), "--units", str(mp)]) == 0
    with open_recording(out) as rec:
        assert set(rec.groups) == {"fast", "flight"}
        assert rec.groups["fast"].rate_hz == 2000.0 and rec.groups["flight"].rate_hz == 50.0
        df = rec.to_dataframe("flight")
        reg = rec.registry
    assert np.array_equal(df.index.to_numpy(), slow["t_ns"].to_numpy())
    assert df["qbar"].to_numpy() == pytest.approx(slow["qbar"].to_numpy() * 47.88025898033584)
    assert reg.unit("qbar") == "Pa" and reg.get("NZ_CG").quantity == "load_factor"
    # The detectors find Nz and q by role in the slow group.
    pipe = Pipeline(reg)
    assert pipe.roles.get("nz") == "NZ_CG" and pipe.roles.get("q") == "qbar"


def test_several_tables_refuse_a_shared_channel_or_a_stray_mapping_entry(tmp_path):
    pf, ps, mp, fast, slow = _two_tables(tmp_path)
    dup = tmp_path / "dup.csv"
    slow.rename(columns={"qbar": "hinge_moment_nm"}).to_csv(dup, index=False)
    mp.write_text('[channels.NZ_CG]\nunit = "g"\n')
    with pytest.raises(TableFormatError, match="'hinge_moment_nm' is also in"):
        convert([pf, dup], tmp_path / "x.mcap", units=str(mp))
    mp.write_text('[channels.NZ_CG]\nunit = "g"\n[channels.gone]\nunit = "g"\n')
    with pytest.raises(TableFormatError, match=r"\['gone'\] named in the mapping file are in "
                       "none of the tables"):
        convert([pf, ps], tmp_path / "x.mcap", units=str(mp))
    assert not (tmp_path / "x.mcap").exists()


# -- held parameters in a fast table -------------------------------------------------------


def _held_table(tmp_path, seed=5):
    """1 kHz: a hinge moment and an accelerometer, and Nz, q and Mach at 50 Hz held between
    updates (each a new value every 20 rows), with the excitation command at rest."""
    rng = np.random.default_rng(seed)
    n = 30_000
    t_s = np.arange(n) / 1000.0
    slow_t = np.arange(n // 20) / 50.0
    nz = 1.0 + 1.5 * np.sin(2 * np.pi * slow_t / 30.0) + rng.normal(0, 0.01, len(slow_t))
    q = 2e4 + rng.normal(0, 30.0, len(slow_t))
    mach = 0.6 + rng.normal(0, 1e-3, len(slow_t))
    df = pd.DataFrame({
        "time": t_s,
        "HM_ELEV_L": 250 * np.sin(2 * np.pi * t_s / 30.0) + rng.normal(0, 5, n),
        "AZ_ELEV_TIP": 0.05 * rng.standard_normal(n),
        "NZ_CG": np.repeat(nz, 20), "qbar_Pa": np.repeat(q, 20),
        "MACH_NO": np.repeat(mach, 20), "FCS_EXC_CMD": np.zeros(n),
    })
    p = tmp_path / "held.csv"
    with open(p, "w") as f:
        f.write(",".join(df.columns) + "\n" + "s,N·m,g,g,Pa,1,deg\n")
        df.to_csv(f, index=False, header=False)
    return p, df


def test_held_columns_are_carried_at_their_own_rate_without_losing_a_value(tmp_path):
    p, df = _held_table(tmp_path)
    imp = read_table(p)
    assert imp.groups == {"data": 1000.0, "data_50hz": 50.0}
    slow = [b for b in imp.blocks if b.group == "data_50hz"]
    assert slow[0].channels == ("NZ_CG", "qbar_Pa", "MACH_NO")
    got = np.concatenate([b.data for b in slow])
    assert np.array_equal(got, df[["NZ_CG", "qbar_Pa", "MACH_NO"]].to_numpy()[::20])
    assert np.concatenate([b.times_ns() for b in slow])[:3].tolist() == [0, 20_000_000,
                                                                          40_000_000]
    assert imp.registry.get("NZ_CG").rate_hz == 50.0
    assert "every 20 rows" in imp.registry.get("NZ_CG").description
    assert any("a 50 Hz parameter sampled and held at 1000 Hz" in n for n in imp.notes)
    # The fast group keeps the rest, the command at rest included (16 changes needed).
    fast = [b for b in imp.blocks if b.group == "data"]
    assert fast[0].channels == ("HM_ELEV_L", "AZ_ELEV_TIP", "FCS_EXC_CMD")
    keep = read_table(p, split_held=False)
    assert keep.groups == {"data": 1000.0} and len(keep.blocks[0].channels) == 6


def test_a_held_table_imports_with_no_saturation_or_stuck_events(tmp_path):
    p, _ = _held_table(tmp_path)
    out = tmp_path / "held.mcap"
    assert main(["convert", str(p), str(out)]) == 0
    with open_recording(out) as rec:
        reg = rec.registry
        blocks = list(rec.iter_blocks())
    events = Pipeline(reg).run(blocks)
    bad = [e for e in events if e.kind in (EventKind.SATURATION, EventKind.STUCK_SENSOR)]
    assert bad == []
    # Also when the held columns are kept at 1 kHz: the data-quality check knows holds.
    events = Pipeline(read_table(p, split_held=False).registry).run(
        read_table(p, split_held=False).blocks)
    assert [e for e in events if e.kind in (EventKind.SATURATION,
                                            EventKind.STUCK_SENSOR)] == []


def test_a_held_column_in_a_table_with_gaps_stays_and_says_why(tmp_path):
    p, df = _held_table(tmp_path)
    cut = pd.concat([df.iloc[:10_000], df.iloc[12_000:]])
    q = tmp_path / "gappy.csv"
    with open(q, "w") as f:
        f.write(",".join(df.columns) + "\n" + "s,N·m,g,g,Pa,1,deg\n")
        cut.to_csv(f, index=False, header=False)
    imp = read_table(q)
    assert imp.groups == {"data": 1000.0} and imp.n_gaps == 1
    assert any("the table has gaps" in n for n in imp.notes)


def test_a_random_column_is_not_taken_for_a_held_one(tmp_path):
    """Quantised noise repeats values, but its changes fall on no common phase."""
    rng = np.random.default_rng(3)
    v = np.round(rng.normal(0, 1, 5000))
    p = tmp_path / "q.csv"
    pd.DataFrame({"t_ns": np.arange(5000) * 500_000, "q_g": v}).to_csv(p, index=False)
    mp = tmp_path / "m.toml"
    mp.write_text('[channels.q_g]\nunit = "g"\n')
    assert read_table(p, mapping=load_unit_mapping(mp)).groups == {"data": 2000.0}


# -- the public lab recordings ---------------------------------------------------------------


def test_silverbox_imports_with_its_documented_command(tmp_path, capsys):
    src = real_file(tmp_path, "silverbox_SNLS80mV.csv")
    out = tmp_path / "silverbox.mcap"
    # The command in docs/csv_import.md.
    assert main(["convert", str(src), str(out), "--rate-hz", "610.35", "--units",
                 str(ROOT / "docs" / "import" / "silverbox.toml")]) == 0
    with open_recording(out) as rec:
        df = rec.to_dataframe("silverbox")
        assert rec.groups["silverbox"].rate_hz == 610.35
    ref = np.loadtxt(src, delimiter=",", skiprows=1, usecols=(0, 1))
    assert df.shape == (131_072, 2)
    assert np.array_equal(df.to_numpy(np.float64), ref)
    assert df.index[-1] == round(131_071 * 1e9 / 610.35)
    capsys.readouterr()
    assert main(["detect", str(out)]) == 0


def test_f16_imports_with_its_documented_command(tmp_path, capsys):
    src = real_file(tmp_path, "f16_subset.txt")
    out = tmp_path / "f16.mcap"
    assert main(["convert", str(src), str(out), "--rate-hz", "400", "--columns", "x1,x2,y",
                 "--units", str(ROOT / "docs" / "import" / "f16_gvt.toml")]) == 0
    with open_recording(out) as rec:
        df = rec.to_dataframe("gvt")
        reg = rec.registry
    ref = np.loadtxt(src, delimiter=",")
    assert df.shape == (32_768, 3) and np.array_equal(df.to_numpy(np.float64), ref)
    assert reg.get("accel_drive_point_norm").quantity == "other"  # normalised: not in g
    assert df.index[1] == 2_500_000
    capsys.readouterr()
    assert main(["detect", str(out)]) == 0
    text = capsys.readouterr().out
    assert "not watched" in text and "the LCO detector does not run" in text
    # Named in [lco] channels, the normalised acceleration is watched (docs/csv_import.md).
    cfg = tmp_path / "lco.toml"
    cfg.write_text('[lco]\nchannels = ["accel_drive_point_norm"]\n')
    assert main(["detect", str(out), "--config", str(cfg)]) == 0
    text = capsys.readouterr().out
    assert "does not run" not in text and "accel_drive_point_norm" not in text


def test_review_fixes_of_the_held_split_and_the_convert_options(tmp_path):
    """Review of row 6: a gapless table at a rate whose period is not a whole number of ns
    is gapless for the held split too; a value held from before the table began is said to
    be dropped; the summary line states the rate of an all-held table's group; options that
    cannot apply are refused, not ignored."""
    rate = 204.8  # 4.8828125 ms: block ends round to whole ns
    n = 2048
    held = np.repeat(np.arange(n // 4, dtype=float), 4)[:n]
    t = np.round(np.arange(n) * 1e9 / rate).astype(np.int64)
    p = tmp_path / "r.csv"
    with open(p, "w") as f:
        f.write("t_ns,a_g,b_g\nns,g,g\n")
        pd.DataFrame({"t": t, "a": np.random.default_rng(1).normal(size=n),
                      "b": held}).to_csv(f, index=False, header=False)
    imp = read_table(p)
    assert imp.n_gaps == 0 and set(imp.groups) == {"data", "data_51p2hz"}
    # the first change at row 2: rows 0-1 hold a value from before the table
    q = tmp_path / "ph.csv"
    v = np.concatenate([[9.0, 9.0], np.repeat(np.arange(40, dtype=float), 4)])
    with open(q, "w") as f:
        f.write("t_ns,x_g\nns,g\n")
        pd.DataFrame({"t": np.arange(len(v)) * 5_000_000, "x": v}).to_csv(
            f, index=False, header=False)
    imp = read_table(q)
    assert imp.groups == {"data": 50.0}
    assert any("held from before the table began" in note for note in imp.notes)
    lines = convert(q, tmp_path / "ph.mcap")
    assert "at 50 Hz" in lines[0] and f"{len(v[2::4])} rows" in lines[0]
    with pytest.raises(ValidationError, match="--keep-held"):
        convert(tmp_path / "ph.mcap", tmp_path / "back.csv", split_held=False)
    pf, ps, mp, _, _ = _two_tables(tmp_path)
    with pytest.raises(ValidationError, match="apply to one table"):
        convert([pf, ps], tmp_path / "two.mcap", rate_hz=2000.0)


def test_column_names_read_the_header_as_the_import_does(tmp_path):
    """The names several-table conversion checks the mapping against are those the import
    itself reads: a whitespace-delimited header, a trailing comma, a byte-order mark."""
    cases = {"ws.txt": "time_s   acc_g\tnz_g\n0 1 2\n0.1 1 2\n",
             "tc.csv": "\ufefftime_s,acc_g,nz_g,\n0,1,2,\n0.1,1,2,\n"}
    for name, text in cases.items():
        p = tmp_path / name
        p.write_text(text, encoding="utf-8")
        assert column_names(p) == ["time_s", "acc_g", "nz_g"], name
    assert column_names(tmp_path / "ws.txt", ["a", "b"]) == ["a", "b"]
