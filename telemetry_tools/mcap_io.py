"""MCAP recording and replay of blocks, events and flight metadata.

Layout of a recording (see ``docs/block_encoding.md``):

* one MCAP channel per channel group on topic ``/lco/blocks/<group>``, message encoding
  ``lco-block-v1`` (a 40-byte header and the raw little-endian samples), channel metadata
  ``lco.group`` and ``lco.channels`` (JSON list of channel specs: name, unit, quantity...);
* events on ``/lco/events`` and flight metadata on ``/lco/flight``, JSON messages with a
  JSON Schema so that generic MCAP tools display them;
* an MCAP metadata record ``lco.flight`` (the flight metadata) at the start and ``lco.index``
  (per-group sample counts and time ranges) at the end.

The recorder closes a chunk and flushes the file at least every ``flush_interval_s`` of wall
time, so a killed process loses at most that much. The reader works from the MCAP summary
when the file is complete and falls back to a sequential scan that recovers every complete
chunk when it is not (:attr:`Recording.integrity` says which).
"""

from __future__ import annotations

import io
import json
import os
import struct
import threading
import time
import zlib
from dataclasses import dataclass, field
from typing import Callable, Iterable, Iterator, Sequence

import numpy as np
import pandas as pd
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import CRCValidationError, breakup_chunk
from mcap.writer import CompressionType, Writer
from zstandard import ZstdError

from . import _block_codec as codec
from ._atomic import atomic_path
from .blocks import Block, BlockOrderChecker, concat_blocks, sample_times_ns
from .channels import ChannelRegistry, ChannelSpec, default_registry
from .errors import (
    CorruptFileError,
    NotMcapError,
    RecordingError,
    TruncatedFileError,
    ValidationError,
)
from .events import EVENT_JSON_SCHEMA, Event
from .metadata import FLIGHT_METADATA_JSON_SCHEMA, FlightMetadata

__all__ = [
    "McapRecorder",
    "Recording",
    "GroupInfo",
    "Integrity",
    "RecoveryReport",
    "open_recording",
    "recover",
    "write_recording",
    "BLOCK_TOPIC_PREFIX",
    "EVENT_TOPIC",
    "FLIGHT_TOPIC",
]

BLOCK_TOPIC_PREFIX = "/lco/blocks/"
EVENT_TOPIC = "/lco/events"
FLIGHT_TOPIC = "/lco/flight"
_META_FLIGHT = "lco.flight"
_META_INDEX = "lco.index"
_PROFILE = "lco"
_MAGIC = b"\x89MCAP0\r\n"
_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4,
                "none": CompressionType.NONE}


# --------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------


