"""The director: turns pad actions into commands for the graph and holds the interactive/autonomous
mode (paper section 6). docs/play.md has the full table; in short:

interactive mode (the user drives):
  select_pose {pose}        -> PoseTarget of that library pose on the `interactive` layer (blended in,
                               lapses after `pose_hold` s so the layers below show through again)
  select_sequence {sequence}-> ControllerCommand{target: sequencer, op: select, name}
  select_script {controller}-> ControllerCommand{target: scripts, op: select, name}
  lean (stick)              -> waist (and compensating ankle) offsets on the interactive layer
  steer (stick)             -> ControllerCommand{target: sequencer, op: command, name: steer, args: {speed, turn}}
  ik_target (stick)         -> moves a hand's IK target; the director solves IK on the shared model mirror
                               (gambol.scripting.mirror) from the current pose with gravity feed-forward
                               and sends the arm targets
autonomous mode: runs the configured behaviour (`autonomous: {sequence, script}`) and ignores the
  user's selections; only the actions in `autonomous_allows` (world actions) and toggle_mode pass.
both modes:
  select_reactive / toggle_reactive -> ControllerCommand activate/deactivate to the reactive nodes
  push {direction, force}   -> PhysicsCommand push (default body Torso)
  toggle_planar / toggle_skis / toggle_force_cut -> PhysicsCommand planar / geometry / cut_forces
  reset                     -> ControllerCommand{target: sim, op: command, name: reset}

attract mode (param `attract`): with no user input the director plays the tour by itself
  (gambol.interactive.attract); any action ends it first. While a script has the legs the reactive
  chain is switched off (on again after).

Every mode change, selection and effect is a `controller` event {what, name, mode, ...}: the run
report has them and a viewer can show them as an overlay.

Lockstep: actions are applied in the tick after the one they were polled in (those stamped before the
current state's time, sorted by source, topic, seq): the barrier guarantees exactly those have arrived,
so runs are reproducible however the processes are scheduled. Realtime: applied the moment they arrive.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gambol.control import Controller, Outbox
from gambol.interactive.arm_ik import ArmIK, IKMirror
from gambol.interactive.attract import Attract, AttractPlan

SELECTIONS = ("select_pose", "select_sequence", "select_script", "lean", "steer", "ik_target")
WORLD_ACTIONS = ("push", "reset", "select_reactive", "toggle_reactive", "toggle_planar", "toggle_skis",
                 "toggle_force_cut")
TOGGLES = ("toggle_mode", "toggle_reactive", "toggle_planar", "toggle_skis", "toggle_force_cut")
PUSH_DIRECTIONS = {"forward": (1.0, 0.0, 0.0), "back": (-1.0, 0.0, 0.0), "left": (0.0, 1.0, 0.0),
                   "right": (0.0, -1.0, 0.0), "up": (0.0, 0.0, 1.0), "down": (0.0, 0.0, -1.0)}
LEAN_JOINTS = ("waist_y", "waist_x", "right_ankle_y", "left_ankle_y")
MODES = ("interactive", "autonomous")
STICK_STALE_S = 0.5  # a stick action not refreshed for this long is stale (the mapping refreshes every 0.25 s)


def _push_vector(direction: Any) -> np.ndarray:
    if isinstance(direction, str):
        if direction not in PUSH_DIRECTIONS:
            raise ValueError(f"push direction {direction!r} is not one of {', '.join(PUSH_DIRECTIONS)} or [x, y, z]")
        v = np.array(PUSH_DIRECTIONS[direction])
    else:
        v = np.asarray(direction, dtype=float).reshape(3)
    n = float(np.linalg.norm(v))
    if not n > 0 or not math.isfinite(n):
        raise ValueError(f"push direction {direction!r} has no length")
    return v / n


class Director(Controller):
    """Interactive/autonomous mode and the mapping of actions to graph commands (see module doc)."""

    name = "director"

    def __init__(self, *, character: str = "humanoid", scene: str = "flat", mode: str = "interactive",
                 autonomous: dict[str, Any] | None = None, autonomous_allows: list[str] | tuple = WORLD_ACTIONS,
                 pose_layer: str = "interactive", pose_blend: float = 0.15, pose_hold: float = 1.5,
                 rest_pose: str = "Stand", rest_blend: float = 0.3,
                 lean_forward_deg: float = 25.0, lean_side_deg: float = 15.0, lean_ankle_ratio: float = 0.17,
                 ik_speed: float = 0.4, ik_range: float = 0.6, ik_hold: float = 2.0, ik_period: float = 0.02,
                 ik_effectors: dict[str, str] | None = None, sequencer: str = "sequencer", scripts: str = "scripts",
                 reactive: list[str] | tuple = ("balance", "fall"), reactive_selected: str = "balance",
                 reactive_on: bool = True, push_body: str = "Torso", push_duration: float = 0.2,
                 force_cut: dict[str, Any] | None = None, resume_after_getup: float = 1.0, sim: str = "sim",
                 source: str = "director", attract: bool = False, attract_idle: float = 0.0,
                 attract_plan: dict[str, Any] | None = None,
                 graph_nodes: Any = None, log: Any = None) -> None:
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, not {mode!r}")
        self.character, self.scene = character, scene
        self.mode = mode
        self.autonomous = dict(autonomous or {})
        unknown = set(self.autonomous) - {"sequence", "script"}
        if unknown:
            raise ValueError(f"autonomous: unknown key(s) {sorted(unknown)} (sequence, script)")
        self.allows = set(autonomous_allows)
        self.pose_layer, self.pose_blend, self.pose_hold = pose_layer, pose_blend, pose_hold
        self.rest_pose, self.rest_blend = rest_pose, rest_blend
        self.rest_at: float | None = None
        self.lean_gain = (math.radians(lean_forward_deg), math.radians(lean_side_deg), lean_ankle_ratio)
        self.ik_speed, self.ik_range, self.ik_hold, self.ik_period = ik_speed, ik_range, ik_hold, ik_period
        self.ik_effectors = dict(ik_effectors or {"left": "left_hand", "right": "right_hand"})
        self.sequencer, self.scripts, self.sim = sequencer, scripts, sim
        self.reactive = list(reactive)
        self.reactive_selected = reactive_selected
        self.reactive_on = reactive_on
        self.push_body, self.push_duration = push_body, push_duration
        self.force_cut_args = dict(force_cut or {"duration": 0.3, "on_impact": {"min_force": 5.0}})
        self.resume_after_getup = float(resume_after_getup)
        self.source = source
        self.graph_nodes = graph_nodes   # () -> set of node ids in the graph, or None when unknown
        self.log = log or (lambda msg: None)
        self.absent_warned: set[str] = set()
        # live state
        self.time = 0.0
        self.state: dict[str, Any] | None = None
        self.poses = None
        self.pose_files = None     # read by prepare(); start() resolves them against the state's joints
        self.mirror = IKMirror(scene, character)   # the shared model mirror, built on first use
        self.lean = np.zeros(2)    # stick (x, y) * scale
        self.lean_base: np.ndarray | None = None
        self.lean_live = False     # lean targets are being sent
        self.lean_on = False       # the stick is off-centre (for events)
        self.ignoring: set[str] = set()
        self.prev_time: float | None = None
        self.ik: dict[str, ArmIK] = {}
        self.steering = False
        self.planar = self.skis = self.force_cut = False
        self.force_cut_sent_tick = -10
        self.auto_running: list[tuple[str, str]] = []
        self.counts: dict[str, int] = {}
        self.ignored = 0
        self.last: dict[str, Any] = {}
        self.ik_report: dict[str, Any] = {}
        self.pending_mode_start = mode == "autonomous"
        self.walking: str | None = None       # the sequence the user selected (resumed after a get-up)
        self.resume_at: float | None = None   # when to select it again
        self.reactive_paused = False          # the chain is off while a script has the legs (on again after)
        self.attract_enabled = bool(attract)
        self.attract = Attract(AttractPlan.from_params(attract_plan), attract_idle)

    # -- helpers ---------------------------------------------------------------------------------
    def _event(self, out: Outbox, what: str, name: str = "", **data: Any) -> None:
        self.counts[what] = self.counts.get(what, 0) + 1
        self.last = {"what": what, "name": name, "mode": self.mode, "t": round(self.time, 6)}
        out.event("controller", self.time, what=what, name=name, mode=self.mode, **data)

    def _absent(self, node_id: str) -> dict[str, Any]:
        """{"absent": node_id} when the graph has no such node (a command nobody will hear), else {}."""
        known = self.graph_nodes() if self.graph_nodes is not None else None
        if known is None or node_id in known:
            return {}
        if node_id not in self.absent_warned:
            self.absent_warned.add(node_id)
            self.log(f"no node '{node_id}' in this graph: its commands go unanswered")
        return {"absent": node_id}

    def _joint_index(self, name: str) -> int:
        assert self.state is not None
        return list(self.state["joint_names"]).index(name)

    # -- Controller hooks ------------------------------------------------------------------------
    def prepare(self) -> None:
        from gambol.nodes.hold import read_pose_library

        # the slow part of the pose library (imports, YAML) before the graph ticks; see HoldPose.prepare
        self.pose_files = read_pose_library(self.character)

    def start(self, state: dict[str, Any], out: Outbox) -> None:
        from gambol.nodes.hold import load_pose_library

        self.poses = load_pose_library(self.character, list(state["joint_names"]), self.pose_files)
        self.time = float(state["time"])
        self.state = state
        self._event(out, "mode", self.mode, initial=True)
        if self.pending_mode_start:
            self.pending_mode_start = False
            self._start_autonomous(out)
        elif self.attract_enabled:
            self.attract.begin(self, out, "no user input yet")

    def observe(self, state: dict[str, Any]) -> None:
        """The latest state, before the actions of this tick are applied."""
        self.time = float(state["time"])
        self.state = state

    def step(self, state: dict[str, Any], out: Outbox) -> None:
        self.observe(state)
        self._step_resume(out)
        self._step_rest(out)
        self._step_lean(out)
        self._step_ik(state, out)
        if self.force_cut and "cut_forces" not in (state.get("modifiers") or {}) and \
                state["tick"] > self.force_cut_sent_tick + 1:
            # the armed cut fired and ended: arm it again while the toggle is on
            self._send_force_cut(out, state["tick"], rearm=True)
        if self.attract_enabled:
            self.attract.tick(self, out)

    def on_event(self, event: dict[str, Any], out: Outbox) -> None:
        """The reactive chain stood the character up again (getup -> balance) while a sequence the user selected
        was on: select that sequence again after ``resume_after_getup`` s of balance, as a press of its button
        would (the sequence restarts from its first state; the chain goes idle and leaves it the legs)."""
        data = event.get("data") or {}
        if (event.get("event") == "controller" and event.get("source") == self.reactive_selected
                and data.get("what") == "selected"):
            self.attract.on_stage(self, out, str(data.get("selected")), str(data.get("from")))
        if (self.resume_after_getup > 0 and self.walking and self.mode == "interactive"
                and event.get("event") == "controller" and event.get("source") == self.reactive_selected
                and data.get("what") == "selected" and data.get("selected") == "balance"
                and data.get("from") == "getup"):
            self.resume_at = float(event["t"]) + self.resume_after_getup

    def _step_resume(self, out: Outbox) -> None:
        if self.resume_at is None or self.time < self.resume_at - 1e-9:
            return
        self.resume_at = None
        name = self.walking
        if name and self.reactive_on:
            self._event(out, "resume_sequence", name, reason="stood up again")
            self._a_select_sequence(1.0, {"sequence": name}, out)

    def on_command(self, msg: dict[str, Any], out: Outbox) -> None:
        if "op" in msg:  # a ControllerCommand for the director: {op: mode, name: interactive|autonomous|toggle}
            if msg["op"] == "mode":
                self.attract.user_action(self, out, by=str(msg.get("source", "")))
                want = msg.get("name") or "toggle"
                if want == "toggle" or (want in MODES and want != self.mode):
                    self._toggle_mode(out, by=msg.get("source", ""))
            return
        self.on_action(msg, out)

    # -- actions ---------------------------------------------------------------------------------
    def on_action(self, a: dict[str, Any], out: Outbox) -> None:
        name = a["name"]
        value = float(a.get("value", 1.0))
        args = dict(a.get("args") or {})
        # a user at the pad or the keys: attract mode hands the character over at once (and waits idle s)
        self.attract.user_action(self, out, by=str(a.get("source") or "pad"))
        if name in TOGGLES and value < 0.5:
            return  # toggles flip on value 1; a 0 is the release of a hold/toggle binding
        if name == "toggle_mode":
            self._toggle_mode(out, by="pad")
            return
        if self.mode == "autonomous" and name not in self.allows:
            stick = name in ("lean", "steer", "ik_target")
            if stick and value == 0.0:
                self.ignoring.discard(name)
            elif not (stick and name in self.ignoring):  # a held stick repeats: say it once
                self.ignored += 1
                self._event(out, "ignored", name, action=name)
                if stick:
                    self.ignoring.add(name)
            return
        handler = getattr(self, f"_a_{name}", None)
        if handler is None:
            self._event(out, "ignored", name, action=name, reason="unknown action")
            return
        try:
            handler(value, args, out)
        except (KeyError, ValueError) as exc:  # a name the pose library or the world does not know
            out.event("error", self.time, message=f"director: {name} {args}: {exc}", action=name)

    def _a_select_pose(self, value: float, args: dict[str, Any], out: Outbox) -> None:
        assert self.poses is not None
        name = str(args["pose"])
        pose = self.poses.get(name)
        blend = float(args.get("blend", pose.blend if pose.blend is not None else self.pose_blend))
        self._clear_ik()  # the pose takes the arms; the IK targets stop being renewed and lapse
        out.target(self.pose_layer, list(pose.joints), pose.q_rad, ks=pose.ks, kd=pose.kd, pose_gain=pose.pose_gain,
                   blend=blend, expiry=self.pose_hold, pose=name)
        self.rest_at = self.time + self.pose_hold if self.pose_hold > 0 and self.rest_pose else None
        self._event(out, "select_pose", name, layer=self.pose_layer, blend=blend, hold=self.pose_hold,
                    **({"t_press": args["t_press"]} if "t_press" in args else {}))

    def _a_select_sequence(self, value: float, args: dict[str, Any], out: Outbox) -> None:
        name = str(args["sequence"])
        self.walking, self.resume_at = name, None
        out.command(self.sequencer, "select", name)
        self.reactive_paused = False  # the idle select below switches a chain a script had paused on again
        if self.reactive_on and self.reactive_selected:
            # the sequence gets the legs: a reactive chain goes idle (it still catches falls) and stays so while
            # the sequence drives them; a single reactive controller ignores the request
            out.command(self.reactive_selected, "select", "idle")
        self._event(out, "select_sequence", name, target=self.sequencer, **self._absent(self.sequencer))

    def _a_select_script(self, value: float, args: dict[str, Any], out: Outbox) -> None:
        name = str(args["controller"])
        self.walking = self.resume_at = None  # a script takes over: no walk to resume
        self._pause_reactive(out, f"script {name} has the legs")
        out.command(self.scripts, "select", name)
        self._event(out, "select_script", name, target=self.scripts, **self._absent(self.scripts))

    def _a_select_reactive(self, value: float, args: dict[str, Any], out: Outbox) -> None:
        name = str(args["controller"])
        for other in self.reactive:
            if other != name:
                out.command(other, "deactivate")
        out.command(name, "activate")
        self.reactive_selected, self.reactive_on = name, True
        self._event(out, "select_reactive", name, on=True, **self._absent(name))

    def _pause_reactive(self, out: Outbox, why: str) -> None:
        """A script gets the legs: switch the reactive chain off (its fall detector would take a script's crouch
        for a fall, and its balance stage, a layer above, would hold the legs); `_resume_reactive` undoes it."""
        if self.reactive_on and self.reactive_selected and not self.reactive_paused:
            self.reactive_paused = True
            out.command(self.reactive_selected, "deactivate")
            self._event(out, "reactive", self.reactive_selected, on=False, paused=True, reason=why)

    def _resume_reactive(self, out: Outbox, why: str) -> None:
        if self.reactive_paused:
            self.reactive_paused = False
            if self.reactive_on:
                out.command(self.reactive_selected, "activate")
                self._event(out, "reactive", self.reactive_selected, on=True, paused=False, reason=why)

    def _a_toggle_reactive(self, value: float, args: dict[str, Any], out: Outbox) -> None:
        self.reactive_paused = False
        self.reactive_on = not self.reactive_on
        out.command(self.reactive_selected, "activate" if self.reactive_on else "deactivate")
        name = self.reactive_selected
        self._event(out, "reactive", name, on=self.reactive_on, **self._absent(name))

    def _a_push(self, value: float, args: dict[str, Any], out: Outbox) -> None:
        force = _push_vector(args["direction"]) * float(args["force"])
        body = str(args.get("body") or self.push_body)
        duration = float(args.get("duration", self.push_duration))
        out.push(body, [float(f) for f in force], duration)
        self._event(out, "push", body, force=[round(float(f), 6) for f in force], duration=duration)

    def _a_toggle_planar(self, value: float, args: dict[str, Any], out: Outbox) -> None:
        self.planar = not self.planar
        out.physics("planar", on=self.planar)
        self._event(out, "planar", "planar", on=self.planar)

    def _a_toggle_skis(self, value: float, args: dict[str, Any], out: Outbox) -> None:
        self.skis = not self.skis
        out.physics("geometry", variant="ski" if self.skis else "normal")
        self._event(out, "skis", "ski" if self.skis else "normal", on=self.skis)

    def _a_toggle_force_cut(self, value: float, args: dict[str, Any], out: Outbox) -> None:
        self.force_cut = not self.force_cut
        if self.force_cut:
            self._send_force_cut(out, self.state["tick"] if self.state else 0)
        else:
            out.physics("cut_forces", on=False)
        self._event(out, "force_cut", "cut_forces", on=self.force_cut)

    def _send_force_cut(self, out: Outbox, tick: int, rearm: bool = False) -> None:
        out.physics("cut_forces", **self.force_cut_args)
        self.force_cut_sent_tick = tick
        if rearm:
            self.counts["force_cut_rearmed"] = self.counts.get("force_cut_rearmed", 0) + 1

    def _a_reset(self, value: float, args: dict[str, Any], out: Outbox) -> None:
        out.command(self.sim, "command", "reset")
        self.walking = self.resume_at = None
        # World.reset clears layers and modifiers: forget what the director holds
        self.planar = self.skis = self.force_cut = False
        self.ik.clear()
        self.lean[:] = 0.0
        self.lean_base = None
        self.lean_live = self.lean_on = False
        self._event(out, "reset", self.sim)

    def _a_steer(self, value: float, args: dict[str, Any], out: Outbox) -> None:
        speed = float(args.get("y", 0.0)) * float(args.get("max_speed", 0.8))
        turn = -float(args.get("x", 0.0)) * float(args.get("max_turn", 1.0))  # stick right = turn right (-z)
        out.command(self.sequencer, "command", "steer", speed=speed, turn=turn)
        moving = value > 0.0
        if moving != self.steering:
            self.steering = moving
            self._event(out, "steer", "steer", speed=round(speed, 4), turn=round(turn, 4), on=moving)

    def _a_lean(self, value: float, args: dict[str, Any], out: Outbox) -> None:
        scale = float(args.get("scale", 1.0))
        self.lean = np.array([float(args.get("x", 0.0)), float(args.get("y", 0.0))]) * scale
        active = value > 0.0
        if active != self.lean_on:
            self.lean_on = active
            self._event(out, "lean", "lean", on=active, x=round(float(self.lean[0]), 4),
                        y=round(float(self.lean[1]), 4))

    def _a_ik_target(self, value: float, args: dict[str, Any], out: Outbox) -> None:
        hand = str(args["hand"])
        if hand not in self.ik_effectors:
            raise ValueError(f"no IK effector for hand {hand!r} (ik_effectors: {self.ik_effectors})")
        x, y = float(args.get("x", 0.0)), float(args.get("y", 0.0))
        speed = float(args.get("speed", self.ik_speed))
        arm = self.ik.get(hand)
        if arm is None:
            if value == 0.0 or self.state is None:
                return
            arm = self.ik[hand] = self.mirror.new_arm(hand, self.ik_effectors[hand], self.state)
        arm.velocity = np.array([0.0, -x, y]) * speed
        arm.last_move_t = self.time

    # -- continuous outputs (every tick) ---------------------------------------------------------
    def _step_rest(self, out: Outbox) -> None:
        """A selected pose has been held long enough: blend to the rest pose, then let it lapse, so the
        layers below show through (or, with none, the character holds the rest pose, not the move)."""
        if self.rest_at is None or self.time < self.rest_at - 1e-9:
            return
        self.rest_at = None
        assert self.poses is not None
        pose = self.poses.get(self.rest_pose)
        busy = {j for arm in self.ik.values() for j in arm.chain} | (set(LEAN_JOINTS) if self.lean_live else set())
        keep = [i for i, j in enumerate(pose.joints) if j not in busy]
        joints = [pose.joints[i] for i in keep]
        out.target(self.pose_layer, joints, pose.q_rad[keep], ks=pose.ks[keep], kd=pose.kd[keep],
                   pose_gain=pose.pose_gain, blend=self.rest_blend, expiry=self.rest_blend + 0.1, pose=self.rest_pose)
        self._event(out, "rest", self.rest_pose, blend=self.rest_blend)

    def _step_lean(self, out: Outbox) -> None:
        state = self.state
        assert state is not None
        active = bool(np.any(self.lean != 0.0))
        if not active:
            if self.lean_live:
                out.release(self.pose_layer if self.pose_layer == "interactive" else "interactive",
                            list(LEAN_JOINTS), blend=0.3)
                self.lean_live = False
                self.lean_base = None
            return
        if self.lean_base is None:
            target = np.asarray(state.get("target") if len(state.get("target", [])) else state["q"])
            self.lean_base = np.array([target[self._joint_index(j)] for j in LEAN_JOINTS])
        fwd, side, ratio = self.lean_gain
        dx, dy = float(self.lean[0]), float(self.lean[1])
        waist_y = fwd * dy                      # + forward flexion
        waist_x = -side * dx                    # + leans left: stick right leans right
        ankle = -ratio * waist_y                # keep the centre of mass over the feet
        q = self.lean_base + np.array([waist_y, waist_x, ankle, ankle])
        out.target("interactive", list(LEAN_JOINTS), q, blend=0.0 if self.lean_live else 0.2, expiry=0.3,
                   pose="lean")
        self.lean_live = True

    def _step_ik(self, state: dict[str, Any], out: Outbox) -> None:
        if not self.ik:
            return
        dt = self._dt(state)
        done = []
        for hand, arm in self.ik.items():
            if self.time - arm.last_move_t > STICK_STALE_S:  # no stick refresh: a stale command, stop
                arm.velocity[:] = 0.0
            if np.any(arm.velocity != 0.0):
                new = arm.target + arm.velocity * dt
                off = new - arm.start
                dist = float(np.linalg.norm(off))
                if dist > self.ik_range:
                    new = arm.start + off * (self.ik_range / dist)
                arm.moved += float(np.linalg.norm(new - arm.target))
                arm.target = new
                arm.hold_until = self.time + self.ik_hold
            if arm.hold_until == -math.inf:
                arm.hold_until = self.time + self.ik_hold
            if self.time > arm.hold_until and not np.any(arm.velocity):
                done.append(hand)
                continue
            if self.time >= arm.next_solve - 1e-9:
                arm.next_solve = self.time + self.ik_period
                self._solve_arm(arm, state, out)
        for hand in done:
            arm = self.ik.pop(hand)
            out.release("interactive", arm.chain, blend=0.3)
            self._ik_report(arm, state)
            self._event(out, "ik_target", arm.effector, on=False, target=[round(float(v), 4) for v in arm.target],
                        error=round(arm.error, 4))

    def _dt(self, state: dict[str, Any]) -> float:
        prev, self.prev_time = self.prev_time, float(state["time"])
        return 0.0 if prev is None else max(0.0, self.prev_time - prev)

    def _solve_arm(self, arm: ArmIK, state: dict[str, Any], out: Outbox) -> None:
        q, tau = self.mirror.solve(arm, state)
        out.target("interactive", arm.chain, q, tau=tau, blend=0.0 if arm.announced else 0.15, expiry=0.3,
                   pose=f"ik:{arm.effector}")
        if not arm.announced:
            arm.announced = True
            self._event(out, "ik_target", arm.effector, on=True, start=[round(float(v), 4) for v in arm.start])
        self._ik_report(arm, state)

    def _ik_report(self, arm: ArmIK, state: dict[str, Any]) -> None:
        self.ik_report[arm.hand] = {
            "effector": arm.effector, "start": [float(v) for v in arm.start],
            "target": [float(v) for v in arm.target], "target_moved": arm.moved, "ik_error": arm.error,
            "hand": [float(v) for v in arm.measured],   # measured from the simulation state
            "tracking_error": float(np.linalg.norm(arm.measured - arm.target)), "t": self.time}

    def _clear_ik(self) -> None:
        for arm in self.ik.values():
            self._ik_report(arm, self.state or {})
        self.ik.clear()

    # -- mode ------------------------------------------------------------------------------------
    def _toggle_mode(self, out: Outbox, by: str) -> None:
        self.walking = self.resume_at = None
        if self.mode == "interactive":
            self.mode = "autonomous"
            self._stop_interactive(out)
            self._event(out, "mode", "autonomous", by=by)
            self._start_autonomous(out)
        else:
            self._stop_autonomous(out)
            self.mode = "interactive"
            self._event(out, "mode", "interactive", by=by)

    def _stop_interactive(self, out: Outbox) -> None:
        """Hand the character to the autonomous behaviour: release what the user holds."""
        if self.state is not None:
            out.release("interactive", list(self.state["joint_names"]), blend=0.3)
            if self.pose_layer != "interactive":
                out.release(self.pose_layer, list(self.state["joint_names"]), blend=0.3)
        for arm in self.ik.values():
            self._ik_report(arm, self.state or {})
        self.ik.clear()
        self.lean[:] = 0.0
        self.lean_live = self.lean_on = False
        self.lean_base = None
        if self.steering:
            out.command(self.sequencer, "command", "steer", speed=0.0, turn=0.0)
            self.steering = False

    def _start_autonomous(self, out: Outbox) -> None:
        seq, script = self.autonomous.get("sequence"), self.autonomous.get("script")
        if seq:
            out.command(self.sequencer, "select", str(seq))
            self.auto_running.append((self.sequencer, str(seq)))
        if script:
            self._pause_reactive(out, f"autonomous script {script} has the legs")
            out.command(self.scripts, "select", str(script))
            self.auto_running.append((self.scripts, str(script)))
        absent = {**(self._absent(self.sequencer) if seq else {}), **(self._absent(self.scripts) if script else {})}
        self._event(out, "autonomous", str(seq or script or ""), sequence=seq or "", script=script or "", **absent)

    def _stop_autonomous(self, out: Outbox) -> None:
        for target, name in self.auto_running:
            out.command(target, "deactivate", name)
        self.auto_running.clear()
        self._resume_reactive(out, "autonomous mode ended")

    # -- report ----------------------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        return {"mode": self.mode, "events": dict(sorted(self.counts.items())), "ignored": self.ignored,
                "last": self.last, "ik": self.ik_report, "reactive": {"selected": self.reactive_selected,
                                                                        "on": self.reactive_on},
                "planar": self.planar, "skis": self.skis, "force_cut": self.force_cut,
                "attract": self.attract.summary() if self.attract_enabled else {"on": False}}


