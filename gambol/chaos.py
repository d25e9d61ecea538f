"""A node that misbehaves on purpose, so a graph's fault handling can be tested (and shown to users).

At chosen simulation times it can hang (stop answering for a while), send garbage bytes or
wrong-schema messages on a topic, or crash with an exit code. It answers lockstep ticks otherwise.

As a rogue (`rogue_at`; run it with `lockstep: false` in the launch file) it attacks the topic once with
everything a misbehaving node could send (garbage bytes, wrong schema, the wrong kind, wrong shapes,
non-finite numbers, a forged source with a huge seq, a huge message, a flood of commands the sim must
refuse), then sends one refused marker per state for `rogue_tail_s` so that every gap is seen. Its report
says how many of each it sent (`sent`), for a test to check that the receiver counted every one.
"""

from __future__ import annotations

import os
import time
from typing import Any

import msgpack
import numpy as np

from gambol import codec
from gambol.node import QUEUED, Node, Param


class ChaosNode(Node):
    """Hangs, crashes or sends garbage at given sim times (fault-handling tests)."""

    PARAMS = {
        "hang_at": Param("float", None, "sim time to stop answering (s)"),
        "hang_s": Param("float", 1.0, "wall seconds to hang", min=0.0),
        "crash_at": Param("float", None, "sim time to exit abruptly (s)"),
        "exit_code": Param("int", 7, "exit code of the crash"),
        "garbage_at": Param("float", None, "sim time to send malformed messages (s)"),
        "garbage_topic": Param("str", "targets", "topic to send them on"),
        "garbage_count": Param("int", 3, "how many of each kind", min=1),
        "rogue_at": Param("float", None, "sim time of the rogue's attack (s)"),
        "rogue_topic": Param("str", "targets", "topic the rogue attacks"),
        "rogue_count": Param("int", 5, "rogue: how many of each bad message", min=1),
        "forge_as": Param("str", "balance", "rogue: the node id its forged messages claim"),
        "forge_joints": Param("list", ["left_knee", "right_knee"], "rogue: joints of the forged targets"),
        "flood": Param("int", 20000, "rogue: messages in the flood", min=0),
        "huge_mb": Param("float", 10.0, "rogue: size of the huge message (MB)", min=0.0),
        "rogue_tail_s": Param("float", 3.0, "rogue: sim seconds of one marker per state after the attack", min=0.0),
    }
    INPUTS = {"state": True}
    OUTPUTS = {"targets": QUEUED}

    def configure(self) -> None:
        self.done: set[str] = set()
        self.sent: dict[str, int] = {}
        self.report["sent"] = self.sent

    def _once(self, what: str, at: float | None, now: float) -> bool:
        if at is None or what in self.done or now < at:
            return False
        self.done.add(what)
        return True

    def on_state(self, msg: dict[str, Any]) -> None:
        now = msg["time"]
        p = self.params
        if self._once("garbage", p["garbage_at"], now):
            topic = p["garbage_topic"].encode()
            for _ in range(p["garbage_count"]):
                self.bus.pub.send_multipart((topic, b"\xc1 not msgpack"))
                self.bus.pub.send_multipart((topic, msgpack.packb({"kind": "PoseTarget", "seq": 1, "stamp": now,
                                                                   "source": self.id, "layer": 3})))
            self.event("chaos", what="garbage", count=2 * p["garbage_count"])
        if self._once("rogue", p["rogue_at"], now):
            self._attack(now)
        elif p["rogue_at"] is not None and "rogue" in self.done and now <= p["rogue_at"] + p["rogue_tail_s"]:
            self._refused("marker", now)
        if self._once("hang", p["hang_at"], now):
            self.event("chaos", what="hang", seconds=p["hang_s"])
            time.sleep(p["hang_s"])  # the fault being simulated: a node that stops answering
        if self._once("crash", p["crash_at"], now):
            self.log.error("crashing on purpose at t=%.3f", now)
            os._exit(p["exit_code"])


    # -- the rogue -----------------------------------------------------------------------------------------------
    def _send(self, what: str, payload: bytes) -> None:
        self.bus.pub.send_multipart((self.params["rogue_topic"].encode(), payload))
        self.sent[what] = self.sent.get(what, 0) + 1

    def _target(self, seq: int, now: float, source: str | None = None, **fields: Any) -> bytes:
        f = {"layer": "reactive", "joints": [], "q": np.zeros(0), **fields}
        return codec.encode("PoseTarget", seq, now, source or self.id, f)

    def _refused(self, what: str, now: float) -> None:
        """A well-formed target the sim must refuse (unknown layer), with this node's next seq: the markers sent
        after the attack make the receiver see every gap before them (a marker can itself be dropped at the
        high-water mark while the flood drains, so there is one per state for rogue_tail_s)."""
        self._send(what, self._target(self.bus.claim_seq(self.params["rogue_topic"]), now, layer="no_such_layer",
                                      joints=["left_knee"], q=np.zeros(1)))

    def _attack(self, now: float) -> None:
        p, topic = self.params, self.params["rogue_topic"]
        k = p["rogue_count"]
        claim = self.bus.claim_seq
        # undecodable or refused before sequence tracking (no seq of ours is used up): counted as malformed/forged
        for _ in range(k):
            self._send("garbage", b"\xc1 not msgpack")
            self._send("bad_schema", msgpack.packb({"kind": "PoseTarget", "seq": 1, "stamp": now, "source": self.id,
                                                    "layer": 3}))
            self._send("wrong_kind", codec.encode("Ping", 1, now, self.id, {"n": 1}))
        joints = list(p["forge_joints"])
        for i in range(k):  # another node's source and a huge seq: the old receivers then ignored the real one
            self._send("forged", self._target(2**62 + i, now, source=p["forge_as"], joints=joints,
                                              q=np.full(len(joints), 1.2)))
        # well-formed but refused by the sim: counted in its rejected_commands
        for _ in range(k):
            self._send("wrong_shape", self._target(claim(topic), now, joints=["left_knee", "right_knee"],
                                                   q=np.zeros(5)))
            self._send("non_finite", self._target(claim(topic), now, joints=["left_knee"], q=np.array([np.nan])))
            self._send("non_finite", self._target(claim(topic), now, joints=["left_knee"], q=np.array([np.inf])))
        if p["huge_mb"] > 0:  # over the topic's max_bytes: refused by ZeroMQ before it is allocated
            n = int(p["huge_mb"] * 1e6 / 8)
            self._send("huge", self._target(claim(topic), now, layer="no_such_layer", joints=["left_knee"],
                                            q=np.zeros(n)))
        for _ in range(p["flood"]):  # as fast as this process can: what the high-water marks drop is a seq gap
            self._send("flood", self._target(claim(topic), now, layer="no_such_layer", joints=["left_knee"],
                                             q=np.zeros(1)))
        self._refused("marker", now)
        self.event("chaos", what="rogue", sent=dict(self.sent))
