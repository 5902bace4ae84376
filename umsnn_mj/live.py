"""Live view of a run in Foxglove: the log's topics and the 3D scene over a local WebSocket.

:class:`LiveServer` starts foxglove-sdk's WebSocket server on a loopback address and
advertises the seven protobuf topics of :data:`umsnn_mj.log.schema.TOPICS` (schemas
from :func:`umsnn_mj.log.proto.file_descriptor_set`, exactly the log's) and, with a
:class:`umsnn_mj.log.scene.SceneStream`, the scene channels. The run loop calls
:meth:`LiveServer.on_chunk` with every chunk it logs; a thinned subset is published,
encoded exactly like the log (:class:`umsnn_mj.log.proto.TopicCodec`), each message
stamped with its simulated time in ns (the log's ``log_time``).

Rates (defaults, and the measurements behind them):

* numeric topics at ``rate_hz`` = 50 Hz of simulated time: the first sample of every
  20 ms. In 20 s default runs of both plants, at least 99.8 % of the power of q, tau
  and chi_hat is below 25 Hz (the Nyquist frequency of 50 Hz), and a 30 s live plot
  holds 1,500 points per series, which the Plot panel redraws without falling
  behind; 1 kHz (the log) would be 20x that for nothing a screen can show.
* the 3D scene (``/tf``) at ``scene_rate_hz`` = 30 Hz: every other frame of the
  log's 60 Hz scene. The fastest joint (the cart's pendulum, 3.75 rad/s at most in
  the default run) moves 0.125 rad per frame, which reads as smooth motion; half
  the 3D panel's work of 60 Hz.

``realtime=True`` paces the run to the wall clock: each message is published when
the wall time since the first chunk equals its simulated time since the first
sample, sleeping in :meth:`on_chunk` as needed (a run slower than real time is
never slowed further). ``realtime=False`` never waits: messages go out as the run
produces them, and so that a run far faster than real time does not flood a
browser, at most ``rate_hz`` (``scene_rate_hz``) messages per topic per wall second
are sent (a token bucket holding at most one second's worth), picked evenly over
the chunk; the rest are skipped (the MCAP log has everything). The server itself
never blocks the publisher: each viewer has a bounded queue whose oldest messages
are dropped when it falls behind.

Subprotocols: foxglove-sdk's server accepts only ``foxglove.sdk.v1`` and
``foxglove.sdk.v1.1``; Foxglove's own ``@foxglove/ws-protocol`` client and older
Lichtblick releases offer only ``foxglove.websocket.v1`` (the same messages under its
former name). So the sdk's server listens on a free loopback port of its own and
:class:`_Front`, a byte-for-byte TCP relay, listens on the requested port: a handshake
that offers ``foxglove.websocket.v1`` and no ``foxglove.sdk.*`` reaches the sdk as
``foxglove.sdk.v1``, and the answer names ``foxglove.websocket.v1`` again; every other
byte passes unchanged.

The one-off ``SceneUpdate`` messages (geometry) are sent at the start and again
after any viewer subscribes to a scene topic (on its next chunk), so a viewer that
connects mid-run still gets the geometry.
"""

from __future__ import annotations

import ipaddress
import math
import re
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Self

import numpy as np

from umsnn_mj.errors import ConfigError
from umsnn_mj.log import proto
from umsnn_mj.log.scene import REFERENCE_SCENE_TOPIC, SCENE_TOPIC, TF_TOPIC
from umsnn_mj.log.schema import TOPICS

DEFAULT_PORT = 8765
DEFAULT_RATE_HZ = 50.0
DEFAULT_SCENE_RATE_HZ = 30.0
SDK_SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.sdk.v1.1")  # what foxglove-sdk 0.30's server accepts
LEGACY_SUBPROTOCOL = "foxglove.websocket.v1"  # @foxglove/ws-protocol's FoxgloveClient, Lichtblick
SUBPROTOCOLS = (*SDK_SUBPROTOCOLS, LEGACY_SUBPROTOCOL)  # what a viewer of LiveServer may offer
_EPS_TICK = 1e-6  # periods: a sample 1 us short of a period boundary counts as reaching it


def _check_rate(name: str, value) -> float:
    if not (isinstance(value, (int, float)) and math.isfinite(value) and value > 0):
        raise ConfigError(f"{name} {value!r}: must be a positive number of Hz")
    return float(value)


