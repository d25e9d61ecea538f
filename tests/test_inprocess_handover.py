"""The in-process bus hands a local receiver the sender's message instead of unpacking its bytes again
(codec.encode_message, LocalBus._send): the receiver gets exactly what decoding the payload gives, its own copy,
and every check of the sockets' path still runs on it (sizes, kinds, forged sources, sequence numbers)."""

from __future__ import annotations

import enum

import numpy as np
import pytest

from gambol import codec
from gambol.inprocess_bus import Hub, LocalBus


def _same(a: object, b: object) -> None:
    """Equal value for value and type for type (arrays: same dtype, bits and read-only flag)."""
    assert type(a) is type(b), (a, b)
    if isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes()  # type: ignore[union-attr]
        assert a.flags.writeable == b.flags.writeable  # type: ignore[union-attr]
    elif isinstance(a, dict):
        assert list(a) == list(b)  # type: ignore[arg-type]
        for k in a:
            _same(a[k], b[k])  # type: ignore[index]
    elif isinstance(a, list):
        assert len(a) == len(b)  # type: ignore[arg-type]
        for x, y in zip(a, b, strict=True):  # type: ignore[call-overload]
            _same(x, y)
    else:
        assert a == b or (a != a and b != b), (a, b)  # NaN is itself


MESSAGES = [
    ("PoseTarget", {"layer": "script", "joints": ["neck_x", "neck_y"], "q": np.array([0.1, -0.2]),
                    "ks": [50.0, 60.0], "kd": np.array([1.0, 2.0]), "pose": "Nod", "blend": 1}),
    ("PoseTarget", {"layer": "script", "joints": ("neck_x",), "q": [float("nan")]}),
    ("Ack", {"tick": 7, "published": {"targets": 12, "events": 3}}),
    ("Event", {"event": "contact", "t": 0.5, "data": {"pair": ("a", "b"), "n": [1, [2, 3]], "f": np.float64(2.5),
                                                      "arr": np.arange(3.0), "none": None, "raw": b"\x00"}}),
    ("ControllerCommand", {"target": "balance", "op": "select", "name": "stand", "args": {}}),
    ("PhysicsCommand", {"op": "push", "body": "Torso", "args": {"force": [1, 2, 3], "duration": 0.2}}),
]


@pytest.mark.parametrize("kind,fields", MESSAGES)
def test_the_handed_message_is_the_decoded_payload(kind: str, fields: dict) -> None:
    payload, msg = codec.encode_message(kind, 3, 1.25, "a", fields)
    assert payload == codec.encode(kind, 3, 1.25, "a", fields)  # the same bytes as ever
    assert msg is not None
    _same(msg, codec.decode("t", payload))
    _same(codec.message_copy(msg), msg)


def test_anything_msgpack_would_not_give_back_is_left_to_the_decoder() -> None:
    class Level(enum.IntEnum):
        HIGH = 2

    class Name(str):
        pass

    for data in ({"level": Level.HIGH}, {"who": Name("x")}, {"deep": [{"who": Name("x")}]}):
        payload, msg = codec.encode_message("Event", 1, 0.0, "a", {"event": "e", "t": 0.0, "data": data})
        assert msg is None  # the receiver unpacks these bytes, as over a socket
        assert payload == codec.encode("Event", 1, 0.0, "a", {"event": "e", "t": 0.0, "data": data})
    # a key the codec turns into a plain str on the way out is plain in the handed message too
    payload, msg = codec.encode_message("Event", 1, 0.0, "a", {"event": "e", "t": 0.0, "data": {Name("k"): 1}})
    assert msg is not None and type(next(iter(msg["data"]))) is str
    _same(msg, codec.decode("events", payload))


@pytest.fixture
def hub():
    h = Hub()
    h.local_endpoints |= {"ep:a", "ep:b"}
    yield h
    h.close()


