"""MCAP recording: bit-exact round trip, independent readers, truncation, corruption, flushing."""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.data_stream import ReadDataStream

from telemetry_tools import (Block, CorruptFileError, Event, FlightMetadata, NotMcapError,
                             Quantity, RecordingError, Severity, TruncatedFileError,
                             UnknownChannelError)
from telemetry_tools.mcap_io import (BLOCK_TOPIC_PREFIX, EVENT_TOPIC, McapRecorder,
                                     open_recording, recover, write_recording)

from conftest import make_blocks

META = FlightMetadata("FT-042", aircraft="M-346 #7", test_point="HT TP3 M0.8 15kft WUT",
                      source="test", scenario="[flight]\nmach = 0.8\n")


def events():
    return [Event("zero_crossing", 1_000_000_000 + 7 * k, "zero_crossing", Severity.ADVISORY,
                  ("hinge_moment_nm",), f"crossing {k}",
                  values=(Quantity("nz", 1.0 + 0.1 * k, "g"), Quantity("rate", -3.5, "N·m/s")))
            for k in range(5)]


def by_group(blocks):
    out = {}
    for b in blocks:
        out.setdefault(b.group, []).append(b)
    return out


def assert_same_blocks(got, want):
    assert len(got) == len(want)
    for a, b in zip(got, want):
        assert a.equals(b), (a, b)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_round_trip_is_bit_exact_with_nan(tmp_path, dtype, compression):
    blocks = make_blocks(dtype=dtype)
    # NaN with a payload (a flagged sample) must keep its exact bits too.
    d = np.array(blocks[0].data)
    d.view(np.uint32 if dtype == np.float32 else np.uint64)[0, 0] |= 0x7F800001 if \
        dtype == np.float32 else 0x7FF0000000000123
    blocks[0] = Block(blocks[0].group, blocks[0].seq, blocks[0].t0_ns, blocks[0].rate_hz,
                      blocks[0].channels, d)
    path = tmp_path / "f.mcap"
    write_recording(path, blocks, events=events(), metadata=META, compression=compression,
                    chunk_size_bytes=8192)
    with open_recording(path) as rec:
        assert rec.integrity.complete
        assert rec.metadata == META
        assert_same_blocks(rec.read_blocks(), blocks)
        assert [e.to_json() for e in rec.events] == [e.to_json() for e in events()]
        g = rec.groups["fast"]
        fast = by_group(blocks)["fast"]
        assert g.n_samples == sum(b.n_samples for b in fast)
        assert (g.t_start_ns, g.t_end_ns) == (fast[0].t0_ns, fast[-1].end_ns)
        assert rec.registry.unit("hinge_moment_nm") == "N·m"


def test_scan_path_equals_summary_path(tmp_path, blocks):
    """A file without its summary is read by the sequential scan to the same result."""
    path = tmp_path / "f.mcap"
    write_recording(path, blocks, events=events(), metadata=META, chunk_size_bytes=4096)
    raw = path.read_bytes()
    with open_recording(path) as rec:
        data_end = max(c.offset + c.length for c in rec._chunks)
    cut = tmp_path / "nosummary.mcap"
    cut.write_bytes(raw[:data_end])
    with open_recording(cut) as rec:
        assert not rec.integrity.complete and rec.integrity.truncated
        assert_same_blocks(rec.read_blocks(), blocks)
        assert len(rec.events) == 5 and rec.metadata == META