def _check_host(host: str) -> str:
    if host == "localhost":
        return host
    try:
        ok = ipaddress.ip_address(host).is_loopback
    except ValueError:
        ok = False
    if not ok:
        raise ConfigError(f"live host {host!r}: only loopback addresses are served (127.0.0.1, ::1, localhost)")
    return host


class _Thinner:
    """The first sample of every period 1 / rate_hz of simulated time, chunk by chunk."""

    def __init__(self, rate_hz: float):
        self.rate_hz = rate_hz
        self.t0: int | None = None  # ns
        self.last_period: int = -1

    def select(self, times_ns: np.ndarray) -> np.ndarray:
        times_ns = np.asarray(times_ns, dtype=np.uint64)
        if times_ns.size == 0:
            return np.empty(0, dtype=np.int64)
        if self.t0 is None:
            self.t0 = int(times_ns[0])
        rel = (times_ns.astype(np.float64) - self.t0) * 1e-9
        period = np.floor(rel * self.rate_hz + _EPS_TICK).astype(np.int64)
        prev = np.concatenate([[self.last_period], period[:-1]])
        idx = np.flatnonzero(period > prev)
        self.last_period = max(self.last_period, int(period[-1]))
        return idx


class _Bucket:
    """Tokens at ``rate`` per wall second, at most ``rate`` held (one second's burst)."""

    def __init__(self, rate: float, clock):
        self.rate = rate
        self.clock = clock
        self.tokens = rate
        self.t = None

    def take(self, n: int) -> int:
        now = self.clock()
        if self.t is not None:
            self.tokens = min(self.rate, self.tokens + (now - self.t) * self.rate)
        self.t = now
        k = min(n, int(self.tokens))
        self.tokens -= k
        return k


def _spread(idx: np.ndarray, k: int) -> np.ndarray:
    """``k`` of ``idx`` picked evenly, the last one always among them."""
    if k >= len(idx):
        return idx
    if k <= 0:
        return idx[:0]
    pos = np.unique(np.round(np.linspace(len(idx) - 1, 0, k)).astype(np.int64))
    return idx[pos]


@dataclass
class LiveStats:
    """What the server did: messages published and skipped per topic, seconds slept."""

    published: dict[str, int] = field(default_factory=dict)
    skipped: dict[str, int] = field(default_factory=dict)
    slept_s: float = 0.0
    scene_sends: int = 0

    def _add(self, d: dict, topic: str, n: int) -> None:
        d[topic] = d.get(topic, 0) + int(n)


