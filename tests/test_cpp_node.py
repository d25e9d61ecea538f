"""The C++ node runtime against Python: gambol_hold on a bus where pyzmq + gambol.codec play the sim.

Covers docs/protocol.md from the C++ side: --describe, params refused at configure, the handshake
(no publishing before the expected subscribers are there), State in -> PoseTarget out, heartbeats
with counters, malformed / wrong-schema / wrong-kind payloads and seq gaps counted as dropped while
the node keeps running, the stats file after SIGTERM, the late-joiner re-send, lockstep acks and the
State barrier, handshake timeout and peer loss.
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import signal
import subprocess
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest
import zmq
from cpp_support import WAIT, Peer, built_bin_dir, ep

from gambol import codec

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def cpp_bin() -> Path:
    return built_bin_dir()


@pytest.fixture
def run_dir() -> Iterator[Path]:
    # Short paths: ipc:// endpoints must fit in a unix socket address (~107 bytes).
    d = Path(tempfile.mkdtemp(prefix="gbcpp-", dir="/tmp"))
    os.chmod(d, 0o700)
    try:
        yield d
    finally:
        shutil.rmtree(d, ignore_errors=True)


@pytest.fixture
def ctx() -> Iterator[zmq.Context]:
    c = zmq.Context()
    try:
        yield c
    finally:
        c.destroy(linger=0)


def state_fields(tick: int, joints: tuple[str, ...] = ("right_knee", "left_knee", "neck")) -> dict[str, Any]:
    n = len(joints)
    return {
        "tick": tick, "time": 0.01 * tick, "joint_names": list(joints), "q": np.zeros(n), "dq": np.zeros(n),
        "body_names": ["Pelvis"], "body_pos": np.array([0.0, 0.0, 1.0]), "body_quat": np.array([1.0, 0, 0, 0]),
        "com": np.array([0.0, 0.0, 0.9]), "com_vel": np.zeros(3),
    }


def hold_config(run_dir: Path, **over: Any) -> dict[str, Any]:
    cfg: dict[str, Any] = {
        "id": "hold", "run_dir": str(run_dir),
        "params": {"joints": ["right_knee", "left_knee"], "angles_deg": [10.0, -20.0], "ks": [1.0, 2.0],
                   "expiry": 0.3},
        "bind": ep(run_dir, "hold"), "publishes": ["targets"],
        "subscribe": {"state": [ep(run_dir, "sim")], "_hb": [ep(run_dir, "sim")]},
        "peers": {"sim": ep(run_dir, "sim")},
        "expect": {"targets": 1, "_hb": 1},
        "lockstep": False, "heartbeat_s": 0.05, "peer_timeout_s": 5.0, "handshake_timeout_s": WAIT,
        "curve": None,
    }
    cfg.update(over)
    return cfg


class NodeProc:
    def __init__(self, proc: subprocess.Popen, log: Path) -> None:
        self.proc = proc
        self.log = log

    def output(self) -> str:
        return self.log.read_text(errors="replace")

    def wait_output(self, text: str, timeout: float = WAIT) -> str:
        deadline = time.monotonic() + timeout
        while text not in self.output():
            assert time.monotonic() < deadline, f"'{text}' not logged within {timeout} s:\n{self.output()}"
            assert self.proc.poll() is None or text in self.output(), f"node exited:\n{self.output()}"
            time.sleep(0.01)  # polling a file: there is nothing to block on
        return self.output()

    def terminate(self, timeout: float = WAIT) -> int:
        self.proc.send_signal(signal.SIGTERM)
        return self.proc.wait(timeout)


@contextmanager
def node_process(binary: Path, config: dict[str, Any], run_dir: Path) -> Iterator[NodeProc]:
    cfg_path = run_dir / f"{config['id']}.config.json"
    cfg_path.write_text(json.dumps(config))
    log = run_dir / f"{config['id']}.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen([str(binary), "--config", str(cfg_path)], stdout=out, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL)
        try:
            yield NodeProc(proc, log)
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.wait(WAIT)


def read_stats(run_dir: Path, node: str = "hold") -> dict[str, Any]:
    return json.loads((run_dir / "stats" / f"{node}.json").read_text())


# ---------------------------------------------------------------------------------------------------


def test_describe_lists_params_inputs_outputs(cpp_bin: Path) -> None:
    out = subprocess.run([str(cpp_bin / "gambol_hold"), "--describe"], capture_output=True, text=True, timeout=WAIT)
    assert out.returncode == 0, out.stderr
    d = json.loads(out.stdout)
    params = d["params"]
    assert params["joints"] == {"type": "list", "default": [], "doc": params["joints"]["doc"]}
    assert params["angles_deg"]["type"] == "list"
    # the common params of the one controller base (gambol/reactive/base.py COMMON_PARAMS)
    assert params["expiry"]["type"] == "float" and params["expiry"]["default"] == 0.1
    assert params["active"]["type"] == "bool" and params["active"]["default"] is True
    assert params["activation"]["default"] == "both" and params["claims"]["type"] == "list"
    assert all(p["doc"] for p in params.values())
    assert d["inputs"] == ["state", "events", "commands", "actions"]
    assert d["required_inputs"] == ["state"]
    assert d["outputs"] == ["targets", "physics", "attach", "commands"]
    assert d["policies"] == {"targets": "latest", "physics": "queued", "attach": "queued", "commands": "queued"}


@pytest.mark.parametrize(("params", "needle"), [
    ({"bogus": 1}, "unknown param 'bogus'"),
    ({"expiry": "soon"}, "param 'expiry': expected float, got str"),
    ({"expiry": -1.0}, "param 'expiry'"),
    ({"joints": ["a", 5], "angles_deg": [0, 0]}, "param 'joints': item 1: expected str"),
    ({"joints": ["a", "b"], "angles_deg": [0]}, "param 'angles_deg': 1 values for 2 joints"),
    ({"joints": ["a"], "angles_deg": [0], "ks": [1, 2]}, "param 'ks'"),
])
def test_bad_params_exit_nonzero_naming_the_param(cpp_bin: Path, run_dir: Path, params: dict, needle: str) -> None:
    cfg = hold_config(run_dir, params=params)
    path = run_dir / "bad.json"
    path.write_text(json.dumps(cfg))
    out = subprocess.run([str(cpp_bin / "gambol_hold"), "--config", str(path)], capture_output=True, text=True,
                         timeout=WAIT)
    assert out.returncode == 2
    assert needle in out.stderr, out.stderr


def test_bad_config_file_names_file_and_key(cpp_bin: Path, run_dir: Path) -> None:
    path = run_dir / "c.json"
    path.write_text(json.dumps({**hold_config(run_dir), "heartbeat_s": "fast"}))
    out = subprocess.run([str(cpp_bin / "gambol_hold")], env={**os.environ, "GAMBOL_NODE_CONFIG": str(path)},
                         capture_output=True, text=True, timeout=WAIT)
    assert out.returncode == 2
    assert str(path) in out.stderr and "'heartbeat_s'" in out.stderr, out.stderr
    path.write_text("{not json")
    out = subprocess.run([str(cpp_bin / "gambol_hold"), "--config", str(path)], capture_output=True, text=True,
                         timeout=WAIT)
    assert out.returncode == 2 and "not JSON" in out.stderr, out.stderr


def test_hold_against_a_python_sim(cpp_bin: Path, run_dir: Path, ctx: zmq.Context) -> None:
    sim = Peer(ctx, "sim", ep(run_dir, "sim"))
    sim.connect(ep(run_dir, "hold"), "_hb")  # heartbeats only: `targets` not yet subscribed
    with node_process(cpp_bin / "gambol_hold", hold_config(run_dir), run_dir) as node:
        sim.wait_subscription("state")
        sim.wait_subscription("_hb")
        # Handshake: the node expects a subscriber for targets too, so it publishes nothing yet.
        assert sim.recv(timeout=0.4) is None, "the node published before its expected subscribers were there"
        sim.subscribe("targets")
        hb = sim.expect("_hb")
        assert hb["seq"] == 1, "the first heartbeat must be the first message the node ever sent"
        assert hb["node"] == "hold" and hb["status"] == "active" and hb["pid"] == node.proc.pid

        # State in, PoseTarget out, one per state.
        for tick in range(5):
            sim.publish("state", "State", stamp=0.01 * tick, **state_fields(tick))
            t = sim.expect("targets")
            assert t["kind"] == "PoseTarget" and t["source"] == "hold" and t["seq"] == tick + 1
            assert t["layer"] == "reactive" and t["joints"] == ["right_knee", "left_knee"]
            assert np.allclose(t["q"], [math.radians(10.0), math.radians(-20.0)], atol=1e-15)
            assert list(t["ks"]) == [1.0, 2.0] and len(t["kd"]) == 0
            assert t["expiry"] == 0.3 and t["pose"] == "hold" and not t["release"]
            assert t["stamp"] == pytest.approx(0.01 * tick)

        # Garbage, a payload that breaks the schema, a valid message of the wrong kind: all dropped.
        sim.send_raw(b"state", b"\xc1\xc1\xc1")
        no_q = {"kind": "State", "seq": 99, "stamp": 0.0, "source": "sim",
                **{k: v for k, v in state_fields(0).items() if k != "q"}}
        no_q = {k: (v.tobytes() if isinstance(v, np.ndarray) else v) for k, v in no_q.items()}
        sim.send_raw(b"state", msgpack.packb(no_q, use_bin_type=True))
        sim.publish("ping", "Ping", n=1)  # a topic the node does not subscribe: not its business
        sim.send_raw(b"state", codec.encode("Ping", 1, 0.0, "sim", {"n": 1}))
        sim.send_raw(b"state", b"one", b"frame too many")
        # The last state had seq 5: seq 9 is a gap of 3 (6, 7, 8 lost).
        sim.publish("state", "State", seq=9, stamp=0.5, **state_fields(50))
        t = sim.expect("targets")
        assert t["seq"] == 6 and t["stamp"] == pytest.approx(0.5), "the node must keep running after bad input"

        def counters(hb: dict[str, Any]) -> dict[str, int]:
            return hb["topics"].get("state", {})

        deadline = time.monotonic() + WAIT
        while True:
            hb = sim.expect("_hb")
            c = counters(hb)
            if c.get("received") == 6 or time.monotonic() > deadline:
                break
        assert c["received"] == 6 and c["malformed"] == 4 and c["dropped"] == 4 + 3, c
        assert hb["topics"]["targets"]["published"] == 6

        assert node.terminate() == 0
        # Deactivation gives the joints back, then the last heartbeat says finalizing.
        release = sim.expect("targets")
        assert release["release"] is True and release["joints"] == ["right_knee", "left_knee"]
        while (hb := sim.expect("_hb"))["status"] != "finalizing":
            pass
    stats = read_stats(run_dir)
    assert stats["node"] == "hold"
    st = stats["topics"]["state"]
    assert (st["received"], st["dropped"], st["malformed"]) == (6, 7, 4)
    assert stats["topics"]["targets"]["published"] == 7  # 6 targets + the release
    assert stats["report"]["claimed_joints"] == ["right_knee", "left_knee"]
    assert stats["report"]["updates"] == 6
    assert "malformed" in node.output()


def test_a_malformed_message_naming_the_next_seq_is_not_also_a_gap(cpp_bin: Path, run_dir: Path,
                                                                    ctx: zmq.Context) -> None:
    """As gambol/bus.py: a malformed State, or one of the wrong kind, from the sim's own connection that names
    the next seq is counted once (malformed), not again as the next State's gap; one naming a wild seq (99)
    does not move the baseline (no restart, and the next State is no gap either)."""
    sim = Peer(ctx, "sim", ep(run_dir, "sim"))
    sim.connect(ep(run_dir, "hold"), "_hb", "targets")
    with node_process(cpp_bin / "gambol_hold", hold_config(run_dir), run_dir) as node:
        sim.wait_subscription("state")
        sim.wait_subscription("_hb")
        for tick in range(3):
            sim.publish("state", "State", stamp=0.01 * tick, **state_fields(tick))
            sim.expect("targets")

        def broken(seq: int) -> bytes:
            fields = {k: (v.tobytes() if isinstance(v, np.ndarray) else v) for k, v in state_fields(3).items()
                      if k != "q"}
            return msgpack.packb({"kind": "State", "seq": seq, "stamp": 0.03, "source": "sim", **fields},
                                 use_bin_type=True)

        sim.send_raw(b"state", broken(4))                                     # the schema: no q
        sim.send_raw(b"state", codec.encode("Ping", 5, 0.04, "sim", {"n": 1}))  # the kind
        sim.send_raw(b"state", broken(99))                                    # a wild seq
        sim.publish("state", "State", seq=6, stamp=0.06, **state_fields(6))
        assert sim.expect("targets")["stamp"] == pytest.approx(0.06)
        deadline = time.monotonic() + WAIT
        while True:
            c = sim.expect("_hb")["topics"].get("state", {})
            if c.get("received") == 4 or time.monotonic() > deadline:
                break
        assert (c["received"], c["malformed"], c["dropped"], c["gaps"], c["restarts"]) == (4, 3, 3, 0, 0), c
        assert node.terminate() == 0


def test_late_subscriber_gets_the_latest_target(cpp_bin: Path, run_dir: Path, ctx: zmq.Context) -> None:
    sim = Peer(ctx, "sim", ep(run_dir, "sim"))
    sim.connect(ep(run_dir, "hold"), "_hb", "targets")
    cfg = hold_config(run_dir, params={"joints": ["right_knee", "left_knee"], "angles_deg": [5.0, 0.0]})
    with node_process(cpp_bin / "gambol_hold", cfg, run_dir) as node:
        sim.wait_subscription("state")
        sim.expect("_hb")
        sim.publish("state", "State", **state_fields(0))
        first = sim.expect("targets")
        late = ctx.socket(zmq.SUB)
        late.setsockopt(zmq.LINGER, 0)
        try:
            late.connect(ep(run_dir, "hold"))
            late.setsockopt(zmq.SUBSCRIBE, b"targets")
            assert late.poll(WAIT * 1000, zmq.POLLIN), "a late subscriber must get the current value at once"
            topic, payload = late.recv_multipart()
            again = codec.decode("targets", payload)
            assert topic == b"targets" and again["seq"] == first["seq"] and list(again["q"]) == list(first["q"])
        finally:
            late.close()
        # The others see the re-send as a duplicate seq (the receiver drops it).
        dup = sim.expect("targets")
        assert dup["seq"] == first["seq"]
        assert node.terminate() == 0


def test_a_claimed_joint_the_character_lacks_fails_the_controller(cpp_bin: Path, run_dir: Path,
                                                                   ctx: zmq.Context) -> None:
    """As gambol.control.resolve_claims: it used to be a warning and the controller drove the rest (or nothing)."""
    sim = Peer(ctx, "sim", ep(run_dir, "sim"))
    sim.connect(ep(run_dir, "hold"), "_hb", "targets", "events")
    cfg = hold_config(run_dir, params={"joints": ["right_knee", "tail"], "angles_deg": [5.0, 0.0]})
    with node_process(cpp_bin / "gambol_hold", cfg, run_dir) as node:
        sim.wait_subscription("state")
        sim.expect("_hb")
        sim.publish("state", "State", **state_fields(0))
        err = sim.expect("events")
        while err["event"] != "error":
            err = sim.expect("events")
        assert "claims joint 'tail', which the sim's character does not have" in err["data"]["message"], err
        failed = sim.expect("events")
        while not (failed["event"] == "controller" and failed["data"].get("what") == "failed"):
            failed = sim.expect("events")
        assert sim.recv(timeout=0.3, topic="targets") is None   # it drives nothing
        assert node.terminate() == 0


def lockstep_hold(run_dir: Path, ctx: zmq.Context) -> tuple[Peer, Peer, dict[str, Any], Callable[..., Any]]:
    """A fake sim and director around the C++ hold node as a lockstep participant: (sim, director, config,
    next_of), next_of(*topics) being the sim's next message on one of ``topics``."""
    sim = Peer(ctx, "sim", ep(run_dir, "sim"))
    director = Peer(ctx, "director", ep(run_dir, "director"))
    sim.connect(ep(run_dir, "hold"), "_hb", "targets", "_ack")
    cfg = hold_config(
        run_dir, lockstep=True, lockstep_participant=True,
        subscribe={"state": [ep(run_dir, "sim")], "commands": [ep(run_dir, "director")],
                   "_hb": [ep(run_dir, "sim"), ep(run_dir, "director")]},
        peers={"sim": ep(run_dir, "sim"), "director": ep(run_dir, "director")},
        expect={"targets": 1, "_ack": 1, "_hb": 1})

    def next_of(*topics: str) -> tuple[str, dict[str, Any]]:
        while True:
            got = sim.recv()
            assert got is not None, f"nothing on {topics}"
            if got[0] in topics:
                return got

    return sim, director, cfg, next_of


