"""Write a run log: one MCAP topic per stream, protobuf schemas inside the file.

File layout (what :class:`LogWriter` produces)::

    magic, Header(profile="", library="umsnn_mj/<version>")
    Metadata "config"   {"json": json.dumps(config, sort_keys=True)}    at open
    Attachment*         (name -> bytes, e.g. the MJCF), log/create time 0, at open
    Chunk* (lz4)        first one holds the 7 Schema + Channel records (ids 1..7 in
                        TOPICS order); then Message records, step by step, topic by
                        topic; each chunk followed by its MessageIndex records
    Metadata "status"   {"json": ...} from finish(); {"finished": false} from close()
    DataEnd, summary (schemas, channels, statistics, chunk/attachment/metadata
    indexes, summary offsets), Footer, magic

Every message: ``log_time == publish_time == round(t * 1e9)`` (simulated ns),
``sequence`` = the message's index on its channel. Nothing depends on the wall
clock, so the same inputs give the same bytes.

Two interchangeable containers write those bytes:

* ``backend="numpy"`` (default): builds every Message record of a block of steps
  as one numpy structured array (the record headers and protobuf tags are
  constants; see :mod:`umsnn_mj.log.proto`) and cuts/compresses/indexes chunks
  with whole-array operations; about 1.5 us per control step (7 messages, lz4).
* ``backend="mcap"``: the ``mcap`` package's own :class:`mcap.writer.Writer`, one
  ``add_message`` per message; 25-40 us per step. The plain reference path: the
  tests check that both produce identical files.

The file is written as ``path + ".partial"`` and renamed to ``path`` only by
:meth:`LogWriter.finish` or :meth:`LogWriter.close`, so a killed process leaves a
``.partial`` (readable with ``complete=False``), never a file named like a good log.
"""

from __future__ import annotations

import errno
import functools
import json
import math
import os
import queue
import struct
import threading
import zlib
from collections.abc import Mapping
from typing import Any

import numba
import numpy as np
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

from umsnn_mj import __version__
from umsnn_mj.errors import ConfigError
from umsnn_mj.log import proto
from umsnn_mj.log.schema import TOPICS

try:  # a dependency of mcap; fall back to no compression without it
    import lz4.frame as _lz4
except ImportError:  # pragma: no cover - depends on the environment
    _lz4 = None

MAGIC = b"\x89MCAP0\r\n"
LIBRARY = f"umsnn_mj/{__version__}"
PARTIAL_SUFFIX = ".partial"
CONFIG_METADATA = "config"
STATUS_METADATA = "status"
JSON_KEY = "json"  # metadata records hold one key: the JSON text of the dict
DEFAULT_CHUNK_SIZE = 1024 * 1024  # uncompressed bytes, as the mcap Writer's default
_MESSAGE_HEADER = 22  # channel_id u16, sequence u32, log_time u64, publish_time u64
_MEDIA_TYPES = {
    ".xml": "application/xml",
    ".json": "application/json",
    ".txt": "text/plain",
    ".yaml": "application/yaml",
    ".csv": "text/csv",
}


def default_compression() -> str:
    """``"lz4"`` when the lz4 package is importable (mcap depends on it), else ``""``."""
    return "lz4" if _lz4 is not None else ""


# ---------------------------------------------------------------------------- JSON


def to_json(value: Any, *, what: str, nonfinite: str = "reject") -> str:
    """JSON text (sorted keys) of a dict of plain values; numpy scalars/arrays allowed.

    ``nonfinite="reject"`` raises :class:`ConfigError` on NaN/Inf (not valid JSON);
    ``"string"`` writes them as the strings ``"nan"``, ``"inf"``, ``"-inf"``.
    """
    return json.dumps(_plain(value, what, nonfinite), sort_keys=True, allow_nan=False)


def _plain(v: Any, where: str, nonfinite: str) -> Any:
    if isinstance(v, np.ndarray):
        return [_plain(x, f"{where}[{i}]", nonfinite) for i, x in enumerate(v.tolist())]
    if isinstance(v, np.generic):
        v = v.item()
    if v is None or isinstance(v, (bool, int, str)):
        return v
    if isinstance(v, float):
        if math.isfinite(v):
            return v
        if nonfinite == "string":
            return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
        raise ConfigError(f"{where} is {v}: NaN/Inf are not valid JSON; use a finite value or null")
    if isinstance(v, Mapping):
        out = {}
        for k, x in v.items():
            if not isinstance(k, str):
                raise ConfigError(f"{where}: key {k!r} is not a string (JSON keys are strings)")
            out[k] = _plain(x, f"{where}[{k!r}]", nonfinite)
        return out
    if isinstance(v, (list, tuple)):
        return [_plain(x, f"{where}[{i}]", nonfinite) for i, x in enumerate(v)]
    raise ConfigError(f"{where} is a {type(v).__name__}, not JSON-serializable; use dict/list/str/number")


# ---------------------------------------------------------------------------- compiled encoder