class McapRecorder:
    """Record blocks, events and flight metadata to an MCAP file.

    Parameters
    ----------
    path : str or Path
        Output file; created or truncated. It is written in place, so a crash leaves a
        file that :func:`open_recording` or :func:`recover` can read up to the last flush.
    registry : ChannelRegistry, optional
        Channels that blocks may use; defaults to :func:`default_registry`.
    metadata : FlightMetadata, optional
        Written at the start of the file.
    compression : {"zstd", "lz4", "none"}
        Chunk compression.
    chunk_size_bytes : int
        A chunk is closed when its uncompressed size passes this.
    flush_interval_s : float
        No data stays unflushed longer than this (wall time): the chunk is closed and the
        file flushed, so a killed process loses at most this much.
    coalesce_s : float
        Merge contiguous blocks of a group into one message of up to this much data time
        (0 = write each block as given). Small blocks (a UDP packet holds 11 samples of 32
        channels) would otherwise spend about 6 % of the file on message headers. Held
        blocks count as unflushed data, so the flush bound still holds.
    background_flush : bool
        Run a thread that enforces ``flush_interval_s`` even when no data arrives. Without
        it, call :meth:`tick` regularly.
    clock : callable
        Monotonic wall clock in seconds (injectable for tests).

    Notes
    -----
    Thread-safe: one lock serialises all writes and flushes.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        registry: ChannelRegistry | None = None,
        metadata: FlightMetadata | None = None,
        compression: str = "zstd",
        chunk_size_bytes: int = 1 << 20,
        flush_interval_s: float = 1.0,
        coalesce_s: float = 0.0,
        background_flush: bool = True,
        clock: Callable[[], float] = time.monotonic,
    ):
        if compression not in _COMPRESSION:
            raise ValidationError(
                f"compression={compression!r} is not one of {sorted(_COMPRESSION)}"
            )
        if not flush_interval_s > 0:
            raise ValidationError(f"flush_interval_s={flush_interval_s!r} must be > 0")
        self.path = str(path)
        self.registry = registry if registry is not None else default_registry()
        self._flush_interval_s = float(flush_interval_s)
        # Background checks run every quarter interval; flushing once data is
        # (interval - check period) old keeps the worst-case age at the interval.
        self._check_period_s = self._flush_interval_s / 4
        self._coalesce_ns = int(round(float(coalesce_s) * 1e9))
        self._held: dict[str, list[Block]] = {}
        self._unordered: set[str] = set()
        self._flush_error: BaseException | None = None
        self._clock = clock
        self._lock = threading.RLock()
        try:
            self._file = open(self.path, "wb")
        except OSError as exc:
            raise RecordingError(self.path, None, f"cannot create the recording: {exc.strerror}"
                                 ) from exc
        # Summary offsets are optional; the mcap 1.6 writer emits one for the empty
        # attachment-index group, which independent checkers (pymcap-cli doctor) flag.
        self._writer = Writer(self._file, chunk_size=int(chunk_size_bytes),
                              compression=_COMPRESSION[compression], use_summary_offsets=False)
        self._writer.start(profile=_PROFILE, library="lco-toolkit")
        self._block_schema = self._writer.register_schema(codec.SCHEMA_NAME, codec.ENCODING,
                                                          codec.SCHEMA_TEXT)
        self._event_channel: int | None = None
        self._group_channels: dict[str, tuple[int, tuple[str, ...]]] = {}
        self._order = BlockOrderChecker()
        self._stats: dict[str, dict] = {}
        self._n_events = 0
        self._pending_since: float | None = None
        self._closed = False
        self.metadata = metadata
        if metadata is not None:
            self._write_metadata(metadata)
        self._flush_locked()
        self._stop = threading.Event()
        self._thread = None
        if background_flush:
            self._thread = threading.Thread(target=self._flush_loop, name="mcap-flush",
                                            daemon=True)
            self._thread.start()

    # -- public API ---------------------------------------------------------------------

    def write_block(self, block: Block, *, check_order: bool = True) -> None:
        """Append one block.

        Parameters
        ----------
        block : Block
            The block.
        check_order : bool
            Require the block to follow the previous one of its group in seq and time.
            ``False`` records out-of-order data as it comes (late packets); such a group
            is read back sorted by time.

        Raises
        ------
        UnknownChannelError
            If a channel is not in the registry.
        NonMonotonicTimeError
            If ``check_order`` and the block does not follow its group's previous block.
        """
        block.validate(self.registry)
        with self._lock:
            self._check_open()
            if check_order:
                self._order.check(block)
            else:
                self._unordered.add(block.group)
            held = self._held.get(block.group)
            if held and (abs(block.t0_ns - held[-1].end_ns) > 1 or not check_order
                         or block.rate_hz != held[-1].rate_hz
                         or block.data.dtype != held[-1].data.dtype):
                self._emit_held(block.group)
            if self._coalesce_ns <= 0 or not check_order:
                self._emit(block)
            else:
                held = self._held.setdefault(block.group, [])
                held.append(block)
                if block.end_ns - held[0].t0_ns >= self._coalesce_ns:
                    self._emit_held(block.group)
            self._mark_pending()

    def write_blocks(self, blocks: Iterable[Block]) -> None:
        """Append every block of ``blocks`` in order."""
        for b in blocks:
            self.write_block(b)

    def write_event(self, event: Event) -> None:
        """Append one event (JSON on ``/lco/events``)."""
        data = event.to_json().encode()
        with self._lock:
            self._check_open()
            if self._event_channel is None:
                sid = self._writer.register_schema("lco.Event", "jsonschema",
                                                   json.dumps(EVENT_JSON_SCHEMA).encode())
                self._event_channel = self._writer.register_channel(EVENT_TOPIC, "json", sid)
            self._writer.add_message(self._event_channel, max(event.t_ns, 0), data,
                                     max(event.t_ns, 0))
            self._n_events += 1
            self._mark_pending()

    def update_metadata(self, metadata: FlightMetadata) -> None:
        """Record new flight metadata (a later record replaces an earlier one on reading):
        a live recorder learns the start time only when the first data arrives."""
        with self._lock:
            self._check_open()
            self._writer.add_metadata(_META_FLIGHT, _with_crc(metadata.to_dict()))
            self.metadata = metadata
            self._mark_pending()

    def tick(self) -> bool:
        """Flush if the oldest unflushed data is older than ``flush_interval_s``.

        Returns
        -------
        bool
            Whether a flush happened.
        """
        with self._lock:
            if self._closed or self._pending_since is None:
                return False
            if self._clock() - self._pending_since >= self._flush_interval_s - self._check_period_s:
                self._flush_locked()
                return True
            return False

    def flush(self) -> None:
        """Close the current chunk and flush the file now."""
        with self._lock:
            self._check_open()
            self._flush_locked()

    def close(self) -> None:
        """Write the index and summary and close the file. Idempotent."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
        with self._lock:
            if self._closed:
                return
            for group in list(self._held):
                self._emit_held(group)
            self._writer.add_metadata(_META_INDEX, _with_crc({
                "version": "1",
                "groups": json.dumps(self._stats),
                "n_events": str(self._n_events),
            }))
            self._writer.finish()
            self._file.close()
            self._closed = True

    def __enter__(self) -> "McapRecorder":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def n_events(self) -> int:
        """Events written so far."""
        return self._n_events

    @property
    def group_stats(self) -> dict[str, dict]:
        """Per group: ``n_blocks``, ``n_samples``, ``t_start_ns``, ``t_end_ns`` written so far."""
        with self._lock:
            return {g: dict(s) for g, s in self._stats.items()}

    # -- internals ----------------------------------------------------------------------

    def _check_open(self) -> None:
        if self._closed:
            raise RecordingError(self.path, None, "recorder is closed")
        if self._flush_error is not None:
            err, self._flush_error = self._flush_error, None
            raise RecordingError(self.path, None, f"background flush failed: {err}") from err

    def _emit(self, block: Block) -> None:
        chan = self._group_channels.get(block.group)
        if chan is None:
            chan = self._register_group(block)
        self._writer.add_message(chan[0], block.t0_ns, codec.encode_block(block), block.t0_ns,
                                 block.seq & 0xFFFFFFFF)
        st = self._stats[block.group]
        st["n_blocks"] += 1
        st["n_samples"] += block.n_samples
        st["t_start_ns"] = min(st["t_start_ns"], block.t0_ns)
        st["t_end_ns"] = max(st["t_end_ns"], block.end_ns)
        st["max_block_ns"] = max(st["max_block_ns"], block.end_ns - block.t0_ns)

    def _emit_held(self, group: str) -> None:
        held = self._held.pop(group, [])
        if held:
            self._emit(concat_blocks(held))

    def _mark_pending(self) -> None:
        if self._pending_since is None:
            self._pending_since = self._clock()
        elif self._clock() - self._pending_since >= self._flush_interval_s - self._check_period_s:
            self._flush_locked()

    def _flush_locked(self) -> None:
        for group in list(self._held):
            self._emit_held(group)
        self._writer.flush()
        self._pending_since = None

    def _flush_loop(self) -> None:
        while not self._stop.wait(self._check_period_s):
            try:
                self.tick()
            except OSError as exc:  # disk full, file gone: report on the next write
                with self._lock:
                    self._flush_error = exc

    def _register_group(self, block: Block) -> tuple[int, tuple[str, ...]]:
        specs = [self.registry.get(c).to_dict() for c in block.channels]
        cid = self._writer.register_channel(
            BLOCK_TOPIC_PREFIX + block.group, codec.ENCODING, self._block_schema,
            {"lco.group": block.group, "lco.channels": json.dumps(specs, ensure_ascii=False),
             "lco.rate_hz": repr(block.rate_hz)},
        )
        self._group_channels[block.group] = (cid, block.channels)
        self._stats[block.group] = {"n_blocks": 0, "n_samples": 0, "t_start_ns": block.t0_ns,
                                    "t_end_ns": block.t0_ns, "max_block_ns": 0,
                                    "rate_hz": block.rate_hz}
        return self._group_channels[block.group]

    def _write_metadata(self, metadata: FlightMetadata) -> None:
        self._writer.add_metadata(_META_FLIGHT, _with_crc(metadata.to_dict()))
        sid = self._writer.register_schema("lco.FlightMetadata", "jsonschema",
                                           json.dumps(FLIGHT_METADATA_JSON_SCHEMA).encode())
        cid = self._writer.register_channel(FLIGHT_TOPIC, "json", sid)
        self._writer.add_message(cid, 0, json.dumps(metadata.to_dict()).encode(), 0)