def test_lockstep_acks_and_honours_the_barrier(cpp_bin: Path, run_dir: Path, ctx: zmq.Context) -> None:
    sim, director, cfg, next_of = lockstep_hold(run_dir, ctx)

    with node_process(cpp_bin / "gambol_hold", cfg, run_dir) as node:
        sim.wait_subscription("state")
        director.wait_subscription("commands")
        assert sim.expect("_hb")["status"] == "active"

        # Tick 0: the target, then the ack naming it (one socket keeps them in order).
        sim.publish("state", "State", **state_fields(0))
        topic, t = next_of("targets", "_ack")
        assert topic == "targets" and t["seq"] == 1
        topic, ack = next_of("targets", "_ack")
        # (events#1 is the `configured` controller event it sent when the bus came up, as Python nodes do)
        assert topic == "_ack" and ack["tick"] == 0 and ack["published"] == {"events": 1, "targets": 1}

        # Tick 1 says director published commands#1 before it: the node must wait for that message.
        sim.publish("state", "State", barrier={"director": {"commands": 1}}, **state_fields(1))
        got = sim.recv(timeout=0.4, topic="_ack")
        assert got is None, "the state was delivered before the message its barrier names"
        director.publish("commands", "ControllerCommand", target="hold", op="deactivate")
        topic, rel = next_of("targets", "_ack")
        assert topic == "targets" and rel["release"] is True, "the command must be delivered before the state"
        topic, ack = next_of("targets", "_ack")
        # the switch is a `controller` event too (what: deactivated): the barrier counts it
        assert topic == "_ack" and ack["tick"] == 1 and ack["published"] == {"targets": 2, "events": 2}

        # Tick 2, inactive: an ack and no target.
        sim.publish("state", "State", barrier={"director": {"commands": 1}}, **state_fields(2))
        topic, ack = next_of("targets", "_ack")
        assert topic == "_ack" and ack["tick"] == 2 and ack["published"] == {"targets": 2, "events": 2}

        # Tick 3 after activate: targets again.
        director.publish("commands", "ControllerCommand", target="*", op="activate")
        sim.publish("state", "State", barrier={"director": {"commands": 2}}, **state_fields(3))
        topic, t = next_of("targets", "_ack")
        assert topic == "targets" and t["seq"] == 3 and not t["release"]
        topic, ack = next_of("targets", "_ack")
        assert topic == "_ack" and ack["tick"] == 3 and ack["published"] == {"targets": 3, "events": 3}
        assert node.terminate() == 0
    st = read_stats(run_dir)["topics"]
    assert st["commands"]["received"] == 2 and st["state"]["received"] == 4
    assert st["_ack"]["published"] == 4


