"""Run controllers against a World in one process: the lockstep graph without the sockets.

Used by tests and benchmarks that need many runs (binary searches over push strength), and by
people iterating on a controller. Commands a controller sends in tick k are applied before the
World steps from tick k, exactly as the sim node does in lockstep.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from typing import Any

from gambol.control import Controller, Outbox
from gambol.sim.commands import CommandError, apply_command, bounds_fields


class Harness:
    def __init__(self, world: Any, controllers: Iterable[tuple[str, Controller]] = (),
                 claims: dict[str, list[str]] | None = None, route: bool = False) -> None:
        """``route``: also deliver what controllers send each other, as the graph does, one tick later: a
        command to the controller it names (``target``), an event to every other controller's ``on_event``."""
        self.world = world
        self.route = route
        self._mail: list[tuple[str, str, dict[str, Any]]] = []   # (topic, source, fields) for the next tick
        self.controllers: list[tuple[str, Controller, Outbox]] = []
        self.started: set[str] = set()
        self.claims = claims or {}
        self.events: list[dict[str, Any]] = []
        self.rejected: list[str] = []
        for name, c in controllers:
            self.add(name, c)

    def add(self, name: str, controller: Controller) -> None:
        prepare = getattr(controller, "prepare", None)  # (tests hand in objects with only start/step)
        if prepare is not None:
            prepare()  # as ControllerNode.configure does: before the first tick
        self.controllers.append((name, controller, Outbox(name)))

    def _deliver(self, name: str, out: Outbox) -> None:
        for topic, _kind, fields in out.take():
            if self.route and topic in ("events", "commands"):
                self._mail.append((topic, name, fields))
            if topic == "events":
                self.events.append({"t": fields["t"], "kind": fields["event"], "source": name, **fields["data"]})
                continue
            try:
                apply_command(self.world, topic, {**fields, "source": name, "stamp": self.world.time}, self.claims)
            except CommandError as exc:
                self.rejected.append(f"{topic} from {name}: {exc}")
                self.world.emit("error", message=f"{topic} from '{name}' rejected: {exc}", source=name, topic=topic,
                                **bounds_fields(exc))

    def tick(self) -> dict[str, Any]:
        state = self.world.state()
        for ev in self.world.drain_events():
            entry = {"t": ev["t"], "kind": ev["event"], "source": "sim", **ev.get("data", {})}
            self.events.append(entry)
            msg = {"event": ev["event"], "t": ev["t"], "data": ev.get("data", {}), "source": "sim"}
            for _name, c, out in self.controllers:
                c.on_event(msg, out)
        mail, self._mail = self._mail, []
        for topic, src, fields in mail:
            for name, c, out in self.controllers:
                if name == src:
                    continue
                if topic == "events":
                    c.on_event({"event": fields["event"], "t": fields["t"], "data": fields["data"], "source": src},
                               out)
                elif fields.get("target") in (name, "*"):
                    c.on_command({**fields, "source": src}, out)
        for name, c, out in self.controllers:
            if name not in self.started:
                self.started.add(name)
                c.start(state, out)
            c.step(state, out)
        for name, _c, out in self.controllers:
            self._deliver(name, out)
        self.world.tick()
        return state

    def run(self, seconds: float, until: Callable[[dict[str, Any]], bool] | None = None) -> dict[str, Any]:
        """Tick for ``seconds`` of simulated time (or until ``until(state)``); return the last state."""
        end = self.world.time + seconds - 1e-9
        state: dict[str, Any] = {}
        while self.world.time < end and not self.world.halted:
            state = self.tick()
            if until is not None and until(state):
                break
        for ev in self.world.drain_events():
            self.events.append({"t": ev["t"], "kind": ev["event"], "source": "sim", **ev.get("data", {})})
        return state