@numba.njit(cache=True, nogil=True)
def _fill_records(rows, template, src, dst, nbytes, lt_off, seq_off, seq0, out):
    """Every Message record of ``rows`` (one step per row, column 0 = t) into ``out``: the
    step's template bytes, per topic its sequence number and log/publish time, then each run
    of doubles: ``nbytes[j]`` bytes from byte ``src[j]`` of the row to byte ``dst[j]`` of the
    step's records. Without the GIL."""
    n = rows.shape[0]
    size = template.shape[0]
    rb = rows.view(np.uint8)  # (n, 8 W): the rows' bytes
    for i in range(n):
        base = i * size
        for b in range(size):
            out[base + b] = template[b]
        lt = np.uint64(np.rint(rows[i, 0] * 1e9))
        for m in range(len(lt_off)):
            o = base + lt_off[m]
            for b in range(8):
                byte = np.uint8((lt >> np.uint64(8 * b)) & np.uint64(0xFF))
                out[o + b] = byte
                out[o + 8 + b] = byte
            seq = (seq0[m] + i) & 0xFFFFFFFF
            o = base + seq_off[m]
            for b in range(4):
                out[o + b] = np.uint8((seq >> (8 * b)) & 0xFF)
        for j in range(len(src)):
            o = base + dst[j]
            s0 = src[j]
            for b in range(nbytes[j]):
                out[o + b] = rb[i, s0 + b]


# ---------------------------------------------------------------------------- containers


def _record(rec) -> bytes:
    b = RecordBuilder()
    rec.write(b)
    return b.end()


def _channels_by_first_message(channel: np.ndarray) -> tuple[list[int], list[int], np.ndarray]:
    """Channel ids in the order of their first message, their message counts, and each
    message's rank of its channel in that order (uint8, for a radix argsort)."""
    counts = np.bincount(channel)
    present = np.flatnonzero(counts)
    first = [int(np.argmax(channel == c)) for c in present]
    ids = [int(c) for _, c in sorted(zip(first, present))]
    lut = np.zeros(len(counts), dtype=np.uint8)
    lut[ids] = np.arange(len(ids), dtype=np.uint8)
    return ids, [int(counts[c]) for c in ids], lut[channel]


class _File:
    """An unbuffered file that knows its position: every record reaches the OS at once, so
    after a failed write (a full disk, a file size limit) the file can be cut back to the
    end of the last whole record."""

    def __init__(self, path: str):
        self._f = open(path, "wb", buffering=0)
        self.pos = 0

    def write(self, data) -> None:
        view = memoryview(data).cast("B")
        while len(view):
            n = self._f.write(view)
            if not n:  # a short write of nothing: the OS has no room
                raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
            self.pos += n
            view = view[n:]

    def tell(self) -> int:
        return self.pos

    def truncate(self, size: int) -> None:
        os.ftruncate(self._f.fileno(), size)
        os.lseek(self._f.fileno(), size, os.SEEK_SET)
        self.pos = size

    def flush(self) -> None:
        pass

    def fileno(self) -> int:
        return self._f.fileno()

    def close(self) -> None:
        self._f.close()


