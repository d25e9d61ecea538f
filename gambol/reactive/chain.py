"""One reactive node that hands the character from balance to protective fall to get up and back.

The stages never drive the layer at the same time (two writers on one layer would fight): the chain runs
exactly one, chosen by this state machine (checked every tick, before the stage's update):

    balance  --lost_balance-->  fall      (balance: capture point / tilt / pelvis height beyond recovery)
    fall     --settled------->  getup     (lying still)
    getup    --done---------->  balance   (standing: pelvis high, only the feet on the ground)
    getup    --failed-------->  idle      (max_attempts used up)
    idle     --fall detected->  fall,  --lying still--> getup,  --standing--> balance
A stage missing from `stages` is skipped (its transition goes to idle). Leaving a stage releases its joints
with its release_blend; the next stage blends in with its engage_blend, in the same tick.
Commands: ControllerCommand {op: select, name: <stage>} forces a stage; activate/deactivate/toggle switch the
whole chain; Action select_reactive {controller: <stage>} selects a stage.
"""

from __future__ import annotations

import time
from typing import Any, ClassVar

from gambol.control import Outbox
from gambol.params import Param, ParamError
from gambol.suggest import did_you_mean

from .balance import BalanceController
from .base import ReactiveController
from .fall import ProtectiveFallController
from .getup import GetUpController
from .stateview import StateView

STAGES: dict[str, type[ReactiveController]] = {"balance": BalanceController, "fall": ProtectiveFallController,
                                               "getup": GetUpController}
IDLE = "idle"


