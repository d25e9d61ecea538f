"""The one Controller contract, and the runtime that drives it (in a graph node and in-process alike).

A controller declares what it is and implements four hooks; it never parses a lifecycle command itself::

    class Wave(Controller):
        name = "wave"
        PARAMS = {"amplitude": Param("float", 0.5, "rad")}   # or params_from_yaml(<file next to it>)
        CLAIMS = ("right_shoulder*",)                          # joint names or globs ("@role": a role's joints)

        def prepare(self): ...                 # expensive set-up, before the graph ticks (no state yet)
        def activate(self, reason): ...        # it takes over (self.joints: the claimed joints of the State)
        def step(self, state, out): ...        # every control tick while active: write messages into `out`
        def deactivate(self, reason): ...      # it lets go (the runtime releases what it drove)
        def report(self): return {...}         # figures for the run report

:class:`ControllerRuntime` (one per controller; ros2_control's controller manager in small) drives it:
configure (``prepare``, event ``configured``), activation at the first State or by command or by the
controller's ``auto_condition``, deactivation, selection (``select`` hook) and faults (an exception in
``step`` is an ``error`` event plus ``failed``; the joints are released and the controller stays off until
an explicit activate). Claims are resolved once, at activation, against the State's joint names; every
target after that is checked by set membership. Every switch is one `controller` event with the same keys
everywhere (docs/protocol.md): ``controller``, ``what`` (configured | activated | deactivated | selected |
failed), ``reason`` and the event's ``t``.

:class:`ControllerNode` runs one controller on the bus; :func:`gambol.sim.harness.Harness` applies the same
outbox straight to a ``World``. Either way the simulation applies the commands of tick k before stepping
from tick k, so a controller behaves the same.
"""

from __future__ import annotations

import fnmatch
import time
import traceback
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from gambol import codec
from gambol.node import QUEUED, Node, Param
from gambol.params import resolve
from gambol.suggest import did_you_mean

# topic -> message kind, for what controllers may send (the kinds come from the schema's topic table)
TOPIC_KIND = {t: codec.topic(t).kind for t in ("targets", "physics", "attach", "commands", "events")}

# what a `controller` event says happened (docs/protocol.md, "controller events")
CONTROLLER_EVENTS = ("configured", "activated", "deactivated", "selected", "failed")
LIFECYCLE_OPS = ("activate", "deactivate", "toggle")
ACTIVATION = ("automatic", "interactive", "both")


class ClaimError(ValueError):
    """A target for a joint the controller does not claim."""


@dataclass
class Outbox:
    """Messages a controller wants sent this tick: (topic, kind, fields).

    ``claimed`` (set by the runtime around a controller's step) is the joints that controller may drive: a
    target naming any other joint raises :class:`ClaimError` (the runtime turns it into a fault)."""

    source: str = "controller"
    messages: list[tuple[str, str, dict[str, Any]]] = field(default_factory=list)
    claimed: frozenset[str] | None = None
    claimant: str = ""
    claim_patterns: tuple[str, ...] = ()

    def target(self, layer: str, joints: list[str], q: Any, *, ks: Any = None, kd: Any = None, tau: Any = None,
               pose_gain: float = 1.0, blend: float = 0.0, expiry: float = 0.5, pose: str = "",
               release: bool = False) -> None:
        if self.claimed is not None and not release:
            for j in joints:
                if j not in self.claimed:
                    raise ClaimError(f"target for joint {j!r}, which {self.claimant} does not claim "
                                     f"(claims: {', '.join(self.claim_patterns)})")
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


def controller_event(out: Outbox, t: float, controller: str, what: str, reason: str, **extra: Any) -> dict[str, Any]:
    """The one `controller` event: {controller, what, reason, **extra} at time t; returns its data."""
    if what not in CONTROLLER_EVENTS:
        raise ValueError(f"controller event what={what!r} is not one of {', '.join(CONTROLLER_EVENTS)}")
    data = {"controller": controller, "what": what, "reason": reason, **extra}
    out.event("controller", t, **data)
    return data


