"""The reactive-controller contract: one lifecycle, one message contract, for every controller on the
`reactive` layer (balance, protective fall, get up; Python here, the C++ base in cpp/include/gambol/reactive.hpp).

Lifecycle
    configure   params validated against PARAMS (unknown, ill-typed or out-of-range: ParamError naming it)
    activate    interactively (ControllerCommand op activate/toggle, Action toggle_reactive/select_reactive)
                or automatically (``auto_condition`` says so from the State), as the `activation` param allows
    update      every State while active: ``update(view) -> Targets | None`` (the subclass's control law)
    deactivate  likewise; the claimed joints are released with `release_blend` so the lower layers take over
                smoothly

Message contract: targets go out as `PoseTarget{layer: reactive, expiry: <expiry>}` stamped with the state's
time, so a dead or stalled node lapses to the lower layers `expiry` seconds later. Every switch is an Event
`controller` {controller, what: activated|deactivated, reason}; an exception in update is an Event `error`
and the controller releases its joints and stays off (faulted) until an explicit activate command.
"""

from __future__ import annotations

import fnmatch
import time
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from gambol.control import LIFECYCLE_OPS, ClaimError, Controller, ControllerNode, ControllerRuntime, Outbox
from gambol.params import Param, ParamError, resolve

from .stateview import StateView

LAYER = "reactive"
ACTIVATION = ("automatic", "interactive", "both")

COMMON_PARAMS: dict[str, Param] = {
    "active": Param("bool", True, "start active (false: wait for a command or the automatic condition)"),
    "activation": Param("str", "both", "who switches it: automatic (sensor conditions), interactive "
                        "(commands, actions) or both", choices=ACTIVATION),
    "expiry": Param("float", 0.1, "s after its stamp a target lapses unless renewed", min=0.02, max=5.0),
    "engage_blend": Param("float", 0.1, "s to blend from the lower layer's targets when taking over", min=0.0),
    "release_blend": Param("float", 0.2, "s to blend back to the lower layers when letting go", min=0.0),
    "claims": Param("list", None, "joints (names or globs) it may drive; default: the controller's own list"),
}


@dataclass
class Targets:
    """What a controller wants this tick: target angles (rad) by joint, optional gains and torques."""

    q: dict[str, float]
    ks: dict[str, float] | None = None     # ks_joint N m/rad per joint (missing: the character's default)
    kd: dict[str, float] | None = None     # kd N m s/rad per joint
    tau: dict[str, float] | None = None    # feed-forward N m per joint
    pose_gain: float = 1.0
    blend: float = 0.0
    pose: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def arrays(self) -> tuple[list[str], np.ndarray, np.ndarray | None, np.ndarray | None, np.ndarray | None]:
        joints = list(self.q)
        q = np.fromiter((self.q[j] for j in joints), dtype=float, count=len(joints))

        def opt(d: dict[str, float] | None, default: float) -> np.ndarray | None:
            if not d:
                return None
            return np.fromiter((d.get(j, default) for j in joints), dtype=float, count=len(joints))

        return joints, q, opt(self.ks, np.nan), opt(self.kd, np.nan), opt(self.tau, 0.0)


