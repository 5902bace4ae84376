"""The Foxglove layout: valid JSON, a complete mosaic, and only topics and fields a log has."""

from __future__ import annotations

import io
import json
import re

import numpy as np
import pytest
from mcap_shim import McapShim

from umsnn_mj.log import TOPICS, proto
from umsnn_mj.log.scene import SCENE_TOPICS, SceneStream, register, write
from umsnn_mj.plants import get_plant
from umsnn_mj.viz.layout import layout, panel_topics, write_layout
from umsnn_mj.viz.video import synthetic_log

PLANTS = ["manipulator", "vibro-cart"]
_PATH = re.compile(r"^(/[a-z_/]+)\.([a-z_]+)(?:\[(\d+)\])?$")


def _leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _leaves(node["first"]) + _leaves(node["second"])


def _log_topics(plant: str) -> set[str]:
    """The channels of a log holding our topics and the scene, read back from the file."""
    from mcap.reader import make_reader

    log = synthetic_log(plant, duration=0.1, dt=0.01)
    n_alpha = log["/adaptation"]["alpha_hat"].shape[1]
    buf = io.BytesIO()
    w = McapShim(buf)
    t = log["/state"]["t"]
    lt = np.rint(t * 1e9).astype(np.uint64)
    for topic in TOPICS:
        w.add_channel(
            topic,
            schema_name=proto.message_name(topic),
            schema_encoding="protobuf",
            schema_data=proto.file_descriptor_set(topic),
            message_encoding="protobuf",
        )
        rows = proto.TopicCodec(topic, n_alpha).encode(t, {k: v for k, v in log[topic].items() if k != "t"})
        w.write_messages(topic, lt, [r.tobytes() for r in rows])
    s = SceneStream(get_plant(plant).load_model(), plant)
    register(w, s)
    write(w, s.initial())
    write(w, s.on_chunk(t, log["/state"]["q"], log["/reference"]["q_d"]))
    w.finish()
    buf.seek(0)
    summary = make_reader(buf).get_summary()
    return {c.topic for c in summary.channels.values()}


@pytest.mark.parametrize("plant", PLANTS)
def test_layout_is_json_with_a_3d_panel_following_world_and_a_complete_mosaic(plant, tmp_path):
    path = write_layout(tmp_path / "sub" / f"{plant}.json", plant)
    doc = json.loads(path.read_text())
    assert doc == layout(plant)
    assert set(doc) >= {"configById", "layout", "globalVariables", "userNodes", "playbackConfig"}
    leaves = _leaves(doc["layout"])
    assert sorted(leaves) == sorted(doc["configById"])  # every panel placed once, none missing
    types = [pid.split("!", 1)[0] for pid in leaves]
    assert types.count("3D") == 1 and types.count("Plot") == 6
    three_d = doc["configById"]["3D!scene"]
    assert three_d["followTf"] == "world"
    assert set(three_d["topics"]) == {"/scene", "/scene/reference"}
    s = SceneStream(get_plant(plant).load_model(), plant)
    assert set(three_d["transforms"]) == {f"frame:{f}" for f in s.ref_frames if f.startswith("ref/")}


@pytest.mark.parametrize("plant", PLANTS)
def test_every_topic_and_field_the_panels_name_is_in_a_log(plant):
    doc = layout(plant)
    in_log = _log_topics(plant)
    assert in_log == set(TOPICS) | set(SCENE_TOPICS)
    named = set().union(*panel_topics(doc).values())
    assert named <= in_log
    assert {"/state", "/reference", "/errors", "/control", "/nn", "/adaptation"} <= named
    fields = {}
    for cfg in doc["configById"].values():
        for s in cfg.get("paths", []):
            m = _PATH.match(s["value"])
            assert m, s["value"]
            topic, field, index = m.group(1), m.group(2), m.group(3)
            assert field in TOPICS[topic], s["value"]
            size = TOPICS[topic][field]
            if index is None:
                assert size == 1, f"{s['value']}: a vector needs an index"
            else:
                assert isinstance(size, int) and int(index) < size, s["value"]
            fields.setdefault(topic, set()).add(field)
    assert fields["/control"] == {"tau", "tau_c", "tau_n", "xi"}
    assert fields["/nn"] == {"chi", "chi_hat"} and fields["/adaptation"] == {"eta"}
    assert fields["/state"] == {"q"} and fields["/reference"] == {"q_d"}
    assert fields["/errors"] == {"q_tilde"}


def test_labels_follow_the_plant():
    series = [s["label"] for c in layout("vibro-cart")["configById"].values() for s in c.get("paths", [])]
    assert "theta" in series and "x_d" in series


@pytest.mark.parametrize("plant", PLANTS)
def test_a_default_run_log_carries_the_scene_the_layout_shows(plant, tmp_path):
    from mcap.reader import make_reader
    from mcap_protobuf.decoder import DecoderFactory

    from umsnn_mj.log import read_log
    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset
    from umsnn_mj.sim.run import simulate_logged

    cfg = apply_overrides(get_preset(plant), ["sim.duration=0.5"])
    simulate_logged(cfg, tmp_path / "log.mcap")
    with open(tmp_path / "log.mcap", "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        topics = {c.topic for c in reader.get_summary().channels.values()}
        tf = [m for _, c, _, m in reader.iter_decoded_messages(topics=["/tf"])]
    assert topics == set(TOPICS) | set(SCENE_TOPICS)
    assert set().union(*panel_topics(layout(plant)).values()) <= topics
    assert len(tf) == 30  # samples t = 0 .. 0.499 s at 1 kHz: frames k / 60 s, k = 0 .. 29
    assert len(tf[0].transforms) == 4  # two bodies and their ghosts
    assert "/tf" not in read_log(tmp_path / "log.mcap").topics  # our reader skips it by default
    assert len(read_log(tmp_path / "log.mcap", scene=True).topics["/tf"]["transforms"]) == 30
    simulate_logged(apply_overrides(cfg, ["log.scene=false"]), tmp_path / "bare.mcap")
    with open(tmp_path / "bare.mcap", "rb") as f:
        assert {c.topic for c in make_reader(f).get_summary().channels.values()} == set(TOPICS)