def params_from_yaml(path: str | Path) -> dict[str, Param]:
    """A controller's declared params from its schema file (the same file cpp/tools/gen_params.py turns into a
    C++ header): ``name: {type, default, doc, min, max, choices}`` per param, in order."""
    from gambol import yamlio

    raw = yamlio.load(path) or {}
    params = raw.get("params", raw) if isinstance(raw, dict) else None
    if not isinstance(params, dict):
        raise ValueError(f"{path}: a params schema is a mapping of name -> {{type, default, doc, ...}}")
    out: dict[str, Param] = {}
    for name, spec in params.items():
        if not isinstance(spec, dict) or "type" not in spec:
            raise ValueError(f"{path}: param {name!r} needs at least a type")
        unknown = set(spec) - {"type", "default", "doc", "min", "max", "choices"}
        if unknown:
            raise ValueError(f"{path}: param {name!r}: unknown key {sorted(unknown)[0]!r}")
        choices = spec.get("choices")
        out[str(name)] = Param(str(spec["type"]), yamlio.plain(spec.get("default")), str(spec.get("doc", "")),
                               choices=tuple(choices) if choices is not None else None,
                               min=spec.get("min"), max=spec.get("max"))
    return out


def resolve_claims(patterns: Iterable[str], joint_names: Iterable[str],
                   roles: dict[str, list[str]] | None = None, where: str = "") -> frozenset[str]:
    """The joints that ``patterns`` claim among ``joint_names``: names, globs (``*_knee``) or ``@role`` (the
    joints a character's role maps to). Done once, at activation; an unknown role is an error naming it.

    Against the joints of the sim's character (``joint_names`` not empty): a name that is none of them is an
    error naming it (with a did-you-mean), as are patterns that together claim no joint at all (the controller
    would drive nothing). A glob or role matching nothing beside others that match is not: a controller's CLAIMS
    may be written for several characters. An empty ``patterns`` claims nothing, by design."""
    names = list(joint_names)
    patterns = list(patterns)
    got: set[str] = set()
    for pat in patterns:
        if pat.startswith("@"):
            if roles is None or pat[1:] not in roles:
                known = ", ".join(sorted(roles or {})) or "none"
                raise ValueError(f"{where or 'claims'}: unknown role {pat[1:]!r} (roles: {known})")
            got.update(j for j in roles[pat[1:]] if j in names)
        elif any(c in pat for c in "*?["):
            got.update(fnmatch.filter(names, pat))
        elif names and pat not in names:
            raise ValueError(f"{where or 'claims'}: claims joint {pat!r}, which the sim's character does not have"
                             f"{did_you_mean(pat, names)} (joints: {_joint_list(names)}); set the controller's "
                             "`claims` param or run it on a character with that joint")
        else:                     # a State without joint names (a test's): the sim refuses unknown joints
            got.add(pat)
    if names and patterns and not got:
        raise ValueError(f"{where or 'claims'}: its claims {patterns} match no joint of the sim's character "
                         f"(joints: {_joint_list(names)}); set the controller's `claims` param")
    return frozenset(got)


def _joint_list(names: list[str], most: int = 30) -> str:
    return ", ".join(names[:most]) + (f", ... ({len(names)} joints)" if len(names) > most else "")


