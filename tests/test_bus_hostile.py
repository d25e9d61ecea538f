"""Hostile peers against the bus (the attacker sweep's defects 4-6):

- a message over ZeroMQ's 16 MiB ceiling (ZMQ_MAXMSGSIZE) made libzmq close that connection for good: now the
  cut is counted, logged and the connection made again, so the sender is heard again;
- the publisher's XPUB took anything: a subscribe/unsubscribe loop made it re-send its latest value to every
  subscriber each time, subscriptions to topics it does not publish were counted, a huge frame was allocated;
- a lockstep participant whose acks claim seqs it never published froze the others at every barrier.
"""

from __future__ import annotations

import logging
import textwrap
import time
from pathlib import Path

import pytest
import yaml
import zmq

from gambol import codec
from gambol.bus import RESEND_MIN_S, XPUB_MAX_NOTICE, Bus, TopicStats
from gambol.node import Node

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def tmp() -> Path:
    from conftest import tempfile_short

    return Path(tempfile_short())


def _until(pred, bus_list, timeout: float = 20.0) -> None:
    """Poll ``bus_list`` until ``pred()`` holds (no sleeps: each poll waits for traffic up to 20 ms)."""
    deadline = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < deadline, "condition not met in time"
        for b in bus_list:
            b.poll(20)


def test_a_message_over_the_ceiling_cuts_the_connection_which_is_counted_and_made_again(tmp: Path, caplog) -> None:
    ep = f"ipc://{tmp}/p.pub"
    pub = Bus("p", ep, policies={"x": "queued"})
    sub = Bus("s", None, {"x": [ep]}, peers={"p": ep})
    got: list[int] = []
    try:
        assert not pub.wait_subscribers({"x": 1}, 10)
        pub.publish("x", "Ping", 0.0, {"n": 1})
        _until(lambda: bool(got.extend(m["n"] for _t, m in sub.poll(20)) or got), [])
        # 17 MiB: over the 16 MiB ceiling, so ZeroMQ refuses it and closes the connection
        big = codec.encode("Ping", pub.claim_seq("x"), 0.0, "p", {"n": 2, "data": b"\0" * (17 << 20)})
        pub.send_raw("x", big)
        n = 3
        caplog.set_level(logging.WARNING, logger="gambol.bus")
        deadline = time.monotonic() + 20
        while not any(k > 2 for k in got):  # the sender keeps talking; it must be heard again
            assert time.monotonic() < deadline, f"nothing from 'p' after the cut; bus errors {sub.errors}"
            pub.publish("x", "Ping", 0.0, {"n": n})
            n += 1
            got.extend(m["n"] for _t, m in sub.poll(20))
            pub.poll(0)
        st = sub.stats["x"]
        assert sub.hostile["connection_cuts"] == 1
        assert st.oversize == 1  # the message it was cut for, on the topic of the sender's next gap
        assert st.dropped == min(got[1:]) - 2  # the cut message and what was sent while cut off, each once
        assert sum("closed by ZeroMQ" in r.getMessage() and "'p'" in r.getMessage() for r in caplog.records) == 1
    finally:
        sub.close()
        pub.close()


def _xsub(ep: str) -> tuple[zmq.Context, zmq.Socket]:
    ctx = zmq.Context.instance()  # the buses' own: not terminated here
    s = ctx.socket(zmq.XSUB)
    s.setsockopt(zmq.LINGER, 0)
    s.setsockopt(zmq.SNDHWM, 0)
    s.connect(ep)
    return ctx, s


def test_a_subscribe_loop_does_not_make_the_publisher_resend_to_everyone(tmp: Path) -> None:
    ep = f"ipc://{tmp}/sim.pub"
    pub = Bus("sim", ep, policies={"state": "latest"}, publishes=["state"])
    sub = Bus("ctl", None, {"state": [ep]}, peers={"sim": ep})
    ctx, attacker = _xsub(ep)
    try:
        assert not pub.wait_subscribers({"state": 1}, 10)
        pub.publish("state", "Ping", 0.0, {"n": 1})
        _until(lambda: sub.stats["state"].received == 1, [sub])
        t0 = time.monotonic()
        loops = 3000
        for _ in range(loops):
            attacker.send(b"\x01state")
            attacker.send(b"\x00state")
        _until(lambda: pub.subscriptions.get("state", 0) >= loops, [pub, sub])
        _until(lambda: not pub._resend_due, [pub, sub])
        elapsed = time.monotonic() - t0
        late = Bus("late", None, {"state": [ep]}, peers={"sim": ep})  # a late joiner still gets the latest value
        try:
            _until(lambda: late.stats["state"].received == 1, [pub, late, sub])
        finally:
            late.close()
        sub.poll(50)
        # every re-send reached the controller as a duplicate: at most one per RESEND_MIN_S, not one per loop
        assert sub.stats["state"].duplicates <= elapsed / RESEND_MIN_S + 3, sub.stats["state"]
        assert pub.hostile["resends_merged"] > loops / 2
    finally:
        attacker.close(0)
        sub.close()
        pub.close()


