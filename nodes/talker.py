"""A tiny demo node: publishes a counter event-stream so a fresh graph does something on day one."""

from __future__ import annotations

from gambol.node import QUEUED, Node, Param


class Talker(Node):
    """Publishes `Ping` on `chatter` at `rate` Hz; stops after `count` messages (0 = never)."""

    PARAMS = {"rate": Param("float", 10.0, "messages per second", min=0.1),
              "count": Param("int", 0, "stop after this many (0: run until stopped)", min=0)}
    OUTPUTS = {"chatter": QUEUED}

    def configure(self) -> None:
        self.RATE = self.params["rate"]  # type: ignore[misc]
        self.n = 0

    def update(self, now: float) -> None:
        self.n += 1
        self.publish("chatter", "Ping", n=self.n)
        if self.params["count"] and self.n >= self.params["count"]:
            self.event("talker_done", sent=self.n)
            self.stop()