class Controller:
    """The contract: declare ``name``, ``PARAMS``, ``CLAIMS``; implement ``prepare`` / ``activate(reason)`` /
    ``step(state, out)`` / ``deactivate(reason)`` / ``report()``. The runtime calls them; none is required.

    What is expensive (imports, reading and parsing files) belongs in ``prepare``, which runs at configure
    time, before the graph ticks; ``activate`` and ``step`` run inside control ticks, and a lockstep graph
    waits for the slowest controller's tick. Optional hooks: ``auto_condition(state)`` (automatic
    activation: "activate", "deactivate" or None), ``select(name, args, reason)`` (a selection among what the
    controller runs: sequences, stages, scripts; True when taken), ``on_event``, ``on_command`` (ops other
    than the lifecycle's).
    """

    name: ClassVar[str] = "controller"
    PARAMS: ClassVar[dict[str, Param]] = {}
    CLAIMS: ClassVar[tuple[str, ...]] = ("*",)
    # A host of several controllers (the sequencer's sequences, the script host's scripts) switches them itself:
    # its runtime hands it activate/deactivate/toggle, and keeps faults, claims and the `controller` events.
    HOSTS_CONTROLLERS: ClassVar[bool] = False
    # runtime-maintained (class defaults, so a controller need not call Controller.__init__)
    joints: list[str] = []                 # the claimed joints of the State, in its order (set at activation)
    claimed: frozenset[str] | None = None  # the same, as a set (None: not activated yet)
    label: str = ""
    runtime: ControllerRuntime | None = None  # the runtime that drives it (one per controller)
    params: dict[str, Any] = {}

    def __init__(self, params: dict[str, Any] | None = None) -> None:
        """``params`` validated against PARAMS (unknown, ill-typed or out of range: ParamError naming it)."""
        self.params = resolve(type(self).PARAMS, dict(params or {}), self.name)

    def prepare(self) -> None:
        """Called once before the first state (`ControllerNode.configure`, `Harness.add`). Raising refuses the
        configuration. A controller built by hand may be activated without it."""

    def activate(self, reason: str) -> None:
        """It takes over: reset what the control law keeps. ``self.joints`` holds the claimed joints."""

    def start(self, state: dict[str, Any], out: Outbox) -> None:
        """Deprecated (use ``activate``): called once with the first state, before its ``step``."""

    def step(self, state: dict[str, Any], out: Outbox) -> None:
        """Called every control tick while active."""

    def deactivate(self, reason: str) -> None:
        """It lets go (the runtime has released its joints)."""

    def report(self) -> dict[str, Any]:
        """Figures for the run report (`node_reports.<id>`)."""
        return {}

    def view_of(self, state: dict[str, Any]) -> Any:
        """What ``auto_condition`` is handed for a State (a controller may wrap it, e.g. in a StateView)."""
        return state

    def auto_condition(self, state: Any) -> str | None:
        return None

    def release(self, out: Outbox) -> bool:
        """Hand back the joints it drove (the runtime calls it when it switches the controller off). False: the
        runtime releases, on each layer, the joints of the last targets it saw the controller send."""
        return False

    def select(self, name: str, args: dict[str, Any], reason: str) -> bool:
        return False

    def on_event(self, event: dict[str, Any], out: Outbox) -> None:
        """An `Event` message (e.g. contact_begin from the sim), if the node subscribes to events."""

    def on_command(self, command: dict[str, Any], out: Outbox) -> None:
        """A `ControllerCommand` (other than activate/deactivate/toggle) or an `Action` for this controller."""