def test_handshake_timeout_and_peer_loss_are_logged(cpp_bin: Path, run_dir: Path) -> None:
    # Nobody subscribes and the sim never speaks: the node goes on after the handshake timeout, notices
    # the silent peer, and still ends cleanly with a stats file.
    cfg = hold_config(run_dir, handshake_timeout_s=0.2, peer_timeout_s=0.3)
    with node_process(cpp_bin / "gambol_hold", cfg, run_dir) as node:
        out = node.wait_output("handshake timed out")
        assert '"targets":1' in out and '"_hb":1' in out, out
        node.wait_output("peer 'sim' lost")
        assert node.terminate() == 0
    assert read_stats(run_dir)["topics"]["state"]["received"] == 0


def test_curve_admits_the_graph_and_refuses_strangers(cpp_bin: Path, run_dir: Path, ctx: zmq.Context) -> None:
    """With `curve` in its config the C++ node talks only CURVE: it subscribes to a CURVE publisher with the
    host's client keys, and its own publisher admits the allowed client keys only (its ZAP handler)."""
    from gambol.keys import load_curve_config, make_keys

    keys = load_curve_config(make_keys(run_dir / "keys"))
    sim = Peer(ctx, "sim", ep(run_dir, "sim"), curve=keys)
    sim.connect(ep(run_dir, "hold"), "_hb")
    plain = ctx.socket(zmq.SUB)  # no CURVE at all
    plain.setsockopt(zmq.LINGER, 0)
    plain.setsockopt(zmq.SUBSCRIBE, b"")
    stranger_pub, stranger_sec = zmq.curve_keypair()  # CURVE, but a client key nobody admitted
    stranger = ctx.socket(zmq.SUB)
    stranger.setsockopt(zmq.LINGER, 0)
    stranger.curve_serverkey = keys["server_public"].encode()
    stranger.curve_publickey = stranger_pub
    stranger.curve_secretkey = stranger_sec
    stranger.setsockopt(zmq.SUBSCRIBE, b"")
    try:
        with node_process(cpp_bin / "gambol_hold", hold_config(run_dir, curve=keys), run_dir) as node:
            plain.connect(ep(run_dir, "hold"))
            stranger.connect(ep(run_dir, "hold"))
            sim.wait_subscription("state")  # the node's CURVE client got through the sim's CURVE server
            sim.subscribe("targets")
            assert sim.expect("_hb")["node"] == "hold"
            for tick in range(3):
                sim.publish("state", "State", stamp=0.01 * tick, **state_fields(tick))
                assert sim.expect("targets")["seq"] == tick + 1
            assert plain.poll(300) == 0 and stranger.poll(300) == 0
            assert node.terminate() == 0
            out = node.output()
        # the stranger is refused each time it tries (it reconnects), the plain socket fails before ZAP
        refused = re.search(r"refused (\d+) CURVE peer\(s\) with an unknown public key", out)
        assert refused and int(refused.group(1)) >= 1, out
    finally:
        plain.close(0)
        stranger.close(0)