def write_recording(
    path: str | os.PathLike,
    blocks: Iterable[Block],
    *,
    events: Iterable[Event] = (),
    registry: ChannelRegistry | None = None,
    metadata: FlightMetadata | None = None,
    **recorder_options,
) -> None:
    """Write a whole recording atomically: a partial file never appears at ``path``.

    Parameters
    ----------
    path : path-like
        Destination; written to a temporary file beside it and renamed on success.
    blocks, events : iterables
        What to record.
    registry, metadata, recorder_options
        Passed to :class:`McapRecorder`.
    """
    with atomic_path(path) as tmp:
        try:
            rec = McapRecorder(tmp, registry=registry, metadata=metadata,
                               background_flush=False, **recorder_options)
            try:
                rec.write_blocks(blocks)
                for ev in events:
                    rec.write_event(ev)
            finally:
                rec.close()
        except RecordingError as exc:
            raise RecordingError(str(path), exc.offset, exc.reason) from None
        except OSError as exc:  # a full disk: nothing partial is left under ``path``
            raise RecordingError(str(path), None, f"cannot write the recording: "
                                 f"{exc.strerror or exc}; is the disk full?") from None


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GroupInfo:
    """Summary of one channel group in a recording."""

    name: str
    channels: tuple[ChannelSpec, ...]
    rate_hz: float
    n_blocks: int
    n_samples: int
    t_start_ns: int
    t_end_ns: int

    @property
    def channel_names(self) -> tuple[str, ...]:
        return tuple(c.name for c in self.channels)

    @property
    def duration_s(self) -> float:
        return (self.t_end_ns - self.t_start_ns) / 1e9


@dataclass(frozen=True)
class Integrity:
    """How completely a recording could be read.

    Attributes
    ----------
    complete : bool
        The file ends with a valid MCAP footer and summary.
    truncated : bool
        The file ends inside a record (or before the footer).
    stop_offset : int or None
        Byte offset where reading stopped, when incomplete.
    reason : str
        Human-readable account; empty when complete.
    file_size : int
        Size of the file in bytes.
    n_chunks : int
        Chunks usable.
    skipped_chunks : tuple of int
        Offsets of corrupt chunks that were skipped (only in recovery).
    """

    complete: bool
    truncated: bool
    stop_offset: int | None
    reason: str
    file_size: int
    n_chunks: int
    skipped_chunks: tuple[int, ...] = ()


@dataclass(frozen=True)
class _ChunkRef:
    offset: int
    length: int  # whole record, opcode and length prefix included
    start_ns: int
    end_ns: int
    channel_ids: frozenset[int]


@dataclass
class _GroupAcc:
    cid: int
    name: str
    specs: tuple[ChannelSpec, ...]
    rate_hz: float
    n_blocks: int = 0
    n_samples: int = 0
    t_start_ns: int | None = None
    t_end_ns: int | None = None
    max_block_ns: int = 0


def open_recording(path: str | os.PathLike, *, require_complete: bool = False,
                   skip_corrupt: bool = False) -> "Recording":
    """Open a recording for reading.

    Parameters
    ----------
    path : path-like
        The MCAP file.
    require_complete : bool
        Raise :class:`TruncatedFileError` instead of recovering a truncated file.
    skip_corrupt : bool
        Skip chunks that fail their CRC (recorded in :attr:`Recording.integrity`) instead of
        raising :class:`CorruptFileError`.

    Raises
    ------
    NotMcapError
        The file is not MCAP.
    CorruptFileError
        A record is damaged (offset in the message).
    RecordingError
        The file cannot be opened.
    """
    return Recording(path, require_complete=require_complete, skip_corrupt=skip_corrupt)