class LiveServer:
    """Serve a run live to Foxglove on ``ws://host:port`` (loopback only).

    ``port=0`` picks a free port (see :attr:`port`). ``scene`` is the run's
    :class:`umsnn_mj.log.scene.SceneStream` (None: no 3D). ``n_alpha`` is the
    plant's number of adapted parameters (None: read from the first chunk's
    ``/adaptation`` ``alpha_hat``). ``clock`` and ``sleep`` are the wall clock and
    the sleep the pacing uses (tests pass their own).
    """

    def __init__(
        self,
        *,
        port: int = DEFAULT_PORT,
        host: str = "127.0.0.1",
        rate_hz: float = DEFAULT_RATE_HZ,
        scene_rate_hz: float = DEFAULT_SCENE_RATE_HZ,
        realtime: bool = False,
        scene=None,
        n_alpha: int | None = None,
        name: str = "umsnn-mj",
        message_backlog_size: int = 1024,
        clock=time.perf_counter,
        sleep=time.sleep,
    ):
        import foxglove

        host = _check_host(host)
        self.rate_hz = _check_rate("live rate", rate_hz)
        self.scene_rate_hz = _check_rate("live scene rate", scene_rate_hz)
        if not (isinstance(port, int) and 0 <= port <= 65535):
            raise ConfigError(f"live port {port!r}: must be an integer 0..65535 (0: any free port)")
        self.realtime = bool(realtime)
        self.scene = scene
        self.n_alpha = n_alpha
        self._clock, self._sleep = clock, sleep
        self._codecs: dict[str, proto.TopicCodec] = {}
        self._ctx = foxglove.Context()
        self._channels: dict[str, foxglove.Channel] = {}
        for topic in TOPICS:
            self._add(topic, proto.message_name(topic), proto.SCHEMA_ENCODING, proto.file_descriptor_set(topic))
        self._initial: list = []
        if scene is not None:
            for topic, schema_name, encoding, data in scene.channels():
                self._add(topic, schema_name, encoding, data)
        self._thin = _Thinner(self.rate_hz)
        self._thin_scene = _Thinner(self.scene_rate_hz)
        self._bucket = _Bucket(self.rate_hz, clock)
        self._bucket_scene = _Bucket(self.scene_rate_hz, clock)
        self._scene_due = threading.Event()
        self._wall0: float | None = None
        self._sim0: int | None = None  # ns
        self._last_ns = 0
        self.stats = LiveStats()
        from foxglove.websocket import Capability

        self._host = host
        try:  # the sdk's server on a free loopback port of its own, behind the front
            server = foxglove.start_server(
                name=name,
                host="127.0.0.1",
                port=0,
                context=self._ctx,
                capabilities=[Capability.Time],
                supported_encodings=[proto.MESSAGE_ENCODING],
                server_listener=_Listener(self._scene_due),
                message_backlog_size=message_backlog_size,
            )
        except RuntimeError as exc:  # FoxgloveError
            raise ConfigError(f"live server: {exc}") from None
        try:
            self._front = _Front(host, port, int(server.port))  # a busy port fails here
        except ConfigError:
            server.stop()
            raise
        self._server = server
        if scene is not None:
            self._initial = scene.initial()
            self._send_scene(0)

    def _add(self, topic: str, schema_name: str, encoding: str, data: bytes) -> None:
        import foxglove

        self._channels[topic] = foxglove.Channel(
            topic,
            schema=foxglove.Schema(name=schema_name, encoding=encoding, data=data),
            message_encoding=proto.MESSAGE_ENCODING,
            context=self._ctx,
        )

    # --- what a viewer needs ----------------------------------------------------------

    @property
    def port(self) -> int:
        return self._front.port

    @property
    def url(self) -> str:
        host = f"[{self._host}]" if ":" in self._host else self._host
        return f"ws://{host}:{self.port}"

    def app_url(self) -> str | None:
        """The Foxglove web app's address that opens this server as a data source."""
        from urllib.parse import parse_qsl, urlencode, urlsplit, urlunsplit

        raw = self._server.app_url()
        if raw is None:
            return None
        parts = urlsplit(raw)
        query = [(k, self.url if k == "ds.url" else v) for k, v in parse_qsl(parts.query)]
        return urlunsplit(parts._replace(query=urlencode(query)))

    def topics(self) -> list[str]:
        return list(self._channels)

    # --- the run loop's call ------------------------------------------------------------

    def on_chunk(self, t, data, scene_messages=None) -> None:
        """Publish the thinned subset of one logged chunk.

        ``t`` (N,) simulated s; ``data[topic][field]`` the chunk's arrays as the log
        writer takes them ((N,) or (N, k)); ``scene_messages`` what
        :meth:`SceneStream.on_chunk` returned for the same chunk, or None: then the
        server's own ``scene`` poses only the samples it publishes (from ``/state`` q
        and ``/reference`` q_d), which costs nothing for the frames a viewer never gets.
        """
        t = np.asarray(t, dtype=np.float64).reshape(-1)
        ns = np.rint(t * 1e9).astype(np.uint64)
        if self._sim0 is None and ns.size:
            self._sim0 = int(ns[0])
            self._wall0 = self._clock()
        if self._scene_due.is_set():
            self._scene_due.clear()
            self._send_scene(int(ns[0]) if ns.size else self._last_ns)
        batches = []  # (log_time_ns array, topic, payloads)
        idx = self._thin.select(ns)
        if idx.size:
            if not self.realtime:
                keep = _spread(idx, self._bucket.take(len(idx)))
                for topic in data:
                    self.stats._add(self.stats.skipped, topic, len(idx) - len(keep))
                idx = keep
            for topic, fields in data.items():
                if topic not in TOPICS or not idx.size:
                    continue
                codec = self._codec(topic, data)
                rows = codec.encode(t[idx], {f.name: np.asarray(fields[f.name])[idx] for f in codec.fields})
                batches.append((ns[idx], topic, [r.tobytes() for r in rows]))
        if scene_messages is None and self.scene is not None and "/state" in data:
            sel = self._thin_scene.select(ns)
            if not self.realtime:
                keep = _spread(sel, self._bucket_scene.take(len(sel)))
                self.stats._add(self.stats.skipped, TF_TOPIC, len(sel) - len(keep))
                sel = keep
            q = np.asarray(data["/state"]["q"])[sel]
            q_d = np.asarray(data["/reference"]["q_d"])[sel] if "/reference" in data else None
            ok = np.all(np.isfinite(q), axis=1)
            if q_d is not None:
                ok &= np.all(np.isfinite(q_d), axis=1)
            sel = sel[ok]
            if sel.size:
                payloads = self.scene.transforms(
                    q[ok], q_d[ok] if (q_d is not None and self.scene.ghost) else None, ns[sel]
                )
                batches.append((ns[sel], TF_TOPIC, payloads))
        for topic, times, payloads in scene_messages or ():
            if topic != TF_TOPIC:
                continue
            times = np.asarray(times, dtype=np.uint64)
            sel = self._thin_scene.select(times)
            if not self.realtime:
                keep = _spread(sel, self._bucket_scene.take(len(sel)))
                self.stats._add(self.stats.skipped, topic, len(sel) - len(keep))
                sel = keep
            if sel.size:
                batches.append((times[sel], topic, [payloads[i] for i in sel]))
        if self.realtime:
            self._publish_paced(batches)
        else:
            for times, topic, payloads in batches:
                self._publish(topic, times, payloads)
        if ns.size:
            self._last_ns = max(self._last_ns, int(ns[-1]))
            self._server.broadcast_time(self._last_ns)

    def _codec(self, topic: str, data) -> proto.TopicCodec:
        codec = self._codecs.get(topic)
        if codec is None:
            if self.n_alpha is None:
                alpha = data.get("/adaptation", {}).get("alpha_hat")
                self.n_alpha = int(np.asarray(alpha).shape[1]) if alpha is not None else 1
            codec = self._codecs[topic] = proto.TopicCodec(topic, self.n_alpha)
        return codec

    def _publish(self, topic: str, times, payloads) -> None:
        ch = self._channels[topic]
        for lt, p in zip(np.asarray(times, dtype=np.uint64).tolist(), payloads):
            ch.log(p, log_time=lt)
        self.stats._add(self.stats.published, topic, len(payloads))

    def _publish_paced(self, batches) -> None:
        """Every message in time order, each when the wall clock reaches its time."""
        items = [
            (int(lt), k, topic, p)
            for k, (times, topic, payloads) in enumerate(batches)
            for lt, p in zip(np.asarray(times, dtype=np.uint64).tolist(), payloads)
        ]
        items.sort(key=lambda it: (it[0], it[1]))
        for lt, _, topic, p in items:
            due = self._wall0 + (lt - self._sim0) * 1e-9
            wait = due - self._clock()
            if wait > 0:
                self._sleep(wait)
                self.stats.slept_s += wait
            self._channels[topic].log(p, log_time=lt)
            self.stats._add(self.stats.published, topic, 1)
            self._server.broadcast_time(lt)

    def _send_scene(self, log_time_ns: int) -> None:
        for topic, _, payloads in self._initial:
            for p in payloads:
                self._channels[topic].log(p, log_time=int(log_time_ns))
        self.stats.scene_sends += 1

    # --- lifetime -----------------------------------------------------------------------

    def close(self) -> None:
        """Stop the server (viewers are disconnected); idempotent."""
        server, self._server = getattr(self, "_server", None), None
        if server is not None:
            self._front.close()
            server.stop()
            for ch in self._channels.values():
                ch.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class _Listener:
    """Sets ``due`` when a viewer subscribes to a scene topic (the geometry is resent)."""

    def __init__(self, due: threading.Event):
        self._due = due

    def on_subscribe(self, client, channel) -> None:
        if channel.topic in (SCENE_TOPIC, REFERENCE_SCENE_TOPIC):
            self._due.set()

    def on_unsubscribe(self, client, channel) -> None:
        return None


