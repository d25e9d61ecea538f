"""The sequencer's state machine: runs a `Book` of sequences against the `State` of every control tick.

A `Sequencer` is a `gambol.control.Controller`: the node `gambol.nodes.sequencer` runs it on the bus, the
in-process `Harness` runs it against a World. Per tick it checks the transitions of the active state (at most
one fires), blends from the previous targets to the state's pose, adds SIMBICON feedback (gambol.sequence.
simbicon), and sends one `PoseTarget` for every joint it drives. What it sends on entering and leaving states
(physics modifiers, attachments, pushes, commands) goes out in the same tick.

Events it emits: `transition` {sequence, from, to, why}, `controller` {controller, what: selected | activated |
deactivated, reason, sequence} (docs/protocol.md), `sequence` {what: done, sequence, state}, `error` (a bad
select). Its `summary()` (the node's report) holds what it
measured: transitions by kind, every state visit with the key joints' tracking and the lowest root height.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gambol.control import Controller, Outbox
from gambol.sim.poses import POSE_EVENT, PoseEventError, apply_pose_event
from gambol.suggest import did_you_mean

from . import conditions
from .catalog import Catalog, repose_states
from .model import Action, Book, SequenceSpec, StateSpec, Transition, Trigger, Upright
from .simbicon import Heading, apply_feedback
from .view import Names, StateView

log = logging.getLogger(__name__)

MAX_VISITS = 400           # state visits kept in the report (the rest are counted)
MAX_STEER = 1000.0         # |speed| and |turn| of a steer request (the stick gives at most max_speed, max_turn)
OPS = ("select", "activate", "deactivate", "toggle", "command")   # ControllerCommand ops the sequencer takes


@dataclass
class _Visit:
    sequence: str
    state: str
    t: float
    why: str
    root_min: float = math.inf
    root_max: float = -math.inf
    key_best: dict[str, tuple[float, float]] = field(default_factory=dict)   # joint -> (|err| rad, q rad)

    def as_dict(self, standing: float, spec: StateSpec | None, end: float) -> dict[str, Any]:
        d: dict[str, Any] = {"sequence": self.sequence, "state": self.state, "t": round(self.t, 4),
                             "duration": round(end - self.t, 4), "why": self.why}
        if math.isfinite(self.root_min):
            d["root_min"] = round(self.root_min, 4)
            d["root_min_frac"] = round(self.root_min / standing, 4) if standing > 0 else None
            d["root_max"] = round(self.root_max, 4)
        if self.key_best and spec is not None:
            d["key"] = {}
            for j, (err, q) in self.key_best.items():
                target = float(spec.q[spec.joints.index(j)])
                d["key"][j] = {"target_deg": round(math.degrees(target), 2), "closest_deg": round(math.degrees(q), 2),
                               "error_deg": round(math.degrees(err), 2)}
        return d


def _numeric(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


class Sequencer(Controller):
    """Runs sequences (state machines of poses). A host of several controllers (its sequences): it switches
    and selects them itself, in the tick (commands are queued to the next State); its runtime keeps faults
    and the common `controller` events."""

    name = "sequencer"
    HOSTS_CONTROLLERS = True

    def __init__(self, book: Book, catalog: Catalog, *, ident: str = "sequencer", sequence: str | None = None,
                 active: bool = True) -> None:
        self.book = book
        self.cat = catalog
        self.ident = ident
        self.flags = dict(book.flags)
        self._clip_anchor: np.ndarray | None = None   # where a followed clip's root track starts in the world
        start = sequence or book.first
        if start not in book.sequences:
            raise ValueError(f"unknown sequence {start!r} (sequences: {', '.join(book.sequences)})")
        self.initial = start
        self.active = active
        self.names = Names()
        n = len(catalog.joint_names)
        self.cmd = np.full(n, np.nan)          # last commanded target per joint (rad), NaN: never driven
        self.ks = np.full(n, np.nan)
        self.kd = np.full(n, np.nan)
        self.driven = np.zeros(n, dtype=bool)
        self._driven_names: list[str] = []
        self._driven_idx = np.zeros(0, dtype=int)
        self._yaw_states: dict[int, tuple[StateSpec, bool]] = {}
        self.seq: SequenceSpec | None = None
        self.state: StateSpec | None = None
        self.t_enter = 0.0
        self.q_from = np.zeros(n)
        self.q_to = np.zeros(n)
        self.publishing = False
        self.release_pending = False
        self.occurrences: list[tuple[str, str, dict[str, Any]]] = []   # (kind, name, data) since the last tick
        self.memory: dict[int, bool] = {}     # id(transition) -> last "in contact" / sensor value, for edges
        self.sensor_active: dict[str, bool] = {}
        self.pending: list[tuple[str, str, dict[str, Any]]] = []        # select / activate / deactivate
        self._joint_pos: np.ndarray | None = None
        self.steer_speed = 0.0                # the last `steer` request (0: the walk's own speed)
        self.steer_turn = 0.0                 # ... and its turn (+ left)
        self.steer_commands = 0
        self.poses_changed = 0                # `pose` events applied / refused (a studio's saves)
        self.poses_refused = 0
        self.heading: Heading | None = None   # what yaw upright terms hold (set when the first one runs)
        self._turned_at = 0.0
        self.banded_ticks = 0                 # banded balance terms acting, summed over ticks (push responses)
        # measurements
        self.counts: dict[str, int] = {}
        self.visits: list[_Visit] = []
        self.visits_dropped = 0
        self.visit: _Visit | None = None
        self.root_min = math.inf
        self.start_pos: np.ndarray | None = None
        self.last_pos: np.ndarray | None = None
        self.ticks = 0
        self.now = 0.0

    # =============================================================================================
    # inputs other than state
    # =============================================================================================
    def on_event(self, event: dict[str, Any], out: Outbox) -> None:
        kind = event.get("event", "")
        if event.get("source") == self.ident:
            return
        data = dict(event.get("data") or {})
        if kind == POSE_EVENT:     # a pose saved in the studio: the states that use it change now
            self._repose(data, event, out)
            return
        if "name" in data and "active" in data:     # a sensor event of the sim: remember its state
            self.sensor_active[str(data["name"])] = bool(data["active"])
        self.occurrences.append(("event", kind, data))

    def _repose(self, data: dict[str, Any], event: dict[str, Any], out: Outbox) -> None:
        try:
            applied = apply_pose_event(self.cat.poses, data, self.cat.character)
        except PoseEventError as exc:
            self.poses_refused += 1
            message = f"events: pose event from {event.get('source') or data.get('node')!r} refused: {exc}"
            log.warning("%s", message)
            out.event("error", self.now, message=message, source=self.ident)
            return
        if applied is None:
            return
        new, old = applied
        self.poses_changed += 1
        for st in repose_states(self.book, old, new):
            if st is self.state and len(st.joints):   # the active state: its targets go out on the next tick
                idx = np.array([self.cat.joint_index(j) for j in st.joints])
                self.q_to[idx] = st.q
                self.ks[idx] = st.ks
                self.kd[idx] = st.kd

    def on_command(self, command: dict[str, Any], out: Outbox) -> None:
        if command.get("kind") == "Action" or ("op" not in command and "name" in command):
            name = str(command.get("name", ""))
            args = dict(command.get("args") or {})
            if name == "select_sequence":
                self.pending.append(("select", str(args.get("sequence", "")), args))
            elif name == "steer":  # the stick itself (no director in the graph): the director's formula
                y, top = args.get("y", 0.0), args.get("max_speed", 0.8)
                x, turn_top = args.get("x", 0.0), args.get("max_turn", 1.0)
                ok = _numeric(y) and _numeric(top) and _numeric(x) and _numeric(turn_top)
                bad = f"y={y!r}, max_speed={top!r}, x={x!r}, max_turn={turn_top!r}"
                self._steer(float(y) * float(top) if ok else bad, out,
                            -float(x) * float(turn_top) if ok else 0.0)
            self.occurrences.append(("action", name, args))
            return
        op = command.get("op", "")
        name = str(command.get("name", ""))
        args = dict(command.get("args") or {})
        if op == "command":
            if name == "steer":
                self._steer(args.get("speed", 0.0), out, args.get("turn", 0.0))
            self.occurrences.append(("command", name, args))
        elif op in ("select", "activate", "deactivate", "toggle"):
            self.pending.append((op, name, args))
        else:
            self.pending.append(("bad", op, args))

    def _steer(self, speed: Any, out: Outbox, turn: Any = 0.0) -> None:
        for what, v in (("speed", speed), ("turn", turn)):
            if not _numeric(v) or not math.isfinite(float(v)):
                out.event("error", self.now, message=f"steer: {what} must be a finite number, got {v!r}",
                          source=self.ident)
                return
            if abs(float(v)) > MAX_STEER:   # the heading goal would run off to infinity, the lean to its limit
                out.event("error", self.now, message=f"steer: {what} must be within [-{MAX_STEER:g}, "
                          f"{MAX_STEER:g}], got {float(v):g}", source=self.ident)
                return
        self.steer_speed = float(speed)
        self.steer_turn = float(turn)
        self.steer_commands += 1

    def lean_offset(self) -> float:
        """Extra forward lean (rad) the current steer request asks of the running sequence (0 without `steer`)."""
        steer = self.seq.steer if self.seq is not None else None
        return 0.0 if steer is None else steer.lean_per_speed * self.steer_speed

    # =============================================================================================
    # the tick
    # =============================================================================================
    def start(self, state: dict[str, Any], out: Outbox) -> None:
        self.names.update(state, self.cat.character_bodies)
        q = np.asarray(state["q"], dtype=float)
        target = np.asarray(state.get("target") if state.get("target") is not None else [], dtype=float)
        pos = np.array([self.names.joint_index.get(j, -1) for j in self.cat.joint_names])
        self._joint_pos = pos
        base = target if len(target) == len(q) else q
        self.cmd = np.where(pos >= 0, base[np.maximum(pos, 0)], 0.0)
        view = StateView(state, self.names, self.cat.root)
        self.start_pos = view.pos(self.cat.root).copy()
        if self.active:
            self._select(self.initial, None, view, out, why="start")

    def step(self, state: dict[str, Any], out: Outbox) -> None:
        self.names.update(state, self.cat.character_bodies)
        view = StateView(state, self.names, self.cat.root)
        self.now = view.time
        self.ticks += 1
        for op, name, args in self.pending:
            self._control(op, name, args, view, out)
        self.pending.clear()
        if self.active and self.state is not None:
            fired = self._check(view)
            if fired is not None:
                t, why = fired
                self._follow(t, why, view, out)
            if self.publishing:
                self._publish(view, out)
                if self.release_pending and view.time - self.t_enter >= self.state.blend - 1e-9:
                    self._release_now(out)
        self._measure(view)
        self.occurrences.clear()

    # =============================================================================================
    # selecting, entering and leaving
    # =============================================================================================
    def _control(self, op: str, name: str, args: dict[str, Any], view: StateView, out: Outbox) -> None:
        if op == "select":
            if name not in self.book.sequences:
                out.event("error", view.time, message=f"select: unknown sequence {name!r}"
                          f"{did_you_mean(name, self.book.sequences)} (sequences: {', '.join(self.book.sequences)})",
                          source=self.ident)
                return
            state = args.get("state")
            states = self.book.sequences[name].states
            if state is not None and (not isinstance(state, str) or state not in states):
                hint = did_you_mean(state, states) if isinstance(state, str) else ""
                out.event("error", view.time, message=f"select: sequence {name!r} has no state {state!r}{hint}",
                          source=self.ident)
                return
            self.active = True
            self._select(name, state, view, out, why=f"select {name}")
        elif op == "activate" or (op == "toggle" and not self.active):
            if not self.active:
                self.active = True
                out.event("controller", view.time, controller=self.ident, what="activated", reason="command",
                          sequence=self.initial if self.seq is None else self.seq.name, node=self.ident)
                self._select(self.seq.name if self.seq else self.initial, None, view, out, why="activate")
        elif op == "deactivate" or op == "toggle":
            if self.active:
                self._leave(out, view, leaving_sequence=True)
                self.active = False
                self.state = None
                if self._driven_names:
                    out.release(self._layer(), self._driven_names, blend=0.2)
                self.publishing = False
                out.event("controller", view.time, controller=self.ident, what="deactivated", reason="command",
                          node=self.ident)
        else:
            hint = did_you_mean(str(name), OPS)
            out.event("error", view.time, source=self.ident,
                      message=f"sequencer: unknown command op {name!r}{hint} (ops: {', '.join(OPS)})")

    def _layer(self) -> str:
        return self.seq.layer if self.seq is not None else "keyframe"

    def _select(self, name: str, state: str | None, view: StateView, out: Outbox, why: str) -> None:
        old_seq, old_state = (self.seq.name if self.seq else ""), (self.state.name if self.state else "")
        if self.state is not None:
            self._leave(out, view, leaving_sequence=True)
        self.seq = self.book.sequences[name]
        self._clip_anchor = None  # a followed clip measures the root's travel from where its sequence began
        self.heading = None  # a new sequence holds where the body faces when its first yaw term runs
        self._run_actions(self.seq.enter, out, view)
        out.event("controller", view.time, controller=self.ident, what="selected", reason=why, selected=name,
                  sequence=name, node=self.ident)
        self._enter(self.seq.states[state or self.seq.start], view, out, why,
                    from_label=f"{old_seq}/{old_state}" if old_state else "")

    def _leave(self, out: Outbox, view: StateView, leaving_sequence: bool) -> None:
        if self.state is not None:
            self._run_actions(self.state.exit, out, view)
        if leaving_sequence and self.seq is not None:
            self._run_actions(self.seq.exit, out, view)

    def _follow(self, t: Transition, why: str, view: StateView, out: Outbox) -> None:
        assert self.seq is not None and self.state is not None
        kind = t.trigger.kind if t.trigger is not None else "timer"
        self.counts[kind] = self.counts.get(kind, 0) + 1
        if t.sequence:
            self._select(t.sequence, None, view, out, why=why)
            return
        frm = self.state.name
        self._leave(out, view, leaving_sequence=False)
        self._enter(self.seq.states[t.to], view, out, why, from_label=frm)

    def _enter(self, st: StateSpec, view: StateView, out: Outbox, why: str, from_label: str) -> None:
        assert self.seq is not None
        now = view.time
        self._close_visit(now)
        self.state = st
        self.t_enter = now
        if st.clip is not None and st.clip_follow is not None and self._clip_anchor is None:
            first, here = st.clip.root_track(0.0), st.clip.root_track(st.clip_from)
            if first is not None and here is not None:
                self._clip_anchor = view.pos(self.cat.root) - (here[0] - first[0])
        self._run_actions(st.enter, out, view)
        out.event("transition", now, sequence=self.seq.name, to=st.name, why=why, pose=st.pose_label,
                  **{"from": from_label})
        # blend from what was commanded to the state's pose; joints driven for the first time start where
        # the simulation has them now
        self.q_from = self.cmd.copy()
        if len(st.joints):
            idx = np.array([self.cat.joint_index(j) for j in st.joints])
            new = ~self.driven[idx]
            if new.any():
                self.q_from[idx[new]] = self.cmd[idx[new]]
                self.driven[idx] = True
                self._driven_idx = np.nonzero(self.driven)[0]
                self._driven_names = [self.cat.joint_names[i] for i in self._driven_idx]
            self.q_to = self.q_from.copy()
            self.q_to[idx] = st.q
            if st.clip is not None:
                self._clip_idx = np.array([self.cat.joint_index(j) for j in st.clip.joints])
            self.ks[idx] = st.ks
            self.kd[idx] = st.kd
        else:
            self.q_to = self.q_from.copy()
        # edge triggers remember how things were when the state began
        self.memory.clear()
        for t in self._transitions():
            if t.trigger is not None and t.trigger.kind in ("contact", "sensor"):
                self.memory[id(t)] = self._level(t.trigger, view)
        self.visit = _Visit(self.seq.name, st.name, now, why)
        self.publishing = bool(self._driven_names)
        self.release_pending = st.stop and st.release
        if st.stop:
            out.event("sequence", now, what="done", sequence=self.seq.name, state=st.name, node=self.ident)
        if self.release_pending and (not len(st.joints) or st.blend <= 0):
            self._release_now(out)

    def _release_now(self, out: Outbox) -> None:
        """A stop state with `release: true`, once its pose has blended in: give the joints back (they hold)."""
        self.release_pending = False
        if self._driven_names:
            out.release(self._layer(), self._driven_names, blend=0.2)
        self.publishing = False

    def _run_actions(self, actions: list[Action], out: Outbox, view: StateView) -> None:
        for a in actions:
            if a.guard is not None and self.flags.get(a.guard.flag, False) != a.guard.value:
                continue
            f = a.fields
            if a.kind == "physics":
                out.physics(f["op"], f.get("body", ""), **f.get("args", {}))
            elif a.kind == "attach":
                out.attach(f["link"], f["obj"])
            elif a.kind == "detach":
                out.detach(f["link"], f["obj"])
            elif a.kind == "push":
                out.push(f["body"], f["force"], f["duration"])
            elif a.kind == "command":
                out.command(f["target"], f["op"], f.get("name", ""), **f.get("args", {}))

    # =============================================================================================
    # transitions
    # =============================================================================================
    def _transitions(self) -> list[Transition]:
        assert self.state is not None and self.seq is not None
        return self.state.transitions + self.seq.transitions if self.seq.transitions else self.state.transitions

    def _level(self, trig: Trigger, view: StateView) -> bool:
        """The level value behind a contact or sequencer-side sensor trigger."""
        if trig.kind == "contact":
            c = trig.contact
            assert c is not None
            if not view.touching(c.a, c.b):
                return False
            return c.min_force <= 0 or view.contact_force(c.a, c.b) >= c.min_force
        assert self.seq is not None
        spec = self.seq.sensors[trig.name]
        if spec.kind == "sim":
            return self.sensor_active.get(trig.name, False)
        on, _value = conditions.evaluate(spec.kind, spec.params, view, self.sensor_active.get(trig.name, False),
                                         self.cat.standing_height)
        self.sensor_active[trig.name] = on
        return on

    def _check(self, view: StateView) -> tuple[Transition, str] | None:
        elapsed = view.time - self.t_enter
        for t in self._transitions():
            trig = t.trigger
            # edge memories keep updating while the guard waits, so an edge is a change seen in this state
            fired_why = None
            if trig is None:
                ok = t.after is not None and elapsed >= t.after - 1e-9
                fired_why = f"timer {t.after:g} s" if ok else None
            else:
                fired_why = self._trigger(t, trig, view)
                if fired_why is not None and t.after is not None and elapsed < t.after - 1e-9:
                    fired_why = None
            if fired_why is None:
                continue
            if t.guard is not None and self.flags.get(t.guard.flag, False) != t.guard.value:
                continue
            return t, fired_why
        return None

    def _trigger(self, t: Transition, trig: Trigger, view: StateView) -> str | None:
        kind = trig.kind
        if kind == "contact":
            c = trig.contact
            assert c is not None
            now = self._level(trig, view)
            before = self.memory.get(id(t), False)
            self.memory[id(t)] = now
            hit = {"begin": now and not before, "end": before and not now, "touching": now, "apart": not now}[c.phase]
            if not hit:
                return None
            if c.phase in ("end", "apart"):
                return f"contact {c.phase} {c.a}/{c.b}"
            return f"contact {c.phase} {c.a}/{c.b} {view.contact_force(c.a, c.b):.0f} N"
        if kind == "sensor":
            assert self.seq is not None
            spec = self.seq.sensors[trig.name]
            if spec.kind == "sim":
                for k, name, data in self.occurrences:
                    if k == "event" and name == spec.event and data.get("name") == trig.name and data.get("active",
                                                                                                           True):
                        return f"sensor {trig.name} (sim)"
                return None
            now = self._level(trig, view)
            before = self.memory.get(id(t), False)
            self.memory[id(t)] = now
            want = trig.active
            if now == want and (trig.level or before != want):
                return f"sensor {trig.name}" + ("" if want else " off")
            return None
        for k, name, data in self.occurrences:
            if k != kind or name != trig.name:
                continue
            if any(data.get(key) != value for key, value in trig.match.items()):
                continue
            return f"{kind} {name}"
        return None

    # =============================================================================================
    # targets
    # =============================================================================================
    def _publish(self, view: StateView, out: Outbox) -> None:
        st, seq = self.state, self.seq
        assert st is not None and seq is not None
        idx = self._driven_idx
        if st.clip is not None:  # a streamed reference: the state's pose moves every tick
            self.q_to[self._clip_idx] = st.clip.sample(view.time - self.t_enter + st.clip_from,
                                                          st.clip_loop, st.clip_lead)
        if st.blend > 0:
            a = min(1.0, (view.time - self.t_enter) / st.blend)
            q = self.q_from + (self.q_to - self.q_from) * a if a < 1.0 else self.q_to.copy()
        else:
            q = self.q_to.copy()
        ks, kd = self.ks, self.kd
        if st.feedback:
            ks, kd = ks.copy(), kd.copy()
            steer = seq.steer
            lean = None if steer is None else (self.lean_offset(), steer.lean_lo, steer.lean_hi)
            if st.clip_follow is not None:
                lean = self._follow_lean(st, view)
            if self.heading is None and self._holds_yaw(st):
                self.heading = Heading(view.attitude()[2])  # hold where the body faces when it starts
                self._turned_at = view.time
            if self.heading is not None and steer is not None and steer.turn_rate:
                self.heading.goal += steer.turn_rate * self.steer_turn * max(0.0, view.time - self._turned_at)
                self.heading.turning = self.steer_turn != 0.0
                self._turned_at = view.time
            self.banded_ticks += apply_feedback(st.feedback, q, ks, kd, view, self.cat, st.pose_gain, lean,
                                                self.heading)
        np.clip(q, self.cat.lo, self.cat.hi, out=q)
        self.cmd = q
        ksv = ks[idx]
        kdv = kd[idx]
        out.target(seq.layer, self._driven_names, q[idx],
                   ks=None if np.isnan(ksv).all() else ksv, kd=None if np.isnan(kdv).all() else kdv,
                   pose_gain=st.pose_gain, blend=0.0, expiry=seq.expiry, pose=st.pose_label)

    def _holds_yaw(self, st: StateSpec) -> bool:
        """Whether a state's feedback has a yaw Upright term (asked every tick until a heading is held: the
        answer is a state's own, remembered by the state object)."""
        key = id(st)
        hit = self._yaw_states.get(key)
        if hit is None or hit[0] is not st:
            hit = self._yaw_states[key] = (st, any(isinstance(t, Upright) and t.axis == "yaw" for t in st.feedback))
        return hit[1]

    def _follow_lean(self, st: StateSpec, view: StateView) -> tuple[float, float, float] | None:
        """Extra forward lean that keeps the root on the clip's root track (a walk's speed follows its lean):
        kx * position error + kv * velocity error along the heading, at most 0.15 rad either way."""
        t = view.time - self.t_enter + st.clip_from
        track, start = st.clip.root_track(t), st.clip.root_track(0.0)
        if track is None or start is None or st.clip_follow is None or self._clip_anchor is None:
            return None
        fwd = view.frame()[0]
        rv = view.state.get("root_vel")
        v = np.asarray(rv, dtype=float)[:3] if rv is not None and len(rv) >= 3 else view.com_vel
        ex = float((track[0] - start[0]) @ fwd - (view.pos(self.cat.root) - self._clip_anchor) @ fwd)
        ev = float(track[1] @ fwd - v @ fwd)
        kx, kv = st.clip_follow
        return min(max(kx * ex + kv * ev, -0.15), 0.15), -math.inf, math.inf

    # =============================================================================================
    # measurements
    # =============================================================================================
    def _measure(self, view: StateView) -> None:
        z = view.root_height()
        if z < self.root_min:
            self.root_min = z
        self.last_pos = view.pos(self.cat.root)
        v = self.visit
        if v is None:
            return
        if z < v.root_min:
            v.root_min = z
        if z > v.root_max:
            v.root_max = z
        st = self.state
        if st is not None and st.key:
            for j in st.key:
                target = float(st.q[st.joints.index(j)])
                q = view.q(j)
                err = abs(q - target)
                best = v.key_best.get(j)
                if best is None or err < best[0]:
                    v.key_best[j] = (err, q)

    def _close_visit(self, now: float) -> None:
        if self.visit is None:
            return
        if len(self.visits) < MAX_VISITS:
            self.visits.append(self.visit)
            self._visit_end = getattr(self, "_visit_end", {})
            self._visit_end[id(self.visit)] = now
        else:
            self.visits_dropped += 1
        self.visit = None

    def summary(self) -> dict[str, Any]:
        """What the sequencer measured (the node's report)."""
        standing = self.cat.standing_height
        ends = getattr(self, "_visit_end", {})
        visits = list(self.visits) + ([self.visit] if self.visit is not None else [])
        specs = {(s, n): st for s, seq in self.book.sequences.items() for n, st in seq.states.items()}
        out_visits = [v.as_dict(standing, specs.get((v.sequence, v.state)), ends.get(id(v), self.now)) for v in visits]
        per_state: dict[str, dict[str, Any]] = {}
        for v in out_visits:
            key = f"{v['sequence']}/{v['state']}"
            e = per_state.setdefault(key, {"visits": 0})
            e["visits"] += 1
            if "root_min_frac" in v:
                e["root_min_frac"] = min(e.get("root_min_frac", math.inf), v["root_min_frac"])
            for j, k in (v.get("key") or {}).items():
                worst = e.setdefault("key_error_deg", {})
                worst[j] = max(worst.get(j, 0.0), k["error_deg"])
        moved = None
        if self.start_pos is not None and self.last_pos is not None:
            moved = [round(float(x), 4) for x in (self.last_pos - self.start_pos)]
        return {
            "sequence": self.seq.name if self.seq else "", "state": self.state.name if self.state else "",
            "active": self.active, "ticks": self.ticks,
            "poses_changed": self.poses_changed, "poses_refused": self.poses_refused,
            "transitions": sum(self.counts.values()), "transitions_by_kind": dict(self.counts),
            "banded_ticks": self.banded_ticks,
            "root_min": round(self.root_min, 4) if math.isfinite(self.root_min) else None,
            "root_min_frac": round(self.root_min / standing, 4) if math.isfinite(self.root_min) and standing else None,
            "root_moved": moved, "flags": dict(self.flags), "states": per_state, "visits": out_visits,
            "visits_dropped": self.visits_dropped,
            "steer": {"commands": self.steer_commands, "speed": round(self.steer_speed, 4),
                      "turn": round(self.steer_turn, 4), "lean_offset_deg": round(math.degrees(self.lean_offset()), 3),
                      "heading_goal_deg": None if self.heading is None else round(math.degrees(self.heading.goal), 3),
                      "heading_trim_deg": None if self.heading is None else round(math.degrees(self.heading.trim), 3)},
        }