class Recording:
    """A recording opened for reading; see :func:`open_recording`."""

    def __init__(self, path: str | os.PathLike, *, require_complete: bool = False,
                 skip_corrupt: bool = False):
        self.path = str(path)
        self._skip_corrupt = skip_corrupt
        try:
            self._file = open(self.path, "rb")
        except OSError as exc:
            raise RecordingError(self.path, None, f"cannot open: {exc.strerror}") from exc
        self._size = os.fstat(self._file.fileno()).st_size
        head = self._file.read(8)
        if head != _MAGIC:
            self._file.close()
            raise NotMcapError(self.path, 0, "not an MCAP file (the first 8 bytes are "
                               f"{head[:8]!r}, expected the MCAP magic {_MAGIC!r})")
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._chunks: list[_ChunkRef] = []
        self._groups: dict[str, _GroupAcc] = {}
        self._flight: FlightMetadata | None = None
        self._events: list[Event] | None = None
        self._skipped: list[int] = []  # corrupt chunks skipped while reading
        self._summary_note = ""  # why the summary could not be used, if it could not
        if not self._open_from_summary():
            self._open_by_scan()
        if require_complete and not self.integrity.complete:
            self.close()
            raise TruncatedFileError(self.path, self.integrity.stop_offset,
                                     self.integrity.reason + "; run `lco recover` to salvage it")

    # -- properties ---------------------------------------------------------------------

    @property
    def integrity(self) -> Integrity:
        """How completely the file could be read (updated as corrupt chunks are skipped)."""
        base = self._integrity
        skipped = tuple(sorted(set(base.skipped_chunks) | set(self._skipped)))
        if skipped == base.skipped_chunks:
            return base
        reason = "; ".join(r for r in (base.reason, f"{len(skipped)} corrupt chunk(s) skipped "
                                       f"at byte offset(s) {list(skipped)}") if r)
        return Integrity(False, base.truncated, base.stop_offset, reason, base.file_size,
                         base.n_chunks - len(skipped), skipped)

    @property
    def metadata(self) -> FlightMetadata | None:
        """Flight metadata, if the recording has any."""
        return self._flight

    @property
    def groups(self) -> dict[str, GroupInfo]:
        """Channel groups by name."""
        return {
            g.name: GroupInfo(g.name, g.specs, g.rate_hz, g.n_blocks, g.n_samples,
                              g.t_start_ns if g.t_start_ns is not None else 0,
                              g.t_end_ns if g.t_end_ns is not None else 0)
            for g in self._groups.values()
        }

    @property
    def registry(self) -> ChannelRegistry:
        """A registry holding the specs of every channel in the recording."""
        return ChannelRegistry(s for g in self._groups.values() for s in g.specs)

    @property
    def events(self) -> list[Event]:
        """Every recorded event, in time order."""
        if self._events is None:
            cids = {cid for cid, ch in self._channels.items() if ch.topic == EVENT_TOPIC}
            evs = []
            for off, msg in self._iter_messages(cids, None, None):
                try:
                    evs.append(Event.from_json(msg.data))
                except (ValueError, KeyError, TypeError) as exc:
                    raise CorruptFileError(self.path, off, f"event message at t="
                                           f"{msg.log_time} ns is not valid: {exc!r}") from exc
            evs.sort(key=lambda e: e.t_ns)
            self._events = evs
        return list(self._events)

    # -- reading blocks -----------------------------------------------------------------

    def iter_blocks(self, groups: Sequence[str] | None = None,
                    channels: Sequence[str] | None = None,
                    start_ns: int | None = None, end_ns: int | None = None) -> Iterator[Block]:
        """Blocks in file order (in time order within each group).

        Parameters
        ----------
        groups : sequence of str, optional
            Only these groups (default all).
        channels : sequence of str, optional
            Only these channels; groups holding none of them are skipped.
        start_ns, end_ns : int, optional
            Only samples with ``start_ns <= t < end_ns``; blocks are cut at the bounds.
        """
        wanted = self._select_groups(groups, channels)
        cid_to_group = {g.cid: g for g in wanted}
        if not cid_to_group:
            return
        lookback = max(g.max_block_ns for g in wanted)
        lo = None if start_ns is None else start_ns - lookback
        names = {g.cid: tuple(s.name for s in g.specs) for g in wanted}
        for off, msg in self._iter_messages(set(cid_to_group), lo, end_ns):
            g = cid_to_group[msg.channel_id]
            self._decode_header(msg, g, off)
            block = codec.decode_block(msg.data, g.name, names[g.cid])
            if start_ns is not None or end_ns is not None:
                block = block.slice_time(start_ns, end_ns)
                if block is None:
                    continue
            if channels is not None:
                keep = tuple(c for c in channels if c in block.channels)
                if keep != block.channels:
                    block = block.select(keep)
            yield block

    def read_blocks(self, **selection) -> list[Block]:
        """:meth:`iter_blocks` as a list."""
        return list(self.iter_blocks(**selection))

    def to_dataframe(self, group: str, channels: Sequence[str] | None = None,
                     start_ns: int | None = None, end_ns: int | None = None) -> pd.DataFrame:
        """Samples of one group as a DataFrame.

        The index is ``t_ns`` (int64 ns). ``df.attrs`` holds ``group``, ``rate_hz``,
        ``units`` (column name to unit) and ``channels`` (list of channel-spec dicts).
        Gaps between blocks show as jumps in the index; NaN marks invalid samples.
        """
        if group not in self._groups:
            raise ValidationError(f"{self.path}: no channel group {group!r}; groups are "
                                  f"{sorted(self._groups)}")
        g = self._groups[group]
        all_names = [s.name for s in g.specs]
        names = all_names if channels is None else list(channels)
        specs = {s.name: s for s in g.specs}
        missing = [c for c in names if c not in specs]
        if missing:
            raise ValidationError(f"{self.path}: group {group!r} has no channel(s) {missing}; "
                                  f"it has {sorted(specs)}")
        # Decode payloads straight into arrays: building a Block per message would cost
        # more than the decoding itself.
        lo = None if start_ns is None else start_ns - g.max_block_ns
        heads, arrays = [], []
        # Copy each payload into one preallocated array as it is decoded, so the message
        # bytes are freed chunk by chunk instead of all being held until a final concatenate.
        out = None
        if start_ns is None and end_ns is None and g.n_samples > 0:
            out = np.empty((g.n_samples, len(all_names)), np.float32)
        filled = 0
        for off, msg in self._iter_messages({g.cid}, lo, end_ns):
            itemsize, _seq, t0, rate, n, m = self._decode_header(msg, g, off)
            arr = np.frombuffer(msg.data, dtype="<f4" if itemsize == 4 else "<f8",
                                count=n * m, offset=codec.HEADER_SIZE).reshape(n, m)
            heads.append((t0, rate, n))
            if out is not None and itemsize == 4 and filled + n <= len(out):
                out[filled:filled + n] = arr
                filled += n
            else:
                if out is not None:  # float64 data or an unexpected count: general path
                    arrays.append(out[:filled])
                    out = None
                arrays.append(arr)
        if heads:
            times = _block_times(heads)
            if out is not None and filled == len(out):
                data = out
            else:
                if out is not None:
                    arrays.insert(0, out[:filled])
                dtype = np.result_type(*[a.dtype for a in arrays])
                data = np.concatenate(arrays, dtype=dtype)
            if start_ns is not None or end_ns is not None:
                keep = np.ones(len(times), bool)
                if start_ns is not None:
                    keep &= times >= start_ns
                if end_ns is not None:
                    keep &= times < end_ns
                if not keep.all():
                    times, data = times[keep], data[keep]
            if names != all_names:
                data = data[:, [all_names.index(c) for c in names]]
            if len(times) > 1 and not np.all(times[1:] > times[:-1]):
                # A group recorded out of order (late packets): present it in time order.
                order = np.argsort(times, kind="stable")
                times, data = times[order], data[order]
        else:
            times = np.zeros(0, np.int64)
            data = np.zeros((0, len(names)), np.float32)
        df = pd.DataFrame(data, index=pd.Index(times, name="t_ns"), columns=names, copy=False)
        df.attrs["group"] = group
        df.attrs["rate_hz"] = g.rate_hz
        df.attrs["units"] = {c: specs[c].unit for c in names}
        df.attrs["channels"] = [specs[c].to_dict() for c in names]
        return df

    def to_dataframes(self, groups: Sequence[str] | None = None,
                      start_ns: int | None = None, end_ns: int | None = None
                      ) -> dict[str, pd.DataFrame]:
        """One DataFrame per group (see :meth:`to_dataframe`)."""
        names = list(self._groups) if groups is None else list(groups)
        return {g: self.to_dataframe(g, start_ns=start_ns, end_ns=end_ns) for g in names}

    def close(self) -> None:
        """Close the file."""
        self._file.close()

    def __enter__(self) -> "Recording":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return (f"Recording({self.path!r}, groups={sorted(self._groups)}, "
                f"complete={self.integrity.complete})")

    # -- internals ----------------------------------------------------------------------

    def _decode_header(self, msg: Message, g: _GroupAcc, offset: int):
        try:
            head = codec.decode_header(msg.data)
        except ValidationError as exc:
            raise CorruptFileError(self.path, offset, f"group {g.name!r}, message at "
                                   f"t={msg.log_time} ns: {exc}") from exc
        if head[5] != len(g.specs):
            raise CorruptFileError(self.path, offset, f"group {g.name!r}, message at "
                                   f"t={msg.log_time} ns has {head[5]} channels, the channel "
                                   f"metadata lists {len(g.specs)}")
        return head

    def _select_groups(self, groups, channels) -> list[_GroupAcc]:
        if groups is not None:
            unknown = [g for g in groups if g not in self._groups]
            if unknown:
                raise ValidationError(f"{self.path}: no channel group(s) {unknown}; groups are "
                                      f"{sorted(self._groups)}")
        sel = [g for g in self._groups.values() if groups is None or g.name in groups]
        if channels is not None:
            present = {s.name for g in sel for s in g.specs}
            missing = [c for c in channels if c not in present]
            if missing:
                raise ValidationError(f"{self.path}: no channel(s) {missing} in the selected "
                                      f"groups; channels are {sorted(present)}")
            sel = [g for g in sel if any(s.name in channels for s in g.specs)]
        return sel

    def _open_from_summary(self) -> bool:
        """Use the footer and summary of a complete file. False (scan instead) if there is
        none, or it fails its CRC, or it was not written by a closed McapRecorder."""
        size = self._size
        if size < 8 + 9 + 20 + 8:
            return False
        self._file.seek(size - 8 - 29)
        tail = self._file.read(29 + 8)
        if tail[-8:] != _MAGIC or tail[0] != Opcode.FOOTER:
            return False
        summary_start, _offsets_start, summary_crc = struct.unpack_from("<QQI", tail, 9)
        if not 8 < summary_start <= size - 37:
            return False
        if summary_crc:
            # The summary has no other protection: one flipped bit could hide a whole group.
            self._file.seek(summary_start)
            if zlib.crc32(self._file.read(size - 12 - summary_start)) != summary_crc:
                self._summary_note = "summary fails its CRC check; the file was read by scanning"
                return False
        self._file.seek(0)
        try:
            summary = make_reader(self._file).get_summary()
        except (McapError, struct.error, ValueError, UnicodeDecodeError, EOFError) as exc:
            self._summary_note = f"summary unreadable ({exc}); the file was read by scanning"
            return False
        if summary is None:
            return False
        index = None
        for mi in summary.metadata_indexes:
            if mi.name in (_META_INDEX, _META_FLIGHT):
                meta = self._read_metadata(mi.offset, mi.length, mi.name)
                if meta is None:
                    continue
                if mi.name == _META_INDEX:
                    index = meta
                else:
                    self._flight = self._parse_flight(meta, mi.offset)
        if index is None:
            return False  # not written by a closed McapRecorder: scan to count samples
        self._schemas = dict(summary.schemas)
        for ci in summary.chunk_indexes:
            if ci.chunk_start_offset < 8 or ci.chunk_start_offset + ci.chunk_length > size:
                raise CorruptFileError(self.path, ci.chunk_start_offset,
                                       f"chunk index points outside the file (length "
                                       f"{ci.chunk_length}); run `lco recover`")
            self._chunks.append(_ChunkRef(ci.chunk_start_offset, ci.chunk_length,
                                          ci.message_start_time, ci.message_end_time,
                                          frozenset(ci.message_index_offsets)))
        for ch in summary.channels.values():
            self._add_channel(ch, None)
        try:
            stats = json.loads(index.metadata["groups"])
            for name, st in stats.items():
                g = self._groups.get(name)
                if g is None:
                    continue
                g.n_blocks, g.n_samples = int(st["n_blocks"]), int(st["n_samples"])
                g.t_start_ns, g.t_end_ns = int(st["t_start_ns"]), int(st["t_end_ns"])
                g.max_block_ns = int(st["max_block_ns"])
        except (KeyError, TypeError, ValueError, AttributeError) as exc:
            raise CorruptFileError(self.path, None, f"metadata {_META_INDEX!r} is not valid "
                                   f"({exc!r}); run `lco recover`") from exc
        self._integrity = Integrity(True, False, None, "", size, len(self._chunks))
        return True

    def _read_metadata(self, offset: int, length: int, name: str) -> Metadata | None:
        """One metadata record by its index entry; None (noted) if it is damaged."""
        if offset < 8 or offset + length > self._size:
            self._summary_note = f"metadata {name!r} index points outside the file"
            return None
        self._file.seek(offset)
        raw = self._file.read(length)
        try:
            opcode, rec_len = struct.unpack_from("<BQ", raw)
            if opcode != Opcode.METADATA or rec_len + 9 != length:
                raise ValueError(f"opcode 0x{opcode:02x}, length {rec_len}")
            meta = Metadata.read(_stream(raw[9:]))
            _check_crc(meta)
        except (struct.error, ValueError, UnicodeDecodeError, McapError) as exc:
            if self._skip_corrupt:
                self._summary_note = f"metadata {name!r} at byte {offset} is damaged ({exc})"
                return None
            raise CorruptFileError(self.path, offset, f"metadata record {name!r} cannot be "
                                   f"parsed ({exc}); run `lco recover`") from exc
        return meta

    def _parse_flight(self, meta: Metadata, offset: int | None) -> FlightMetadata:
        try:
            return FlightMetadata.from_dict({k: v for k, v in meta.metadata.items()
                                             if k != _CRC_KEY})
        except ValidationError as exc:
            raise CorruptFileError(self.path, offset, f"flight metadata is not valid: {exc}"
                                   ) from exc

    def _open_by_scan(self) -> None:
        """Read every record in order, keeping what precedes the first damage."""
        f = self._file
        offset = 8
        stop_offset = None
        reason = ""
        truncated = False
        skipped: list[int] = []
        saw_footer = False
        in_summary = False
        while True:
            f.seek(offset)
            prefix = f.read(9)
            if len(prefix) == 0:
                truncated, stop_offset = True, offset
                reason = f"file ends at byte {offset} without an MCAP footer (truncated)"
                break
            if len(prefix) < 9:
                truncated, stop_offset = True, offset
                reason = f"file ends inside a record header at byte {offset} (truncated)"
                break
            opcode, length = struct.unpack("<BQ", prefix)
            if offset + 9 + length > self._size:
                truncated, stop_offset = True, offset
                reason = (f"record (opcode 0x{opcode:02x}) at byte {offset} needs {length} bytes, "
                          f"only {self._size - offset - 9} remain (truncated)")
                break
            body = f.read(length)
            if in_summary and opcode != Opcode.FOOTER:
                # Summary records repeat what the data section holds (and have no checksum
                # of their own when the summary CRC failed): the data section is the truth.
                offset += 9 + length
                continue
            try:
                if opcode == Opcode.DATA_END:
                    in_summary = True
                elif opcode == Opcode.CHUNK:
                    if not self._scan_chunk(offset, body):
                        skipped.append(offset)
                elif opcode == Opcode.SCHEMA:
                    s = Schema.read(_stream(body))
                    self._schemas[s.id] = s
                elif opcode == Opcode.CHANNEL:
                    self._add_channel(Channel.read(_stream(body)), offset)
                elif opcode == Opcode.METADATA:
                    m = Metadata.read(_stream(body))
                    if m.name == _META_FLIGHT:
                        try:
                            _check_crc(m)
                            self._flight = self._parse_flight(m, offset)
                        except ValueError as exc:
                            if not self._skip_corrupt:
                                raise CorruptFileError(self.path, offset, str(exc)) from exc
                            self._summary_note = f"flight metadata at byte {offset} is damaged"
                elif opcode == Opcode.MESSAGE:
                    raise CorruptFileError(self.path, offset, "un-chunked message records are "
                                           "not supported in lco recordings")
                elif opcode == Opcode.FOOTER:
                    saw_footer = True
                    f.seek(offset + 9 + length)
                    if f.read(8) != _MAGIC:
                        truncated, stop_offset = True, offset + 9 + length
                        reason = (f"file ends inside the closing magic at byte "
                                  f"{offset + 9 + length} (truncated after the footer)")
                    break
            except (struct.error, UnicodeDecodeError, McapError) as exc:
                raise CorruptFileError(self.path, offset,
                                       f"record with opcode 0x{opcode:02x} cannot be parsed: {exc}"
                                       ) from exc
            offset += 9 + length
        note = self._summary_note
        if saw_footer and not truncated:
            # Complete file that was not closed by McapRecorder (e.g. written by another
            # tool), or whose summary was damaged.
            reason = "; ".join(r for r in (note, f"{len(skipped)} corrupt chunk(s) skipped"
                                           if skipped else "") if r)
            self._integrity = Integrity(not skipped and not note, False, None, reason,
                                        self._size, len(self._chunks), tuple(skipped))
        else:
            if note:
                reason += f"; {note}"
            if skipped:
                reason += f"; {len(skipped)} corrupt chunk(s) skipped"
            self._integrity = Integrity(False, truncated, stop_offset, reason, self._size,
                                       len(self._chunks), tuple(skipped))

    def _scan_chunk(self, offset: int, body: bytes) -> bool:
        try:
            records = _chunk_records(self.path, offset, body)
        except CorruptFileError:
            if self._skip_corrupt:
                return False
            raise
        cids = set()
        t_lo, t_hi = None, None
        for r in records:
            if isinstance(r, Schema):
                self._schemas[r.id] = r
            elif isinstance(r, Channel):
                self._add_channel(r, offset)
            elif isinstance(r, Message):
                cids.add(r.channel_id)
                t_lo = r.log_time if t_lo is None else min(t_lo, r.log_time)
                t_hi = r.log_time if t_hi is None else max(t_hi, r.log_time)
                g = self._group_of_cid(r.channel_id)
                if g is not None:
                    try:
                        _, _, t0, rate, n, _ = codec.decode_header(r.data)
                    except ValidationError as exc:
                        raise CorruptFileError(self.path, offset, f"group {g.name!r}: {exc}"
                                               ) from exc
                    dur = int(round(n * 1e9 / rate))
                    g.n_blocks += 1
                    g.n_samples += n
                    g.t_start_ns = t0 if g.t_start_ns is None else min(g.t_start_ns, t0)
                    g.t_end_ns = t0 + dur if g.t_end_ns is None else max(g.t_end_ns, t0 + dur)
                    g.max_block_ns = max(g.max_block_ns, dur)
        self._chunks.append(_ChunkRef(offset, 9 + len(body), t_lo or 0, t_hi or 0,
                                      frozenset(cids)))
        return True

    def _group_of_cid(self, cid: int) -> _GroupAcc | None:
        ch = self._channels.get(cid)
        if ch is None or not ch.topic.startswith(BLOCK_TOPIC_PREFIX):
            return None
        return self._groups.get(ch.metadata.get("lco.group", ""))

    def _add_channel(self, ch: Channel, offset: int | None) -> None:
        self._channels[ch.id] = ch
        if not ch.topic.startswith(BLOCK_TOPIC_PREFIX) or ch.message_encoding != codec.ENCODING:
            return
        try:
            specs = tuple(ChannelSpec.from_dict(d) for d in json.loads(ch.metadata["lco.channels"]))
            name = ch.metadata["lco.group"]
            rate = float(ch.metadata.get("lco.rate_hz", "nan"))
        except (KeyError, TypeError, ValueError, ValidationError) as exc:
            raise CorruptFileError(self.path, offset, f"channel {ch.topic!r} has invalid lco "
                                   f"metadata: {exc!r}") from exc
        if name not in self._groups:
            self._groups[name] = _GroupAcc(ch.id, name, specs, rate)
        elif self._groups[name].cid != ch.id or self._groups[name].specs != specs:
            raise CorruptFileError(self.path, offset, f"channel {ch.topic!r} is defined twice "
                                   "with different ids or channels")

    def _iter_messages(self, cids: set[int], start_ns: int | None, end_ns: int | None
                       ) -> Iterator[tuple[int, Message]]:
        """``(chunk offset, message)`` of the wanted channels, in file order."""
        for ref in self._chunks:
            if not (ref.channel_ids & cids):
                continue
            if start_ns is not None and ref.end_ns < start_ns:
                continue
            if end_ns is not None and ref.start_ns >= end_ns:
                continue
            self._file.seek(ref.offset)
            raw = self._file.read(ref.length)
            if len(raw) != ref.length:
                raise TruncatedFileError(self.path, ref.offset, "file shrank while reading")
            try:
                records = _chunk_records(self.path, ref.offset, raw[9:])
            except CorruptFileError:
                if self._skip_corrupt:
                    if ref.offset not in self._skipped:
                        self._skipped.append(ref.offset)
                    continue
                raise
            for r in records:
                if isinstance(r, Message) and r.channel_id in cids:
                    if start_ns is not None and r.log_time < start_ns:
                        continue
                    if end_ns is not None and r.log_time >= end_ns:
                        continue
                    yield ref.offset, r