_HEAD_MAX = 64 * 1024  # bytes: an HTTP upgrade request or answer longer than this is refused
_PROTO_HEADER = re.compile(rb"^sec-websocket-protocol:(.*)$", re.IGNORECASE | re.MULTILINE)


def _read_head(sock: socket.socket) -> tuple[bytes, bytes] | None:
    """An HTTP head (through the blank line) and whatever followed it; None if the peer
    closed first or the head exceeds :data:`_HEAD_MAX`."""
    buf = b""
    while b"\r\n\r\n" not in buf:
        if len(buf) > _HEAD_MAX:
            return None
        part = sock.recv(4096)
        if not part:
            return None
        buf += part
    end = buf.index(b"\r\n\r\n") + 4
    return buf[:end], buf[end:]


def _offered(head: bytes) -> list[str]:
    return [
        p.strip().decode("latin-1")
        for m in _PROTO_HEADER.finditer(head)
        for p in m.group(1).strip().split(b",")
        if p.strip()
    ]


def _set_protocol(head: bytes, value: str) -> bytes:
    """``head`` with its Sec-WebSocket-Protocol header(s) replaced by one naming ``value``."""
    lines = [ln for ln in head[:-4].split(b"\r\n") if not _PROTO_HEADER.match(ln)]
    lines.insert(1, b"Sec-WebSocket-Protocol: " + value.encode())
    return b"\r\n".join(lines) + b"\r\n\r\n"


