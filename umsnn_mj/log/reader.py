"""Read a run log back into numpy arrays: :func:`read_log`.

The file is read front to back with the mcap stream reader (so a killed run's
``.partial`` file, which has no summary, reads too): chunks are decompressed and
checked (size, CRC) here, their Message records located with array operations
(the writer's step-by-step pattern is verified, not assumed), and each topic is
decoded either

* by numpy, when its schema is exactly the one this package writes and every
  message has the fixed layout (:class:`umsnn_mj.log.proto.TopicCodec`), or
* generically, through ``mcap_protobuf.decoder.DecoderFactory`` (any protobuf
  schema; also forced with ``decoder="protobuf"``, the check of the fast path).

The first record that cannot be read (cut short, bad CRC, garbage) ends the data:
``RunLog.complete`` is then False and the topics hold every message before it.
"""

from __future__ import annotations

import json
import os
import struct
import zlib
from io import BytesIO

import numpy as np
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, DataEnd, Footer, Header, Metadata, Schema
from mcap.stream_reader import StreamReader

from umsnn_mj.errors import LogError
from umsnn_mj.log import proto
from umsnn_mj.log.schema import TOPICS, RunLog
from umsnn_mj.log.writer import CONFIG_METADATA, JSON_KEY, MAGIC, PARTIAL_SUFFIX, STATUS_METADATA

_MSG_PAYLOAD = 9 + 22  # record header (opcode, length) + message header


class _Reader(StreamReader):
    """The mcap stream reader, skipping MessageIndex records instead of parsing them
    (one Python tuple per message; the offsets are found from the chunks instead)."""

    def _read_record(self, opcode: int, length: int):
        if opcode == Opcode.MESSAGE_INDEX:
            self._stream.read(length)
            return None
        return super()._read_record(opcode, length)


class _Channels:
    """Per channel: the chunks' buffers and the offsets of its Message records."""

    def __init__(self):
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        # cid -> [(chunk buffer, first record offset, stride, count)]
        self.parts: dict[int, list[tuple[np.ndarray, int, int, int]]] = {}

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
            length = int.from_bytes(data[pos + 1:pos + 9], "little")
            end = pos + 9 + length
            if end > n:
                raise ValueError("record cut short")
            if op == Opcode.MESSAGE:
                if length < 22:
                    raise ValueError("message record too short")
                cid = int.from_bytes(data[pos + 9:pos + 11], "little")
                seen = [c for c, _, _ in run]
                if cid in seen:  # the pattern repeats: jump over all its repetitions at once
                    run = run[seen.index(cid):]
                    jumped = self._repeat(buf, run, pos)
                    if jumped:
                        pos, run = jumped, []
                        continue
                    run = run[1:]
                run.append((cid, end - pos, pos))
                self.add(cid, buf, pos, 0, 1)
            elif op == Opcode.SCHEMA:
                s = Schema.read(_body(data[pos + 9:end]))
                self.schemas[s.id] = s
            elif op == Opcode.CHANNEL:
                c = Channel.read(_body(data[pos + 9:end]))
                self.channels[c.id] = c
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
            dt = np.dtype({"names": ["op", "len", "ch"], "formats": ["u1", "<u8", "<u2"],
                           "offsets": [rel, rel + 1, rel + 9], "itemsize": period})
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


def _body(data: bytes) -> ReadDataStream:
    return ReadDataStream(BytesIO(data))


def _chunk_records(chunk: Chunk) -> bytes:
    if chunk.compression == "":
        data = chunk.data
    elif chunk.compression == "lz4":
        import lz4.frame

        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "zstd":
        import zstandard

        data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
    else:
        raise ValueError(f"unsupported chunk compression {chunk.compression!r}")
    if len(data) != chunk.uncompressed_size:
        raise ValueError("chunk size mismatch")
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    return data


def _json_metadata(m: Metadata, path: str) -> dict:
    if JSON_KEY not in m.metadata:
        return dict(m.metadata)
    try:
        value = json.loads(m.metadata[JSON_KEY])
    except ValueError:
        raise LogError(f"{path}: metadata {m.name!r} is not valid JSON") from None
    return value if isinstance(value, dict) else {"value": value}


