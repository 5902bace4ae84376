"""Live streaming: a WebSocket client on localhost subscribes and decodes what the server sends.

The client speaks the Foxglove WebSocket protocol itself (websockets' sync client):
JSON ``serverInfo`` and ``advertise`` from the server, a JSON ``subscribe`` with our
subscription ids, then binary frames ``0x01 | subscription id u32 | log time u64 |
payload`` (little-endian), under each subprotocol a viewer may offer:
``foxglove.sdk.v1`` (each advertised channel carries its schema, base64),
``foxglove.sdk.v1.1`` (schemas listed once in the advertise's ``schemas``, channels
name a ``schemaId``) and ``foxglove.websocket.v1`` (the sdk's server refuses it with
HTTP 400; the live server's front introduces it as ``foxglove.sdk.v1``). Every wait
is bounded: the test ends within a few seconds and fails if nothing arrives.
"""

from __future__ import annotations

import base64
import json
import struct
import time

import numpy as np
import pytest
import websockets.sync.client as ws_sync
from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

from umsnn_mj.errors import ConfigError
from umsnn_mj.live import SUBPROTOCOLS, LiveServer
from umsnn_mj.log import TOPICS, proto
from umsnn_mj.log.scene import SceneStream
from umsnn_mj.plants import get_plant
from umsnn_mj.viz.video import synthetic_log

DEADLINE_S = 4.0


def _chunks(plant: str, duration: float, size: int):
    log = synthetic_log(plant, duration=duration, dt=0.001)
    t = log["/state"]["t"]
    for a in range(0, len(t), size):
        sl = slice(a, a + size)
        yield t[sl], {topic: {k: v[sl] for k, v in log[topic].items() if k != "t"} for topic in TOPICS}


def _class(channel: dict):
    assert channel["encoding"] == "protobuf" and channel["schemaEncoding"] == "protobuf"
    pool = descriptor_pool.DescriptorPool()
    for fdp in descriptor_pb2.FileDescriptorSet.FromString(base64.b64decode(channel["schema"])).file:
        pool.Add(fdp)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(channel["schemaName"]))


def _advertised(body: dict) -> dict[str, dict]:
    """topic -> {id, encoding, schemaName, schemaEncoding, schema}, from either form."""
    schemas = {sc["id"]: sc for sc in body.get("schemas", [])}
    out = {}
    for c in body["channels"]:
        if "schemaId" in c:  # foxglove.sdk.v1.1
            sc = schemas[c["schemaId"]]
            c = {**c, "schemaName": sc["name"], "schemaEncoding": sc["encoding"], "schema": sc["data"]}
        out[c["topic"]] = c
    return out


def _recv(ws, timeout: float):
    try:
        return ws.recv(timeout=timeout)
    except TimeoutError:
        return None