def test_the_publisher_refuses_what_is_not_a_subscription_to_its_topics(tmp: Path) -> None:
    ep = f"ipc://{tmp}/sim.pub"
    pub = Bus("sim", ep, policies={"state": "latest"}, publishes=["state"])
    assert pub.pub.getsockopt(zmq.MAXMSGSIZE) == XPUB_MAX_NOTICE <= 4096
    sub = Bus("ctl", None, {"state": [ep]}, peers={"sim": ep})
    ctx, attacker = _xsub(ep)
    try:
        assert not pub.wait_subscribers({"state": 1}, 10)
        for i in range(50):
            attacker.send(b"\x01nope%d" % i)
        attacker.send(b"\x07garbage")
        _until(lambda: pub.hostile["notices_refused"] >= 51, [pub])
        assert set(pub.subscriptions) == {"state"}  # not counted
        # a frame over the ceiling: ZeroMQ refuses it unread and drops that connection; the others are served.
        # (Not a subscription: the attacker's own XSUB would keep an 8 MB deep trie, whose recursive destruction
        # overflows the stack at exit; a subscriber's XPUB refuses a name over 512 bytes for the same reason.)
        attacker.send(b"\x02" + b"z" * (8 << 20))
        for i in range(3):
            pub.publish("state", "Ping", 0.0, {"n": i})
            _until(lambda i=i: sub.stats["state"].received == i + 1, [pub, sub])
    finally:
        attacker.close(0)
        sub.close()
        pub.close()


def test_ack_claims_are_checked_against_what_was_received(tmp: Path) -> None:
    ep = f"ipc://{tmp}/liar.pub"
    liar = Bus("liar", ep, policies={"targets": "queued"})
    sim = Bus("sim", None, {"targets": [ep], "_ack": [ep]}, peers={"liar": ep})
    try:
        assert not liar.wait_subscribers({"targets": 1, "_ack": 1}, 10)
        for i in range(3):
            liar.publish("targets", "Ping", 0.0, {"n": i})
        _until(lambda: sim.last_seen("liar", "targets") == 3, [sim])
        honest = {"targets": 3, "events": 7}
        same, bad = sim.check_claims("liar", honest)
        assert same is honest and bad == []
        out, bad = sim.check_claims("liar", {"targets": 2**62, "events": 2**62, "x": "no", 5: 1})
        assert out == {"targets": 3, "events": 7}  # what was received; the last accepted claim
        assert len(bad) == 4 and "'targets' up to seq 4611686018427387904" in bad[0]
        assert sim.hostile["claims_refused"] == 4
        out, bad = sim.check_claims("liar", {"targets": 1, "events": 9})  # behind, or a plausible step: kept
        assert bad == [] and out == {"targets": 1, "events": 9}
    finally:
        sim.close()
        liar.close()


class _Participant(Node):
    INPUTS = {"state": True, "events": False}
    OUTPUTS = {"targets": "queued"}