class ControllerRuntime:
    """Drives one controller's lifecycle: activation, deactivation, selection, claims and faults.

    ``active``: start active (else wait for a command or the automatic condition); ``activation``: who may
    switch it (automatic, interactive, both); ``claims``: overrides the controller's CLAIMS; ``roles``: the
    character's role -> joints map for ``@role`` claims. ``lifecycle_commands`` False (default: a controller
    with HOSTS_CONTROLLERS) hands activate/deactivate/toggle to the controller's ``on_command``.
    """

    def __init__(self, controller: Controller, label: str | None = None, *, active: bool = True,
                 activation: str = "both", claims: Iterable[str] | None = None,
                 roles: dict[str, list[str]] | None = None, check_claims: bool = True,
                 lifecycle_commands: bool | None = None) -> None:
        if activation not in ACTIVATION:
            raise ValueError(f"activation {activation!r} is not one of {', '.join(ACTIVATION)}")
        self.controller = controller
        self.label = label or controller.label or controller.name
        controller.label = self.label
        controller.runtime = self
        self.active = bool(active)
        self.activation = activation
        self.patterns = tuple(claims) if claims else tuple(controller.CLAIMS)
        self.roles = roles
        self.check_claims = check_claims and "*" not in self.patterns
        self.lifecycle_commands = (not controller.HOSTS_CONTROLLERS) if lifecycle_commands is None \
            else lifecycle_commands
        self.faulted = False
        self.started = False          # the first state came (a start-active controller is activated then)
        self.state: dict[str, Any] | None = None
        self.switches: list[dict[str, Any]] = []
        self._names: Any = None
        self.driven: dict[str, list[str]] = {}   # layer -> joints of the controller's last targets on it
        self.release_blend = 0.2
        self.steps = 0
        self.step_s_total = 0.0
        self.step_s_max = 0.0

    # -- what the host (node, harness, chain) calls ---------------------------------------------------
    def configure(self, out: Outbox | None = None) -> None:
        self.controller.prepare()
        if out is not None:
            controller_event(out, 0.0, self.label, "configured", "configure")

    @property
    def automatic(self) -> bool:
        return self.activation in ("automatic", "both")

    @property
    def interactive(self) -> bool:
        return self.activation in ("interactive", "both")

    def on_state(self, state: dict[str, Any], out: Outbox) -> None:
        self.state = state
        t = float(state.get("time", 0.0))
        names = state.get("joint_names")
        # each decoded State has its own list: compare the names, not the object (resolving the claims every
        # tick cost ~10 % of a trivial controller's tick: fnmatch over every joint)
        if names is not self._names and names != self._names:
            self._names = names
            if self.controller.claimed is not None:       # the model changed under an active controller
                try:
                    self._resolve(state)
                except ValueError as exc:                  # a claim the new model lacks: as a raising step
                    self.fail(exc, out, t)
                    return
        else:
            self._names = names
        if not self.started:
            self.started = True
            if self.active:
                try:
                    self._resolve(state)
                    self.controller.activate("start")
                    self.controller.start(state, out)
                except Exception as exc:  # e.g. a pose file with an error: reported with its file:line
                    self.fail(exc, out, t)
                    return
        if self.automatic and not self.faulted:
            try:
                want = self.controller.auto_condition(self.controller.view_of(state))
            except Exception as exc:  # as a raising step: reported once, the controller faulted (not every tick)
                self.fail(exc, out, t)
                return
            if want == "activate":
                self.switch(True, "automatic", out, t)
            elif want == "deactivate":
                self.switch(False, "automatic", out, t)
        if not self.active:
            return
        t0 = time.perf_counter()
        saved = (out.claimed, out.claimant, out.claim_patterns)
        if self.check_claims:
            out.claimed, out.claimant, out.claim_patterns = self.controller.claimed, self.label, self.patterns
        first = len(out.messages)
        try:
            self.controller.step(state, out)
            self._track(out.messages[first:])
        except Exception as exc:  # a controller bug must not take the character with it
            self.fail(exc, out, t)
        finally:
            out.claimed, out.claimant, out.claim_patterns = saved
            dt = time.perf_counter() - t0
            self.steps += 1
            self.step_s_total += dt
            self.step_s_max = max(self.step_s_max, dt)

    def on_command(self, command: dict[str, Any], out: Outbox) -> None:
        """A ControllerCommand addressed to this controller: the lifecycle ops and selections are the runtime's,
        the rest (and an op naming something of the controller's own: a stage, a script) the controller's."""
        op = command.get("op")
        name = str(command.get("name") or "")
        # the event's time: this runtime's latest State (what it switches at), not the sender's stamp (its own
        # clock: stale for a realtime sender without `state`, anything for a foreign one); in lockstep the same
        t = float(self.state["time"]) if self.state is not None else 0.0
        if op in LIFECYCLE_OPS and self.lifecycle_commands:
            if name and name not in (self.label, self.controller.name):
                self.controller.on_command(command, out)
            elif self.interactive:
                self.command(op, out, f"command from {command.get('source', '?')}", t)
            return
        if op == "select":
            args = dict(command.get("args") or {})
            reason = f"select from {command.get('source', '?')}"
            if self.controller.select(name, args, reason):
                self.selected(name, reason, out, t)
                return
        self.controller.on_command(command, out)

    def command(self, op: str, out: Outbox, reason: str = "command", t: float | None = None) -> None:
        """activate | deactivate | toggle; an explicit activate clears a fault."""
        if op not in LIFECYCLE_OPS:
            raise ValueError(f"{self.label}: unknown op {op!r} ({', '.join(LIFECYCLE_OPS)})")
        on = op == "activate" or (op == "toggle" and not self.active)
        if on:
            self.faulted = False
        self.switch(on, reason, out, t)

    def switch(self, on: bool, reason: str, out: Outbox, t: float | None = None,
               state: dict[str, Any] | None = None) -> None:
        """Activate or deactivate (idempotent); one `controller` event; claims resolved at activation, joints
        released at deactivation. ``state``: the State at hand, when the host has a newer one than the last
        this runtime stepped (a chain switching a stage)."""
        if state is not None:
            self.state = state
        if on == self.active:
            return
        t = float(self.state["time"]) if t is None and self.state is not None else float(t or 0.0)
        self.active = on
        self._record(controller_event(out, t, self.label, "activated" if on else "deactivated", reason), t)
        if on:
            self.started = True           # activated now: the first state must not activate it again
            if self.state is not None:
                self._resolve(self.state)
            self.controller.activate(reason)
        else:
            self.release(out)
            self.controller.deactivate(reason)

    def release(self, out: Outbox) -> None:
        """Hand the controller's joints back to the lower layers (its own ``release``, else what it drove)."""
        if not self.controller.release(out):
            for layer, joints in self.driven.items():
                if joints:
                    out.release(layer, joints, blend=self.release_blend)
        self.driven = {}

    def selected(self, name: str, reason: str, out: Outbox, t: float, **extra: Any) -> None:
        self._record(controller_event(out, t, self.label, "selected", reason, selected=name, **extra), t)

    def fail(self, exc: Exception, out: Outbox, t: float) -> None:
        """Report a raising step (with its traceback), release, and stay off until an explicit activate."""
        self.faulted = True
        out.event("error", t, controller=self.label, message=f"{type(exc).__name__}: {exc}",
                  traceback=traceback.format_exc()[-2000:])
        self.active = False
        # the reason is "error": what went wrong is the `error` event's message, just before
        self._record(controller_event(out, t, self.label, "failed", "error"), t)
        self.release(out)
        self.controller.deactivate("error")

    def report(self) -> dict[str, Any]:
        n = max(1, self.steps)
        return {"controller": self.label, "active": self.active, "faulted": self.faulted,
                "claims": list(self.patterns), "steps": self.steps,
                "step_us_mean": round(1e6 * self.step_s_total / n, 2), "step_us_max": round(1e6 * self.step_s_max, 2),
                "switches": self.switches[-20:], **self.controller.report()}

    # -- internals -------------------------------------------------------------------------------------
    def _track(self, sent: list[tuple[str, str, dict[str, Any]]]) -> None:
        for topic, _kind, f in sent:
            if topic != "targets":
                continue
            if f["release"]:
                gone = set(f["joints"])
                self.driven[f["layer"]] = [j for j in self.driven.get(f["layer"], []) if j not in gone]
            else:
                have = self.driven.setdefault(f["layer"], [])
                if have != f["joints"]:
                    seen = set(have)
                    have.extend(j for j in f["joints"] if j not in seen)

    def _record(self, data: dict[str, Any], t: float) -> None:
        self.switches.append({"t": t, **data})

    def _resolve(self, state: dict[str, Any]) -> None:
        names = list(state.get("joint_names") or [])
        claimed = resolve_claims(self.patterns, names, self.roles, self.label)
        self.controller.claimed = claimed
        self.controller.joints = [j for j in names if j in claimed]


