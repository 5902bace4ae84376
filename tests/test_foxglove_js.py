"""What a Foxglove user sees: a default log read by Foxglove's own TypeScript MCAP reader.

``@mcap/core`` (the reader Foxglove is built on) with lz4 from ``@foxglove/wasm-lz4``, and
protobufjs decoding each message from the schema inside the file (tests/js/read_mcap.js).
Skipped where node/npm are not installed or npm's registry cannot be reached; it installs the
pinned packages into a temporary folder (a few seconds).
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from npm_pkgs import npm_folder

from umsnn_mj.log import TOPICS
from umsnn_mj.log.scene import SCENE_TOPICS

JS = Path(__file__).parent / "js" / "read_mcap.js"
# the versions this was written against (npm install takes these, and only these)
PACKAGES = ["@mcap/core@2.2.2", "@mcap/nodejs@1.0.2", "@foxglove/wasm-lz4@1.0.2", "protobufjs@8.8.1"]


@pytest.fixture(scope="module")
def node_reader(tmp_path_factory):
    return npm_folder(tmp_path_factory.mktemp("mcapjs"), PACKAGES, [JS])


@pytest.mark.slow
@pytest.mark.parametrize("plant", ["manipulator", "vibro-cart"])
def test_foxglove_reader_decodes_every_topic_of_a_default_log(node_reader, plant, tmp_path):
    from umsnn_mj.log import read_log
    from umsnn_mj.sim.config import apply_overrides
    from umsnn_mj.sim.presets import get_preset
    from umsnn_mj.sim.run import simulate_logged

    cfg = apply_overrides(get_preset(plant), ["sim.duration=0.5" if plant == "manipulator" else "sim.duration=0.05"])
    simulate_logged(cfg, tmp_path / "log.mcap")
    r = subprocess.run(
        ["node", "read_mcap.js", str(tmp_path / "log.mcap")],
        cwd=node_reader,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    seen = json.loads(r.stdout)
    assert set(seen["topics"]) == set(TOPICS) | set(SCENE_TOPICS)
    assert seen["topics"]["/tf"]["schema"] == ".foxglove.FrameTransforms"
    assert seen["topics"]["/scene"]["schema"] == ".foxglove.SceneUpdate"
    assert seen["topics"]["/scene"]["n"] == 1 and seen["topics"]["/scene/reference"]["n"] == 1
    ours = read_log(tmp_path / "log.mcap")
    for topic in TOPICS:  # every message decodes, and the same values as our reader's
        assert seen["topics"][topic]["n"] == len(ours.topics[topic]["t"]), topic
    q0 = seen["topics"]["/state"]["first"]["q"]
    assert q0 == pytest.approx(list(ours.topics["/state"]["q"][0]), abs=0)  # the same doubles
    assert {"config", "status"} <= set(seen["metadata"]) and len(seen["attachments"]) == 1