class _NumpyContainer:
    """MCAP writer that takes Message records as whole numpy byte blocks.

    Mirrors :class:`mcap.writer.Writer` (chunked, all indexes, statistics, summary
    offsets, summary CRC, no data-section CRC) decision for decision, so both give
    the same bytes; only the per-message Python work is replaced by array operations.

    A write that fails (``OSError``: no space, file too large) marks the container
    ``failed``; :meth:`recover` then cuts the file back to the end of the last whole
    chunk (``good_end``), whose messages the statistics and indexes describe, so a
    summary can still be written after it.
    """

    def __init__(self, stream: _File, *, compression: str, chunk_size: int):
        self._s = stream
        self.good_end = 0  # file offset after the last whole record group (chunk + indexes)
        self.failed: BaseException | None = None
        self._compression = compression
        self._chunk_size = chunk_size
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._pieces: list = []  # record bytes in the open chunk, in order (Schema, Channel, Message)
        self._index: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # (channel, log_time, offset)
        self._count = 0  # bytes in the open chunk
        self._nmsg = 0
        self._chunk_indexes: list[ChunkIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self._metadata_indexes: list[MetadataIndex] = []
        self._stats = Statistics(
            attachment_count=0,
            channel_count=0,
            channel_message_counts={},
            chunk_count=0,
            message_count=0,
            metadata_count=0,
            message_start_time=0,
            message_end_time=0,
            schema_count=0,
        )

    def _write(self, data) -> None:
        try:
            self._s.write(data)
        except OSError as exc:
            self.failed = exc
            raise

    def start(self, library: str) -> None:
        self._write(MAGIC + _record(Header(profile="", library=library)))
        self.good_end = self._s.tell()

    def register(
        self,
        topic: str,
        schema_name: str,
        schema_data: bytes,
        schema_encoding: str = proto.SCHEMA_ENCODING,
        message_encoding: str = proto.MESSAGE_ENCODING,
    ) -> int:
        sid = len(self._schemas) + 1
        schema = Schema(id=sid, name=schema_name, encoding=schema_encoding, data=schema_data)
        self._schemas[sid] = schema
        self._stats.schema_count += 1
        cid = len(self._channels) + 1
        channel = Channel(id=cid, topic=topic, message_encoding=message_encoding, schema_id=sid, metadata={})
        self._channels[cid] = channel
        self._stats.channel_count += 1
        # as the mcap Writer: both records go into the open chunk, in order, and may close it
        for rec in (_record(schema), _record(channel)):
            self._pieces.append(rec)
            self._count += len(rec)
            if self._count > self._chunk_size:
                self._finalize_chunk()
        return cid

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        rec = _record(Metadata(name=name, metadata=data))
        offset = self._s.tell()
        self._write(rec)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(rec), name=name))
        self._stats.metadata_count += 1
        self.good_end = self._s.tell()

    def add_attachment(self, name: str, media_type: str, data: bytes) -> None:
        att = Attachment(create_time=0, log_time=0, name=name, media_type=media_type, data=data)
        rec = _record(att)
        offset = self._s.tell()
        self._write(rec)
        self._attachment_indexes.append(
            AttachmentIndex(
                offset=offset,
                length=len(rec),
                create_time=0,
                log_time=0,
                data_size=len(data),
                name=name,
                media_type=media_type,
            )
        )
        self._stats.attachment_count += 1
        self.good_end = self._s.tell()

    def add_records(self, raw: np.ndarray, channel: np.ndarray, log_time: np.ndarray, size: np.ndarray) -> None:
        """Append Message records: ``raw`` their bytes back to back (uint8), one entry
        per message in ``channel``, ``log_time`` (uint64) and ``size`` (record bytes)."""
        n = len(size)
        if n == 0:
            return
        if self.failed is not None:
            raise self.failed
        ends = np.cumsum(size, dtype=np.int64)
        starts = ends - size
        i = 0
        while i < n:
            base = int(starts[i])
            # The mcap Writer closes a chunk right after the message that takes it past
            # chunk_size bytes: find that message k (first with count + bytes > limit).
            k = int(np.searchsorted(ends, self._chunk_size - self._count + base, side="right"))
            j = k + 1 if k < n else n
            stop = int(ends[j - 1])
            self._pieces.append(raw[base:stop])
            self._index.append((channel[i:j], log_time[i:j], starts[i:j] - base + self._count))
            self._count += stop - base
            self._nmsg += j - i
            if k < n:
                self._finalize_chunk()
            i = j

    def _finalize_chunk(self) -> None:
        if self._nmsg == 0:
            return
        pieces = list(self._pieces)
        size = self._count
        crc = 0
        for piece in pieces:
            crc = zlib.crc32(piece, crc)
        if self._compression == "lz4":
            pieces = [_lz4.compress(b"".join(pieces))]
        stored = sum(len(p) for p in pieces)
        channel = np.concatenate([c for c, _, _ in self._index])
        log_time = np.concatenate([t for _, t, _ in self._index])
        offset = np.concatenate([o for _, _, o in self._index])
        start_time, end_time = int(log_time.min()), int(log_time.max())
        ids, counts, rank = _channels_by_first_message(channel)
        # Chunk record (as mcap.records.Chunk.write), written without joining the data.
        comp = self._compression.encode()
        body = 8 + 8 + 8 + 4 + 4 + len(comp) + 8 + stored
        head = struct.pack("<BQQQQI", Opcode.CHUNK, body, start_time, end_time, size, crc)
        head += struct.pack("<I", len(comp)) + comp + struct.pack("<Q", stored)
        chunk_start = self._s.tell()
        self._write(head)
        for piece in pieces:
            self._write(piece)
        chunk_length = 9 + body
        # MessageIndex records, channels in order of their first message in the chunk.
        order = np.argsort(rank, kind="stable")  # radix sort of small ints: messages by channel
        entries = np.empty(len(order), dtype=[("t", "<u8"), ("o", "<u8")])
        entries["t"] = log_time[order]
        entries["o"] = offset[order]
        index_start = chunk_start + chunk_length
        offsets: dict[int, int] = {}
        parts, pos, k = [], 0, 0
        for cid, m in zip(ids, counts):
            offsets[cid] = index_start + pos
            parts += [struct.pack("<BQHI", Opcode.MESSAGE_INDEX, 6 + 16 * m, cid, 16 * m), entries[k : k + m].tobytes()]
            pos += 15 + 16 * m
            k += m
        self._write(b"".join(parts))  # unbuffered: a killed process keeps every finished chunk
        self.good_end = self._s.tell()
        st = self._stats  # statistics count whole chunks only (what the file holds)
        st.message_start_time = start_time if st.message_count == 0 else min(start_time, st.message_start_time)
        st.message_end_time = max(end_time, st.message_end_time)
        st.message_count += len(channel)
        for cid, count in zip(ids, counts):  # dict order = order of each channel's first message
            st.channel_message_counts[cid] = st.channel_message_counts.get(cid, 0) + count
        self._chunk_indexes.append(
            ChunkIndex(
                message_start_time=start_time,
                message_end_time=end_time,
                chunk_start_offset=chunk_start,
                chunk_length=chunk_length,
                message_index_offsets=offsets,
                message_index_length=pos,
                compression=self._compression,
                compressed_size=stored,
                uncompressed_size=size,
            )
        )
        self._stats.chunk_count += 1
        self._pieces, self._index, self._count, self._nmsg = [], [], 0, 0

    def recover(self) -> None:
        """After a failed write: cut the file back to the last whole chunk, drop the open one
        (the summary still lists every schema and channel)."""
        self._s.truncate(self.good_end)
        self._pieces, self._index, self._count, self._nmsg = [], [], 0, 0
        self.failed = None

    def finish(self) -> None:
        self._finalize_chunk()
        self._write(_record(DataEnd(data_section_crc=0)))
        summary_start = self._s.tell()
        b = RecordBuilder()
        groups: list[SummaryOffset] = []

        def group(opcode, records):
            start = b.count
            for r in records:
                r.write(b)
            groups.append(
                SummaryOffset(group_opcode=opcode, group_start=summary_start + start, group_length=b.count - start)
            )

        group(Opcode.SCHEMA, self._schemas.values())
        group(Opcode.CHANNEL, self._channels.values())
        group(Opcode.STATISTICS, [self._stats])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.ATTACHMENT_INDEX, self._attachment_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + b.count
        for g in groups:
            g.write(b)
        summary = b.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, offset_start), crc)
        self._write(
            summary
            + _record(Footer(summary_start=summary_start, summary_offset_start=offset_start, summary_crc=crc))
            + MAGIC
        )