class ReactiveChain(ReactiveController):
    """balance -> protective fall -> get up -> balance, one stage at a time."""

    name: ClassVar[str] = "reactive"
    CLAIMS: ClassVar[tuple[str, ...]] = ("*",)
    PARAMS: ClassVar[dict[str, Param]] = {
        "stages": Param("list", ["balance", "fall", "getup"], "stages in use, from balance, fall, getup"),
        "balance": Param("dict", {}, "params of the balance stage (gambol.reactive.balance)"),
        "fall": Param("dict", {}, "params of the protective-fall stage (gambol.reactive.fall)"),
        "getup": Param("dict", {}, "params of the get-up stage (gambol.reactive.getup)"),
        "start_on": Param("str", "standing", "when idle may first go to balance: standing (at once), impact "
                          "(only once another character hits this one: a contact of at least impact_force "
                          "with a body named CHARACTER/BODY in the State, docs/multi.md) or fall (never before "
                          "a fall: the layers below keep the legs; the chain catches a fall and gets up)",
                          choices=("standing", "impact", "fall")),
        "impact_force": Param("float", 20.0, "start_on impact: the contact force (N) that counts as a hit", min=0.0),
    }

    def configure(self) -> None:
        names = list(self.params["stages"])
        bad = [n for n in names if n not in STAGES]
        if bad or not names or len(set(names)) != len(names):
            raise ParamError(f"{self.label}: stages must be distinct names from {', '.join(STAGES)}; got {names}",
                             "stages")
        self.stages: dict[str, ReactiveController] = {}
        for n in names:
            given = dict(self.params[n])
            unknown = sorted((k for k in given if k not in STAGES[n].all_params()), key=str)
            if unknown:
                raise ParamError(f"{self.label}.{n}: unknown param {unknown[0]!r}"
                                 f"{did_you_mean(str(unknown[0]), STAGES[n].all_params())} (param '{n}' holds "
                                 f"the params of gambol.reactive.{STAGES[n].__module__.rsplit('.', 1)[-1]})", n)
            given.update({"activation": "interactive", "active": False})
            try:
                self.stages[n] = STAGES[n](given, label=f"{self.label}.{n}")
            except ParamError as exc:
                # named as the chain's param (`balance`, `fall`, `getup`) and the key in it, for the launch file
                err = ParamError(str(exc), n)
                err.path = (n, exc.param) if exc.param else (n,)  # type: ignore[attr-defined]
                raise err from None
        self.stage = IDLE
        self.history: list[dict[str, Any]] = []
        self._forced: str | None = None
        self._first = True      # the first state after a (re)start: pick the stage the character needs now
        self._woken = self.params["start_on"] == "standing"   # start_on impact: asleep until the first hit

    # -- the state machine ---------------------------------------------------------------------------------
    def _next(self, view: StateView) -> tuple[str, str]:
        s = self.stages
        cur = self.stage
        if self._forced is not None:
            forced, self._forced = self._forced, None
            return forced, "selected"
        if cur != IDLE and not s[cur].active:
            return IDLE, f"{cur} stopped" + (" (error)" if s[cur].faulted else "")
        if cur == "balance" and s["balance"].lost:
            return ("fall" if "fall" in s else IDLE), "lost_balance"
        if cur == "fall" and s["fall"].settled:
            return ("getup" if "getup" in s else IDLE), "fall_settled"
        if cur == "getup":
            if s["getup"].done:
                return ("balance" if "balance" in s else IDLE), "getup_done"
            if s["getup"].failed:
                return IDLE, "getup_failed"
        if cur == IDLE and not self._woken:
            hit = self._hit(view) if self.params["start_on"] == "impact" else ""
            if not hit:
                why = s["fall"].fall_reason(view) if "fall" in s else ""
                if why and not self._lying(view):
                    self._woken = True
                    return "fall", f"fall detected: {why}"
                return IDLE, ""
            self._woken = True
            self._first = False
            if "balance" in s:
                return "balance", f"impact: {hit}"
        if cur == IDLE and self._first:
            # A chain (re)started mid-recovery (a respawn after a crash) must not wait for the character to
            # come to rest, as the idle rule below does: upright and high is enough to take over balancing now.
            self._first = False
            if "balance" in s and self._upright(view) and not view.driven_below(s["balance"].claims_joint):
                return "balance", "picked up at start"
        if cur == IDLE:
            why = s["fall"].fall_reason(view) if "fall" in s else ""
            if why and not self._lying(view):
                return "fall", f"fall detected: {why}"
            if "getup" in s and s["getup"].lying_still(view):
                return "getup", "lying still"
            # standing, and no sequence or script below drives the legs (a walk keeps them until it stops)
            if "balance" in s and s["balance"].auto_condition(view) == "activate" \
                    and not view.driven_below(s["balance"].claims_joint):
                return "balance", "standing"
        return cur, ""

    def _hit(self, view: StateView) -> str:
        """start_on impact: "BODY by OTHER/BODY (N)" when another character pushes on this one hard enough."""
        own = set(view.body_names)
        limit = self.params["impact_force"]
        for c in view.raw.get("contacts") or ():
            a, b, f = str(c.get("a")), str(c.get("b")), float(c.get("force", 0.0))
            if f < limit:
                continue
            for mine, other in ((a, b), (b, a)):
                if mine in own and "/" not in mine and "/" in other:
                    return f"{mine} by {other} ({f:.0f} N)"
        return ""

    def _upright(self, view: StateView) -> bool:
        """Balance could hold it: a foot down and nothing balance calls lost (tilt, pelvis height). The hip
        strategy tilts the pelvis 25-30 degrees in a recovery, past the fall stage's own threshold."""
        b = self.stages["balance"]
        return len(b.feet_down(view)) >= 1 and not b.lost_reason(view, 0.0)

    def _lying(self, view: StateView) -> bool:
        h = view.standing_height or 1.0
        return float(view.pos(self.stages.get("fall", self).params.get("pelvis", "Pelvis"))[2]) < 0.45 * h

    def _switch(self, to: str, reason: str, out: Outbox, t: float, state: dict[str, Any]) -> None:
        """The chain is the stages' controller manager: it switches them through their runtimes."""
        if to == self.stage:
            return
        old = self.stage
        if old != IDLE and self.stages[old].active:
            self.stages[old].runtime.switch(False, reason, out, t)
        self.stage = to
        if to != IDLE:
            stage = self.stages[to]
            stage.runtime.faulted = False
            stage.share_view(self.view_of(state), state)     # on_activate sees the current state
            stage.runtime.switch(True, reason, out, t, state=state)
        entry = self.runtime.switches
        self.runtime.selected(to, reason, out, t, **{"from": old})
        self.history.append(entry[-1])

    # -- Controller protocol -------------------------------------------------------------------------------
    def activate(self, reason: str) -> None:
        if reason != "start":
            self._first = False     # switched on later (interactive): the usual idle rules choose the stage
        super().activate(reason)

    def step(self, state: dict[str, Any], out: Outbox) -> None:
        view = self.view_of(state)
        self.check_character(view)
        t0 = time.perf_counter()
        try:
            to, why = self._next(view)
            if to != self.stage:
                self._switch(to, why, out, view.time, state)
            if self.stage != IDLE:
                stage = self.stages[self.stage]
                stage.share_view(view, state)   # the chain's view of this State (its _next read it already)
                stage.runtime.on_state(state, out)
        finally:
            self._count_update(t0)

    def check_character(self, view: StateView) -> None:
        if not self._character_checked:
            for stage in self.stages.values():     # its rules read every stage's bodies, active or not
                stage.check_character(view)
            self._character_checked = True

    def release(self, out: Outbox, blend: float | None = None) -> bool:
        if self.stage != IDLE:
            self.stages[self.stage].release(out, blend)
        return True

    def on_deactivate(self, view: StateView | None, reason: str) -> None:
        if self.stage != IDLE:
            self.stages[self.stage].runtime.switch(False, reason, Outbox(self.label), view.time if view else 0.0)
        self.stage = IDLE

    def on_command(self, command: dict[str, Any], out: Outbox) -> None:
        if not self.interactive:
            return
        name = command.get("name") or ""
        if command.get("op") == "select" or (command.get("op") is None and name == "select_reactive"):
            stage = name if command.get("op") == "select" else (command.get("args") or {}).get("controller", "")
            if stage in self.stages or stage == IDLE:
                self.runtime.active = True     # a forced stage runs the chain (the stage says so when it starts)
                self._forced = stage
            elif command.get("op") == "select":
                self.refuse_command(command, out, [*self.stages, IDLE])
            return
        if command.get("op") in ("activate", "deactivate", "toggle") and name in self.stages:
            self._forced = name if command["op"] != "deactivate" else IDLE
            self.runtime.active = True
            return
        if command.get("op") is not None:
            self.refuse_command(command, out, [self.label, *self.stages])
            return
        super().on_command(command, out)

    def stats(self) -> dict[str, Any]:
        out = super().stats()
        out["stage"] = self.stage
        out["history"] = self.history[-30:]
        out["stages"] = {n: c.stats() for n, c in self.stages.items()}
        return out
