"""The bus and node runtime with real processes and real sockets."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import numpy as np
import pytest
import zmq

from gambol import codec
from gambol.bus import Bus, CurveConfig
from gambol.keys import load_curve_config, make_keys


@pytest.fixture
def tmp(short_tmp: Path) -> Path:
    return short_tmp


def start_echo(tmp: Path, a_ep: str, reply: bool = True) -> subprocess.Popen:
    cfg = {"id": "echo", "run_dir": str(tmp), "params": {"reply": reply}, "bind": f"ipc://{tmp}/echo.pub",
           "subscribe": {"ping": [a_ep]}, "expect": {"pong": 1} if reply else {}, "heartbeat_s": 0.1}
    (tmp / "echo.json").write_text(json.dumps(cfg))
    return subprocess.Popen([sys.executable, "-m", "gambol.runner", "gambol.benches.bus:EchoNode",
                             "--config", str(tmp / "echo.json")], stderr=subprocess.PIPE, text=True)


def stop(proc: subprocess.Popen) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.stderr.read() if proc.stderr else ""


def recv_until(bus: Bus, pred, timeout: float = 10.0) -> list:
    got: list = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        got.extend(bus.poll(50))
        if pred(got):
            return got
    raise AssertionError(f"condition not met; got {len(got)} messages")


def test_malformed_and_wrong_schema_are_counted_and_the_node_keeps_running(tmp: Path) -> None:
    a_ep = f"ipc://{tmp}/a.pub"
    a = Bus("tester", a_ep, {"pong": [f"ipc://{tmp}/echo.pub"]})
    proc = start_echo(tmp, a_ep)
    try:
        assert not a.wait_subscribers({"ping": 1}, 30)
        # wait for the echo to be active: it answers once it saw our pong subscription
        got: list = []
        deadline = time.monotonic() + 30
        while not got and time.monotonic() < deadline:
            a.publish("ping", "Ping", 0.0, {"n": 0})
            got = a.poll(50)
        assert got
        garbage = [
            [b"ping", b"\xc1\xc1"],                                  # not msgpack
            [b"ping", msgpack.packb([1, 2])],                         # not a map
            [b"ping", msgpack.packb({"kind": "Ping", "seq": 99, "stamp": 0.0, "source": "x", "n": "one"})],
            [b"ping", msgpack.packb({"kind": "Teleport", "seq": 1, "stamp": 0.0, "source": "x"})],
            [b"ping"],                                                # one frame
            [b"ping", b"x", b"y"],                                     # three frames
        ]
        for frames in garbage:
            a.pub.send_multipart(frames)
        a.publish("ping", "Ping", 0.0, {"n": 7, "data": np.ones(3)})
        got = recv_until(a, lambda g: any(m["n"] == 7 for _t, m in g))
        assert [m for _t, m in got if m["n"] == 7][0]["data"].tolist() == [1.0, 1.0, 1.0]
    finally:
        err = stop(proc)
        a.close()
    stats = json.loads((tmp / "stats" / "echo.json").read_text())["topics"]["ping"]
    assert stats["malformed"] == len(garbage)
    assert stats["dropped"] >= len(garbage)
    assert "topic 'ping'" in err and "field 'n'" in err, err[-2000:]
    assert proc.returncode == 0


def test_late_subscriber_gets_every_message_from_its_handshake_on(tmp: Path) -> None:
    ep = f"ipc://{tmp}/pub.pub"
    pub = Bus("pub", ep, policies={"state": "latest"})
    for i in range(50):  # nobody listens yet: these are gone, and that is expected
        pub.publish("events", "Ping", 0.0, {"n": i})
        pub.publish("state", "Ping", 0.0, {"n": i})
    sub = Bus("sub", None, {"events": [ep], "state": [ep]})
    try:
        assert not pub.wait_subscribers({"events": 1, "state": 1}, 10)
        # the latest-value topic is re-sent to the newcomer at once
        got = recv_until(sub, lambda g: any(t == "state" for t, _ in g), timeout=5)
        assert [m["n"] for t, m in got if t == "state"] == [49]
        for i in range(50, 1050):
            pub.publish("events", "Ping", 0.0, {"n": i})
        got = recv_until(sub, lambda g: sum(t == "events" for t, _ in g) >= 1000)
        ns = [m["n"] for t, m in got if t == "events"]
        assert ns == list(range(50, 1050))
        assert sub.stats["events"].dropped == 0
    finally:
        pub.close()
        sub.close()


def test_gaps_are_counted(tmp: Path) -> None:
    ep = f"ipc://{tmp}/p.pub"
    pub = Bus("p", ep)
    sub = Bus("s", None, {"x": [ep]})
    try:
        assert not pub.wait_subscribers({"x": 1}, 10)
        for n in range(10):
            seq = pub._seq.get("x", 0) + 1
            pub._seq["x"] = seq + (5 if n == 4 else 0)  # skip 5 seq numbers once, as a lost burst would
            pub.send_raw("x", codec.encode("Ping", pub._seq["x"], 0.0, "p", {"n": n}))
        recv_until(sub, lambda g: len(g) >= 10)
        assert sub.stats["x"].dropped == 5
    finally:
        pub.close()
        sub.close()


def test_no_loss_at_1khz_state_rate(tmp: Path) -> None:
    a_ep = f"ipc://{tmp}/a.pub"
    a = Bus("tester", a_ep)
    proc = start_echo(tmp, a_ep, reply=False)
    try:
        assert not a.wait_subscribers({"ping": 1}, 30)
        t0 = time.perf_counter()
        for i in range(2000):  # 2 s at 1 kHz, 120 floats each
            while time.perf_counter() < t0 + i * 1e-3:
                pass
            a.publish("ping", "Ping", i * 1e-3, {"n": i, "data": np.zeros(120)})
    finally:
        stop(proc)
        a.close()
    stats = json.loads((tmp / "stats" / "echo.json").read_text())["topics"]["ping"]
    assert stats["received"] == 2000 and stats["dropped"] == 0


def test_curve_refuses_a_peer_without_keys(tmp: Path) -> None:
    keys = make_keys(tmp / "keys")
    curve = CurveConfig.from_dict(load_curve_config(keys))
    ctx = zmq.Context()
    pub = Bus("srv", "tcp://127.0.0.1:0", curve=curve, context=ctx)
    ep = pub.endpoint
    good = Bus("good", None, {"x": [ep]}, curve=curve, context=ctx)
    plain = ctx.socket(zmq.SUB)  # no CURVE at all
    plain.setsockopt(zmq.SUBSCRIBE, b"")
    plain.connect(ep)
    stranger_pub, stranger_sec = zmq.curve_keypair()  # CURVE, but a key the server does not admit
    stranger = ctx.socket(zmq.SUB)
    stranger.curve_serverkey = curve.server_public
    stranger.curve_publickey = stranger_pub
    stranger.curve_secretkey = stranger_sec
    stranger.setsockopt(zmq.SUBSCRIBE, b"")
    stranger.connect(ep)
    try:
        assert not pub.wait_subscribers({"x": 1}, 10)
        for i in range(200):
            pub.publish("x", "Ping", 0.0, {"n": i})
        recv_until(good, lambda g: len(g) >= 200)
        assert pub.subscriptions.get("x") == 1  # only the admitted peer ever subscribed
        assert plain.poll(300) == 0 and stranger.poll(300) == 0
    finally:
        plain.close(0)
        stranger.close(0)
        good.close()
        pub.close()
        ctx.term()


def test_handshake_waits_for_expected_subscribers(tmp: Path) -> None:
    """A node does not publish before its expected subscribers are there (no slow joiner)."""
    a_ep = f"ipc://{tmp}/a.pub"
    a = Bus("tester", a_ep)
    proc = start_echo(tmp, a_ep)  # expects 1 subscriber on pong before it becomes active
    late = None
    try:
        assert not a.wait_subscribers({"ping": 1}, 30)
        for i in range(20):  # the echo is not active yet: nobody subscribed to its pong
            a.publish("ping", "Ping", 0.0, {"n": i})
        late = Bus("late", None, {"pong": [f"ipc://{tmp}/echo.pub"]})
        got: list = []
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not got:
            a.publish("ping", "Ping", 0.0, {"n": 100})
            got = late.poll(50)
        assert got, "the echo never answered after its subscriber arrived"
        # The pings sent before activation were received and answered only after the handshake,
        # so the late subscriber sees the first pong with seq 1: nothing was published into the void.
        assert got[0][1]["seq"] == 1
    finally:
        stop(proc)
        a.close()
        if late:
            late.close()
    assert os.path.exists(tmp / "stats" / "echo.json")
