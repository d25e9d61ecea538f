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
import traceback
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from gambol.control import Controller, ControllerNode, Outbox
from gambol.params import Param, resolve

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


class ClaimError(ValueError):
    """update() returned a target for a joint the controller does not claim."""


class ReactiveController(Controller):
    """Base class: subclasses set ``name``, ``PARAMS`` (merged with COMMON_PARAMS), ``CLAIMS`` and override
    ``update`` (and optionally ``configure``, ``auto_condition``, ``on_activate``, ``on_deactivate``)."""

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
        self.active = bool(self.params["active"])
        self.faulted = False
        self._engage = self.active          # blend in from the lower layers at the first targets
        self._ramp_t0 = 0.0
        self._ramp_s = 0.0
        self._ramp_from: dict[str, float] = {}
        self._driven: list[str] = []        # joints we sent targets for (released on deactivate)
        self._claim_cache: dict[str, bool] = {}
        self._index_cache: dict = {}
        self.view: StateView | None = None
        self.updates = 0
        self.update_s_total = 0.0
        self.update_s_max = 0.0
        self.switches: list[dict[str, Any]] = []
        self.configure()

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

    # -- the contract ---------------------------------------------------------------------------------
    def claims_joint(self, joint: str) -> bool:
        ok = self._claim_cache.get(joint)
        if ok is None:
            ok = any(fnmatch.fnmatchcase(joint, pat) for pat in self.claims)
            self._claim_cache[joint] = ok
        return ok

    @property
    def automatic(self) -> bool:
        return self.params["activation"] in ("automatic", "both")

    @property
    def interactive(self) -> bool:
        return self.params["activation"] in ("interactive", "both")

    def set_active(self, on: bool, reason: str, out: Outbox, t: float | None = None) -> None:
        """Switch on or off (idempotent); emits a `controller` event and releases joints when switching off."""
        if on == self.active:
            return
        t = self.view.time if t is None and self.view is not None else (t or 0.0)
        self.active = on
        entry = {"controller": self.label, "what": "activated" if on else "deactivated", "reason": reason}
        self.switches.append({"t": t, **entry})
        out.event("controller", t, **entry)
        if on:
            self._engage = True
            self.on_activate(self.view, reason)
        else:
            self.release(out)
            self.on_deactivate(self.view, reason)

    def release(self, out: Outbox, blend: float | None = None) -> None:
        if self._driven:
            out.release(LAYER, self._driven, blend=self.params["release_blend"] if blend is None else blend)
            self._driven = []

    def command(self, op: str, out: Outbox, reason: str = "command", t: float | None = None) -> None:
        """activate | deactivate | toggle (what a ControllerCommand or an Action asks)."""
        if op == "activate":
            self.faulted = False
            self.set_active(True, reason, out, t)
        elif op == "deactivate":
            self.set_active(False, reason, out, t)
        elif op == "toggle":
            if not self.active:
                self.faulted = False
            self.set_active(not self.active, reason, out, t)
        else:
            raise ValueError(f"{self.label}: unknown op {op!r} (activate, deactivate, toggle)")

    # -- Controller protocol ----------------------------------------------------------------------------
    def on_command(self, command: dict[str, Any], out: Outbox) -> None:
        if not self.interactive:
            return
        t = float(command.get("stamp", self.view.time if self.view else 0.0))
        if "op" in command:                                   # ControllerCommand (already addressed to us)
            if command["op"] in ("activate", "deactivate", "toggle"):
                name = command.get("name") or ""
                if name and name not in (self.label, self.name):
                    return
                self.command(command["op"], out, f"command from {command.get('source', '?')}", t)
            return
        action = command.get("name")                           # Action from the input node
        if action == "toggle_reactive" and float(command.get("value", 1.0)) > 0.5:
            self.command("toggle", out, "action toggle_reactive", t)
        elif action == "select_reactive":
            chosen = (command.get("args") or {}).get("controller", "")
            self.command("activate" if chosen in (self.label, self.name) else "deactivate", out,
                         f"action select_reactive {chosen}", t)

    def step(self, state: dict[str, Any], out: Outbox) -> None:
        view = StateView(state, self._index_cache)
        self.view = view
        if self.automatic and not self.faulted:
            want = self.auto_condition(view)
            if want == "activate":
                self.set_active(True, "automatic", out, view.time)
            elif want == "deactivate":
                self.set_active(False, "automatic", out, view.time)
        if not self.active:
            return
        t0 = time.perf_counter()
        try:
            targets = self.update(view)
            if targets is not None:
                self._send(targets, view, out)
        except Exception as exc:  # a controller bug must not take the character with it
            self._fault(exc, out, view.time)
        finally:
            self._count_update(t0)

    def _fault(self, exc: Exception, out: Outbox, t: float) -> None:
        """Report a raising update (with its traceback) and switch the controller off."""
        self.faulted = True
        out.event("error", t, controller=self.label, message=f"{type(exc).__name__}: {exc}",
                  traceback=traceback.format_exc()[-2000:])
        self.set_active(False, "error", out, t)

    def _count_update(self, t0: float) -> None:
        dt = time.perf_counter() - t0
        self.updates += 1
        self.update_s_total += dt
        self.update_s_max = max(self.update_s_max, dt)

    def _send(self, targets: Targets, view: StateView, out: Outbox) -> None:
        joints, q, ks, kd, tau = targets.arrays()
        if not joints:
            return
        if self.check_claims:
            for j in joints:
                if not self.claims_joint(j):
                    raise ClaimError(f"target for joint {j!r}, which {self.label} does not claim "
                                     f"(claims: {', '.join(self.claims)})")
        if not np.all(np.isfinite(q)):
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

    def on_state(self, msg: dict[str, Any]) -> None:
        super().on_state(msg)
        if int(msg.get("tick", 0)) % 50 == 0:       # the report is written at the end; keep it fresh, cheaply
            self.report.update(self.controller.stats())

    def deactivate(self) -> None:
        # a clean shutdown hands the joints back at once instead of waiting for the expiry
        if getattr(self, "controller", None) is not None and self.bus is not None:
            self.controller.release(self.outbox, blend=self.controller.params["release_blend"])
            self.flush()
        self.report.update(self.controller.stats())