def test_a_local_receiver_does_not_unpack_and_each_has_its_own(hub: Hub, monkeypatch) -> None:
    a = LocalBus(hub, "a", "ep:a", policies={"targets": "queued"})
    b = LocalBus(hub, "b", None, {"targets": ["ep:a"]}, peers={"a": "ep:a"}, strict_kinds=True)
    c = LocalBus(hub, "c", None, {"targets": ["ep:a"]}, peers={"a": "ep:a"}, strict_kinds=True)
    try:
        decoded: list[str] = []
        orig = codec.decode
        monkeypatch.setattr(codec, "decode", lambda t, p: decoded.append(t) or orig(t, p))
        fields = {"layer": "script", "joints": ["neck_x"], "q": [0.1]}
        a.publish("targets", "PoseTarget", 0.5, fields)
        (tb, mb), (tc, mc) = b.poll(0)[0], c.poll(0)[0]
        assert tb == tc == "targets"
        assert decoded == []  # handed over, not unpacked
        want = orig("targets", codec.encode("PoseTarget", 1, 0.5, "a", fields))
        _same(mb, want)
        _same(mc, want)
        assert mb is not mc and mb["joints"] is not mc["joints"]
        mb["joints"].append("oops")
        assert mc["joints"] == ["neck_x"]
        assert b.stats["targets"].received == c.stats["targets"].received == 1
    finally:
        for bus in (a, b, c):
            bus.close()