def _block_times(heads: list[tuple[int, float, int]]) -> np.ndarray:
    """Sample times of consecutive blocks ``(t0_ns, rate_hz, n_samples)``, as
    :func:`sample_times_ns` per block, vectorised when the rate does not change."""
    rates = {h[1] for h in heads}
    if len(rates) != 1:
        return np.concatenate([sample_times_ns(t0, r, n) for t0, r, n in heads])
    period = 1e9 / rates.pop()
    counts = np.array([h[2] for h in heads], np.int64)
    starts = np.repeat(np.array([h[0] for h in heads], np.int64), counts)
    first = np.repeat(np.cumsum(counts) - counts, counts)
    within = np.arange(int(counts.sum()), dtype=np.int64) - first
    return starts + np.round(within * period).astype(np.int64)


_CRC_KEY = "lco.crc32"


def _with_crc(data: dict[str, str]) -> dict[str, str]:
    """Metadata records have no checksum in MCAP: carry one as an extra key."""
    body = json.dumps(data, sort_keys=True, ensure_ascii=False).encode()
    return {**data, _CRC_KEY: f"{zlib.crc32(body):08x}"}


def _check_crc(meta: Metadata) -> None:
    """Raise ValueError if one of our metadata records (written with :func:`_with_crc`) was
    altered."""
    data = dict(meta.metadata)
    crc = data.pop(_CRC_KEY, None)
    if crc is None:
        # Our record names always carry the key; its absence means a damaged record.
        raise ValueError(f"metadata record {meta.name!r} has no {_CRC_KEY!r} key (damaged)")
    body = json.dumps(data, sort_keys=True, ensure_ascii=False).encode()
    if f"{zlib.crc32(body):08x}" != crc:
        raise ValueError(f"metadata record {meta.name!r} fails its CRC check")


