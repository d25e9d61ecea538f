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
    a = Bus("tester", a_ep, {"_hb": [f"ipc://{tmp}/echo.pub"]})
    proc = start_echo(tmp, a_ep, reply=False)
    try:
        assert not a.wait_subscribers({"ping": 1}, 30)
        t0 = time.perf_counter()
        for i in range(2000):  # 2 s at 1 kHz, 120 floats each
            while time.perf_counter() < t0 + i * 1e-3:
                pass
            a.publish("ping", "Ping", i * 1e-3, {"n": i, "data": np.zeros(120)})
        # a loaded machine delays the echo's reading, not its count: stop it only once its heartbeat says it
        # has taken all 2000 (or a minute has gone by; the assertion below then names the shortfall)
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if any(t == "_hb" and m["topics"].get("ping", {}).get("received", 0) >= 2000 for t, m in a.poll(100)):
                break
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


def _target(seq: int, source: str, q: float = 0.0) -> bytes:
    return codec.encode("PoseTarget", seq, 0.0, source, {"layer": "reactive", "joints": ["j"], "q": np.array([q])})


def test_a_forged_source_is_dropped_and_the_real_sender_keeps_being_heard(tmp: Path) -> None:
    """Identity by connection: 'rogue' forges 'balance' with seq 2**62; balance's own targets still arrive."""
    real_ep, rogue_ep = f"ipc://{tmp}/balance.pub", f"ipc://{tmp}/rogue.pub"
    real = Bus("balance", real_ep, policies={"targets": "queued"})
    rogue = Bus("rogue", rogue_ep, policies={"targets": "queued"})
    sim = Bus("sim", None, {"targets": [real_ep, rogue_ep]}, peers={"balance": real_ep, "rogue": rogue_ep},
              strict_kinds=True)
    try:
        assert not real.wait_subscribers({"targets": 1}, 10) and not rogue.wait_subscribers({"targets": 1}, 10)
        for i in range(3):
            real.send_raw("targets", _target(real.claim_seq("targets"), "balance", i))
        recv_until(sim, lambda g: len(g) >= 3)
        rogue.send_raw("targets", _target(2**62, "balance", 99.0))
        for i in range(3, 6):
            real.send_raw("targets", _target(real.claim_seq("targets"), "balance", i))
        got = recv_until(sim, lambda g: len(g) >= 3)
        assert [m["q"][0] for _, m in got] == [3.0, 4.0, 5.0]  # not the forgery, and none taken for a duplicate
        # the forgery came on another connection: it may be read after the real ones
        assert recv_until(sim, lambda g: sim.stats["targets"].forged == 1) == []
        st = sim.stats["targets"]
        assert st.forged == 1 and st.dropped == 1 and st.duplicates == 0 and st.received == 6
    finally:
        for b in (real, rogue, sim):
            b.close()


def test_a_seq_jump_is_one_counted_gap_and_the_new_baseline(tmp: Path) -> None:
    """The real sender's own counter jumps to 2**62 and back: counted, never blocking, no 4.6e18 drops."""
    ep = f"ipc://{tmp}/p.pub"
    pub = Bus("p", ep)
    sub = Bus("s", None, {"x": [ep]}, peers={"p": ep})
    try:
        assert not pub.wait_subscribers({"x": 1}, 10)
        for seq in (1, 2, 2**62, 3, 4, 2**63 + 5):  # the last one is outside the int64 range: malformed
            pub.send_raw("x", codec.encode("Ping", seq, 0.0, "p", {"n": seq % 1000}) if seq < 2**63 else
                         msgpack.packb({"kind": "Ping", "seq": seq, "stamp": 0.0, "source": "p", "n": 5}))
        got = recv_until(sub, lambda g: len(g) >= 5)
        assert [m["seq"] for _, m in got] == [1, 2, 2**62, 3, 4]
        recv_until(sub, lambda g: sub.stats["x"].malformed == 1, timeout=5)
        st = sub.stats["x"]
        assert st.gaps == 1 and st.restarts == 1 and st.duplicates == 0
        assert st.dropped == 1 + 2**32  # the jump counts at most MAX_GAP, the out-of-range seq one
    finally:
        pub.close()
        sub.close()