@pytest.mark.parametrize("subprotocol", SUBPROTOCOLS)
def test_a_client_subscribes_and_decodes_what_the_run_sends(subprotocol):
    plant = "vibro-cart"
    scene = SceneStream(get_plant(plant).load_model(), plant)
    want = ["/state", "/control", "/adaptation", "/tf", "/scene"]
    with LiveServer(port=0, scene=scene, rate_hz=50, scene_rate_hz=30) as live:
        assert set(live.topics()) == set(TOPICS) | {"/tf", "/scene", "/scene/reference"}
        t_end = time.monotonic() + DEADLINE_S
        with ws_sync.connect(
            f"ws://127.0.0.1:{live.port}", subprotocols=[subprotocol], open_timeout=2, close_timeout=1
        ) as ws:
            channels = {}
            while len(channels) < len(live.topics()) and time.monotonic() < t_end:
                msg = _recv(ws, 0.5)
                if isinstance(msg, str):
                    body = json.loads(msg)
                    if body["op"] == "advertise":
                        channels.update(_advertised(body))
            assert ws.subprotocol == subprotocol
            assert set(channels) == set(live.topics())
            assert channels["/state"]["schemaName"] == "umsnn_mj.State"
            assert base64.b64decode(channels["/state"]["schema"]) == proto.file_descriptor_set("/state")
            subs = {100 + k: topic for k, topic in enumerate(want)}
            ws.send(
                json.dumps(
                    {
                        "op": "subscribe",
                        "subscriptions": [
                            {"id": sid, "channelId": channels[topic]["id"]} for sid, topic in subs.items()
                        ],
                    }
                )
            )
            classes = {topic: _class(channels[topic]) for topic in want}
            got: dict[str, list] = {topic: [] for topic in want}
            sent: dict[int, bytes] = {}  # log time -> the /state payload the log would hold
            codec = proto.TopicCodec("/state", 4)
            chunks = _chunks(plant, duration=4.0, size=100)
            enough = {topic: 1 if topic == "/scene" else 3 for topic in want}
            while time.monotonic() < t_end and not all(len(got[k]) >= n for k, n in enough.items()):
                chunk = next(chunks, None)
                if chunk is not None:
                    t, data = chunk
                    live.on_chunk(t, data, scene.on_chunk(t, data["/state"]["q"], data["/reference"]["q_d"]))
                    rows = codec.encode(t, data["/state"])
                    sent.update(zip(np.rint(t * 1e9).astype(np.uint64).tolist(), [r.tobytes() for r in rows]))
                while (msg := _recv(ws, 0.02)) is not None:
                    if isinstance(msg, bytes) and msg[0] == 1:
                        sid, log_time = struct.unpack_from("<IQ", msg, 1)
                        topic = subs[sid]
                        got[topic].append((log_time, msg[13:]))
                    if time.monotonic() > t_end:
                        break
    assert all(got[topic] for topic in want), {k: len(v) for k, v in got.items()}
    for log_time, payload in got["/state"]:
        m = classes["/state"].FromString(payload)
        assert round(m.t * 1e9) == log_time and len(m.q) == 2
        assert payload == sent[log_time]  # byte for byte what the log writes
    for _, payload in got["/control"]:
        assert np.isfinite(classes["/control"].FromString(payload).tau)
    for _, payload in got["/adaptation"]:
        assert len(classes["/adaptation"].FromString(payload).alpha_hat) == 4
    tf = classes["/tf"].FromString(got["/tf"][0][1])
    assert {x.child_frame_id for x in tf.transforms} == {"cart", "pendulum", "ref/cart", "ref/pendulum"}
    entities = classes["/scene"].FromString(got["/scene"][0][1]).entities
    assert [e.frame_id for e in entities] == ["world", "cart", "pendulum"]
    state_times = [lt for lt, _ in got["/state"]]
    assert state_times == sorted(state_times)
    assert min(np.diff(state_times), default=20_000_000) >= 20_000_000  # never above 50 Hz


class _FakeClock:
    """Wall time that moves only when the pacing sleeps (or when told)."""

    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now

    def sleep(self, s):
        self.now += s


def test_realtime_paces_published_messages_to_simulated_time():
    clock = _FakeClock()
    with LiveServer(port=0, realtime=True, rate_hz=50, clock=clock, sleep=clock.sleep) as live:
        for t, data in _chunks("manipulator", duration=2.0, size=250):
            live.on_chunk(t, data)
    assert clock.now - 100.0 == pytest.approx(2.0, abs=0.021)  # slept until the last 50 Hz tick
    assert live.stats.published["/state"] == 101  # 2 s at 50 Hz, both ends
    assert live.stats.slept_s == pytest.approx(2.0, abs=0.021)


def test_without_realtime_the_run_never_waits_and_the_browser_is_not_flooded():
    clock = _FakeClock()
    slept = []
    with LiveServer(port=0, realtime=False, rate_hz=50, clock=clock, sleep=slept.append) as live:
        t0 = time.perf_counter()
        for t, data in _chunks("manipulator", duration=6.0, size=1000):
            clock.now += 0.1  # the run makes 1 s of simulated time per 0.1 s of wall time
            live.on_chunk(t, data)
        elapsed = time.perf_counter() - t0
    assert slept == [] and live.stats.slept_s == 0.0
    assert elapsed < 2.0
    # 0.6 s of wall time: one second's burst plus 0.5 s at 50 per second, not 6 s at 50 Hz
    assert live.stats.published["/state"] == pytest.approx(75, abs=2)
    assert live.stats.published["/state"] + live.stats.skipped["/state"] == 301