def _stream(body: bytes) -> ReadDataStream:
    return ReadDataStream(io.BytesIO(body))


def _chunk_records(path: str, offset: int, body: bytes) -> list:
    """Decompressed, CRC-checked records of the chunk whose record starts at ``offset``."""
    try:
        chunk = Chunk.read(_stream(body))
        return breakup_chunk(chunk, validate_crc=True)
    except CRCValidationError as exc:
        raise CorruptFileError(path, offset, f"chunk fails its CRC check ({exc})") from exc
    except (struct.error, McapError, UnicodeDecodeError, ValueError, zlib.error, ZstdError,
            RuntimeError) as exc:
        # lz4.frame reports bad frames as RuntimeError.
        raise CorruptFileError(path, offset, f"chunk cannot be decoded: {exc}") from exc


# --------------------------------------------------------------------------------------
# Recovery
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class RecoveryReport:
    """What :func:`recover` salvaged."""

    source: str
    output: str
    integrity: Integrity
    n_blocks: int
    n_events: int
    samples_by_group: dict[str, int] = field(default_factory=dict)
    t_end_ns_by_group: dict[str, int] = field(default_factory=dict)

    def __str__(self) -> str:
        lines = [f"recovered {self.n_blocks} blocks and {self.n_events} events from "
                 f"{self.source} into {self.output}"]
        if not self.integrity.complete:
            lines.append(f"  source was incomplete: {self.integrity.reason}")
        for g, n in self.samples_by_group.items():
            lines.append(f"  group {g}: {n} samples, up to t={self.t_end_ns_by_group[g] / 1e9:.3f} s")
        return "\n".join(lines)