def test_dataframe_selection_and_units(tmp_path, blocks):
    path = tmp_path / "f.mcap"
    write_recording(path, blocks, metadata=META)
    fast = by_group(blocks)["fast"]
    t_all = np.concatenate([b.times_ns() for b in fast])
    d_all = np.concatenate([b.data for b in fast])
    with open_recording(path) as rec:
        df = rec.to_dataframe("fast")
        assert df.index.name == "t_ns" and df.index.dtype == np.int64
        assert np.array_equal(df.index.to_numpy(), t_all)
        assert df.to_numpy().tobytes() == d_all.tobytes()
        assert df.attrs["units"] == {"hinge_moment_nm": "N·m", "accel_surface_tip_g": "g",
                                     "accel_pilot_seat_g": "g"}
        lo, hi = 123_456_789, 1_500_000_001
        part = rec.to_dataframe("fast", channels=["accel_pilot_seat_g"], start_ns=lo, end_ns=hi)
        sel = (t_all >= lo) & (t_all < hi)
        assert np.array_equal(part.index.to_numpy(), t_all[sel])
        assert np.array_equal(part["accel_pilot_seat_g"].to_numpy(), d_all[sel, 2],
                              equal_nan=True)
        frames = rec.to_dataframes()
        assert set(frames) == {"fast", "slow"} and frames["slow"].attrs["rate_hz"] == 50.0


def test_official_reader_reads_our_files(tmp_path, blocks):
    """foxglove's mcap reader, and our documented byte layout decoded by hand (no codec)."""
    path = tmp_path / "f.mcap"
    write_recording(path, blocks, events=events(), metadata=META)
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        topics = {c.topic for c in summary.channels.values()}
        assert topics == {BLOCK_TOPIC_PREFIX + "fast", BLOCK_TOPIC_PREFIX + "slow", EVENT_TOPIC,
                          "/lco/flight"}
        metas = {m.name: m.metadata for m in reader.iter_metadata()}
        assert metas["lco.flight"]["flight_id"] == "FT-042"
        decoded, evs = [], []
        for schema, channel, msg in reader.iter_messages(log_time_order=False):
            if channel.topic.startswith(BLOCK_TOPIC_PREFIX):
                assert schema.name == "lco.Block" and channel.message_encoding == "lco-block-v1"
                names = [c["name"] for c in json.loads(channel.metadata["lco.channels"])]
                magic, ver, item, _fl, seq, t0, rate, n, m = struct.unpack_from("<4sHBBQqdII",
                                                                                 msg.data)
                assert (magic, ver, m) == (b"LCOB", 1, len(names))
                arr = np.frombuffer(msg.data, dtype="<f%d" % item, offset=40).reshape(n, m)
                decoded.append(Block(channel.metadata["lco.group"], seq, t0, rate, tuple(names),
                                     arr))
                assert msg.log_time == t0
            elif channel.topic == EVENT_TOPIC:
                assert schema.encoding == "jsonschema" and channel.message_encoding == "json"
                evs.append(json.loads(msg.data))
    assert_same_blocks(decoded, blocks)
    assert [e["message"] for e in evs] == [f"crossing {k}" for k in range(5)]
    # The streaming reader with CRC validation sees the same messages.
    with open(path, "rb") as f:
        n_msgs = sum(1 for r in StreamReader(f, validate_crcs=True).records
                     if type(r).__name__ == "Message")
    assert n_msgs == len(blocks) + 5 + 1


def test_independent_checker_finds_no_errors(tmp_path, blocks):
    """pymcap-cli doctor (built on small-mcap, an independent implementation)."""
    here = Path(sys.executable).with_name("pymcap-cli")
    exe = str(here) if here.exists() else shutil.which("pymcap-cli")
    assert exe, "pymcap-cli is missing: install the [test] extra (pip install -e '.[dev]')"
    path = tmp_path / "f.mcap"
    write_recording(path, blocks, events=events(), metadata=META)
    out = subprocess.run([exe, "doctor", "--format", "jsonl", str(path)], capture_output=True,
                         text=True, check=False)
    lines = [json.loads(x) for x in out.stdout.splitlines() if x.startswith("{")]
    summary = [x for x in lines if x["type"] == "summary"][0]
    errors = [x for x in lines if x["type"] == "finding" and x["severity"] == "error"]
    assert errors == [] and summary["errors"] == 0
    assert summary["messages"] == len(blocks) + 5 + 1 and summary["complete"]