def read_log(path: str | os.PathLike, *, decoder: str = "auto", scene: bool = False) -> RunLog:
    """Read a log written by :class:`~umsnn_mj.log.writer.LogWriter` (or a ``.partial``).

    ``decoder``: ``"auto"`` (numpy for this package's layout, protobuf otherwise),
    ``"numpy"`` (LogError if a topic is not in this package's layout) or
    ``"protobuf"`` (every message through ``mcap_protobuf``'s DecoderFactory).
    Topics hold the messages in file order (the order written). The Foxglove scene
    channels (schemas ``foxglove.*``: /tf, /scene, ...) are for Foxglove and are skipped
    unless ``scene=True`` (they then decode generically, one object per message).
    """
    if decoder not in ("auto", "numpy", "protobuf"):
        raise ValueError(f"decoder must be 'auto', 'numpy' or 'protobuf', got {decoder!r}")
    path = os.fspath(path)
    if not os.path.isfile(path):
        hint = ""
        if os.path.isfile(path + PARTIAL_SUFFIX):
            hint = f" (but {path + PARTIAL_SUFFIX} exists: the run was killed or is still running)"
        raise LogError(f"{path}: no such log file{hint}")
    size = os.path.getsize(path)
    if size == 0:
        raise LogError(f"{path}: empty file, not an MCAP log")
    with open(path, "rb") as f:
        if f.read(len(MAGIC)) != MAGIC:
            raise LogError(f"{path}: not an MCAP file (bad magic bytes)")
        f.seek(0)
        return _read(f, path, decoder, scene)