# the runtime's params of a node made by controller_node (the reactive base has the same, with more)
LIFECYCLE_PARAMS: dict[str, Param] = {
    "active": Param("bool", True, "start active (false: wait for a command or the automatic condition)"),
    "activation": Param("str", "both", "who switches it: automatic (sensor conditions), interactive "
                        "(commands, actions) or both", choices=ACTIVATION),
    "claims": Param("list", None, "joints (names, globs, @role) it may drive; default: the controller's CLAIMS"),
}


SELECT_FROM_ACTIONS = Param("bool", True, "act on the pad's select_* and stick actions (steer, lean, ik_target) "
                            "directly (false when a director turns them into commands)")
# actions a director turns into commands: a node with select_from_actions false leaves them to it
DIRECTED_ACTIONS = ("steer", "lean", "ik_target")


class ControllerNode(Node):
    """A node that runs one :class:`Controller` under a :class:`ControllerRuntime`; subclasses set
    ``make_controller`` (and ``make_runtime`` for lifecycle params of their own).

    Messages other than state are handed to the runtime before the next state (in lockstep, sorted by
    source, topic and seq by the runtime).
    """

    PARAMS: ClassVar[dict[str, Param]] = {}
    INPUTS = {"state": True, "events": False, "commands": False, "actions": False}
    OUTPUTS = {"targets": QUEUED, "physics": QUEUED, "attach": QUEUED, "commands": QUEUED}

    def make_controller(self) -> Controller:
        raise NotImplementedError

    def make_runtime(self, controller: Controller) -> ControllerRuntime:
        """The controller's runtime: the one it built for itself (from lifecycle params of its own), else one
        with the defaults (active from the first state, claims from CLAIMS)."""
        own = controller.runtime
        return own if own is not None and own.controller is controller else ControllerRuntime(controller, self.id)

    def configure(self) -> None:
        self.controller = self.make_controller()
        self.runtime = self.make_runtime(self.controller)
        self.outbox = Outbox(self.id)
        self.started = False      # (a node that drives its controller itself, the director, keeps it)
        self.runtime.configure()  # prepare now, not on the first state: configure runs before the graph ticks

    def activate(self) -> None:
        # the bus is up: say the controller is configured (the event could not be sent at configure)
        controller_event(self.outbox, self.sim_time, self.runtime.label, "configured", "configure")
        self.flush()

    def flush(self) -> None:
        for topic, kind, fields in self.outbox.take():
            if topic == "events":
                self.event(fields["event"], fields["t"], **fields["data"])
            else:
                self.publish(topic, kind, **fields)

    def on_state(self, msg: dict[str, Any]) -> None:
        self.started = True
        self.runtime.on_state(msg, self.outbox)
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
                self.runtime.on_command(msg, self.outbox)
        self.flush()

    def deactivate(self) -> None:
        self.report.update(self.runtime.report())


def controller_node(cls: type[Controller]) -> type[ControllerNode]:
    """The graph node of a controller class: its params are LIFECYCLE_PARAMS plus the controller's PARAMS
    (so `gambol launch` checks them before anything starts); ``NODE = controller_node(MyController)``."""
    own = dict(cls.PARAMS)

    class _Node(ControllerNode):
        PARAMS: ClassVar[dict[str, Param]] = {**LIFECYCLE_PARAMS, **own}
        DOC = (cls.__doc__ or cls.name).strip().split("\n")[0]

        def make_controller(self) -> Controller:
            return cls({k: v for k, v in self.params.items() if k in own})

        def make_runtime(self, controller: Controller) -> ControllerRuntime:
            p = self.params
            return ControllerRuntime(controller, self.id, active=p["active"], activation=p["activation"],
                                     claims=p["claims"])

    _Node.CONTROLLER = cls  # type: ignore[attr-defined]  # (the launch check reads its hooks)
    _Node.__name__ = _Node.__qualname__ = f"{cls.__name__}Node"
    _Node.__module__ = cls.__module__
    return _Node