def test_bad_curve_keys_are_a_config_error_naming_the_key(cpp_bin: Path, run_dir: Path) -> None:
    from gambol.keys import load_curve_config, make_keys

    keys = load_curve_config(make_keys(run_dir / "keys"))
    keys["client_secret"] = "not-a-key"
    with node_process(cpp_bin / "gambol_hold", hold_config(run_dir, curve=keys), run_dir) as node:
        assert node.proc.wait(WAIT) == 2
        assert "'curve.client_secret' not a 40-character Z85 CURVE key" in node.output()


def test_a_curve_node_whose_bind_fails_exits_1_cleanly(cpp_bin: Path, run_dir: Path) -> None:
    from gambol.keys import load_curve_config, make_keys

    keys = load_curve_config(make_keys(run_dir / "keys"))
    cfg = hold_config(run_dir, curve=keys, bind=f"ipc://{run_dir}/no/such/dir/hold.pub")
    with node_process(cpp_bin / "gambol_hold", cfg, run_dir) as node:
        assert node.proc.wait(WAIT) == 1, node.output()  # not an abort from a still-running ZAP thread
        assert "cannot bind" in node.output()


def test_ctest_passes(cpp_bin: Path) -> None:
    out = subprocess.run(["ctest", "--test-dir", str(cpp_bin.parent), "--output-on-failure"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-2000:]
    assert "100% tests passed" in out.stdout


def test_a_forged_source_is_dropped_and_the_real_sim_keeps_being_heard(cpp_bin: Path, run_dir: Path,
                                                                      ctx: zmq.Context) -> None:
    """Identity by connection (issue 17.1), C++ side: a rogue publishes `state` claiming to be 'sim' with seq 2**62;
    the node counts it as forged, and the real sim's later states (seq 2, 3, ...) are still answered."""
    sim = Peer(ctx, "sim", ep(run_dir, "sim"))
    rogue = Peer(ctx, "rogue", ep(run_dir, "rogue"))
    sim.connect(ep(run_dir, "hold"), "_hb", "targets")
    cfg = hold_config(run_dir, subscribe={"state": [ep(run_dir, "sim"), ep(run_dir, "rogue")],
                                          "_hb": [ep(run_dir, "sim")]},
                      peers={"sim": ep(run_dir, "sim"), "rogue": ep(run_dir, "rogue")})
    with node_process(cpp_bin / "gambol_hold", cfg, run_dir) as node:
        sim.wait_subscription("state")
        rogue.wait_subscription("state")
        sim.publish("state", "State", stamp=0.0, **state_fields(0))
        assert sim.expect("targets")["seq"] == 1
        rogue.send_raw(b"state", codec.encode("State", 2**62, 0.9, "sim", state_fields(90)))
        for tick in (1, 2, 3):
            sim.publish("state", "State", stamp=0.01 * tick, **state_fields(tick))
            t = sim.expect("targets")
            assert t["stamp"] == pytest.approx(0.01 * tick), "the real sim's states must still be answered"
        deadline = time.monotonic() + WAIT
        while (c := sim.expect("_hb")["topics"].get("state", {})).get("forged") != 1:
            assert time.monotonic() < deadline, c
        assert c["received"] == 4 and c["duplicates"] == 0 and c["dropped"] == 1, c
        assert node.terminate() == 0
    assert "claiming source 'sim' came from 'rogue'" in node.output()


def test_lockstep_holds_a_message_stamped_at_the_states_time_for_the_next_state(
        cpp_bin: Path, run_dir: Path, ctx: zmq.Context) -> None:
    """As gambol/node.py: only what was made before a State belongs to its tick. A command stamped at the State's
    own time (another participant's answer to that State) is delivered with the next State, even when it
    arrived first (docs/cpp.md, "Lockstep delivery")."""
    sim, director, cfg, next_of = lockstep_hold(run_dir, ctx)

    with node_process(cpp_bin / "gambol_hold", cfg, run_dir) as node:
        sim.wait_subscription("state")
        director.wait_subscription("commands")
        sim.expect("_hb")
        sim.publish("state", "State", **state_fields(0))
        assert next_of("targets", "_ack")[0] == "targets" and next_of("targets", "_ack")[0] == "_ack"

        # the command is stamped at tick 1's time and the barrier names it: it must arrive before tick 1 is
        # delivered, and still wait for tick 2
        director.publish("commands", "ControllerCommand", stamp=state_fields(1)["time"], target="hold",
                         op="deactivate")
        sim.publish("state", "State", barrier={"director": {"commands": 1}}, **state_fields(1))
        topic, t = next_of("targets", "_ack")
        assert topic == "targets" and not t["release"], "a command stamped at the state's time was delivered with it"
        assert next_of("targets", "_ack")[1]["tick"] == 1

        sim.publish("state", "State", barrier={"director": {"commands": 1}}, **state_fields(2))
        topic, rel = next_of("targets", "_ack")
        assert topic == "targets" and rel["release"] is True, "the held command was not delivered with the next state"
        topic, ack = next_of("targets", "_ack")
        assert topic == "_ack" and ack["tick"] == 2
        assert node.terminate() == 0


def test_lockstep_bounds_the_messages_held_for_later_states(cpp_bin: Path, run_dir: Path, ctx: zmq.Context) -> None:
    """As gambol/node.py (tests/test_bus_hostile.py): a sender stamping far ahead has each message held until the
    sim's time gets there; past the limit the ones stamped furthest ahead are dropped and counted."""
    sim, director, cfg, next_of = lockstep_hold(run_dir, ctx)
    over = 4096 + 7
    with node_process(cpp_bin / "gambol_hold", cfg, run_dir) as node:
        sim.wait_subscription("state")
        director.wait_subscription("commands")
        sim.expect("_hb")
        sent = 0
        while sent < over:  # in rounds the node has taken (its heartbeat counts them): no high-water-mark drops
            for _ in range(min(500, over - sent)):
                director.publish("commands", "ControllerCommand", stamp=1e300, target="hold", op="deactivate")
                sent += 1
            deadline = time.monotonic() + 60
            while sim.expect("_hb")["topics"].get("commands", {}).get("received", 0) < sent:
                assert time.monotonic() < deadline, f"the node did not take {sent} commands"
        sim.publish("state", "State", barrier={"director": {"commands": over}}, **state_fields(0))
        topic, t = next_of("targets", "_ack")
        assert topic == "targets" and not t["release"], "a command stamped 1e300 was delivered"
        assert next_of("targets", "_ack")[1]["tick"] == 0
        assert node.terminate() == 0
    stats = read_stats(run_dir)
    assert stats["held_dropped"] == 7 and stats["topics"]["commands"]["dropped"] == 7, stats
    assert stats["topics"]["commands"]["received"] == over
