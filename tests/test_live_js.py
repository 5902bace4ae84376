"""Foxglove's own WebSocket client watches ``umsnn-mj run ... --live``.

``@foxglove/ws-protocol``'s ``FoxgloveClient`` (with the ``ws`` package as its socket)
offers only the ``foxglove.websocket.v1`` subprotocol, as Foxglove's client library and
older Lichtblick releases do; tests/js/live_client.js subscribes to ``/state`` and decodes
it with the schema the server advertises. Skipped where node/npm are not installed or
npm's registry cannot be reached (it installs the pinned packages, a few seconds).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from npm_pkgs import npm_folder

JS = Path(__file__).parent / "js" / "live_client.js"
# the versions this was written against (npm install takes these, and only these)
PACKAGES = ["@foxglove/ws-protocol@0.8.0", "ws@8.18.3", "protobufjs@8.8.1"]
N = 25  # /state messages to decode: half a second at the live rate of 50 Hz


@pytest.fixture(scope="module")
def node_client(tmp_path_factory):
    return npm_folder(tmp_path_factory.mktemp("wsjs"), PACKAGES, [JS])


@pytest.mark.slow
def test_foxglove_ws_protocol_client_decodes_state_from_a_live_run(node_client, tmp_path):
    from umsnn_mj.log import read_log

    out = tmp_path / "run"
    cmd = [
        sys.executable,
        "-m",
        "umsnn_mj.cli",
        "run",
        "manipulator",
        "--duration",
        "4",
        "--live",
        "--port",
        "0",
        "--realtime",
        "--no-progress",
        "--out",
        str(out),
    ]
    run = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        line = run.stderr.readline()  # the run announces its address before the first step
        m = re.search(r"live: (ws://\S+)", line)
        assert m, line
        r = subprocess.run(
            ["node", JS.name, m.group(1), "/state", str(N), "10"],
            check=False,
            cwd=node_client,
            capture_output=True,
            text=True,
            timeout=30,
        )
        assert r.returncode == 0, r.stderr
        assert run.wait(timeout=60) == 0, run.stderr.read()
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
        run.stderr.close()
    got = json.loads(r.stdout)
    assert got["protocol"] == "foxglove.websocket.v1"
    assert got["schemaName"] == "umsnn_mj.State"
    times = [int(x["logTime"]) for x in got["messages"]]
    assert len(times) == N and times == sorted(times)
    assert min(np.diff(times)) >= 20_000_000  # never above 50 Hz of simulated time
    state = read_log(out / "log.mcap").topics["/state"]
    row = {round(t * 1e9): k for k, t in enumerate(state["t"])}
    for lt, x in zip(times, got["messages"]):
        k = row[lt]  # every message is a logged sample, the same doubles
        assert x["msg"].get("t", 0.0) == state["t"][k]  # proto3 leaves t = 0 out
        assert x["msg"]["q"] == list(state["q"][k]) and x["msg"]["qdot"] == list(state["qdot"][k])