def recover(source: str | os.PathLike, output: str | os.PathLike) -> RecoveryReport:
    """Write a clean, complete recording from whatever of ``source`` is readable.

    Every complete chunk before a truncation is kept; corrupt chunks are skipped and
    reported. The output is written atomically.

    Raises
    ------
    NotMcapError, RecordingError
        When nothing can be read, or nothing is left to recover (no block and no event):
        no empty output is written.
    """
    rec = Recording(source, skip_corrupt=True)
    try:
        if next(iter(rec.iter_blocks()), None) is None and not rec.events:
            why = rec.integrity.reason if not rec.integrity.complete else "it holds no data"
            raise RecordingError(str(source), None, f"nothing to recover: {why}; no output "
                                 f"written")
    except BaseException:
        rec.close()
        raise
    samples: dict[str, int] = {}
    t_end: dict[str, int] = {}
    n_blocks = 0

    def counted(blocks: Iterable[Block]) -> Iterator[Block]:
        nonlocal n_blocks
        for b in blocks:
            n_blocks += 1
            samples[b.group] = samples.get(b.group, 0) + b.n_samples
            t_end[b.group] = max(t_end.get(b.group, 0), b.end_ns)
            yield b

    try:
        events = rec.events
        write_recording(output, counted(rec.iter_blocks()), events=events,
                        registry=rec.registry, metadata=rec.metadata)
        return RecoveryReport(str(source), str(output), rec.integrity, n_blocks, len(events),
                              samples, t_end)
    finally:
        rec.close()