def test_handed_messages_are_checked_as_payloads_are(hub: Hub) -> None:
    """Oversized, forged, of the wrong kind, a seq gap: refused and counted on the handed path too."""
    a = LocalBus(hub, "a", "ep:a", policies={"targets": "queued"})
    b = LocalBus(hub, "b", None, {"targets": ["ep:a"]}, peers={"a": "ep:a"}, strict_kinds=True)
    intruder = LocalBus(hub, "intruder", "ep:a", policies={"targets": "queued"})  # on a's endpoint
    try:
        ok = {"layer": "script", "joints": ["neck_x"], "q": [0.1]}
        big = {"layer": "script", "joints": ["j"] * 10, "q": np.zeros(codec.topic("targets").max_bytes // 8)}
        a.publish("targets", "PoseTarget", 0.0, ok)                     # seq 1: delivered
        a.publish("targets", "PoseTarget", 0.0, big)                    # seq 2: over max_bytes
        intruder.publish("targets", "PoseTarget", 0.0, ok)              # forged: not a's
        a.publish("targets", "Event", 0.0, {"event": "x", "t": 0.0})    # seq 3: not the topic's kind
        a._seq["targets"] = 6
        a.publish("targets", "PoseTarget", 0.0, ok)                     # seq 7: 3 and 4-6 ... a gap
        got = b.poll(0)
        assert [m["seq"] for _t, m in got] == [1, 7]
        st = b.stats["targets"]
        assert (st.oversize, st.forged, st.malformed, st.gaps, st.received) == (1, 1, 1, 1, 2)
    finally:
        for bus in (a, b, intruder):
            bus.close()


def test_bytes_packed_elsewhere_are_decoded_once_for_several_receivers(hub: Hub, monkeypatch) -> None:
    """The sim's State (packed in C): with two local receivers it is decoded once, each gets its own copy."""
    a = LocalBus(hub, "a", "ep:a", policies={"state": "latest"})
    rx = [LocalBus(hub, n, None, {"state": ["ep:a"]}, peers={"a": "ep:a"}, strict_kinds=True) for n in "bc"]
    try:
        from gambol.sim.world import World

        w = World("flat", "humanoid", physics_dt=0.002, control_dt=0.01, initial_pose="Stand", seed=0)
        w.tick()
        payload = w.state_message(a.claim_seq("state"), w.time, "a", {})
        calls: list[str] = []
        orig = codec.decode
        monkeypatch.setattr(codec, "decode", lambda t, p: calls.append(t) or orig(t, p))
        a.send_raw("state", payload)
        got = [r.poll(0)[0][1] for r in rx]
        assert calls == ["state"]
        want = orig("state", payload)
        for m in got:
            _same(m, want)
        assert got[0] is not got[1] and got[0]["joint_names"] is not got[1]["joint_names"]
        assert got[0]["q"].flags.writeable is False
    finally:
        for bus in (a, *rx):
            bus.close()


@pytest.mark.parametrize("fields", [
    {"layer": "script", "joints": ["a"], "q": [0.1]},                            # every optional one left out
    {"layer": "script", "joints": ["a"], "q": [0.1], "kd": [2.0], "pose": "P"},  # some given
])
def test_leaving_optional_fields_out_writes_the_schema_defaults(fields: dict) -> None:
    want = codec.PACKER.pack(codec._encode_checked("PoseTarget", 2, 0.5, "a", fields))
    assert codec.encode("PoseTarget", 2, 0.5, "a", fields) == want
    assert codec.encode_message("PoseTarget", 2, 0.5, "a", fields)[0] == want


def test_a_missing_or_unknown_field_is_still_named() -> None:
    with pytest.raises(codec.EncodeError, match="missing required field 'q'"):
        codec.encode("PoseTarget", 1, 0.0, "a", {"layer": "script", "joints": ["a"]})
    with pytest.raises(codec.EncodeError, match="unknown field.*'nope'"):
        codec.encode("PoseTarget", 1, 0.0, "a", {"layer": "script", "joints": ["a"], "q": [0.1], "nope": 1})
    with pytest.raises(codec.EncodeError, match="unknown field.*'nope'"):
        codec.encode_message("Ack", 1, 0.0, "a", {"tick": 1, "nope": 1})


def test_latest_values_and_the_tick_budget_on_the_local_path(hub: Hub) -> None:
    """What Bus.poll and LocalBus.poll share (Bus._batch, Bus._spend): only the newest State per source, at its
    own place, the older ones superseded; past a topic's burst in one tick a connection waits for the next."""
    a = LocalBus(hub, "a", "ep:a", policies={"state": "latest", "targets": "queued"})
    b = LocalBus(hub, "b", None, {"state": ["ep:a"], "targets": ["ep:a"]}, peers={"a": "ep:a"},
                 policies={"state": "latest"}, strict_kinds=True)
    try:
        from gambol.sim.world import World

        w = World("flat", "humanoid", physics_dt=0.002, control_dt=0.01, initial_pose="Stand", seed=0)
        tgt = {"layer": "script", "joints": ["neck_x"], "q": [0.1]}
        a.send_raw("state", w.state_message(a.claim_seq("state"), 0.0, "a", {}))
        a.publish("targets", "PoseTarget", 0.0, tgt)
        a.send_raw("state", w.state_message(a.claim_seq("state"), 0.0, "a", {}))
        a.send_raw("state", w.state_message(a.claim_seq("state"), 0.0, "a", {}))
        a.publish("targets", "PoseTarget", 0.0, tgt)
        assert [(t, m["seq"]) for t, m in b.poll(0)] == [("targets", 1), ("state", 3), ("targets", 2)]
        assert b.stats["state"].superseded == 2 and b.stats["state"].received == 3

        burst = codec.topic("targets").burst
        b.tick_budget = True
        for _ in range(burst + 5):
            a.publish("targets", "PoseTarget", 0.0, tgt)
        assert len(b.poll(0)) == burst and b.stats["targets"].throttled == 1
        assert b.poll(0) == []  # paused until the next tick
        b.new_tick()
        assert len(b.poll(0)) == 5
        b.exempt_peers = {"a"}  # a lockstep participant: no budget
        for _ in range(burst + 5):
            a.publish("targets", "PoseTarget", 0.0, tgt)
        assert len(b.poll(0)) == burst + 5
    finally:
        a.close()
        b.close()


def test_a_flood_past_the_high_water_mark_is_counted_even_with_no_message_after_it() -> None:
    """A local publish past a receiver's high-water mark is dropped, as ZeroMQ does. The receiver counts a gap when
    a later message comes; a flood at the very end has none after it, and its drops were counted nowhere (100000
    events from a node: 10000 in the report, 0 dropped). Now its topic stats count them, and a gap seen later is
    not counted twice."""
    from gambol.inprocess_bus import Hub, LocalBus

    hub = Hub()
    hub.local_endpoints.update({"inproc://a", "inproc://b"})
    pub = LocalBus(hub, "a", "inproc://a", {})
    sub = LocalBus(hub, "b", None, {"targets": ["inproc://a"]}, peers={"a": "inproc://a"})
    try:
        hwm = sub._lconns["inproc://a"].hwm
        n = hwm + 500
        for i in range(n):
            pub.publish("targets", "PoseTarget", 0.0, {"layer": "script", "joints": ["neck_y"], "q": [0.1 * (i % 3)]})
        got = sub.poll(0)
        assert len(got) == hwm
        st = sub.topic_stats()["targets"]
        assert st["received"] == hwm and st["dropped"] == 500, st
        assert sub.topic_stats()["targets"]["dropped"] == 500  # asked again (a heartbeat): not added twice
        pub.publish("targets", "PoseTarget", 0.0, {"layer": "script", "joints": ["neck_y"], "q": [0.0]})  # a later one
        assert len(sub.poll(0)) == 1
        st = sub.topic_stats()["targets"]
        assert st["received"] == hwm + 1 and st["dropped"] == 500, st
    finally:
        sub.close()
        pub.close()
