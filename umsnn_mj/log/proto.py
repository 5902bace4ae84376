"""Protobuf schemas for the log topics, and a numpy encoder/decoder of their fixed layout.

Each topic of :data:`umsnn_mj.log.schema.TOPICS` becomes one proto3 message in
package ``umsnn_mj`` (``/state`` -> ``umsnn_mj.State``)::

    message State {
      double t = 1;             // simulated time, s
      repeated double q = 2;    // size > 1 (or "alpha"): packed repeated double
      repeated double qdot = 3;
    }                           // size 1: plain double

The MCAP schema of a channel is the serialized ``FileDescriptorSet`` holding that
one file, so any protobuf reader (Foxglove, ``mcap_protobuf.decoder``) decodes
the messages with nothing but the file.

Every message of a topic has the same bytes layout, because the writer always
emits every field (also zeros, which proto3 serializers would omit; parsers accept
both) and each vector has a fixed length::

    0x09 <t: 8 bytes>  then per field, in order, with tag (number << 3 | wire type):
      scalar: <tag | 1> <8 bytes>
      vector: <tag | 2> <8 k> <8 k bytes>        (packed, k <= 15 so one length byte)

all doubles little-endian. :func:`message_dtype` is that layout as a numpy
structured dtype: :func:`encode` writes N messages at once, :func:`decode` reads
them back, and both are checked against the real protobuf classes in the tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from google.protobuf import descriptor_pb2

from umsnn_mj.log.schema import TOPICS

PACKAGE = "umsnn_mj"
SCHEMA_ENCODING = "protobuf"
MESSAGE_ENCODING = "protobuf"

_WIRE_I64 = 1  # fixed 64-bit (double)
_WIRE_LEN = 2  # length-delimited (packed repeated)
_MAX_VECTOR = 15  # 8 * 15 = 120 < 128: the packed length fits one varint byte


@dataclass(frozen=True)
class Field:
    """One field of a topic's message: proto field ``number``, ``size`` doubles."""

    name: str
    number: int
    size: int
    repeated: bool  # True: packed ``repeated double`` (shape (N, size)); False: ``double``


def message_name(topic: str) -> str:
    """Fully qualified message name of a topic: ``/state`` -> ``umsnn_mj.State``."""
    words = topic.strip("/").replace("/", "_").split("_")
    return PACKAGE + "." + "".join(w[:1].upper() + w[1:] for w in words)


def topic_fields(topic: str, n_alpha: int) -> list[Field]:
    """The fields of ``topic`` after ``t`` (number 1), sizes resolved with ``n_alpha``.

    ``"alpha"`` fields are always vectors (``repeated double``), even when
    ``n_alpha == 1``, so a field's shape does not depend on the plant.
    """
    if topic not in TOPICS:
        raise ValueError(f"unknown topic {topic!r}; known: {', '.join(TOPICS)}")
    out = []
    for i, (name, size) in enumerate(TOPICS[topic].items()):
        if size == "alpha":
            k, repeated = int(n_alpha), True
        else:
            k, repeated = int(size), int(size) > 1
        if not 1 <= k <= _MAX_VECTOR:
            raise ValueError(f"{topic} {name}: size {k} is outside 1..{_MAX_VECTOR}")
        out.append(Field(name=name, number=i + 2, size=k, repeated=repeated))
    return out


def file_descriptor_set(topic: str) -> bytes:
    """Serialized ``FileDescriptorSet`` (one proto3 file, one message) for ``topic``.

    Independent of ``n_alpha``: vector lengths are not part of a protobuf schema.
    Serialized deterministically, so the same topic always gives the same bytes.
    """
    full = message_name(topic)
    fdp = descriptor_pb2.FileDescriptorProto(
        name=f"{PACKAGE}/{topic.strip('/').replace('/', '_')}.proto",
        package=PACKAGE,
        syntax="proto3",
    )
    msg = fdp.message_type.add(name=full.split(".")[-1])
    fdt = descriptor_pb2.FieldDescriptorProto
    msg.field.add(name="t", number=1, type=fdt.TYPE_DOUBLE, label=fdt.LABEL_OPTIONAL)
    for f in topic_fields(topic, n_alpha=1):
        msg.field.add(
            name=f.name,
            number=f.number,
            type=fdt.TYPE_DOUBLE,
            label=fdt.LABEL_REPEATED if f.repeated else fdt.LABEL_OPTIONAL,
        )
    fds = descriptor_pb2.FileDescriptorSet(file=[fdp])
    return fds.SerializeToString(deterministic=True)