class _McapWriterContainer:
    """The same file through :class:`mcap.writer.Writer`, one ``add_message`` per message."""

    def __init__(self, stream, *, compression: str, chunk_size: int):
        from mcap.writer import CompressionType, Writer

        kind = {"lz4": CompressionType.LZ4, "": CompressionType.NONE, "zstd": CompressionType.ZSTD}
        self._w = Writer(stream, chunk_size=chunk_size, compression=kind[compression])

    def start(self, library: str) -> None:
        self._w.start(profile="", library=library)

    def register(
        self,
        topic: str,
        schema_name: str,
        schema_data: bytes,
        schema_encoding: str = proto.SCHEMA_ENCODING,
        message_encoding: str = proto.MESSAGE_ENCODING,
    ) -> int:
        sid = self._w.register_schema(name=schema_name, encoding=schema_encoding, data=schema_data)
        return self._w.register_channel(topic=topic, message_encoding=message_encoding, schema_id=sid)

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._w.add_metadata(name, data)

    def add_attachment(self, name: str, media_type: str, data: bytes) -> None:
        self._w.add_attachment(create_time=0, log_time=0, name=name, media_type=media_type, data=data)

    def add_messages(self, messages) -> None:
        """``messages``: iterable of (channel_id, log_time, data, sequence)."""
        add = self._w.add_message
        for cid, lt, data, seq in messages:
            add(cid, lt, data, lt, seq)

    def finish(self) -> None:
        self._w.finish()


# ---------------------------------------------------------------------------- writer