def test_a_participant_gives_up_on_a_lying_source_once_and_answers_a_newer_state(tmp: Path, caplog) -> None:
    sim_ep, liar_ep, me_ep = (f"ipc://{tmp}/{n}.pub" for n in ("sim", "liar", "me"))
    sim = Bus("sim", sim_ep, policies={"state": "latest"})
    liar = Bus("liar", liar_ep)
    node = _Participant({"id": "me", "lockstep": True, "lockstep_participant": True, "lockstep_timeout_s": 0.5,
                         "bind": me_ep, "peers": {"sim": sim_ep, "liar": liar_ep},
                         "subscribe": {"state": [sim_ep], "events": [liar_ep]}})
    node.bus = node._make_bus()
    acks: list[dict] = []
    real_publish = node.bus.publish

    def publish(topic, kind, stamp, fields):
        if topic == "_ack":
            acks.append(fields)
        return real_publish(topic, kind, stamp, fields)

    node.bus.publish = publish  # type: ignore[method-assign]
    polls = []
    real_poll = node.bus.poll
    node.bus.poll = lambda *a: polls.append(1) or real_poll(*a)  # type: ignore[method-assign]
    try:
        assert not sim.wait_subscribers({"state": 1}, 10) and not liar.wait_subscribers({"events": 1}, 10)
        liar.publish("events", "Event", 0.0, {"event": "note", "t": 0.0, "data": {}})
        _until(lambda: node.bus.last_seen("liar", "events") == 1, [node.bus])
        caplog.set_level(logging.WARNING)
        lie = {"liar": {"events": 1000}}
        state = {"tick": 1, "time": 0.01, "barrier": lie}
        node._deliver_lockstep_state(state)
        assert acks[-1]["tick"] == 1
        warned = [r.getMessage() for r in caplog.records if "not waiting for 'liar' on 'events'" in r.getMessage()]
        assert len(warned) == 1 and "'liar' acked 'events' up to seq 1000" in warned[0]
        # the next ticks name the same lie: not waited for again (no poll at all)
        polls.clear()
        node._deliver_lockstep_state({"tick": 2, "time": 0.02, "barrier": {"liar": {"events": 1001}}})
        assert acks[-1]["tick"] == 2 and polls == []
        # a source given up on is waited for again once it has sent that far
        assert node._not_given_up({("liar", "events"): 1001}) == {}
        node._given_up[("liar", "events")] = 1
        assert node._not_given_up({("liar", "events"): 2}) == {("liar", "events"): 2}
        # the sim went on without this node (a newer state while it waits): it answers the newer one
        sim.publish("state", "Ping", 0.0, {"n": 0})  # any message on `state`: ends the wait
        node.config["lockstep_timeout_s"] = 30.0
        real_accept = node.bus._accept

        def accept(frames, now, msg=None):  # the sim's newer State (a Ping stands for it on the wire)
            if frames[0] == b"state":
                return "state", {"tick": 9, "time": 0.09, "barrier": {}, "stamp": 0.08, "source": "sim", "seq": 9}
            return real_accept(frames, now, msg)
        node.bus._accept = accept  # type: ignore[method-assign]
        t0 = time.monotonic()
        node._deliver_lockstep_state({"tick": 3, "time": 0.03, "barrier": {"liar": {"events": 5}}})
        assert time.monotonic() - t0 < 25 and acks[-1]["tick"] == 9 and node.superseded_states == 1
    finally:
        node.bus.close()
        sim.close()
        liar.close()


def test_a_node_that_was_stopped_does_not_blame_its_peers(monkeypatch, caplog) -> None:
    class _Bus:
        pub = None
        peer_last_heard = {"other": 100.0}

        def check_connections(self) -> None:
            pass

    node = _Participant({"id": "me"})
    node.bus = _Bus()  # type: ignore[assignment]
    node._peer_timeout, node._hb_period, node._lost_peers = 1.0, 0.2, set()
    clock = [100.0]
    monkeypatch.setattr(time, "monotonic", lambda: clock[0])
    caplog.set_level(logging.WARNING)
    node._heartbeat()
    clock[0] = 105.0  # SIGSTOP for 5 s: the peer's messages are still queued
    node._heartbeat()
    node._check_peers(clock[0])
    assert not [r for r in caplog.records if "silent" in r.getMessage()]
    for _ in range(8):  # and then really not heard for more than peer_timeout_s, heartbeating as usual
        clock[0] += 0.2
        node._heartbeat()
        node._check_peers(clock[0])
    assert [r for r in caplog.records if "peer 'other' silent" in r.getMessage()]


LIAR = '''
from gambol.node import QUEUED, Node


class Liar(Node):
    """A lockstep participant whose acks claim it published far more than it did, from t = 0.5 s."""
    INPUTS = {"state": True}
    OUTPUTS = {"commands": QUEUED}

    def on_state(self, msg):
        if msg["time"] >= 0.5 and not getattr(self, "lying", False):
            self.lying = True
            real = self.bus.published_seqs
            self.bus.published_seqs = lambda: {**real(), "commands": 2**62, "events": 2**62}
'''


def test_a_lying_participant_does_not_freeze_the_others(tmp_path: Path, launch) -> None:
    mod = tmp_path / "mods"
    (mod / "hostile_liar").mkdir(parents=True)
    (mod / "hostile_liar" / "__init__.py").write_text("")
    (mod / "hostile_liar" / "node.py").write_text(textwrap.dedent(LIAR))
    doc = yaml.safe_load((ROOT / "launch" / "balance.yaml").read_text())
    doc["nodes"].append({"id": "liar", "node": "hostile_liar.node:Liar"})
    path = tmp_path / "liar.yaml"
    path.write_text(yaml.safe_dump(doc))
    import os

    run = launch(str(path), "--headless", "--lockstep", "--duration", "2", "--quiet",
                 env={"PYTHONPATH": f"{mod}{os.pathsep}{os.environ.get('PYTHONPATH', '')}"})
    assert run.wait(300) == 0, run.output()
    rep = run.report()
    m = rep["measurements"]
    assert m["lockstep_stalls"] == 0, [e for e in rep["events"] if e.get("kind") == "error"]
    assert m["lockstep_refused_claims"]["liar"] >= 2
    assert any(e.get("kind") == "error" and e.get("node") == "liar" and "claiming 'commands'" in e["message"]
               for e in rep["events"])