def message_dtype(topic: str, n_alpha: int) -> np.dtype:
    """numpy structured dtype (unaligned) of one encoded message of ``topic``."""
    spec: list[tuple] = [("_tag_t", "u1"), ("t", "<f8")]
    for f in topic_fields(topic, n_alpha):
        if f.repeated:
            spec += [(f"_tag_{f.name}", "u1"), (f"_len_{f.name}", "u1"), (f.name, "<f8", (f.size,))]
        else:
            spec += [(f"_tag_{f.name}", "u1"), (f.name, "<f8")]
    return np.dtype(spec)  # packed: no padding between fields


def _constants(topic: str, n_alpha: int) -> dict[str, int]:
    """The tag and length bytes of the layout: column name -> constant byte."""
    const = {"_tag_t": (1 << 3) | _WIRE_I64}
    for f in topic_fields(topic, n_alpha):
        if f.repeated:
            const[f"_tag_{f.name}"] = (f.number << 3) | _WIRE_LEN
            const[f"_len_{f.name}"] = 8 * f.size
        else:
            const[f"_tag_{f.name}"] = (f.number << 3) | _WIRE_I64
    return const


class TopicCodec:
    """Encoder/decoder of one topic's fixed layout (built once per file)."""

    def __init__(self, topic: str, n_alpha: int):
        self.topic = topic
        self.n_alpha = int(n_alpha)
        self.fields = topic_fields(topic, n_alpha)
        self.dtype = message_dtype(topic, n_alpha)
        self.size = self.dtype.itemsize  # bytes per message
        self._const = _constants(topic, n_alpha)
        # One message with the constant bytes set and a zero payload.
        self.template = np.zeros((), dtype=self.dtype)
        for name, value in self._const.items():
            self.template[name] = value

    def encode(self, t: np.ndarray, values: dict[str, np.ndarray]) -> np.ndarray:
        """N messages as a structured array (``.tobytes()`` is N * size bytes).

        ``t`` has shape (N,); ``values[field]`` (N,) or (N, k), already validated.
        """
        out = np.empty(len(t), dtype=self.dtype)
        out[...] = self.template
        self.fill(out, t, values)
        return out

    def fill(self, out: np.ndarray, t: np.ndarray, values: dict[str, np.ndarray]) -> None:
        """Write the payload into ``out`` (a view of this dtype whose constants are set)."""
        out["t"] = t
        for f in self.fields:
            out[f.name] = values[f.name]

    def decode(self, buf: bytes | np.ndarray, n: int | None = None) -> dict[str, np.ndarray] | None:
        """Fields of N concatenated messages, or None if the bytes are not this layout."""
        raw = np.frombuffer(buf, dtype=np.uint8) if not isinstance(buf, np.ndarray) else buf
        if raw.size % self.size:
            return None
        arr = raw.view(self.dtype)
        if n is not None and arr.size != n:
            return None
        for name, value in self._const.items():
            if not np.all(arr[name] == value):
                return None
        out = {"t": arr["t"].astype(np.float64)}  # astype copies into aligned native arrays
        for f in self.fields:
            out[f.name] = arr[f.name].astype(np.float64)
        return out


def encode_reference(topic: str, t: float, values: dict[str, np.ndarray], message_class) -> bytes:
    """One message through the protobuf classes (the plain path the fast one is tested against)."""
    msg = message_class(t=float(t))
    for name, value in values.items():
        v = np.asarray(value, dtype=np.float64)
        if v.ndim:
            getattr(msg, name).extend(v.tolist())
        else:
            setattr(msg, name, float(v))
    return msg.SerializeToString()


def message_class(topic: str):
    """The generated protobuf class of ``topic`` (built from :func:`file_descriptor_set`)."""
    from google.protobuf import descriptor_pool, message_factory

    fds = descriptor_pb2.FileDescriptorSet.FromString(file_descriptor_set(topic))
    pool = descriptor_pool.DescriptorPool()
    for fdp in fds.file:
        pool.Add(fdp)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(message_name(topic)))