def _expected_after_cut(full: bytes, cut: int):
    """Blocks in the chunks that lie wholly before ``cut``, found with the mcap library."""
    reader = make_reader(io.BytesIO(full))
    summary = reader.get_summary()
    groups = {cid: (c.metadata["lco.group"],
                    tuple(d["name"] for d in json.loads(c.metadata["lco.channels"])))
              for cid, c in summary.channels.items() if c.topic.startswith(BLOCK_TOPIC_PREFIX)}
    out = []
    for ci in sorted(summary.chunk_indexes, key=lambda c: c.chunk_start_offset):
        if ci.chunk_start_offset + ci.chunk_length > cut:
            break
        body = full[ci.chunk_start_offset + 9: ci.chunk_start_offset + ci.chunk_length]
        chunk = Chunk.read(ReadDataStream(io.BytesIO(body)))
        for r in breakup_chunk(chunk, validate_crc=True):
            if type(r).__name__ == "Message" and r.channel_id in groups:
                g, names = groups[r.channel_id]
                _, _, item, _, seq, t0, rate, n, m = struct.unpack_from("<4sHBBQqdII", r.data)
                out.append(Block(g, seq, t0, rate, names,
                                 np.frombuffer(r.data, "<f%d" % item, offset=40).reshape(n, m)))
    return out


def test_truncation_at_random_offsets_recovers_every_complete_chunk(tmp_path):
    blocks = make_blocks(seed=3, n_fast=200)
    path = tmp_path / "full.mcap"
    write_recording(path, blocks, events=events(), metadata=META, chunk_size_bytes=16384)
    full = path.read_bytes()
    rng = np.random.default_rng(20261214)
    cuts = sorted(rng.integers(9, len(full) - 1, size=20).tolist())
    n_seen = set()
    for cut in cuts:
        p = tmp_path / f"cut_{cut}.mcap"
        p.write_bytes(full[:cut])
        want = _expected_after_cut(full, cut)
        with open_recording(p) as rec:
            assert rec.integrity.truncated and not rec.integrity.complete
            assert "truncated" in rec.integrity.reason
            got = rec.read_blocks()
        assert_same_blocks(got, want)
        n_seen.add(len(want))
        out = tmp_path / f"rec_{cut}.mcap"
        if not want:  # nothing left to recover: an error, and no empty output (issue 10)
            with pytest.raises(RecordingError, match="nothing to recover"):
                recover(p, out)
            assert not out.exists()
            continue
        report = recover(p, out)
        with open_recording(out) as clean:
            assert clean.integrity.complete
            assert_same_blocks(clean.read_blocks(), want)
        assert report.n_blocks == len(want)
        with pytest.raises(TruncatedFileError, match="lco recover"):
            open_recording(p, require_complete=True)
    assert len(n_seen) > 5  # the cuts really fell in different chunks


def test_corrupt_chunk_names_file_and_offset(tmp_path, blocks):
    path = tmp_path / "f.mcap"
    write_recording(path, blocks, chunk_size_bytes=8192, compression="none")
    raw = bytearray(path.read_bytes())
    with open_recording(path) as rec:
        victim = rec._chunks[2]
    raw[victim.offset + victim.length - 100] ^= 0x40  # a bit inside the chunk's samples
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(raw))
    with open_recording(bad) as rec:
        with pytest.raises(CorruptFileError) as err:
            rec.read_blocks()
    assert err.value.offset == victim.offset
    assert str(bad) in str(err.value) and f"byte offset {victim.offset}" in str(err.value)
    assert "CRC" in str(err.value)
    # Recovery skips the damaged chunk and says so.
    report = recover(bad, tmp_path / "fixed.mcap")
    assert report.integrity.skipped_chunks == (victim.offset,)
    with open_recording(tmp_path / "fixed.mcap") as rec:
        assert rec.integrity.complete
        assert 0 < sum(g.n_blocks for g in rec.groups.values()) < len(blocks)