def test_only_loopback_and_sane_settings():
    with pytest.raises(ConfigError):
        LiveServer(port=0, host="0.0.0.0")
    with pytest.raises(ConfigError):
        LiveServer(port=0, rate_hz=0)
    with LiveServer(port=0) as a:
        assert a.url == f"ws://127.0.0.1:{a.port}"
        assert f"ds.url=ws%3A%2F%2F127.0.0.1%3A{a.port}" in a.app_url()  # the port viewers use
        with pytest.raises(ConfigError, match="port"):
            LiveServer(port=a.port)


@pytest.mark.slow
def test_a_live_run_streams_and_logs_what_a_plain_run_logs(tmp_path):
    """``run --live --realtime`` as the CLI wires it: the run's own samples reach a subscribed
    client, and the MCAP log is the same file, byte for byte, as without --live."""
    import threading

    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset
    from umsnn_mj.sim.run import simulate_logged, start_live
    from umsnn_mj.sim.runner import build_model

    cfg = apply_overrides(get_preset("manipulator"), ["sim.duration=1.0"])
    model, xml = build_model(cfg, return_xml=True)
    simulate_logged(cfg, tmp_path / "plain.mcap", model=model, xml=xml)
    got: dict[str, list] = {"/state": [], "/tf": []}
    ready, done = threading.Event(), threading.Event()
    with start_live(cfg, model, port=0, realtime=True) as live:

        def client():
            with ws_sync.connect(
                f"ws://127.0.0.1:{live.port}", subprotocols=[SUBPROTOCOLS[0]], open_timeout=2, close_timeout=1
            ) as ws:
                channels, t_end = {}, time.monotonic() + DEADLINE_S
                while len(channels) < len(live.topics()) and time.monotonic() < t_end:
                    msg = _recv(ws, 0.5)
                    if isinstance(msg, str) and json.loads(msg)["op"] == "advertise":
                        channels.update(_advertised(json.loads(msg)))
                subs = {1: "/state", 2: "/tf"}
                ws.send(
                    json.dumps(
                        {
                            "op": "subscribe",
                            "subscriptions": [{"id": sid, "channelId": channels[tp]["id"]} for sid, tp in subs.items()],
                        }
                    )
                )
                ready.set()
                while not done.is_set() and time.monotonic() < t_end + DEADLINE_S:
                    msg = _recv(ws, 0.05)
                    if isinstance(msg, bytes) and msg[0] == 1:
                        sid, lt = struct.unpack_from("<IQ", msg, 1)
                        got[subs[sid]].append((lt, msg[13:]))
                while (msg := _recv(ws, 0.2)) is not None:  # what is still on the way
                    if isinstance(msg, bytes) and msg[0] == 1:
                        sid, lt = struct.unpack_from("<IQ", msg, 1)
                        got[subs[sid]].append((lt, msg[13:]))

        th = threading.Thread(target=client)
        th.start()
        assert ready.wait(DEADLINE_S)
        time.sleep(0.2)  # the server has taken the subscription
        t0 = time.monotonic()
        simulate_logged(cfg, tmp_path / "live.mcap", model=model, xml=xml, live=live)
        wall = time.monotonic() - t0
        done.set()
        th.join(timeout=DEADLINE_S)
    assert wall >= 0.95  # --realtime: 1 s simulated took a second
    assert (tmp_path / "live.mcap").read_bytes() == (tmp_path / "plain.mcap").read_bytes()
    assert len(got["/state"]) >= 40 and len(got["/tf"]) >= 20  # 50 Hz and 30 Hz over 1 s
    state = proto.message_class("/state")
    times = [lt for lt, _ in got["/state"]]
    assert times == sorted(times) and all(round(state.FromString(p).t * 1e9) == lt for lt, p in got["/state"])
