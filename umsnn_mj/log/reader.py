"""Read a run log back: whole, a time window, some topics, every k-th sample, or chunk by chunk.

* :func:`read_log` ``(path, topics=None, start=None, end=None, every=None)`` -> :class:`RunLog`
  of numpy arrays holding what was selected;
* :func:`iter_log` (same selection) yields it in pieces of about one MCAP chunk,
  so a consumer (a plot's decimation, a video's frames) holds one piece at a time;
* :func:`open_log` -> :class:`LogFile`: the metadata (config, status, attachments,
  message counts, time range) without reading the data.

**Seeking.** A complete file (its Footer and summary are there) is read through
its summary: schemas, channels, statistics and the chunk index, which gives each
chunk's time range, file offset and (its message indexes) the channels it holds,
so a window or a topic selection decompresses only the chunks that can hold it. A
file without a usable summary (a killed run's ``.partial``, a file cut short) is
read front to back: chunks outside the window are stepped over by their headers,
and the first record that cannot be read (cut short, bad CRC, garbage) ends the
data: ``complete`` is then False and the topics hold every message before it.

**Windows.** ``[start, end]`` in seconds, *both ends inclusive*, compared in the
log's integer nanoseconds (every message's ``log_time`` is ``round(t * 1e9)``): a
sample belongs to the window when ``round(start * 1e9) <= log_time <=
round(end * 1e9)``. A window with no sample of the selected topics raises
:class:`EmptyWindowError`. ``every=k`` keeps the 1st, (k+1)-th, ... sample of each
topic inside the selection.

**Decoding.** Each chunk read is decompressed and checked (size, CRC), its Message
records located with array operations (the writer's step-by-step pattern is
verified, not assumed), and each topic decoded either

* by numpy, when its schema is exactly the one this package writes and every
  message has the fixed layout (:class:`umsnn_mj.log.proto.TopicCodec`), or
* generically, through ``mcap_protobuf.decoder.DecoderFactory`` (any protobuf
  schema; also forced with ``decoder="protobuf"``, the check of the fast path).

Memory: the chunk being decoded (about 1 MB uncompressed) plus what was selected.
"""

from __future__ import annotations

import functools
import json
import math
import os
import struct
import zlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from io import BytesIO

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)

from umsnn_mj.errors import ConfigError, LogError
from umsnn_mj.log import proto
from umsnn_mj.log.schema import TOPICS, RunLog
from umsnn_mj.log.writer import (
    CONFIG_METADATA,
    JSON_KEY,
    MAGIC,
    PARTIAL_SUFFIX,
    STATUS_METADATA,
)

_MSG_PAYLOAD = 9 + 22  # record header (opcode, length) + message header
_FOOTER_TAIL = 9 + 20 + len(MAGIC)  # Footer record + closing magic
_LOOSE_BATCH = 1 << 20  # bytes of loose (unchunked) Message records decoded together


class EmptyWindowError(LogError):
    """A time window (``start``/``end``) that holds no sample of the selected topics."""


def _body(data: bytes) -> ReadDataStream:
    return ReadDataStream(BytesIO(data))


class _Walker:
    """Per channel of one chunk: its buffer and the offsets of the channel's Message records.

    Schema and Channel records met on the way go into the ``schemas``/``channels``
    dicts passed in (shared with the :class:`LogFile`).
    """

    def __init__(self, schemas: dict[int, Schema], channels: dict[int, Channel]):
        self.schemas = schemas
        self.channels = channels
        # cid -> [(chunk buffer, first record offset, stride, count)]
        self.parts: dict[int, list[tuple[np.ndarray, int, int, int]]] = {}
        self.failed = False

    def walk_safe(self, data: bytes) -> None:
        """:meth:`walk`, a damaged record ending the walk (``failed``), keeping what came before."""
        try:
            self.walk(data)
        except Exception:  # noqa: BLE001 - cut short, bad lengths: the data ends there
            self.failed = True

    def add(self, cid: int, buf: np.ndarray, start: int, step: int, count: int) -> None:
        self.parts.setdefault(cid, []).append((buf, start, step, count))

    def walk(self, data: bytes) -> None:
        """Find every record in ``data`` (a chunk's records, or one loose Message)."""
        buf = np.frombuffer(data, dtype=np.uint8)
        n, pos = len(data), 0
        run: list[tuple[int, int, int]] = []  # (channel, record size, start) of recent messages
        while pos < n:
            if n - pos < 9:
                raise ValueError("record header cut short")
            op = data[pos]
            length = int.from_bytes(data[pos + 1 : pos + 9], "little")
            end = pos + 9 + length
            if end > n:
                raise ValueError("record cut short")
            if op == Opcode.MESSAGE:
                if length < 22:
                    raise ValueError("message record too short")
                cid = int.from_bytes(data[pos + 9 : pos + 11], "little")
                seen = [c for c, _, _ in run]
                if cid in seen:  # the pattern repeats: jump over all its repetitions at once
                    run = run[seen.index(cid) :]
                    jumped = self._repeat(buf, run, pos)
                    if jumped:
                        pos, run = jumped, []
                        continue
                    run = run[1:]
                run.append((cid, end - pos, pos))
                self.add(cid, buf, pos, 0, 1)
            elif op == Opcode.SCHEMA:
                s = Schema.read(_body(data[pos + 9 : end]))
                self.schemas.setdefault(s.id, s)
            elif op == Opcode.CHANNEL:
                c = Channel.read(_body(data[pos + 9 : end]))
                self.channels.setdefault(c.id, c)
            if op != Opcode.MESSAGE:
                run = []
            pos = end

    def _repeat(self, buf: np.ndarray, run: list[tuple[int, int, int]], pos: int) -> int:
        """Accept the periods of ``run`` repeated from ``pos`` whose record headers all
        match (opcode, length, channel); returns the position after them (0: none)."""
        period = sum(size for _, size, _ in run)
        count = (len(buf) - pos) // period
        if count < 1:
            return 0
        ok = np.ones(count, dtype=bool)
        rel = 0
        for cid, size, _ in run:
            dt = np.dtype(
                {
                    "names": ["op", "len", "ch"],
                    "formats": ["u1", "<u8", "<u2"],
                    "offsets": [rel, rel + 1, rel + 9],
                    "itemsize": period,
                }
            )
            head = np.frombuffer(buf, dtype=dt, count=count, offset=pos)
            ok &= (head["op"] == Opcode.MESSAGE) & (head["len"] == size - 9) & (head["ch"] == cid)
            rel += size
        good = count if ok.all() else int(np.argmin(ok))
        if good == 0:
            return 0
        rel = 0
        for cid, size, _ in run:
            self.add(cid, buf, pos + rel, period, good)
            rel += size
        return pos + period * good


