"""Controller logic that runs the same in-process (tests, benchmarks) and as a graph node.

A controller reads a `State` dict (the decoded message, or ``World.state()``: the same fields) and
writes what it wants into an :class:`Outbox`. :class:`ControllerNode` publishes that outbox on the
bus; :func:`gambol.sim.harness.run` applies it straight to a ``World``. Either way the simulation
applies the commands of tick k before stepping from tick k, so a controller behaves the same.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from gambol import codec
from gambol.node import QUEUED, Node, Param

# topic -> message kind, for what controllers may send (the kinds come from the schema's topic table)
TOPIC_KIND = {t: codec.topic(t).kind for t in ("targets", "physics", "attach", "commands", "events")}


@dataclass
class Outbox:
    """Messages a controller wants sent this tick: (topic, kind, fields)."""

    source: str = "controller"
    messages: list[tuple[str, str, dict[str, Any]]] = field(default_factory=list)

    def target(self, layer: str, joints: list[str], q: Any, *, ks: Any = None, kd: Any = None, tau: Any = None,
               pose_gain: float = 1.0, blend: float = 0.0, expiry: float = 0.5, pose: str = "",
               release: bool = False) -> None:
        f: dict[str, Any] = {"layer": layer, "joints": list(joints), "q": np.asarray(q, dtype=float),
                             "pose_gain": float(pose_gain), "blend": float(blend), "expiry": float(expiry),
                             "pose": pose, "release": bool(release)}
        for k, v in (("ks", ks), ("kd", kd), ("tau", tau)):
            if v is not None:
                f[k] = np.asarray(v, dtype=float)
        self.messages.append(("targets", "PoseTarget", f))

    def release(self, layer: str, joints: list[str], blend: float = 0.2) -> None:
        self.target(layer, joints, np.zeros(len(joints)), blend=blend, release=True)

    def physics(self, op: str, body: str = "", **args: Any) -> None:
        self.messages.append(("physics", "PhysicsCommand", {"op": op, "body": body, "args": args}))

    def push(self, body: str, force: list[float], duration: float = 0.2) -> None:
        self.physics("push", body, force=list(force), duration=float(duration))

    def attach(self, link: str, obj: str) -> None:
        self.messages.append(("attach", "Attach", {"op": "attach", "link": link, "obj": obj}))

    def detach(self, link: str, obj: str) -> None:
        self.messages.append(("attach", "Attach", {"op": "detach", "link": link, "obj": obj}))

    def command(self, target: str, op: str, name: str = "", **args: Any) -> None:
        self.messages.append(("commands", "ControllerCommand", {"target": target, "op": op, "name": name,
                                                                "args": args}))

    def event(self, kind: str, t: float, **data: Any) -> None:
        self.messages.append(("events", "Event", {"event": kind, "t": float(t), "data": data}))

    def take(self) -> list[tuple[str, str, dict[str, Any]]]:
        out, self.messages = self.messages, []
        return out


class Controller:
    """Base for controller logic. Override ``start`` (first state) and ``step`` (every tick), and ``prepare``
    for set-up that needs no state.

    The lifecycle is ros2_control's: what is expensive (imports, reading and parsing files) belongs in
    ``prepare``, which the node calls at configure time, before the graph ticks; ``start`` and ``step`` run
    inside control ticks, and a lockstep graph waits for the slowest controller's tick.
    """

    name: ClassVar[str] = "controller"

    def prepare(self) -> None:
        """Called once before the first state (`ControllerNode.configure`, `Harness.add`). Optional: a
        controller built by hand may be started without it, so ``start`` must not depend on it having run.
        Raising refuses the configuration; errors that used to show on the first state should be kept for
        ``start`` instead, so they are reported the same way whether or not prepare ran."""

    def start(self, state: dict[str, Any], out: Outbox) -> None:
        """Called once with the first state after the controller is applied."""

    def step(self, state: dict[str, Any], out: Outbox) -> None:
        """Called every control tick."""

    def on_event(self, event: dict[str, Any], out: Outbox) -> None:
        """An `Event` message (e.g. contact_begin from the sim), if the node subscribes to events."""

    def on_command(self, command: dict[str, Any], out: Outbox) -> None:
        """A `ControllerCommand` or `Action` addressed to this controller."""


SELECT_FROM_ACTIONS = Param("bool", True, "act on the pad's select_* and stick actions (steer, lean, ik_target) "
                            "directly (false when a director turns them into commands)")
# actions a director turns into commands: a node with select_from_actions false leaves them to it
DIRECTED_ACTIONS = ("steer", "lean", "ik_target")


class ControllerNode(Node):
    """A node that runs one :class:`Controller`; subclasses set ``make_controller``.

    Messages other than state are handed to the controller before the next state (in lockstep,
    sorted by source, topic and seq by the runtime).
    """

    PARAMS: ClassVar[dict[str, Param]] = {}
    INPUTS = {"state": True, "events": False, "commands": False, "actions": False}
    OUTPUTS = {"targets": QUEUED, "physics": QUEUED, "attach": QUEUED, "commands": QUEUED}

    def make_controller(self) -> Controller:
        raise NotImplementedError

    def configure(self) -> None:
        self.controller = self.make_controller()
        self.controller.prepare()  # now, not on the first state: configure runs before the graph ticks
        self.outbox = Outbox(self.id)
        self.started = False

    def flush(self) -> None:
        for topic, kind, fields in self.outbox.take():
            if topic == "events":
                self.event(fields["event"], **fields["data"])
            else:
                self.publish(topic, kind, **fields)

    def on_state(self, msg: dict[str, Any]) -> None:
        if not self.started:
            self.started = True
            self.controller.start(msg, self.outbox)
        self.controller.step(msg, self.outbox)
        self.flush()

    def on_message(self, topic: str, msg: dict[str, Any]) -> None:
        if topic == "events":
            if msg["source"] != self.id:
                self.controller.on_event(msg, self.outbox)
        elif topic == "actions":
            # With a director in the graph, selections and sticks go through it (it holds interactive/autonomous
            # mode); a node with `select_from_actions: false` still sees every other action (transitions).
            name = str(msg["name"])
            if self.params.get("select_from_actions", True) or not (name.startswith("select_")
                                                                     or name in DIRECTED_ACTIONS):
                self.controller.on_command(msg, self.outbox)
        elif topic == "commands":
            if msg.get("target") in (self.id, "*"):
                self.controller.on_command(msg, self.outbox)
        self.flush()