class ReactiveController(Controller):
    """Base class: subclasses set ``name``, ``PARAMS`` (merged with COMMON_PARAMS), ``CLAIMS`` and override
    ``update`` (and optionally ``configure``, ``auto_condition``, ``on_activate``, ``on_deactivate``).

    The lifecycle is the runtime's (gambol.control.ControllerRuntime, built here from the common params
    `active`, `activation` and `claims`): it switches the controller, checks its claims, turns an exception in
    ``update`` into a fault. What the base adds: the view of the State, the engage ramp, the release of the
    joints it drove, ``expiry`` on every target."""

    name: ClassVar[str] = "reactive"
    PARAMS: ClassVar[dict[str, Param]] = {}
    CLAIMS: ClassVar[tuple[str, ...]] = ()
    # Checked in Python before sending; the sim's `claims` param is the authority (tests turn this off to
    # show the sim refusing).
    check_claims: ClassVar[bool] = True

    def __init__(self, params: dict[str, Any] | None = None, label: str | None = None):
        self.label = label or self.name
        self.params: dict[str, Any] = resolve(self.all_params(), dict(params or {}), self.label)
        self.claims: list[str] = list(self.params["claims"] or self.CLAIMS)
        self._engage = bool(self.params["active"])  # blend in from the lower layers at the first targets
        self._ramp_t0 = 0.0
        self._ramp_s = 0.0
        self._ramp_from: dict[str, float] = {}
        self._driven: list[str] = []        # joints we sent targets for (released on deactivate)
        self._claim_cache: dict[str, bool] = {}
        self._index_cache: dict = {}
        self.view: StateView | None = None
        self._view_of: Any = None           # the State self.view was built from
        self._character_checked = False
        self.updates = 0
        self.update_s_total = 0.0
        self.update_s_max = 0.0
        self.runtime = ControllerRuntime(self, self.label, active=bool(self.params["active"]),
                                         activation=self.params["activation"], claims=self.claims,
                                         check_claims=self.check_claims)
        self.runtime.release_blend = self.params["release_blend"]
        self.configure()
        if tuple(self.claims) != self.runtime.patterns:
            # configure chose its joints (balance's ankle strategy names the character's leg joints by role):
            # the runtime resolves and checks those, not the default CLAIMS written for the gambol humanoid
            self.runtime.patterns = tuple(self.claims)
            self.runtime.check_claims = self.check_claims and "*" not in self.runtime.patterns

    @classmethod
    def all_params(cls) -> dict[str, Param]:
        return {**COMMON_PARAMS, **cls.PARAMS}

    # -- hooks for subclasses -------------------------------------------------------------------------
    def configure(self) -> None:
        """Params are validated (self.params); build what the controller needs. Raise to refuse."""

    def auto_condition(self, view: StateView) -> str | None:
        """Automatic activation: "activate", "deactivate" or None (no change), from the State alone."""
        return None

    def on_activate(self, view: StateView | None, reason: str) -> None:
        """Called when the controller becomes active (reset internal state here)."""

    def on_deactivate(self, view: StateView | None, reason: str) -> None:
        """Called when it stops."""

    def update(self, view: StateView) -> Targets | None:
        """The control law: targets for this tick (None: send nothing)."""
        return None

    # -- the runtime's view of it ---------------------------------------------------------------------
    @property
    def active(self) -> bool:
        return self.runtime.active

    @property
    def faulted(self) -> bool:
        return self.runtime.faulted

    @property
    def switches(self) -> list[dict[str, Any]]:
        return self.runtime.switches

    @property
    def automatic(self) -> bool:
        return self.runtime.automatic

    @property
    def interactive(self) -> bool:
        return self.runtime.interactive

    def claims_joint(self, joint: str) -> bool:
        """Whether it claims ``joint`` (the claims resolved against the State once activated; the patterns
        before that)."""
        if self.claimed is not None:
            return joint in self.claimed
        ok = self._claim_cache.get(joint)
        if ok is None:
            ok = any(fnmatch.fnmatchcase(joint, pat) for pat in self.claims)
            self._claim_cache[joint] = ok
        return ok

    def set_active(self, on: bool, reason: str, out: Outbox, t: float | None = None) -> None:
        """Switch on or off through the runtime (idempotent; one `controller` event)."""
        self.runtime.switch(on, reason, out, t)

    def command(self, op: str, out: Outbox, reason: str = "command", t: float | None = None) -> None:
        """activate | deactivate | toggle (what a ControllerCommand or an Action asks), through the runtime."""
        self.runtime.command(op, out, reason, t)

    # -- Controller protocol ----------------------------------------------------------------------------
    def view_of(self, state: dict[str, Any]) -> StateView:
        if state is not self._view_of:
            self.view = StateView(state, self._index_cache)
            self._view_of = state
        assert self.view is not None
        return self.view

    def share_view(self, view: StateView, state: dict[str, Any]) -> None:
        """Use ``view`` (another controller's view of this very State: the reactive chain's) as its own for
        ``state``, instead of building a second one: a view is read-only and a function of the State alone."""
        self.view = view
        self._view_of = state

    def activate(self, reason: str) -> None:
        self._engage = True
        if reason != "start":     # a controller that starts active was set up by configure
            self.on_activate(self.view, reason)

    def deactivate(self, reason: str) -> None:
        self.on_deactivate(self.view, reason)

    def report(self) -> dict[str, Any]:
        return self.stats()

    def on_command(self, command: dict[str, Any], out: Outbox) -> None:
        """Actions from the pad (ControllerCommands are the runtime's): toggle_reactive, select_reactive."""
        if "op" in command:
            # (a lifecycle op naming another controller is ignored, as the C++ port does: cpp/ parity tests)
            if command["op"] not in LIFECYCLE_OPS:
                self.refuse_command(command, out)
            return
        if not self.interactive:
            return
        # when it switches: the runtime's latest State time (None), not the sender's stamp: a realtime input node
        # keeps only the first State, so its stamp stays at that time (in lockstep the two are the same)
        t = None
        action = command.get("name")
        if action == "toggle_reactive" and float(command.get("value", 1.0)) > 0.5:
            self.command("toggle", out, "action toggle_reactive", t)
        elif action == "select_reactive":
            chosen = (command.get("args") or {}).get("controller", "")
            self.command("activate" if chosen in (self.label, self.name) else "deactivate", out,
                         f"action select_reactive {chosen}", t)

    def refuse_command(self, command: dict[str, Any], out: Outbox, known: list[str] | None = None) -> None:
        """A ControllerCommand addressed to this node by its id that it cannot act on (an unknown op, a select or
        a switch naming what it does not have): an Event `warning` saying so, not silence. One sent to `*`
        may be meant for another node and is left alone."""
        if command.get("target") != self.label:
            return
        from gambol.suggest import did_you_mean

        op, name = str(command.get("op") or ""), str(command.get("name") or "")
        ops = [*LIFECYCLE_OPS, "select"]
        if op not in ops:
            why = f"unknown op {op!r}{did_you_mean(op, ops)} (ops: {', '.join(ops)})"
        else:
            names = known if known is not None else [self.label]
            why = f"op {op!r}: no {name!r} here{did_you_mean(name, names)} (names: {', '.join(names)})"
        state = self.runtime.state
        out.event("warning", float(state["time"]) if state is not None else 0.0, controller=self.label,
                  message=f"{self.label}: ControllerCommand from {command.get('source', '?')} ignored: {why}")

    def check_character(self, view: StateView) -> None:
        """Once, at the first State: the bodies its `character` param's roles name are the sim's. A controller
        given another character's params (a params file tuned for another character) fails with an error
        saying so, not with a KeyError from deep in its control law."""
        if self._character_checked:
            return
        names = set(view.body_names)
        missing = [(k, self.params[k]) for k in ("pelvis", "torso") if isinstance(self.params.get(k), str)
                   and self.params[k] and self.params[k] not in names]
        if missing:
            key, body = missing[0]
            raise ValueError(f"{self.label}: param 'character' is {self.params.get('character')!r}, whose {key} "
                             f"is body {body!r}, but the sim's character has no such body (bodies: "
                             f"{', '.join(view.body_names[:12])}{', ...' if len(view.body_names) > 12 else ''}): "
                             f"set {self.label}.character to the sim's character")
        self._character_checked = True

    def step(self, state: dict[str, Any], out: Outbox) -> None:
        view = self.view_of(state)
        self.check_character(view)
        t0 = time.perf_counter()
        try:
            targets = self.update(view)
            if targets is not None:
                self._send(targets, view, out)
        finally:
            self._count_update(t0)

    def release(self, out: Outbox, blend: float | None = None) -> bool:  # type: ignore[override]
        if self._driven:
            out.release(LAYER, self._driven, blend=self.params["release_blend"] if blend is None else blend)
            self._driven = []
        return True

    def _count_update(self, t0: float) -> None:
        dt = time.perf_counter() - t0
        self.updates += 1
        self.update_s_total += dt
        self.update_s_max = max(self.update_s_max, dt)

    def _send(self, targets: Targets, view: StateView, out: Outbox) -> None:
        joints, q, ks, kd, tau = targets.arrays()
        if not joints:
            return
        if out.claimed is not None:   # the claims resolved at activation; checked before anything is computed
            for j in joints:
                if j not in out.claimed:
                    raise ClaimError(f"target for joint {j!r}, which {self.label} does not claim "
                                     f"(claims: {', '.join(self.claims)})")
        if not np.isfinite(q).all():      # the method: np.all's wrapper costs more than the test
            bad = joints[int(np.nonzero(~np.isfinite(q))[0][0])]
            raise ValueError(f"non-finite target for joint {bad!r}")
        if self._engage:
            self._engage = False
            self.start_ramp(view, self.params["engage_blend"])
        q = self._ramped(view, joints, q)
        blend = targets.blend if targets.blend > 1e-9 else 0.0
        out.target(LAYER, joints, q, ks=ks, kd=kd, tau=tau, pose_gain=targets.pose_gain, blend=blend,
                   expiry=self.params["expiry"], pose=targets.pose or self.label)
        if joints != self._driven:
            missing = [j for j in self._driven if j not in set(joints)]
            if missing:                                      # joints we stopped driving go back now
                out.release(LAYER, missing, blend=self.params["release_blend"])
            self._driven = joints

    def start_ramp(self, view: StateView, seconds: float) -> None:
        """Blend the targets sent from now on in from what the joints are driven to now (State.target), over
        `seconds`. The ramp is computed here rather than left to the layer's `blend`: targets that change every
        tick (feedback) would restart the layer's blend each tick and not move until it ran out."""
        self._engage = False                # an explicit ramp replaces the engage ramp
        self._ramp_t0 = view.time
        self._ramp_s = max(0.0, float(seconds))
        self._ramp_from = {}
        applied = view.raw.get("target")
        if self._ramp_s > 0.0 and applied is not None and len(applied) == len(view.joint_names):
            self._ramp_from = {n: float(a) for n, a in zip(view.joint_names, applied, strict=True)}

    def _ramped(self, view: StateView, joints: list[str], q: np.ndarray) -> np.ndarray:
        if not self._ramp_from or self._ramp_s <= 0.0:
            return q
        frac = (view.time - self._ramp_t0) / self._ramp_s
        if frac >= 1.0:
            self._ramp_from = {}
            return q
        start = np.fromiter((self._ramp_from.get(j, q[i]) for i, j in enumerate(joints)), dtype=float,
                            count=len(joints))
        return start + (q - start) * max(0.0, frac)

    def stats(self) -> dict[str, Any]:
        n = max(1, self.updates)
        return {"controller": self.label, "active": self.active, "faulted": self.faulted, "updates": self.updates,
                "update_us_mean": round(1e6 * self.update_s_total / n, 2),
                "update_us_max": round(1e6 * self.update_s_max, 2), "claims": list(self.claims),
                "switches": self.switches[-20:]}