class LogWriter:
    """Writes one run's MCAP log. Use as a context manager, or call finish()/close().

    Args:
      path: the log's final name (``.mcap``); written as ``path + ".partial"`` until
        :meth:`finish` / :meth:`close` rename it.
      n_alpha: length of the ``"alpha"`` vectors (5 manipulator, 4 cart), 1..15.
      config: the resolved config, JSON-serializable, no NaN/Inf (ConfigError).
        Stored as metadata ``config`` = ``{"json": json.dumps(config, sort_keys=True)}``.
      attachments: name -> bytes (e.g. ``{"manipulator.xml": mjcf_bytes}``).
      compression: ``"lz4"`` (default when available) or ``""``.
      chunk_size: uncompressed bytes per chunk (a killed run loses at most one chunk).
      backend: ``"numpy"`` (fast) or ``"mcap"`` (the mcap package's Writer); same bytes.

    Status metadata: :meth:`finish` writes ``{"finished": True, **status}`` (a status
    may say ``"finished": False`` itself, e.g. a run stopped early); :meth:`close`
    without finish writes ``{"finished": False}`` (and the exception, when leaving a
    ``with`` block by one). NaN/Inf in status become strings.

    Besides the fixed topics, :meth:`add_channel` registers any channel (e.g. Foxglove's
    scene schemas) and :meth:`write_messages` writes its messages.

    A failed write (no space left, file size limit): the error propagates from the
    write call and later calls raise it again; :meth:`finish` / :meth:`close` then cut
    the file back to its last whole chunk and still write the summary after it
    (:attr:`summary_written` says whether that worked; if not, the file is the data
    up to the last whole chunk, readable by ``read_log`` as incomplete).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        *,
        n_alpha: int,
        config: Mapping,
        attachments: Mapping[str, bytes] | None = None,
        compression: str | None = None,
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        backend: str = "numpy",
    ):
        if isinstance(n_alpha, bool) or not isinstance(n_alpha, (int, np.integer)) or not 1 <= n_alpha <= 15:
            raise ValueError(f"n_alpha must be an integer in 1..15, got {n_alpha!r}")
        if not isinstance(config, Mapping):
            raise ConfigError(f"config must be a dict, got {type(config).__name__}")
        config_json = to_json(config, what="config")
        compression = default_compression() if compression is None else compression
        if compression not in ("lz4", ""):
            raise ValueError(f"compression must be 'lz4' or '', got {compression!r}")
        if compression == "lz4" and _lz4 is None:
            raise ValueError("compression 'lz4' needs the lz4 package; pass compression=''")
        if backend not in ("numpy", "mcap"):
            raise ValueError(f"backend must be 'numpy' or 'mcap', got {backend!r}")
        if not isinstance(chunk_size, int) or chunk_size < 1:
            raise ValueError(f"chunk_size must be a positive int, got {chunk_size!r}")
        attachments = dict(attachments or {})
        for name, data in attachments.items():
            if not isinstance(name, str) or not isinstance(data, (bytes, bytearray, memoryview)):
                raise ValueError(f"attachment {name!r}: need a str name and bytes data")

        self.path = os.fspath(path)
        self.partial_path = self.path + PARTIAL_SUFFIX
        self.n_alpha = int(n_alpha)
        self.backend = backend
        self._codecs = {topic: proto.TopicCodec(topic, self.n_alpha) for topic in TOPICS}
        self._seq = dict.fromkeys(TOPICS, 0)
        self._rows: dict[tuple[str, ...], tuple[np.dtype, np.ndarray]] = {}
        self.n_messages = dict.fromkeys(TOPICS, 0)
        self._closed = False

        self._stream = _File(self.partial_path) if backend == "numpy" else open(self.partial_path, "wb")
        self._extra_seq: dict[str, int] = {}
        self.summary_written = False
        try:
            cls = _NumpyContainer if backend == "numpy" else _McapWriterContainer
            self._c = cls(self._stream, compression=compression, chunk_size=chunk_size)
            self._c.start(LIBRARY)
            self._cid = {
                topic: self._c.register(topic, proto.message_name(topic), proto.file_descriptor_set(topic))
                for topic in TOPICS
            }
            self._c.add_metadata(CONFIG_METADATA, {JSON_KEY: config_json})
            for name, data in attachments.items():
                self.add_attachment(name, bytes(data))
        except BaseException:
            self._stream.close()
            os.remove(self.partial_path)
            raise

    # -- writing

    def add_attachment(self, name: str, data: bytes, media_type: str | None = None) -> None:
        """Attach a file (e.g. the MJCF, metrics.json); media type from the extension."""
        self._check_open()
        if media_type is None:
            media_type = _MEDIA_TYPES.get(os.path.splitext(name)[1].lower(), "application/octet-stream")
        self._c.add_attachment(name, media_type, bytes(data))

    def add_channel(
        self,
        topic: str,
        *,
        schema_name: str,
        schema_data: bytes,
        schema_encoding: str = "protobuf",
        message_encoding: str = "protobuf",
    ) -> int:
        """Register a channel beyond the fixed topics; returns its id."""
        self._check_open()
        if topic in self._cid:
            raise ValueError(f"channel {topic!r} is already registered")
        cid = self._c.register(topic, schema_name, bytes(schema_data), schema_encoding, message_encoding)
        self._cid[topic] = cid
        self._extra_seq[topic] = 0
        return cid

    def write_messages(self, topic: str, log_time: np.ndarray, payloads) -> None:
        """Messages of a channel added with :meth:`add_channel`: ``log_time`` (N,) integer ns,
        ``payloads`` N byte strings (already encoded in the channel's message encoding)."""
        self._check_open()
        if topic not in self._extra_seq:
            raise ValueError(f"unknown channel {topic!r}: register it with add_channel first")
        lt = np.asarray(log_time, dtype=np.uint64).reshape(-1)
        payloads = [bytes(p) for p in payloads]
        if len(payloads) != len(lt):
            raise ValueError(f"{topic}: {len(lt)} log times but {len(payloads)} payloads")
        if not len(lt):
            return
        cid, seq0 = self._cid[topic], self._extra_seq[topic]
        if self.backend == "numpy":
            head = struct.Struct("<BQHIQQ")
            parts = []
            for i, (t, data) in enumerate(zip(lt.tolist(), payloads)):
                parts.append(head.pack(Opcode.MESSAGE, _MESSAGE_HEADER + len(data), cid, (seq0 + i) & 0xFFFFFFFF, t, t))
                parts.append(data)
            raw = np.frombuffer(b"".join(parts), dtype=np.uint8)
            size = np.array([9 + _MESSAGE_HEADER + len(d) for d in payloads], dtype=np.int64)
            self._c.add_records(raw, np.full(len(lt), cid, dtype=np.uint16), lt, size)
        else:
            self._c.add_messages(
                (cid, t, d, (seq0 + i) & 0xFFFFFFFF) for i, (t, d) in enumerate(zip(lt.tolist(), payloads))
            )
        self._extra_seq[topic] += len(lt)

    def write_steps(self, t: np.ndarray, data: Mapping[str, Mapping[str, np.ndarray]]) -> None:
        """Write N control steps: ``t`` (N,) seconds; ``data[topic][field]`` (N,) or (N, k).

        Any subset of the topics; each given topic needs all its fields. Within the
        file the messages go step by step, topic by topic (TOPICS order). Call with
        many steps at once (a few hundred or more): the cost per call is ~100 us.
        """
        self._check_open()
        t, log_time, values = self._validate(t, data)
        topics = tuple(topic for topic in TOPICS if topic in values)
        if len(t) == 0 or not topics:
            return
        if self.backend == "numpy":
            self._write_numpy(topics, t, log_time, values)
        else:
            self._write_mcap(topics, t, log_time, values)
        for topic in topics:
            self._seq[topic] += len(t)
            self.n_messages[topic] += len(t)

    def _validate(self, t, data):
        t = np.asarray(t, dtype=np.float64)
        if t.ndim != 1:
            raise ValueError(f"t must have shape (N,), got {t.shape}")
        if not np.all(np.isfinite(t)) or (t.size and t.min() < 0.0):
            raise ValueError("t must be finite and >= 0 (log_time is t in unsigned ns)")
        n = len(t)
        log_time = np.rint(t * 1e9).astype(np.uint64)  # == round(t * 1e9), half to even
        if not isinstance(data, Mapping):
            raise ValueError(f"data must map topic -> field -> array, got {type(data).__name__}")
        values: dict[str, dict[str, np.ndarray]] = {}
        for topic, fields in data.items():
            if topic not in TOPICS:
                raise ValueError(f"unknown topic {topic!r}; known: {', '.join(TOPICS)}")
            fields = dict(fields)
            out = {}
            for f in self._codecs[topic].fields:
                if f.name not in fields:
                    raise ValueError(f"{topic}: missing field {f.name!r}")
                try:
                    arr = np.asarray(fields.pop(f.name), dtype=np.float64)
                except (TypeError, ValueError) as exc:
                    raise ValueError(f"{topic} {f.name}: not a float array ({exc})") from None
                want = (n, f.size) if f.repeated else (n,)
                if arr.shape != want:
                    raise ValueError(f"{topic} {f.name}: shape {arr.shape}, expected {want}")
                out[f.name] = arr
            if fields:
                raise ValueError(f"{topic}: unknown field(s) {', '.join(map(repr, fields))}")
            values[topic] = out
        return t, log_time, values

    def _row_layout(self, topics: tuple[str, ...]):
        """Structured dtype of one step's Message records for ``topics``, and its template."""
        if topics not in self._rows:
            spec = []
            for topic in topics:
                spec.append(
                    (
                        topic,
                        np.dtype(
                            [
                                ("op", "u1"),
                                ("len", "<u8"),
                                ("ch", "<u2"),
                                ("seq", "<u4"),
                                ("lt", "<u8"),
                                ("pt", "<u8"),
                                ("msg", self._codecs[topic].dtype),
                            ]
                        ),
                    )
                )
            dtype = np.dtype(spec)
            template = np.zeros((), dtype=dtype)
            for topic in topics:
                codec = self._codecs[topic]
                rec = template[topic]
                rec["op"] = Opcode.MESSAGE
                rec["len"] = _MESSAGE_HEADER + codec.size
                rec["ch"] = self._cid[topic]
                rec["msg"] = codec.template
            self._rows[topics] = (dtype, np.frombuffer(template.tobytes(), dtype=np.uint8))
        return self._rows[topics]

    def write_rows(self, rows: np.ndarray, cols: Mapping[tuple[str, str], slice]) -> None:
        """Write N control steps given as the runner's record rows: ``rows`` (N, W) float64,
        column 0 the time t, ``cols[(topic, field)]`` the columns of each field. The same
        bytes as :meth:`write_steps` of the same values, encoded by a compiled loop that
        does not hold the GIL (the writer thread and the simulation then run side by side).
        """
        self._check_open()
        rows = np.ascontiguousarray(rows, dtype=np.float64)
        if rows.ndim != 2:
            raise ValueError(f"rows must have shape (N, W), got {rows.shape}")
        n = len(rows)
        if n == 0:
            return
        t = rows[:, 0]
        if not np.all(np.isfinite(t)) or t.min() < 0.0:
            raise ValueError("t must be finite and >= 0 (log_time is t in unsigned ns)")
        if self.backend != "numpy":
            views = {
                tp: {
                    f.name: rows[:, cols[(tp, f.name)]] if f.repeated else rows[:, cols[(tp, f.name)].start]
                    for f in self._codecs[tp].fields
                }
                for tp in TOPICS
            }
            self.write_steps(t, views)
            return
        plan = self._rows_plan(cols)
        template, src, dst, nbytes, lt_off, seq_off, channels, sizes = plan
        seq0 = np.array([self._seq[tp] for tp in TOPICS], dtype=np.int64)
        raw = np.empty(n * len(template), dtype=np.uint8)
        _fill_records(rows, template, src, dst, nbytes, lt_off, seq_off, seq0, raw)
        log_time = np.rint(t * 1e9).astype(np.uint64)
        m = len(TOPICS)
        self._c.add_records(raw, np.tile(channels, n), np.repeat(log_time, m), np.tile(sizes, n))
        for topic in TOPICS:
            self._seq[topic] += n
            self.n_messages[topic] += n

    def _rows_plan(self, cols):
        """Per layout: the step template and where each double goes (built once)."""
        key = tuple(sorted((k, (v.start, v.stop)) for k, v in cols.items()))
        plan = self._rows.get(("rows", key))
        if plan is not None:
            return plan
        topics = tuple(TOPICS)
        dtype, template = self._row_layout(topics)
        src, dst, nbytes, lt_off, seq_off = [], [], [], [], []
        for topic in topics:
            base = dtype.fields[topic][1]
            rec = dtype[topic]
            msg = base + rec.fields["msg"][1]
            lt_off.append(base + rec.fields["lt"][1])
            seq_off.append(base + rec.fields["seq"][1])
            mdt = self._codecs[topic].dtype
            src.append(0)  # t: column 0, byte 0 of the row
            dst.append(msg + mdt.fields["t"][1])
            nbytes.append(8)
            for f in self._codecs[topic].fields:  # a field's doubles are contiguous in both
                sl = cols[(topic, f.name)]
                if sl.stop - sl.start != f.size:
                    raise ValueError(f"{topic} {f.name}: {sl.stop - sl.start} columns, expected {f.size}")
                src.append(8 * sl.start)
                dst.append(msg + mdt.fields[f.name][1])
                nbytes.append(8 * f.size)
        plan = (
            np.ascontiguousarray(template),
            np.array(src, dtype=np.int64),
            np.array(dst, dtype=np.int64),
            np.array(nbytes, dtype=np.int64),
            np.array(lt_off, dtype=np.int64),
            np.array(seq_off, dtype=np.int64),
            np.array([self._cid[tp] for tp in topics], dtype=np.uint16),
            np.array([9 + _MESSAGE_HEADER + self._codecs[tp].size for tp in topics], dtype=np.int64),
        )
        self._rows[("rows", key)] = plan
        return plan

    def _write_numpy(self, topics, t, log_time, values):
        self._c.add_records(*self._encode_records(topics, t, log_time, values))

    def _encode_records(self, topics, t, log_time, values):
        """All Message records of N steps as one byte array, plus per-message
        (channel, log_time, record size), in file order: step by step, topic by topic."""
        n, m = len(t), len(topics)
        dtype, template = self._row_layout(topics)
        rows = np.tile(template, n).view(dtype)  # constants in place; a plain byte copy
        steps = np.arange(n, dtype=np.uint32)
        for topic in topics:
            rec = rows[topic]
            rec["seq"] = steps + np.uint32(self._seq[topic] & 0xFFFFFFFF)
            rec["lt"] = log_time
            rec["pt"] = log_time
            self._codecs[topic].fill(rec["msg"], t, values[topic])
        sizes = np.array([9 + _MESSAGE_HEADER + self._codecs[tp].size for tp in topics], dtype=np.int64)
        channels = np.array([self._cid[tp] for tp in topics], dtype=np.uint16)
        return rows.view(np.uint8), np.tile(channels, n), np.repeat(log_time, m), np.tile(sizes, n)

    def _encode_messages(self, topics, t, values):
        """Per topic: (channel id, first sequence, list of N message payloads)."""
        n = len(t)
        out = []
        for topic in topics:
            codec = self._codecs[topic]
            buf = codec.encode(t, values[topic]).tobytes()
            s = codec.size
            out.append((self._cid[topic], self._seq[topic], [buf[i * s : (i + 1) * s] for i in range(n)]))
        return out

    def _write_mcap(self, topics, t, log_time, values):
        per_topic = self._encode_messages(topics, t, values)
        lts = log_time.tolist()
        self._c.add_messages(
            (cid, lts[i], msgs[i], (seq0 + i) & 0xFFFFFFFF) for i in range(len(t)) for cid, seq0, msgs in per_topic
        )

    # -- ending

    def finish(self, status: Mapping | None = None) -> None:
        """Write metadata ``status`` = ``{"finished": True, **status}``, close, rename."""
        self._check_open()
        text = to_json({"finished": True, **dict(status or {})}, what="status", nonfinite="string")
        self._end(text)

    def close(self) -> None:
        """Close without finish: status ``{"finished": False}``; still a valid, renamed file."""
        if not self._closed:
            self._end(to_json({"finished": False}, what="status"))

    @property
    def failed(self) -> BaseException | None:
        """The write error that stopped this log, if any."""
        return getattr(self._c, "failed", None)

    def _end(self, status_json: str) -> None:
        c = self._c
        try:
            status_written = False
            for _ in range(2):  # a second try without the open chunk, which the first could not fit
                try:
                    if isinstance(c, _NumpyContainer) and c.failed is not None:
                        c.recover()
                    if not status_written:
                        c.add_metadata(STATUS_METADATA, {JSON_KEY: status_json})
                        status_written = True
                    c.finish()
                    self.summary_written = True
                    break
                except OSError:
                    if not isinstance(c, _NumpyContainer):
                        raise
                    c.recover()  # what stays: every whole chunk (and the status, if it fit)
            self._stream.flush()
            os.fsync(self._stream.fileno())
        finally:
            self._closed = True
            self._stream.close()
        os.replace(self.partial_path, self.path)

    def _check_open(self) -> None:
        if self._closed:
            raise ValueError(f"{self.path}: the log writer is already closed")

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if self._closed:
            return
        if exc_type is None:
            self.close()
        else:
            error = f"{exc_type.__name__}: {exc}".splitlines()[0] if str(exc) else exc_type.__name__
            self._end(to_json({"finished": False, "error": error}, what="status", nonfinite="string"))


class BackgroundWriter:
    """A :class:`LogWriter` fed through a bounded queue and written on a thread of its own.

    Encoding, lz4 and the file writes run beside the simulation (the compiled loop
    releases the GIL), in the order the calls were made, so the file's bytes are those
    of the same calls made directly. ``max_queue`` bounds the memory held by pending
    calls: a full queue makes the caller wait. An error on the thread (e.g. no space
    left) is raised by the next call of the caller, and by :meth:`finish`.

    The arrays handed to :meth:`write_steps` / :meth:`write_messages` are used later, on
    the thread: pass arrays nobody modifies afterwards (copies).
    """

    SWITCH_INTERVAL = 0.0005  # s: while the thread runs, the GIL changes hands this often

    def __init__(self, writer: LogWriter, *, max_queue: int = 4):
        import sys

        self.writer = writer
        self.error: BaseException | None = None
        # The caller's thread needs the GIL only briefly between its GIL-free stretches; a
        # short switch interval (default 5 ms) keeps it from waiting on this thread's Python.
        self._switch = sys.getswitchinterval()
        sys.setswitchinterval(min(self._switch, self.SWITCH_INTERVAL))
        self._q: queue.Queue = queue.Queue(maxsize=max(1, int(max_queue)))
        self._thread = threading.Thread(target=self._run, name="umsnn-log-writer", daemon=True)
        self._thread.start()

    @property
    def path(self) -> str:
        return self.writer.path

    def _run(self) -> None:
        while True:
            item = self._q.get()
            if item is None:
                return
            if self.error is None:
                method, args = item
                try:
                    method(*args)
                except BaseException as exc:  # noqa: BLE001 - handed to the caller's thread
                    self.error = exc

    def _put(self, method, *args) -> None:
        if self.error is not None:
            raise self.error
        if not self._thread.is_alive():
            raise RuntimeError("the log writer thread has stopped")
        self._q.put((method, args))

    def write_steps(self, t, data) -> None:
        self._put(self.writer.write_steps, t, data)

    def write_rows(self, rows, cols) -> None:
        self._put(self.writer.write_rows, rows, cols)

    def submit(self, fn) -> None:
        """Run ``fn(writer)`` on the thread, in order with the writes (e.g. work that makes
        messages, such as the 3D scene's, off the caller's thread)."""
        self._put(fn, self.writer)

    def write_messages(self, topic, log_time, payloads) -> None:
        self._put(self.writer.write_messages, topic, log_time, payloads)

    def add_channel(self, topic: str, **kw) -> None:
        self._put(functools.partial(self.writer.add_channel, topic, **kw))

    def drain(self) -> None:
        """Wait until every queued call is written (the thread then ends)."""
        import sys

        if self._thread.is_alive():
            self._q.put(None)
            self._thread.join()
        sys.setswitchinterval(self._switch)

    def finish(self, status: Mapping | None = None) -> None:
        """Drain, then :meth:`LogWriter.finish` (also after an error: the file is cut back to
        its last whole chunk and summarised; see LogWriter)."""
        self.drain()
        self.writer.finish(status)

    def close(self) -> None:
        self.drain()
        self.writer.close()