def _decompress(compression: str, data: bytes, size: int, crc: int) -> bytes:
    if compression == "":
        out = data
    elif compression == "lz4":
        import lz4.frame

        out = lz4.frame.decompress(data)
    elif compression == "zstd":
        import zstandard

        out = zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    else:
        raise ValueError(f"unsupported chunk compression {compression!r}")
    if len(out) != size:
        raise ValueError("chunk size mismatch")
    if crc and zlib.crc32(out) != crc:
        raise ValueError("chunk CRC mismatch")
    return out


@dataclass(frozen=True)
class _ChunkHead:
    """What a Chunk record says about itself, before its data."""

    start: int  # first log_time, ns
    end: int  # last log_time, ns
    size: int  # uncompressed bytes
    crc: int
    compression: str
    data_offset: int  # file offset of the compressed data
    data_length: int


def _chunk_head(raw: bytes, offset: int) -> _ChunkHead:
    """Parse a Chunk record's fields from ``raw`` (its body from the start; ``offset`` in file)."""
    start, end, size, crc, n = struct.unpack_from("<QQQII", raw, 0)
    compression = raw[32 : 32 + n].decode("utf-8")
    (length,) = struct.unpack_from("<Q", raw, 32 + n)
    return _ChunkHead(start, end, size, crc, compression, offset + 40 + n, length)


def _json_metadata(m: Metadata, path: str) -> dict:
    if JSON_KEY not in m.metadata:
        return dict(m.metadata)
    try:
        value = json.loads(m.metadata[JSON_KEY])
    except ValueError:
        raise LogError(f"{path}: metadata {m.name!r} is not valid JSON") from None
    return value if isinstance(value, dict) else {"value": value}


def _to_ns(x, name: str) -> int | None:
    if x is None:
        return None
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ConfigError(f"{name} {x!r}: must be a number of seconds") from None
    if not math.isfinite(v):
        raise ConfigError(f"{name} {x!r}: must be a finite number of seconds")
    return round(v * 1e9)


def _window(start, end) -> tuple[int, int]:
    lo, hi = _to_ns(start, "start"), _to_ns(end, "end")
    if lo is not None and hi is not None and lo > hi:
        raise ConfigError(f"window start {start} s is after its end {end} s")
    return (-(1 << 63) if lo is None else lo), ((1 << 63) if hi is None else hi)


def _every(every) -> int:
    if every is None:
        return 1
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise ConfigError(f"every {every!r}: must be a positive integer (keep every k-th sample)")
    return int(every)


