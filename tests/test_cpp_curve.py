"""C++ nodes in CURVE graphs (issue 17 item 8), through the launch file's `curve:` keys (`gambol keys DIR`).

What was true when checked: cpp/include/gambol/node.hpp already had CURVE (a CURVE client SUB, a CURVE server XPUB
with a ZAP allow-list; tests/test_cpp_node.py drives it against raw sockets), so a `curve` config no longer made
it exit 2. What was broken was the graph: the supervisor's own SUB was no CURVE client, so every node refused it,
every CURVE graph (Python or C++) sat out the 20 s handshake timeout, and its report had no events or heartbeats.
"""

from __future__ import annotations

import re
import socket
import subprocess
import sys
from pathlib import Path

import pytest
import zmq
from cpp_support import WAIT, built_bin_dir
from test_cpp_node import hold_config, node_process, read_stats, state_fields

from gambol.bus import Bus, CurveConfig
from gambol.keys import load_curve_config

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def cpp_bin() -> Path:
    return built_bin_dir()


def _keys(d: Path) -> Path:
    out = subprocess.run([sys.executable, "-m", "gambol.cli", "keys", str(d / "keys")], capture_output=True,
                         text=True, timeout=60, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    return d / "keys"


def _graph(d: Path, cpp_bin: Path, duration: float) -> Path:
    _keys(d)
    f = d / "curve.yaml"
    f.write_text(f"""name: curve_cpp
duration: {duration}
transport: tcp
curve: keys
nodes:
  - id: sim
    node: sim
    params: {{scene: flat, initial_pose: Stand}}
  - id: hold
    exec: {cpp_bin / "gambol_hold"}
    params: {{joints: [right_elbow], angles_deg: [80], expiry: 0.3}}
""")
    return f


def test_a_cpp_node_in_a_curve_graph_talks_both_ways(launch, cpp_bin: Path, tmp_path: Path) -> None:
    run = launch(str(_graph(tmp_path, cpp_bin, 2.0)), "--headless", "--lockstep")
    assert run.wait(180) == 0, run.output(tail=True)
    out = run.output()
    assert "handshake timed out" not in out, out[-3000:]
    r = run.report()
    ticks = r["measurements"]["ticks"]
    sim, hold = read_stats(run.run_dir, "sim")["topics"], read_stats(run.run_dir, "hold")["topics"]
    # Python -> C++: every State reached the C++ node; C++ -> Python: its targets reached the sim and drove the arm
    assert hold["state"]["received"] >= ticks and hold["state"]["dropped"] == 0, hold
    assert sim["targets"]["received"] >= ticks and sim["targets"]["dropped"] == 0, sim
    assert [e for e in r["events"] if e["kind"] == "pose" and e.get("by") == "hold"], r["events"]
    assert r["node_reports"]["hold"]["updates"] >= ticks
    # the supervisor (a CURVE client too) heard both nodes
    assert {"sim", "hold"} <= {e.get("node") for e in r["events"] if e["kind"] == "node"}


def test_a_stranger_gets_nothing_from_a_cpp_node_in_a_curve_graph(launch, cpp_bin: Path, tmp_path: Path) -> None:
    run = launch(str(_graph(tmp_path, cpp_bin, 30.0)), "--headless")
    g = run.wait_graph(120, lambda g: g["nodes"].get("hold", {}).get("publishes", {}).get("targets")
                       and g["nodes"].get("hold", {}).get("pid"))
    endpoint = g["nodes"]["hold"]["publishes"]["targets"]
    keys = load_curve_config(tmp_path / "keys")
    ctx = zmq.Context()
    try:
        def sub(public: bytes, secret: bytes) -> zmq.Socket:
            s = ctx.socket(zmq.SUB)
            s.setsockopt(zmq.LINGER, 0)
            s.curve_serverkey = keys["server_public"].encode()
            s.curve_publickey, s.curve_secretkey = public, secret
            s.setsockopt(zmq.SUBSCRIBE, b"targets")
            s.connect(endpoint)
            return s

        admitted = sub(keys["client_public"].encode(), keys["client_secret"].encode())
        stranger = sub(*zmq.curve_keypair())
        assert admitted.poll(int(WAIT * 1000)), "the admitted client got no targets from the C++ node"
        assert stranger.poll(1000) == 0, "a client with an unknown key got a message"
    finally:
        ctx.destroy(linger=0)
        run.stop()
    out = run.output()
    refused = re.search(r"refused (\d+) CURVE peer\(s\) with an unknown public key", out)
    assert refused and int(refused.group(1)) >= 1, out[-3000:]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("known", [True, False])
def test_a_python_curve_server_admits_a_cpp_client_only_with_a_known_key(cpp_bin: Path, tmp_path: Path,
                                                                         known: bool) -> None:
    """Python (gambol.bus.Bus, the sim's side) -> C++: a C++ client whose key is on the allow-list gets States and
    answers them; one with an unknown key never subscribes and gets nothing."""
    keys = load_curve_config(_keys(tmp_path))
    cpp_keys = dict(keys)
    if not known:
        pub, sec = zmq.curve_keypair()
        cpp_keys["client_public"], cpp_keys["client_secret"] = pub.decode(), sec.decode()
    hold_ep = f"tcp://127.0.0.1:{_free_port()}"
    ctx = zmq.Context()
    sim = Bus("sim", "tcp://127.0.0.1:0", {"targets": [hold_ep]}, curve=CurveConfig.from_dict(keys), context=ctx)
    cfg = hold_config(tmp_path, curve=cpp_keys, bind=hold_ep, subscribe={"state": [sim.endpoint],
                      "_hb": [sim.endpoint]}, peers={"sim": sim.endpoint}, expect={})
    try:
        with node_process(cpp_bin / "gambol_hold", cfg, tmp_path) as node:
            short = sim.wait_subscribers({"state": 1}, WAIT if known else 3.0)
            assert bool(short) != known, (short, node.output())
            answers = []
            for tick in range(50):
                sim.publish("state", "State", 0.01 * tick, state_fields(tick))
                answers += [m for t, m in sim.poll(40) if t == "targets"]
                if known and answers:
                    break
            assert bool(answers) == known, node.output()
            assert node.terminate() == 0
        received = read_stats(tmp_path)["topics"]["state"]["received"]
        assert (received > 0) == known, received
    finally:
        sim.close()
        ctx.destroy(linger=0)
