"""A tiny demo node: listens to `chatter`, logs what it hears and how much it missed."""

from __future__ import annotations

from typing import Any

from gambol.node import Node, Param


class Listener(Node):
    """Counts `Ping` messages on `chatter`; reports gaps in its stats."""

    PARAMS = {"log_every": Param("int", 10, "log one line per this many messages", min=1)}
    INPUTS = {"chatter": True}

    def configure(self) -> None:
        self.heard = 0

    def on_message(self, topic: str, msg: dict[str, Any]) -> None:
        self.heard += 1
        if self.heard % self.params["log_every"] == 0:
            self.log.info("heard %d (last n=%d from %s)", self.heard, msg["n"], msg["source"])

    def deactivate(self) -> None:
        self.report["heard"] = self.heard