def test_not_mcap_and_unreadable_files(tmp_path):
    p = tmp_path / "x.mcap"
    p.write_text("t_ns,nz_g\n0,1.0\n")
    with pytest.raises(NotMcapError) as err:
        open_recording(p)
    assert err.value.offset == 0 and str(p) in str(err.value)
    (tmp_path / "empty.mcap").write_bytes(b"")
    with pytest.raises(NotMcapError):
        open_recording(tmp_path / "empty.mcap")
    with pytest.raises(RecordingError, match="cannot open"):
        open_recording(tmp_path / "missing.mcap")
    # Magic only: a file cut right after it has nothing, but is reported, not a crash.
    (tmp_path / "magic.mcap").write_bytes(b"\x89MCAP0\r\n")
    with open_recording(tmp_path / "magic.mcap") as rec:
        assert rec.read_blocks() == [] and rec.integrity.truncated


def test_recorder_rejects_unknown_channels_and_backwards_time(tmp_path):
    with McapRecorder(tmp_path / "f.mcap", background_flush=False) as rec:
        with pytest.raises(UnknownChannelError, match="mystery"):
            rec.write_block(Block("fast", 0, 0, 100.0, ("mystery",), np.zeros((2, 1))))
        rec.write_block(Block("fast", 0, 0, 100.0, ("nz_g",), np.zeros((10, 1))))
        with pytest.raises(ValueError, match="time must increase"):
            rec.write_block(Block("fast", 1, 50_000_000, 100.0, ("nz_g",), np.zeros((10, 1))))


class FakeClock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


def test_recorder_flushes_within_the_interval(tmp_path):
    """Data older than flush_interval_s is on disk and readable while the recorder runs."""
    clock = FakeClock()
    path = tmp_path / "live.mcap"
    rec = McapRecorder(path, flush_interval_s=1.0, background_flush=False, clock=clock,
                       coalesce_s=0.2)
    blocks = make_blocks(seed=5, n_fast=30)
    fast = [b for b in blocks if b.group == "fast"]
    for i, b in enumerate(fast[:10]):
        clock.t = 0.05 * i
        rec.write_block(b)
    snap = tmp_path / "snap.mcap"
    shutil.copy(path, snap)
    with open_recording(snap) as r:
        assert r.read_blocks() == []  # 0.45 s old: allowed to be pending
    clock.t = 1.0  # oldest pending data is now 1.0 s old
    assert rec.tick()
    shutil.copy(path, snap)
    with open_recording(snap) as r:
        got = r.read_blocks()
    assert sum(b.n_samples for b in got) == sum(b.n_samples for b in fast[:10])
    rec.close()


KILL_SCRIPT = r"""
import sys, time, numpy as np
from telemetry_tools import Block
from telemetry_tools.mcap_io import McapRecorder
rec = McapRecorder(sys.argv[1], flush_interval_s=1.0)
rng = np.random.default_rng(1)
t0 = time.monotonic()
k = 0
while True:
    # one block of 10 ms per 10 ms of wall time; its data time is the wall time
    rec.write_block(Block("fast", k, k * 10_000_000, 2000.0, ("accel_surface_tip_g",),
                          rng.standard_normal((20, 1)).astype(np.float32)))
    print(k, flush=True)
    k += 1
    time.sleep(max(0.0, t0 + k * 0.01 - time.monotonic()))
"""


def test_sigkill_loses_at_most_one_second(tmp_path):
    path = tmp_path / "killed.mcap"
    proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(path)],
                            stdout=subprocess.PIPE, text=True)
    last = -1
    t_start = time.monotonic()
    for line in proc.stdout:
        last = int(line)
        if last >= 300:  # about 3 s of recording
            break
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    assert time.monotonic() - t_start < 30
    written_end_ns = (last + 1) * 10_000_000
    report = recover(path, tmp_path / "recovered.mcap")
    got_end_ns = report.t_end_ns_by_group["fast"]
    lost_s = (written_end_ns - got_end_ns) / 1e9
    assert 0 <= lost_s <= 1.0, lost_s
    with open_recording(tmp_path / "recovered.mcap") as rec:
        assert rec.integrity.complete and rec.groups["fast"].n_samples == got_end_ns // 500_000