class _Front:
    """A TCP relay on ``host:port`` in front of the sdk's server on ``127.0.0.1:backend``.

    A client offering ``foxglove.websocket.v1`` and no ``foxglove.sdk.*`` is introduced
    to the sdk as ``foxglove.sdk.v1`` and told ``foxglove.websocket.v1`` back (the
    Sec-WebSocket-Accept key does not depend on the subprotocol); every other byte, both
    ways, is relayed unchanged. One accept thread, two relay threads per viewer.
    """

    def __init__(self, host: str, port: int, backend: int):
        self.backend = backend
        family = socket.AF_INET6 if ":" in host else socket.AF_INET
        self._sock = socket.socket(family, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self._sock.bind((host, port))
            self._sock.listen(16)
        except OSError as exc:
            self._sock.close()
            raise ConfigError(f"live server on {host}:{port}: {exc.strerror or exc}; choose another --port") from None
        self.port = int(self._sock.getsockname()[1])
        self._open: set[socket.socket] = set()
        self._lock = threading.Lock()
        self._closed = False
        threading.Thread(target=self._accept, name="umsnn-live-front", daemon=True).start()

    def _track(self, *socks: socket.socket) -> bool:
        with self._lock:
            if self._closed:
                return False
            self._open.update(socks)
            return True

    def _drop(self, *socks: socket.socket) -> None:
        for s in socks:
            with self._lock:
                self._open.discard(s)
            try:
                s.close()
            except OSError:
                pass

    def _accept(self) -> None:
        while True:
            try:
                client, _ = self._sock.accept()
            except OSError:  # closed
                return
            if not self._track(client):
                self._drop(client)
                return
            threading.Thread(target=self._serve, args=(client,), daemon=True).start()

    def _serve(self, client: socket.socket) -> None:
        backend = None
        try:
            got = _read_head(client)
            if got is None:
                return
            head, rest = got
            offered = _offered(head)
            legacy = LEGACY_SUBPROTOCOL in offered and not any(p in SDK_SUBPROTOCOLS for p in offered)
            if legacy:
                head = _set_protocol(head, SDK_SUBPROTOCOLS[0])
            backend = socket.create_connection(("127.0.0.1", self.backend), timeout=5)
            backend.settimeout(None)
            if not self._track(backend):
                return
            backend.sendall(head + rest)
            if legacy:
                got = _read_head(backend)
                if got is None:
                    return
                answer, rest = got
                if _offered(answer) == [SDK_SUBPROTOCOLS[0]]:
                    answer = _set_protocol(answer, LEGACY_SUBPROTOCOL)
                client.sendall(answer + rest)
            up = threading.Thread(target=self._pump, args=(client, backend), daemon=True)
            up.start()
            self._pump(backend, client)
            up.join()
        except OSError:
            pass
        finally:
            self._drop(client, *([backend] if backend is not None else []))

    @staticmethod
    def _pump(src: socket.socket, dst: socket.socket) -> None:
        try:
            while data := src.recv(65536):
                dst.sendall(data)
        except OSError:
            pass
        for s, how in ((dst, socket.SHUT_WR), (src, socket.SHUT_RD)):
            try:
                s.shutdown(how)
            except OSError:
                pass

    def close(self) -> None:
        with self._lock:
            self._closed = True
            socks, self._open = list(self._open), set()
        for s in (self._sock, *socks):
            try:
                s.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            s.close()