def _read(f, path: str, decoder: str, scene: bool = False) -> RunLog:
    found = _Channels()
    header = None
    metadata: dict[str, Metadata] = {}
    attachments: dict[str, bytes] = {}
    complete = False
    try:
        for rec in _Reader(f, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                found.walk(_chunk_records(rec))
            elif isinstance(rec, Header):
                header = rec
            elif isinstance(rec, Schema):
                found.schemas.setdefault(rec.id, rec)
            elif isinstance(rec, Channel):
                found.channels.setdefault(rec.id, rec)
            elif isinstance(rec, Metadata):
                metadata[rec.name] = rec
            elif isinstance(rec, Attachment):
                attachments[rec.name] = rec.data
            elif isinstance(rec, DataEnd):
                pass
            elif isinstance(rec, Footer):
                complete = True
            elif type(rec).__name__ == "Message":  # unchunked file
                data = _message_record(rec)
                found.walk(data)
    except Exception:  # noqa: BLE001 - any failure (short read, bad CRC, missing end
        complete = False  # magic, garbage) means the file was cut there: keep what came before

    if header is None:
        raise LogError(f"{path}: MCAP magic but no readable header (cut short or corrupt)")
    ours = header.library.startswith("umsnn_mj/")
    our_schemas = any(s.name.startswith(proto.PACKAGE + ".") for s in found.schemas.values())
    if not (ours or our_schemas or CONFIG_METADATA in metadata):
        raise LogError(f"{path}: an MCAP file, but not a umsnn_mj run log "
                       f"(written by {header.library or 'an unnamed library'!r}, no umsnn_mj topics)")

    topics: dict[str, dict[str, np.ndarray]] = {}
    for cid, channel in sorted(found.channels.items(), key=lambda kv: kv[0]):
        schema = found.schemas.get(channel.schema_id)
        if not scene and schema is not None and schema.name.startswith("foxglove."):
            continue
        arrays = _decode_channel(channel, schema, found.parts.get(cid, []), decoder, path)
        if arrays is not None:
            topics[channel.topic] = arrays

    if ours:  # a run killed before its first chunk still shows every topic, empty
        for topic in TOPICS:
            if topic not in topics:
                topics[topic] = _empty(topic)
    config = _json_metadata(metadata[CONFIG_METADATA], path) if CONFIG_METADATA in metadata else {}
    status = _json_metadata(metadata[STATUS_METADATA], path) if STATUS_METADATA in metadata else {}
    return RunLog(path=path, topics=topics, config=config, status=status,
                  attachments=attachments, complete=complete)


def _message_record(rec) -> bytes:
    """Re-serialize a loose Message record (unchunked files) so walk() can index it."""
    body = struct.pack("<HIQQ", rec.channel_id, rec.sequence, rec.log_time, rec.publish_time) + rec.data
    return struct.pack("<BQ", Opcode.MESSAGE, len(body)) + body


def _views(parts: list[tuple[np.ndarray, int, int, int]], width: int) -> np.ndarray:
    """The first ``width`` bytes of every message record in ``parts``, as (M, width)."""
    blocks = []
    for buf, start, step, count in parts:
        if start + (count - 1) * step + width > len(buf):
            raise ValueError("message record runs past its chunk")
        blocks.append(np.lib.stride_tricks.as_strided(
            buf[start:], shape=(count, width), strides=(step, 1), writeable=False))
    return np.concatenate(blocks) if blocks else np.empty((0, width), dtype=np.uint8)


def _payloads(parts) -> list[bytes]:
    out = []
    for buf, start, step, count in parts:
        for k in range(count):
            off = start + k * step
            length = int.from_bytes(buf[off + 1:off + 9].tobytes(), "little")
            out.append(buf[off + _MSG_PAYLOAD:off + 9 + length].tobytes())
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
    size = int.from_bytes(buf[start + 1:start + 9].tobytes(), "little") - 22
    alpha = [name for name, k in TOPICS[topic].items() if k == "alpha"]
    n_alpha = 1
    if alpha:  # the only free length: infer it from the message size
        extra = size - proto.message_dtype(topic, 1).itemsize
        if extra < 0 or extra % (8 * len(alpha)):
            return None
        n_alpha = 1 + extra // (8 * len(alpha))
    try:
        codec = proto.TopicCodec(topic, n_alpha)
    except ValueError:
        return None
    if codec.size != size:
        return None
    lengths = np.ascontiguousarray(_views(parts, 9)[:, 1:9]).view("<u8")[:, 0]
    if not np.all(lengths == 22 + size):
        return None  # messages of different sizes: not the fixed layout
    records = _views(parts, _MSG_PAYLOAD + size)
    return codec.decode(np.ascontiguousarray(records[:, _MSG_PAYLOAD:]).reshape(-1))


def _is_repeated(fd) -> bool:
    """protobuf >= 6 has ``is_repeated`` (``label`` is gone in 7); older ones ``label``."""
    if hasattr(fd, "is_repeated"):
        return bool(fd.is_repeated)
    return fd.label == fd.LABEL_REPEATED


_NUMERIC = {"TYPE_DOUBLE", "TYPE_FLOAT", "TYPE_INT32", "TYPE_INT64", "TYPE_UINT32", "TYPE_UINT64",
            "TYPE_SINT32", "TYPE_SINT64", "TYPE_FIXED32", "TYPE_FIXED64", "TYPE_SFIXED32",
            "TYPE_SFIXED64", "TYPE_BOOL", "TYPE_ENUM"}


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
        raise LogError(f"{path}: a message on {channel.topic} does not decode with its schema "
                       f"({type(exc).__name__})") from None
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


def _decode_channel(channel: Channel, schema: Schema | None, parts, decoder: str, path: str):
    mine = (
        channel.topic in TOPICS
        and channel.message_encoding == proto.MESSAGE_ENCODING
        and schema is not None
        and schema.encoding == proto.SCHEMA_ENCODING
        and schema.name == proto.message_name(channel.topic)
        and schema.data == proto.file_descriptor_set(channel.topic)
    )
    if decoder != "protobuf" and mine:
        arrays = _fast_decode(channel.topic, parts)
        if arrays is not None:
            return arrays
    if decoder == "numpy":
        raise LogError(f"{path}: topic {channel.topic} is not in this package's fixed layout")
    return _generic_decode(channel, schema, parts, path)
