"""The director's runtime glue: when actions, commands and events are applied (the lockstep order)."""

from __future__ import annotations

from typing import Any

from gambol.control import ControllerNode


class DirectorRuntime(ControllerNode):
    """Realtime: actions act the moment they arrive. Lockstep: at each State, the buffered messages stamped
    before its time, sorted by (source, topic, seq): the barrier guarantees exactly those have arrived."""

    REALTIME_PRIORITY = True  # realtime graphs: turns the pad's actions into targets (gambol.node)

    def _graph_nodes(self) -> set[str] | None:
        """Node ids of the running graph (the supervisor puts them in every node's config), None if unknown."""
        if self._known is None:
            ids = self.config.get("graph_nodes")
            if not isinstance(ids, list):
                return None
            self._known = {str(i) for i in ids}
        return self._known

    def configure(self) -> None:
        self._known: set[str] | None = None
        super().configure()
        self.inbox: list[tuple[str, dict[str, Any]]] = []

    def on_message(self, topic: str, msg: dict[str, Any]) -> None:
        if topic == "commands" and msg.get("target") not in (self.id, "*"):
            return
        if topic == "events" and (msg.get("source") == self.id or msg.get("event") != "controller"):
            return  # of all events, only controllers' (the reactive chain's stages) matter here
        if not self.lockstep and self.started:
            super().on_message(topic, msg)  # realtime: act at once (latency)
            return
        self.inbox.append((topic, msg))  # lockstep, or before the first state (no pose library yet)

    def on_state(self, msg: dict[str, Any]) -> None:
        if not self.started:
            self.started = True
            self.controller.start(msg, self.outbox)
        self.controller.observe(msg)
        if self.inbox:
            if self.lockstep:
                # Exactly the messages stamped before this state's time: the barrier guarantees they are
                # all here whatever the scheduling (later ones may or may not have arrived: they wait).
                due = [tm for tm in self.inbox if tm[1]["stamp"] < msg["time"] - 1e-9]
                self.inbox = [tm for tm in self.inbox if tm[1]["stamp"] >= msg["time"] - 1e-9]
                due.sort(key=lambda tm: (tm[1]["source"], tm[0], tm[1]["seq"]))
            else:
                due, self.inbox = self.inbox, []
            for topic, m in due:
                if topic == "events":
                    self.controller.on_event(m, self.outbox)
                else:
                    self.controller.on_command(m, self.outbox)
        self.controller.step(msg, self.outbox)
        self.flush()

    def deactivate(self) -> None:
        self.report.update(self.controller.summary())