def test_an_oversized_payload_is_dropped_uncopied_and_counted_once(tmp: Path) -> None:
    ep = f"ipc://{tmp}/p.pub"
    pub = Bus("p", ep, policies={"targets": "queued"})
    sub = Bus("s", None, {"targets": [ep]}, peers={"p": ep})
    try:
        assert not pub.wait_subscribers({"targets": 1}, 10)
        limit = codec.topic("targets").max_bytes
        pub.send_raw("targets", _target(pub.claim_seq("targets"), "p"))
        huge = codec.encode("PoseTarget", pub.claim_seq("targets"), 0.0, "p",
                            {"layer": "reactive", "joints": ["j"], "q": np.zeros(10 * limit // 8)})
        assert len(huge) > limit
        pub.send_raw("targets", huge)
        pub.send_raw("targets", _target(pub.claim_seq("targets"), "p"))
        got = recv_until(sub, lambda g: len(g) >= 2)
        assert [m["seq"] for _, m in got] == [1, 3]
        st = sub.stats["targets"]
        assert st.oversize == 1 and st.dropped == 1 and st.gaps == 0  # counted once, not also as a gap
    finally:
        pub.close()
        sub.close()


def test_a_malformed_message_is_counted_once_not_also_as_the_next_messages_gap(tmp: Path) -> None:
    """A malformed message from the connection's own peer that names the next seq used it: the next one is no gap.
    One of another kind on the topic (strict kinds), the same. A wild seq is not believed (no restart, no gap);
    a malformed header names no seq: the next one is a gap."""
    ep = f"ipc://{tmp}/p.pub"
    pub = Bus("p", ep, policies={"targets": "queued"})
    sub = Bus("s", None, {"targets": [ep]}, peers={"p": ep}, strict_kinds=True)
    try:
        assert not pub.wait_subscribers({"targets": 1}, 10)
        pub.send_raw("targets", _target(pub.claim_seq("targets"), "p"))
        bad = msgpack.unpackb(_target(pub.claim_seq("targets"), "p"))
        bad["joints"] = 5                       # the header is fine, a field is not
        pub.send_raw("targets", msgpack.packb(bad))
        pub.send_raw("targets", codec.encode("Ping", pub.claim_seq("targets"), 0.0, "p", {"n": 1}))
        pub.send_raw("targets", _target(pub.claim_seq("targets"), "p"))
        got = recv_until(sub, lambda g: len(g) >= 2)
        assert [m["seq"] for _, m in got] == [1, 4]
        st = sub.stats["targets"]
        assert st.malformed == 2 and st.dropped == 2 and st.gaps == 0, st
        wild = msgpack.unpackb(_target(99, "p"))
        wild["joints"] = 5                      # a wild seq: not believed, the baseline stays
        pub.send_raw("targets", msgpack.packb(wild))
        pub.send_raw("targets", _target(pub.claim_seq("targets"), "p"))
        got = recv_until(sub, lambda g: len(g) >= 1)
        assert [m["seq"] for _, m in got] == [5]
        assert st.malformed == 3 and st.dropped == 3 and st.gaps == 0 and st.restarts == 0, st
        pub.claim_seq("targets")
        pub.send_raw("targets", b"\x81\xa4kind\xc1")   # no header to read: its seq is unknown
        pub.send_raw("targets", _target(pub.claim_seq("targets"), "p"))
        got = recv_until(sub, lambda g: len(g) >= 1)
        assert [m["seq"] for _, m in got] == [7]
        assert st.malformed == 4 and st.gaps == 1 and st.dropped == 5, st  # the gap's one message, counted twice
    finally:
        pub.close()
        sub.close()


def test_a_flooding_connection_waits_for_the_next_tick_past_its_burst(tmp: Path) -> None:
    flood_ep, good_ep = f"ipc://{tmp}/f.pub", f"ipc://{tmp}/g.pub"
    flood = Bus("f", flood_ep, policies={"targets": "queued"})
    good = Bus("g", good_ep, policies={"targets": "queued"})
    sub = Bus("s", None, {"targets": [flood_ep, good_ep]}, peers={"f": flood_ep, "g": good_ep})
    sub.tick_budget = True
    burst = codec.topic("targets").burst
    try:
        assert not flood.wait_subscribers({"targets": 1}, 10) and not good.wait_subscribers({"targets": 1}, 10)
        for _ in range(5 * burst):
            flood.send_raw("targets", _target(flood.claim_seq("targets"), "f"))
        good.send_raw("targets", _target(good.claim_seq("targets"), "g"))
        per_tick: list[int] = []
        good_seen = False
        deadline = time.monotonic() + 20
        while sum(per_tick) < 5 * burst and time.monotonic() < deadline:
            sub.new_tick()
            n = 0
            for _ in range(20):  # one tick: several polls, as the sim's realtime wait does
                for _t, m in sub.poll(5):
                    good_seen |= m["source"] == "g"
                    n += m["source"] == "f"
            per_tick.append(n)
        assert sum(per_tick) == 5 * burst and max(per_tick) <= burst
        assert good_seen  # the flood did not starve the other connection
        assert sub.stats["targets"].throttled >= 4
    finally:
        for b in (flood, good, sub):
            b.close()


def test_the_topic_table_sets_the_policies_and_the_layers_come_from_the_schema() -> None:
    from gambol import control
    from gambol.bus import DEFAULT_POLICIES
    from gambol.sim import commands

    t = codec.topics()
    assert t["targets"].policy == "queued" and t["state"].policy == "latest"  # C++ once said targets: latest
    assert DEFAULT_POLICIES == {n: "latest" for n, s in t.items() if s.policy == "latest"}
    assert control.TOPIC_KIND["targets"] == t["targets"].kind == "PoseTarget"
    assert commands.LAYERS == codec.layers() == ("keyframe", "script", "reactive", "interactive")
    assert codec.topic("no/such/topic").policy == "queued"


def test_a_message_that_cannot_be_encoded_takes_no_seq(tmp: Path) -> None:
    """A publish refused by the codec (a field of the wrong kind) sends nothing, so it must not use up a seq: the
    receivers would count a gap, and the lockstep barrier a message never sent."""
    from gambol.inprocess_bus import Hub, LocalBus

    buses = [Bus("tester", f"ipc://{tmp}/a.pub"), LocalBus(Hub(), "tester", f"ipc://{tmp}/b.pub")]
    try:
        for bus in buses:
            assert bus.publish("ping", "Ping", 0.0, {"n": 1}) == 1
            with pytest.raises(codec.EncodeError):
                bus.publish("ping", "Ping", 0.0, {"n": "one"})
            assert bus.publish("ping", "Ping", 0.0, {"n": 2}) == 2, type(bus).__name__
            assert bus.published_seqs()["ping"] == 2
    finally:
        for bus in buses:
            bus.close()