def test_no_single_byte_flip_loses_data_silently_or_crashes(tmp_path):
    """Flip one byte anywhere (every byte of the summary, a sample elsewhere): the reader
    either raises a RecordingError naming the file, or says the file is not intact, or
    returns exactly the original data."""
    blocks = make_blocks(seed=9, n_fast=8)
    path = tmp_path / "f.mcap"
    write_recording(path, blocks, events=events(), metadata=META, chunk_size_bytes=4096)
    raw = path.read_bytes()
    summary_start = struct.unpack_from("<Q", raw, len(raw) - 8 - 20)[0]
    rng = np.random.default_rng(1)
    # every byte of the header and flight metadata, a sample of the summary and the rest
    offsets = sorted(set(range(8, 600)) |
                     set(rng.integers(summary_start, len(raw), 1200).tolist()) |
                     set(range(len(raw) - 40, len(raw))) |
                     set(rng.integers(600, summary_start, 200).tolist()))
    bad = tmp_path / "bad.mcap"
    outcomes = {"error": 0, "flagged": 0, "identical": 0}
    for off in offsets:
        b = bytearray(raw)
        b[off] ^= 0x5A
        bad.write_bytes(bytes(b))
        try:
            with open_recording(bad) as rec:
                got = rec.read_blocks()
                evs = rec.events
                meta = rec.metadata
                complete = rec.integrity.complete
        except RecordingError as exc:
            assert str(bad) in str(exc)
            outcomes["error"] += 1
            continue
        same = (len(got) == len(blocks) and all(a.equals(c) for a, c in zip(got, blocks))
                and [e.to_json() for e in evs] == [e.to_json() for e in events()]
                and meta == META)
        if not complete:
            outcomes["flagged"] += 1
        else:
            assert same, f"byte {off} flipped: data changed but the file reads as complete"
            outcomes["identical"] += 1
    assert outcomes["error"] > 0 and outcomes["flagged"] > 0


def test_cut_inside_the_closing_magic_is_not_complete(tmp_path, blocks):
    path = tmp_path / "f.mcap"
    write_recording(path, blocks)
    raw = path.read_bytes()
    for cut in range(len(raw) - 8, len(raw)):
        p = tmp_path / "cut.mcap"
        p.write_bytes(raw[:cut])
        with open_recording(p) as rec:
            assert not rec.integrity.complete and rec.integrity.truncated
            assert_same_blocks(rec.read_blocks(), blocks)
        with pytest.raises(TruncatedFileError):
            open_recording(p, require_complete=True)


def test_coalescing_recorder_keeps_data_on_a_rate_change(tmp_path):
    rec = McapRecorder(tmp_path / "f.mcap", coalesce_s=1.0, background_flush=False)
    a = Block("fast", 0, 0, 2000.0, ("nz_g",), np.ones((150, 1)))
    rec.write_block(a)
    with pytest.raises(ValueError, match="keeps one rate"):
        rec.write_block(Block("fast", 1, a.end_ns, 1000.0, ("nz_g",), np.ones((10, 1))))
    rec.close()
    with open_recording(tmp_path / "f.mcap") as r:
        assert r.groups["fast"].n_samples == 150


def test_late_blocks_recorded_out_of_order_read_back_sorted(tmp_path):
    with McapRecorder(tmp_path / "f.mcap", background_flush=False) as rec:
        for k in (3, 1, 2):
            rec.write_block(Block("g__late", k, k * 10_000_000, 100.0, ("nz_g",),
                                  np.full((1, 1), float(k))), check_order=False)
    with open_recording(tmp_path / "f.mcap") as r:
        df = r.to_dataframe("g__late")
    assert df.index.tolist() == [10_000_000, 20_000_000, 30_000_000]
    assert df["nz_g"].tolist() == [1.0, 2.0, 3.0]


def test_block_does_not_alias_a_writeable_input():
    a = np.zeros((2, 1))
    b = Block("g", 0, 0, 10.0, ("nz_g",), a)
    a[0, 0] = 42.0
    assert b.data[0, 0] == 0.0