class LogFile:
    """An open run log: metadata at once, data on demand (:meth:`read`, :meth:`iter_chunks`).

    Attributes: ``path``, ``config``, ``status`` ({} while the run's status is not
    in the file), ``attachments`` (name -> bytes), ``indexed`` (True: read through
    the summary; False: front to back), ``complete`` (False for a file cut short;
    for a file read front to back this is known once the data has been scanned).
    Use as a context manager, or call :meth:`close`.
    """

    def __init__(self, path, *, decoder: str = "auto"):
        if decoder not in ("auto", "numpy", "protobuf"):
            raise ValueError(f"decoder must be 'auto', 'numpy' or 'protobuf', got {decoder!r}")
        self.path = path = os.fspath(path)
        self.decoder = decoder
        if not os.path.isfile(path):
            hint = ""
            if os.path.isfile(path + PARTIAL_SUFFIX):
                hint = f" (but {path + PARTIAL_SUFFIX} exists: the run was killed or is still running)"
            raise LogError(f"{path}: no such log file{hint}")
        self.size = os.path.getsize(path)
        if self.size == 0:
            raise LogError(f"{path}: empty file, not an MCAP log")
        self._f = open(path, "rb")  # noqa: SIM115 - held open by the LogFile, closed by close()
        try:
            self._open()
        except BaseException:
            self._f.close()
            raise

    # ------------------------------------------------------------------ opening

    def _open(self) -> None:
        f, path = self._f, self.path
        if f.read(len(MAGIC)) != MAGIC:
            raise LogError(f"{path}: not an MCAP file (bad magic bytes)")
        self.header = None
        try:
            head = f.read(9)
            if len(head) == 9 and head[0] == Opcode.HEADER:
                length = int.from_bytes(head[1:9], "little")
                if len(MAGIC) + 9 + length <= self.size:
                    self.header = Header.read(_body(f.read(length)))
                    self._data_start = len(MAGIC) + 9 + length
        except Exception:  # noqa: BLE001 - any parse failure: no readable header
            self.header = None
        if self.header is None:
            raise LogError(f"{path}: MCAP magic but no readable header (cut short or corrupt)")
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self._metadata: dict[str, Metadata] = {}
        self.attachments: dict[str, bytes] = {}
        self.statistics: Statistics | None = None
        self._chunks: list[ChunkIndex] = []
        self.indexed = self._read_summary()
        self.complete = self.indexed
        self._scanned = False  # front to back: True once a whole scan has run
        self._seen = [None, None]  # front to back: the log_time range of the chunks seen
        if not self.indexed:
            self._head_scan()
        self._mine: dict[int, bool] = {}
        ours = self.header.library.startswith("umsnn_mj/")
        our_schemas = any(s.name.startswith(proto.PACKAGE + ".") for s in self.schemas.values())
        self.ours = ours
        if not (ours or our_schemas or CONFIG_METADATA in self._metadata):
            raise LogError(
                f"{path}: an MCAP file, but not a umsnn_mj run log "
                f"(written by {self.header.library or 'an unnamed library'!r}, "
                "no umsnn_mj topics)"
            )

    def _read_summary(self) -> bool:
        """Read the Footer and summary; True when they are whole and index every message."""
        f, size = self._f, self.size
        if size < self._data_start + _FOOTER_TAIL:
            return False
        f.seek(size - _FOOTER_TAIL)
        tail = f.read(_FOOTER_TAIL)
        if tail[-len(MAGIC) :] != MAGIC or tail[0] != Opcode.FOOTER or int.from_bytes(tail[1:9], "little") != 20:
            return False
        footer = Footer.read(_body(tail[9:29]))
        if not self._data_start <= footer.summary_start <= size - _FOOTER_TAIL:
            return False
        f.seek(footer.summary_start)
        summary = f.read(size - _FOOTER_TAIL - footer.summary_start)
        if footer.summary_crc and zlib.crc32(tail[:25], zlib.crc32(summary)) != footer.summary_crc:
            return False
        stats, chunks, meta, attach = None, [], [], []
        schemas, channels = {}, {}
        try:
            pos = 0
            while pos < len(summary):
                op = summary[pos]
                length = int.from_bytes(summary[pos + 1 : pos + 9], "little")
                body = summary[pos + 9 : pos + 9 + length]
                if len(body) != length:
                    return False
                if op == Opcode.SCHEMA:
                    s = Schema.read(_body(body))
                    schemas[s.id] = s
                elif op == Opcode.CHANNEL:
                    c = Channel.read(_body(body))
                    channels[c.id] = c
                elif op == Opcode.STATISTICS:
                    stats = Statistics.read(_body(body))
                elif op == Opcode.CHUNK_INDEX:
                    chunks.append(ChunkIndex.read(_body(body)))
                elif op == Opcode.METADATA_INDEX:
                    meta.append(MetadataIndex.read(_body(body)))
                elif op == Opcode.ATTACHMENT_INDEX:
                    attach.append(AttachmentIndex.read(_body(body)))
                pos += 9 + length
            if stats is None or (stats.message_count and not chunks):
                return False  # messages the index does not locate (e.g. an unchunked file)
            for m in meta:
                rec = Metadata.read(_body(self._record_at(m.offset, m.length, Opcode.METADATA)))
                self._metadata[rec.name] = rec
            for a in attach:
                att = Attachment.read(_body(self._record_at(a.offset, a.length, Opcode.ATTACHMENT)))
                self.attachments[att.name] = att.data
        except Exception:  # noqa: BLE001 - a damaged summary: read front to back instead
            self._metadata.clear()
            self.attachments.clear()
            return False
        self.schemas, self.channels, self.statistics = schemas, channels, stats
        self._chunks = sorted(chunks, key=lambda c: c.chunk_start_offset)
        return True

    def _record_at(self, offset: int, length: int, opcode: int):
        self._f.seek(offset)
        raw = self._f.read(length)
        if len(raw) != length or length < 9 or raw[0] != opcode:
            raise ValueError("index points at no such record")
        return raw[9 : 9 + int.from_bytes(raw[1:9], "little")]

    def _head_scan(self) -> None:
        """Front to back: metadata, attachments and the channels, up to the first chunk."""
        for _ in self._scan(-(1 << 63), 1 << 63):
            break

    # ------------------------------------------------------------------ front to back

    def _scan(self, lo: int, hi: int) -> Iterator[bytes]:
        """Records (decompressed chunks, batches of loose messages) that can overlap [lo, hi].

        Notes schemas, channels, metadata and attachments on the way; at the end sets
        ``complete`` (the Footer was reached) and the time range seen.
        """
        pos = self._data_start
        loose = bytearray()
        while True:
            step = self._next(pos, lo, hi)
            if step is None:
                break
            pos, kind, payload = step
            if kind == "message":
                loose += payload
                if len(loose) < _LOOSE_BATCH:
                    continue
                payload = bytes(loose)
                loose.clear()
            elif loose:
                yield bytes(loose)
                loose.clear()
            if kind in ("chunk", "message"):
                yield payload
            if kind == "footer":
                break
        if loose:
            yield bytes(loose)

    def _next(self, pos: int, lo: int, hi: int):
        """(next position, kind, payload) of the record at ``pos``; None where the data ends."""
        f, size = self._f, self.size
        try:
            if size - pos < 9:
                return None
            f.seek(pos)
            head = f.read(9)
            op, length = head[0], int.from_bytes(head[1:9], "little")
            end = pos + 9 + length
            if end > size:
                return None
            if op == Opcode.CHUNK:
                raw = f.read(min(length, 4096))
                ch = _chunk_head(raw, pos + 9)
                if ch.data_offset + ch.data_length != end:
                    return None
                seen = self._seen
                seen[0] = ch.start if seen[0] is None else min(seen[0], ch.start)
                seen[1] = ch.end if seen[1] is None else max(seen[1], ch.end)
                if (ch.end < lo or ch.start > hi) and (ch.size == 0 or self.channels):
                    return end, "skip", None  # (the first chunk is read: it holds the channels)
                f.seek(ch.data_offset)
                data = _decompress(ch.compression, f.read(ch.data_length), ch.size, ch.crc)
                if not self.channels:
                    _Walker(self.schemas, self.channels).walk(data)
                return end, "chunk", data
            if op == Opcode.FOOTER:
                f.seek(end)
                if f.read(len(MAGIC)) != MAGIC:  # no closing magic: cut short
                    return None
                self.complete = True
                self._scanned = True
                return end, "footer", None
            if op in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.METADATA, Opcode.ATTACHMENT, Opcode.MESSAGE):
                body = f.read(length)
                if op == Opcode.SCHEMA:
                    s = Schema.read(_body(body))
                    self.schemas.setdefault(s.id, s)
                elif op == Opcode.CHANNEL:
                    c = Channel.read(_body(body))
                    self.channels.setdefault(c.id, c)
                elif op == Opcode.METADATA:
                    m = Metadata.read(_body(body))
                    self._metadata[m.name] = m
                elif op == Opcode.ATTACHMENT:
                    a = Attachment.read(_body(body))
                    self.attachments[a.name] = a.data
                else:
                    if length < 22:
                        return None
                    (lt,) = struct.unpack_from("<Q", body, 6)
                    seen = self._seen
                    seen[0] = lt if seen[0] is None else min(seen[0], lt)
                    seen[1] = lt if seen[1] is None else max(seen[1], lt)
                    return end, "message", head + body
            return end, "skip", None
        except Exception:  # noqa: BLE001 - a short read, bad CRC, garbage: the data ends here
            return None

    def _end_of_scan(self) -> None:
        if not self._scanned:
            self.complete = False
        self._scanned = True

    # ------------------------------------------------------------------ metadata

    @property
    def config(self) -> dict:
        m = self._metadata.get(CONFIG_METADATA)
        return _json_metadata(m, self.path) if m is not None else {}

    @property
    def status(self) -> dict:
        m = self._metadata.get(STATUS_METADATA)
        return _json_metadata(m, self.path) if m is not None else {}

    @property
    def plant(self) -> str:
        return str(self.config.get("plant", ""))

    def topic_names(self, *, scene: bool = False) -> list[str]:
        """The log's topics in channel order (this package's first), scene topics with ``scene``."""
        out = []
        for _, ch in sorted(self.channels.items()):
            schema = self.schemas.get(ch.schema_id)
            if not scene and schema is not None and schema.name.startswith("foxglove."):
                continue
            if ch.topic not in out:
                out.append(ch.topic)
        if self.ours:
            out += [tp for tp in TOPICS if tp not in out]
        return out

    def time_range(self) -> tuple[float, float] | None:
        """(first, last) log_time in s: from the summary, or (a file read front to back)
        from the chunks' headers, stepping over their data."""
        if self.indexed:
            s = self.statistics
            return None if not s.message_count else (s.message_start_time / 1e9, s.message_end_time / 1e9)
        if not self._scanned:
            for _ in self._scan(1 << 63, -(1 << 63)):  # an empty window: every chunk stepped over
                pass
            self._end_of_scan()
        lo, hi = self._seen
        return None if lo is None else (lo / 1e9, hi / 1e9)

    def message_counts(self) -> dict[str, int] | None:
        """Messages per topic from the summary's statistics (None for a file read front to back)."""
        if not self.indexed:
            return None
        out: dict[str, int] = {}
        for cid, n in sorted(self.statistics.channel_message_counts.items()):
            ch = self.channels.get(cid)
            if ch is not None:
                out[ch.topic] = out.get(ch.topic, 0) + int(n)
        return out

    def count_messages(self) -> dict[str, int]:
        """Messages per topic: from the summary, or by a scan of the whole file (no decoding)."""
        counts = self.message_counts()
        if counts is not None:
            return counts
        out: dict[int, int] = {}
        for records in self._scan(-(1 << 63), 1 << 63):
            w = _Walker(self.schemas, self.channels)
            w.walk_safe(records)
            for cid, parts in w.parts.items():
                out[cid] = out.get(cid, 0) + sum(p[3] for p in parts)
            if w.failed:  # a damaged record ends the data, as for reading
                self.complete = False
                break
        self._end_of_scan()
        names: dict[str, int] = {}
        for cid, n in sorted(out.items()):
            tp = self.channels[cid].topic if cid in self.channels else f"<channel {cid}>"
            names[tp] = names.get(tp, 0) + n
        return names

    # ------------------------------------------------------------------ data

    def _chunk_records(self, lo: int, hi: int, cids: set[int] | None):
        """(records, message index) of each chunk that can hold [lo, hi] and a channel of ``cids``.

        The message index is ``{channel: (log_time, offset)}`` from the chunk's MessageIndex
        records (None for a file read front to back, or where they do not parse).
        """
        if not self.indexed:
            for records in self._scan(lo, hi):
                yield records, None
            self._end_of_scan()
            return
        f = self._f
        for ci in self._chunks:
            if ci.message_end_time < lo or ci.message_start_time > hi:
                continue
            if cids is not None and ci.message_index_offsets and not cids & set(ci.message_index_offsets):
                continue
            try:
                f.seek(ci.chunk_start_offset)
                raw = f.read(ci.chunk_length + ci.message_index_length)
                if len(raw) < ci.chunk_length or raw[0] != Opcode.CHUNK:
                    raise ValueError("chunk index points at no chunk")
                ch = _chunk_head(raw[9 : 9 + 4096], 9)
                data = raw[ch.data_offset : ch.data_offset + ch.data_length]
                if len(data) != ch.data_length:
                    raise ValueError("chunk cut short")
                records = _decompress(ch.compression, data, ch.size, ch.crc)
            except Exception:  # noqa: BLE001 - a damaged chunk ends the data, as for a cut file
                self.complete = False
                return
            yield records, _message_index(raw, ci, cids)

    def _select(self, topics, scene: bool) -> list[str]:
        names = self.topic_names(scene=True)
        if topics is None:
            return self.topic_names(scene=scene)
        if isinstance(topics, str):
            topics = [topics]
        topics = list(dict.fromkeys(str(t) for t in topics))
        bad = [t for t in topics if t not in names]
        if bad:
            raise LogError(f"{self.path}: no topic {', '.join(bad)} in this log; it has {', '.join(names) or '(none)'}")
        return topics

    def _pieces(self, names: list[str], lo: int, hi: int, every: int):
        """Per chunk: {topic: (arrays, log_time)} of the selected samples (unaligned)."""
        want = set(names)
        cids = {cid for cid, ch in self.channels.items() if ch.topic in want} if self.indexed else None
        counters = dict.fromkeys(names, 0)
        for records, index in self._chunk_records(lo, hi, cids):
            decoded = self._decode_indexed(records, index, cids, lo, hi) if index is not None else None
            failed = False
            if decoded is None:  # no message index (or it does not match): walk the records
                w = _Walker(self.schemas, self.channels)
                w.walk_safe(records)
                failed = w.failed
                decoded = []
                for cid, parts in w.parts.items():
                    ch = self.channels.get(cid)
                    if ch is not None and ch.topic in want:
                        decoded.append((ch, *self._decode(ch, parts)))
            out = {}
            for ch, arrays, lt in decoded:
                if arrays is None:
                    continue
                keep = None
                if lt[0] < lo or lt[-1] > hi:
                    keep = np.flatnonzero((lt >= lo) & (lt <= hi))
                if every > 1:
                    idx = np.arange(len(lt)) if keep is None else keep
                    c0 = counters[ch.topic]
                    counters[ch.topic] += len(idx)
                    keep = idx[(c0 + np.arange(len(idx))) % every == 0]
                if keep is not None:
                    arrays = {k: v[keep] for k, v in arrays.items()}
                    lt = lt[keep]
                if len(lt):
                    if ch.topic in out:  # two channels of one topic
                        a0, l0 = out[ch.topic]
                        arrays = {k: np.concatenate([a0[k], arrays[k]]) for k in a0}
                        lt = np.concatenate([l0, lt])
                    out[ch.topic] = (arrays, lt)
            if failed:
                self.complete = False
                if out:
                    yield out
                return
            if out:
                yield out

    def _decode_indexed(self, records: bytes, index: dict, cids: set[int], lo: int, hi: int):
        """[(channel, arrays, log_time)] of the wanted channels, located by the message index
        (only the messages inside [lo, hi] are decoded); None when a located record is not
        the message the index says (opcode, length, channel, log_time are checked)."""
        buf = np.frombuffer(records, dtype=np.uint8)
        out = []
        for cid in sorted(cids):
            if cid not in index:
                continue
            ch = self.channels[cid]
            lt, off = index[cid]
            if lt[0] < lo or lt[-1] > hi:
                sel = (lt >= lo) & (lt <= hi)
                lt, off = lt[sel], off[sel]
            if not len(off):
                continue
            got = self._decode_at(ch, buf, off)
            if got is None or not np.array_equal(got[1], lt):
                return None
            out.append((ch, *got))
        return out

    def _decode_at(self, ch: Channel, buf: np.ndarray, off: np.ndarray):
        """(arrays, log_time) of the Message records at ``off`` in ``buf``; None if they are not."""
        if off[-1] + 9 + 22 > len(buf) or off[0] < 0:
            return None
        length = int.from_bytes(buf[off[0] + 1 : off[0] + 9].tobytes(), "little")
        width = 9 + length
        if int(off.max()) + width > len(buf) or length < 22:
            return None
        # every record as one row (a gather of rows from a sliding view: no index arrays)
        rows = np.lib.stride_tricks.sliding_window_view(buf, min(width, len(buf)))[off]
        head = rows[:, :23]
        ok = (head[:, 0] == Opcode.MESSAGE) & (np.ascontiguousarray(head[:, 9:11]).view("<u2")[:, 0] == ch.id)
        if not ok.all():
            return None
        lengths = np.ascontiguousarray(head[:, 1:9]).view("<u8")[:, 0]
        lt = np.ascontiguousarray(head[:, 15:23]).view("<u8")[:, 0].astype(np.int64)
        if self._is_mine(ch) and self.decoder != "protobuf" and np.all(lengths == length):
            arrays = _fast_decode_rows(ch.topic, rows[:, _MSG_PAYLOAD:])
            if arrays is not None:
                return arrays, lt
        if int((off + 9 + lengths).max()) > len(buf):
            return None
        parts = [(buf, int(o), 0, 1) for o in off]
        return self._decode(ch, parts)[0], lt

    def _is_mine(self, ch: Channel) -> bool:
        mine = self._mine.get(ch.id)
        if mine is None:
            schema = self.schemas.get(ch.schema_id)
            mine = self._mine[ch.id] = (
                ch.topic in TOPICS
                and ch.message_encoding == proto.MESSAGE_ENCODING
                and schema is not None
                and schema.encoding == proto.SCHEMA_ENCODING
                and schema.name == proto.message_name(ch.topic)
                and schema.data == proto.file_descriptor_set(ch.topic)
            )
        return mine

    def _decode(self, ch: Channel, parts):
        schema = self.schemas.get(ch.schema_id)
        mine = self._is_mine(ch)
        lt = np.ascontiguousarray(_views(parts, 23)[:, 15:23]).view("<u8")[:, 0].astype(np.int64)
        if self.decoder != "protobuf" and mine:
            arrays = _fast_decode(ch.topic, parts)
            if arrays is not None:
                return arrays, lt
        if self.decoder == "numpy":
            raise LogError(f"{self.path}: topic {ch.topic} is not in this package's fixed layout")
        arrays = _generic_decode(ch, schema, parts, self.path)
        return arrays, lt

    def iter_chunks(
        self, topics=None, *, start=None, end=None, every=None, scene: bool = False
    ) -> Iterator[dict[str, dict[str, np.ndarray]]]:
        """Yield the selection in pieces: ``{topic: {"t": (n,), field: (n,) or (n, k)}}``.

        Pieces are aligned in time: each holds every selected sample up to some time
        and none after it, so one control step's topics come in the same piece (the
        pieces are about one MCAP chunk long). Every selected topic is in every piece
        (with 0 rows where it has none there). Raises :class:`EmptyWindowError` at the
        end when a window was given and held no sample.
        """
        lo, hi = _window(start, end)
        every = _every(every)
        names = self._select(topics, scene)
        pending: dict[str, list] = {tp: [] for tp in names}  # [(arrays, lt)]
        shapes: dict[str, dict[str, np.ndarray]] = {}
        any_rows = False

        def take(tp, cut):
            got = pending[tp]
            if not got:
                return shapes.get(tp) or _empty_like(tp)
            arrays = _concat([a for a, _ in got])
            lt = np.concatenate([x for _, x in got])
            n = len(lt) if cut is None else int(np.searchsorted(lt, cut, side="right"))
            pending[tp] = [({k: v[n:] for k, v in arrays.items()}, lt[n:])] if n < len(lt) else []
            return {k: v[:n] for k, v in arrays.items()}

        for piece in self._pieces(names, lo, hi, every):
            for tp, (arrays, lt) in piece.items():
                pending[tp].append((arrays, lt))
                shapes.setdefault(tp, {k: v[:0] for k, v in arrays.items()})
            lasts = [got[-1][1][-1] for got in pending.values() if got]
            if not lasts:
                continue
            cut = min(lasts)
            out = {tp: take(tp, cut) for tp in names}
            if any(len(v["t"]) for v in out.values()):
                any_rows = True
                yield out
        out = {tp: take(tp, None) for tp in names}
        if any(len(v["t"]) for v in out.values()):
            any_rows = True
            yield out
        if not any_rows and (start is not None or end is not None):
            raise self._empty_window(start, end, names)

    def _empty_window(self, start, end, names) -> EmptyWindowError:
        span = self.time_range()
        has = f"the log's samples run from {span[0]:g} s to {span[1]:g} s" if span else "the log has no samples"
        lo = "-inf" if start is None else f"{float(start):g}"
        hi = "+inf" if end is None else f"{float(end):g}"
        return EmptyWindowError(f"{self.path}: no samples of {', '.join(names)} in the window [{lo}, {hi}] s; {has}")

    def read(self, topics=None, *, start=None, end=None, every=None, scene: bool = False) -> RunLog:
        """The selection as one :class:`RunLog` (memory: what was selected)."""
        lo, hi = _window(start, end)
        every = _every(every)
        names = self._select(topics, scene)
        got: dict[str, list] = {tp: [] for tp in names}
        for piece in self._pieces(names, lo, hi, every):
            for tp, (arrays, _) in piece.items():
                got[tp].append(arrays)
        out = {}
        for tp in names:
            if got[tp]:
                out[tp] = _concat(got[tp])
            elif tp in TOPICS:
                out[tp] = _empty_like(tp)
        if (start is not None or end is not None) and not any(len(v.get("t", ())) for v in out.values()):
            raise self._empty_window(start, end, names)
        return RunLog(
            path=self.path,
            topics=out,
            config=self.config,
            status=self.status,
            attachments=dict(self.attachments),
            complete=self.complete,
        )

    def close(self) -> None:
        self._f.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _message_index(raw: bytes, ci: ChunkIndex, cids: set[int] | None) -> dict | None:
    """``{channel: (log_time, offset)}`` from the MessageIndex records after a chunk (``raw``
    starts at the chunk); None when they are missing or do not parse."""
    if not ci.message_index_offsets:
        return None  # a file written without message indexes
    out = {}
    base = ci.chunk_start_offset
    for cid, at in ci.message_index_offsets.items():
        if cids is not None and cid not in cids:
            continue
        pos = at - base
        if pos < ci.chunk_length or pos + 15 > len(raw) or raw[pos] != Opcode.MESSAGE_INDEX:
            return None
        (length,) = struct.unpack_from("<Q", raw, pos + 1)
        channel, n = struct.unpack_from("<HI", raw, pos + 9)
        if channel != cid or n % 16 or 6 + n > length or pos + 15 + n > len(raw):
            return None
        pairs = np.frombuffer(raw, dtype="<u8", count=n // 8, offset=pos + 15).reshape(-1, 2)
        lt, off = pairs[:, 0].astype(np.int64), pairs[:, 1].astype(np.int64)
        if len(off) > 1 and np.any(np.diff(off) <= 0):  # keep file order
            order = np.argsort(off, kind="stable")
            lt, off = lt[order], off[order]
        if len(off):
            out[cid] = (lt, off)
    return out


def _concat(blocks: list[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    if len(blocks) == 1:
        return blocks[0]
    out = {}
    for k in blocks[0]:
        parts = [b[k] for b in blocks]
        try:
            out[k] = np.concatenate(parts)
        except ValueError:  # a generic field whose rows change length: rows as objects
            rows = [r for p in parts for r in p]
            arr = np.empty(len(rows), dtype=object)
            for i, r in enumerate(rows):
                arr[i] = r
            out[k] = arr
    return out


def _empty_like(topic: str) -> dict[str, np.ndarray]:
    return _empty(topic) if topic in TOPICS else {"t": np.empty(0)}


def open_log(path, *, decoder: str = "auto") -> LogFile:
    """Open a log for reading: metadata now, data through :meth:`LogFile.read` / ``iter_chunks``."""
    return LogFile(path, decoder=decoder)


def read_log(
    path,
    topics: Sequence[str] | str | None = None,
    start: float | None = None,
    end: float | None = None,
    every: int | None = None,
    *,
    decoder: str = "auto",
    scene: bool = False,
) -> RunLog:
    """Read a log written by :class:`~umsnn_mj.log.writer.LogWriter` (or a ``.partial``).

    ``topics``: the topics to read (default: all but the Foxglove scene channels,
    schemas ``foxglove.*``: /tf, /scene, ..., which come only with ``scene=True``,
    decoded generically, one object per message). ``start``/``end``: a window in
    seconds, both ends inclusive (see the module docstring); ``every``: keep every
    k-th sample of each topic. ``decoder``: ``"auto"`` (numpy for this package's
    layout, protobuf otherwise), ``"numpy"`` (LogError if a topic is not in this
    package's layout) or ``"protobuf"`` (every message through ``mcap_protobuf``).
    Topics hold the messages in file order (the order written).
    """
    with LogFile(path, decoder=decoder) as lf:
        return lf.read(topics, start=start, end=end, every=every, scene=scene)


def iter_log(
    path,
    topics: Sequence[str] | str | None = None,
    start: float | None = None,
    end: float | None = None,
    every: int | None = None,
    *,
    decoder: str = "auto",
    scene: bool = False,
) -> Iterator[dict[str, dict[str, np.ndarray]]]:
    """:meth:`LogFile.iter_chunks` of the log at ``path``: the selection in time-aligned pieces."""
    with LogFile(path, decoder=decoder) as lf:
        yield from lf.iter_chunks(topics, start=start, end=end, every=every, scene=scene)


def _views(parts: list[tuple[np.ndarray, int, int, int]], width: int) -> np.ndarray:
    """The first ``width`` bytes of every message record in ``parts``, as (M, width)."""
    blocks = []
    for buf, start, step, count in parts:
        if start + (count - 1) * step + width > len(buf):
            raise ValueError("message record runs past its chunk")
        blocks.append(
            np.lib.stride_tricks.as_strided(buf[start:], shape=(count, width), strides=(step, 1), writeable=False)
        )
    return np.concatenate(blocks) if blocks else np.empty((0, width), dtype=np.uint8)


def _payloads(parts) -> list[bytes]:
    out = []
    for buf, start, step, count in parts:
        for k in range(count):
            off = start + k * step
            length = int.from_bytes(buf[off + 1 : off + 9].tobytes(), "little")
            out.append(buf[off + _MSG_PAYLOAD : off + 9 + length].tobytes())
    return out


def _empty(topic: str) -> dict[str, np.ndarray]:
    """A topic with no messages: shapes (0,) and (0, k); k = 0 for "alpha" (unknown)."""
    out = {"t": np.empty(0)}
    for f in proto.topic_fields(topic, 1):
        k = 0 if TOPICS[topic][f.name] == "alpha" else f.size
        out[f.name] = np.empty((0, k)) if f.repeated else np.empty(0)
    return out


def _fast_decode(topic: str, parts) -> dict[str, np.ndarray] | None:
    """numpy decode when every message has this package's fixed layout, else None."""
    if not parts:
        return _empty(topic)
    buf, start, _, _ = parts[0]
    size = int.from_bytes(buf[start + 1 : start + 9].tobytes(), "little") - 22
    alpha = [name for name, k in TOPICS[topic].items() if k == "alpha"]
    n_alpha = 1
    if alpha:  # the only free length: infer it from the message size
        extra = size - proto.message_dtype(topic, 1).itemsize
        if extra < 0 or extra % (8 * len(alpha)):
            return None
        n_alpha = 1 + extra // (8 * len(alpha))
    codec = _codec(topic, n_alpha)
    if codec is None:
        return None
    if codec.size != size:
        return None
    lengths = np.ascontiguousarray(_views(parts, 9)[:, 1:9]).view("<u8")[:, 0]
    if not np.all(lengths == 22 + size):
        return None  # messages of different sizes: not the fixed layout
    records = _views(parts, _MSG_PAYLOAD + size)
    return codec.decode(np.ascontiguousarray(records[:, _MSG_PAYLOAD:]).reshape(-1))


def _fast_decode_rows(topic: str, rows: np.ndarray) -> dict[str, np.ndarray] | None:
    """numpy decode of (n, payload size) message payloads of one size; None if not the layout."""
    codec = _codec_for_size(topic, rows.shape[1])
    if codec is None:
        return None
    return codec.decode(np.ascontiguousarray(rows).reshape(-1))


def _codec_for_size(topic: str, size: int) -> proto.TopicCodec | None:
    """The codec of ``topic`` whose messages are ``size`` bytes (infers the alpha length)."""
    alpha = [name for name, k in TOPICS[topic].items() if k == "alpha"]
    n_alpha = 1
    if alpha:
        extra = size - proto.message_dtype(topic, 1).itemsize
        if extra < 0 or extra % (8 * len(alpha)):
            return None
        n_alpha = 1 + extra // (8 * len(alpha))
    codec = _codec(topic, n_alpha)
    return codec if codec is not None and codec.size == size else None


def _is_repeated(fd) -> bool:
    """protobuf >= 6 has ``is_repeated`` (``label`` is gone in 7); older ones ``label``."""
    if hasattr(fd, "is_repeated"):
        return bool(fd.is_repeated)
    return fd.label == fd.LABEL_REPEATED


_NUMERIC = {
    "TYPE_DOUBLE",
    "TYPE_FLOAT",
    "TYPE_INT32",
    "TYPE_INT64",
    "TYPE_UINT32",
    "TYPE_UINT64",
    "TYPE_SINT32",
    "TYPE_SINT64",
    "TYPE_FIXED32",
    "TYPE_FIXED64",
    "TYPE_SFIXED32",
    "TYPE_SFIXED64",
    "TYPE_BOOL",
    "TYPE_ENUM",
}


def _generic_decode(channel: Channel, schema: Schema | None, parts, path: str):
    """Arrays per field through mcap_protobuf's decoder; None for non-protobuf channels.

    Numeric fields become arrays ((N,) or (N, k) for repeated fields of one length);
    anything else (strings, nested messages, ragged repeats) object arrays.
    """
    from mcap_protobuf.decoder import DecoderFactory

    try:
        decode = DecoderFactory().decoder_for(channel.message_encoding, schema)
    except Exception:  # noqa: BLE001 - a broken schema: the topic cannot be decoded
        return None
    if decode is None:
        return None  # not protobuf: not a topic of ours
    try:
        msgs = [decode(p) for p in _payloads(parts)]
        fields = (msgs[0] if msgs else decode(b"")).DESCRIPTOR.fields
    except Exception as exc:  # noqa: BLE001 - protobuf's DecodeError and friends
        raise LogError(
            f"{path}: a message on {channel.topic} does not decode with its schema ({type(exc).__name__})"
        ) from None
    out: dict[str, np.ndarray] = {}
    for fd in fields:
        numeric = any(fd.type == getattr(fd, name) for name in _NUMERIC)
        values = [getattr(m, fd.name) for m in msgs]
        if _is_repeated(fd):
            values = [list(v) for v in values]
            lengths = {len(v) for v in values}
            if numeric and len(lengths) <= 1:
                k = lengths.pop() if lengths else 0
                out[fd.name] = np.array(values, dtype=np.float64).reshape(len(values), k)
                continue
        elif numeric:
            out[fd.name] = np.array(values, dtype=np.float64 if fd.type == fd.TYPE_DOUBLE else None)
            continue
        arr = np.empty(len(values), dtype=object)
        for i, v in enumerate(values):
            arr[i] = v
        out[fd.name] = arr
    return out


@functools.lru_cache(maxsize=64)
def _codec(topic: str, n_alpha: int) -> proto.TopicCodec | None:
    try:
        return proto.TopicCodec(topic, n_alpha)
    except ValueError:
        return None
