"""A node that misbehaves on purpose, so a graph's fault handling can be tested (and shown to users).

At chosen simulation times it can hang (stop answering for a while), send garbage bytes or
wrong-schema messages on a topic, or crash with an exit code. It answers lockstep ticks otherwise.
"""

from __future__ import annotations

import os
import time
from typing import Any

import msgpack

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
    }
    INPUTS = {"state": True}
    OUTPUTS = {"targets": QUEUED}

    def configure(self) -> None:
        self.done: set[str] = set()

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
        if self._once("hang", p["hang_at"], now):
            self.event("chaos", what="hang", seconds=p["hang_s"])
            time.sleep(p["hang_s"])  # the fault being simulated: a node that stops answering
        if self._once("crash", p["crash_at"], now):
            self.log.error("crashing on purpose at t=%.3f", now)
            os._exit(p["exit_code"])


NODE = ChaosNode
