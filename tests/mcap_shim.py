"""A stand-in, on mcap's own Writer, for a log writer with a channel API.

``add_channel(topic, schema_name=, schema_encoding=, schema_data=, message_encoding=)``
returns a channel id; ``write_messages(topic, log_time_ns, payloads)`` writes one
message per entry (``publish_time == log_time``). Used by the scene and live tests
to make MCAP files holding the scene channels.
"""

from __future__ import annotations

import numpy as np
from mcap.writer import CompressionType, Writer


class McapShim:
    def __init__(self, stream, *, library: str = "umsnn_mj/test-shim"):
        self._w = Writer(stream, compression=CompressionType.ZSTD)
        self._w.start(profile="", library=library)
        self._channels: dict[str, int] = {}
        self._seq: dict[str, int] = {}

    def add_channel(
        self, topic: str, *, schema_name: str, schema_encoding: str, schema_data: bytes, message_encoding: str
    ) -> int:
        sid = self._w.register_schema(name=schema_name, encoding=schema_encoding, data=schema_data)
        cid = self._w.register_channel(topic=topic, message_encoding=message_encoding, schema_id=sid)
        self._channels[topic] = cid
        self._seq[topic] = 0
        return cid

    def write_messages(self, topic: str, log_time_ns: np.ndarray, payloads: list[bytes]) -> None:
        cid = self._channels[topic]
        times = np.asarray(log_time_ns, dtype=np.uint64).tolist()
        if len(times) != len(payloads):
            raise ValueError(f"{topic}: {len(times)} times for {len(payloads)} payloads")
        for lt, data in zip(times, payloads):
            self._w.add_message(channel_id=cid, log_time=lt, publish_time=lt, data=data, sequence=self._seq[topic])
            self._seq[topic] += 1

    def finish(self) -> None:
        self._w.finish()