class CheckError(ValueError):
    """A controller's configure refusing its params at launch; ``path`` names the param (and the key in it)."""

    def __init__(self, message: str, path: tuple[Any, ...] = ()) -> None:
        super().__init__(message)
        self.path = path


class ReactiveNode(ControllerNode):
    """Runs one ReactiveController as a graph node; subclasses set CONTROLLER. Its PARAMS are the
    controller's, so `gambol launch` validates them (FILE:LINE) before anything starts."""

    CONTROLLER: ClassVar[type[ReactiveController]] = ReactiveController
    PARAMS: ClassVar[dict[str, Param]] = {}

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "PARAMS" not in cls.__dict__:
            cls.PARAMS = cls.CONTROLLER.all_params()

    def make_controller(self) -> ReactiveController:
        return self.CONTROLLER(self.params, label=self.id)

    @classmethod
    def check(cls, params: dict[str, Any]) -> None:
        """`gambol launch` calls this before anything starts: the controller is built (its configure run) from
        the params, so a param configure refuses (a ParamError: a wrong shape, a posture joint it does not
        claim, a chain stage's unknown param, a bad get-up phase) is a launch error naming it (exit 2), not a
        node that fails once the graph runs. The character's own faults (unknown, a role missing: a
        CharacterError) are left to the node's configure, which reports them when the graph starts."""
        try:
            cls.CONTROLLER(dict(params))      # (configure assigns its own params, never mutates the values)
        except ParamError as exc:
            path = tuple(getattr(exc, "path", ()) or ((exc.param,) if exc.param else ()))
            raise CheckError(str(exc), path) from None
        except Exception:  # noqa: BLE001 - not a param's fault: the node's configure says it, as before
            return

    def on_state(self, msg: dict[str, Any]) -> None:
        ctl = self.controller
        if not ctl._character_checked and not self.runtime.faulted:
            # before the runtime: an inactive controller's auto_condition reads the bodies too, outside the
            # runtime's guard of step (a KeyError there every tick); failed here, it stays off, reported once
            try:
                ctl.check_character(ctl.view_of(msg))
            except ValueError as exc:
                self.runtime.state = msg
                self.runtime.fail(exc, self.outbox, float(msg.get("time", 0.0)))
                self.flush()
        super().on_state(msg)
        if int(msg.get("tick", 0)) % 50 == 0:       # the report is written at the end; keep it fresh, cheaply
            self.report.update(self.controller.stats())

    def deactivate(self) -> None:
        # a clean shutdown hands the joints back at once instead of waiting for the expiry
        if getattr(self, "controller", None) is not None and self.bus is not None:
            self.controller.release(self.outbox, blend=self.controller.params["release_blend"])
            self.flush()
        self.report.update(self.controller.stats())