def test_a_malformed_message_is_logged_naming_the_connection_it_came_in_on(tmp: Path, caplog) -> None:
    """A malformed message's `source` proves nothing: the log names the peer whose connection carried it."""
    ep = f"ipc://{tmp}/p.pub"
    pub = Bus("alice", ep, policies={"x": "queued"})
    sub = Bus("s", None, {"x": [ep]}, peers={"alice": ep})
    try:
        assert not pub.wait_subscribers({"x": 1}, 10)
        caplog.set_level(logging.WARNING, logger="gambol.bus")
        pub.pub.send_multipart((b"x", b"\xc1 not msgpack"))
        _until(lambda: sub.stats["x"].malformed == 1, [sub])
        lines = [r.getMessage() for r in caplog.records if "malformed" in r.getMessage()]
        assert len(lines) == 1 and f"from alice ({ep})" in lines[0], lines
    finally:
        sub.close()
        pub.close()


def test_messages_held_for_later_states_are_bounded_and_the_far_ahead_ones_dropped(tmp: Path, caplog) -> None:
    """A sender stamping far in the future (finite: 1e300) has each message held until the sim's time gets there:
    past PENDING_LIMIT the ones stamped furthest ahead are dropped and counted; the rest is delivered as ever."""
    from gambol.node import PENDING_LIMIT

    me_ep = f"ipc://{tmp}/me.pub"
    node = _Participant({"id": "me", "lockstep": True, "lockstep_participant": True, "bind": me_ep,
                         "subscribe": {"state": [], "events": []}})
    node.bus = node._make_bus()
    got: list[float] = []
    node.on_message = lambda topic, msg: got.append(msg["stamp"])  # type: ignore[method-assign]
    try:
        node.bus.stats.setdefault("events", TopicStats())
        caplog.set_level(logging.WARNING)
        honest = [("events", {"stamp": 0.01, "source": "a", "seq": 1})]
        flood = [("events", {"stamp": 1e300, "source": "b", "seq": i}) for i in range(PENDING_LIMIT + 50)]
        node._pending = honest + flood
        node._deliver_lockstep_state({"tick": 1, "time": 0.005, "barrier": {}})
        assert got == [] and len(node._pending) == PENDING_LIMIT          # the honest one kept, the flood cut
        assert node.held_dropped == 51 and node.bus.stats["events"].dropped == 51
        assert any("dropped the 51 stamped furthest ahead" in r.getMessage() for r in caplog.records)
        node._deliver_lockstep_state({"tick": 2, "time": 0.02, "barrier": {}})
        assert got == [0.01]                                               # delivered at its time, as ever
    finally:
        node.bus.close()


FOREIGN_SUBSCRIBER = """#!{python}
# A node that is a process, beside an in-process graph: it subscribes to the sim's State, and to topics the sim
# does not publish. The in-process sim's real XPUB (for such peers) must refuse those as a process's sim does.
import json, os, sys, time
if "--describe" in sys.argv:
    print(json.dumps({{"params": {{}}, "inputs": ["state"], "required_inputs": [], "outputs": [],
                      "policies": {{}}, "lockstep": False, "doc": "subscribes to foreign topics"}}))
    sys.exit(0)
import zmq
ep = json.load(open(os.environ["GAMBOL_NODE_CONFIG"]))["subscribe"]["state"][0]
sock = zmq.Context().socket(zmq.XSUB)
sock.connect(ep)
for topic in (b"state", b"_hb", b"events"):   # what a node's handshake expects of its subscribers
    sock.send(b"\\x01" + topic)
for i in range(10):
    sock.send(b"\\x01nope%d" % i)
while True:
    time.sleep(1)
"""


def test_an_in_process_sim_refuses_foreign_subscriptions_from_a_process(tmp_path: Path, launch) -> None:
    """Its LocalBus was made without the topics it publishes: its XPUB took any subscription (and grew with
    them). Now it refuses them as gambol.bus.Bus does, and counts them."""
    import stat
    import sys

    exe = tmp_path / "foreign.py"
    exe.write_text(FOREIGN_SUBSCRIBER.format(python=sys.executable))
    exe.chmod(exe.stat().st_mode | stat.S_IXUSR)
    path = tmp_path / "foreign.yaml"
    path.write_text("name: foreign\nlockstep: true\nduration: 0.5\nnodes:\n"
                    "  - id: sim\n    node: sim\n    params: {scene: flat, initial_pose: Stand}\n"
                    "  - id: hold\n    node: hold\n"
                    f"  - id: foreign\n    exec: {exe}\n")
    run = launch(str(path), "--headless", "--in-process", "--quiet")
    assert run.wait(300) == 0, run.output()
    rep = run.report()
    assert rep["node_reports"]["sim"]["bus"]["notices_refused"] == 10, rep["node_reports"]["sim"]
    assert rep["sim_time"] >= 0.5
