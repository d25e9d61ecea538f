"""The simulation node's logic: owns the World; everything else drives it by messages (nodes/sim.py wires it).

Two clocks (docs/clocks.md):
- realtime: control ticks are paced to the wall clock; commands are applied at the next tick
  boundary in arrival order; late ticks are counted.
- lockstep: after publishing the state of tick k the node waits until every lockstep participant
  acked tick k, applies that tick's commands sorted by (source, topic, seq), then steps. Same launch
  file and inputs give the same trajectory, bit for bit.

The sim runs on the node runtime's loop (gambol.node.Node.run) through its tick hook: ``tick()`` is one
control tick (publish the state, collect commands, apply them, step); the runtime keeps the heartbeats
and the lifecycle, and ``deactivate`` publishes the last state and writes sim_final.json.
"""

from __future__ import annotations

import hashlib
import json
import os
import time
from typing import Any

import numpy as np

from gambol import trace
from gambol.codec import split_character_topic
from gambol.node import (
    DEFAULT_SPIN_US,
    LATEST,
    QUEUED,
    RUN_ID_ENV,
    Node,
    Param,
    Spin,
    set_normal_priority,
    spin_setting,
)
from gambol.rundirs import GraphWatch
from gambol.sim.commands import CommandError, apply_command, bounds_fields, short_repr
from gambol.sim.pacing import Pacing

# a lockstep barrier still waiting this long (a normal answer takes under a millisecond) looks whether a
# participant has ended (graph.json), and so again every as long
ENDED_LOOK_S = 0.05


SIM_PARAMS = {
    "scene": Param("str", "flat", "scene name (gambol/assets/scenes) or MJCF path"),
    "character": Param("str", "humanoid", "character name (gambol/assets/characters) or MJCF path"),
    "physics_rate": Param("float", 500.0, "physics steps per second", min=10.0),
    "control_rate": Param("float", 100.0, "control ticks (state messages) per second", min=1.0),
    "ks_global": Param("float", 1.0, "ks_global of paper eq. 3", min=0.0),
    "seed": Param("int", 0, "seed for every random choice in the sim", min=0),  # numpy refuses a negative one
    "pushes": Param("list", [], "scheduled pushes: [{t, body, force: [fx, fy, fz], duration}]"),
    "duration": Param("float", None, "stop after this many simulated seconds (none: run until stopped)"),
    "initial_pose": Param("str", "Stand", "pose held at start (hold layer) and the character's start pose"),
    "nan_policy": Param("str", "stop", "what to do when physics blows up", choices=("stop", "reset")),
    "watch": Param("list", [], "contact pairs to report: [[bodyA, bodyB], ...] (names or '*')"),
    "sensors": Param("list", [], "named sensors: [{name, kind, ...}] (docs/sim.md)"),
    "modifiers": Param("list", [], "physics commands applied at start: [{op, body, args}]"),
    "claims": Param("dict", {}, "joints each source may drive: {node_id: [joint glob, ...]}"),
    "lockstep_timeout_s": Param("float", 2.0, "wall seconds to wait for a lockstep participant", min=0.01),
    "realtime_factor": Param("float", 1.0, "realtime mode: simulated seconds per wall second", min=0.01),
    "world": Param("dict", {}, "extra keyword arguments for gambol.sim.World"),
    "characters": Param("list", [], "several characters in one scene (docs/multi.md): [{id, character, pos: [x, y], "
                        "heading_deg, initial_pose, pushes, claims, sensors, watch, modifiers}]; topics per "
                        "character (`red/state`, `red/targets`, ...)"),
    "standby": Param("dict", {}, "hot standbys: {replica node id: primary node id}; the launch key `standby: 1` "
                     "fills it (docs/reactive.md)"),
}


class SimNode(Node):
    """Physics, PD pose control, layers, modifiers, attachments, pushes; publishes `state` and `events`."""

    REALTIME_PRIORITY = True  # realtime graphs: the control tick that applies a pad's target (gambol.node)

    PARAMS = SIM_PARAMS
    INPUTS = {"targets": False, "physics": False, "attach": False, "commands": False}
    OUTPUTS = {"state": LATEST, "events": QUEUED}
    LOCKSTEP = False

    @classmethod
    def wire_topics(cls, params: dict[str, Any]) -> tuple[list[str], list[str]] | None:
        """Several characters: (inputs, outputs) per character namespace (docs/multi.md); None for one."""
        ids = [str(c.get("id")) for c in params.get("characters") or [] if isinstance(c, dict)]
        if not ids:
            return None
        inputs = [f"{c}/{t}" for c in ids for t in cls.INPUTS] + ["commands"]
        return inputs, [f"{c}/state" for c in ids] + ["events"]

    @classmethod
    def check(cls, params: dict[str, Any]) -> None:
        """Before anything starts (gambol launch): scene, character, poses, push bodies, rates, world keys."""
        from gambol.sim.check import check_sim_params

        check_sim_params(params)
    TICKS = True

    def configure(self) -> None:
        from gambol.sim.world import World

        p = self.params
        ratio = p["physics_rate"] / p["control_rate"]
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"control period must be a whole multiple of the physics step: physics_rate "
                             f"{p['physics_rate']} / control_rate {p['control_rate']} = {ratio:g}")
        self.multi = None
        if p["characters"]:
            self._configure_multi()
            return
        self.world = World(p["scene"], p["character"], physics_dt=1.0 / p["physics_rate"],
                           control_dt=1.0 / p["control_rate"], ks_global=p["ks_global"], seed=p["seed"],
                           pushes=p["pushes"], nan_policy=p["nan_policy"], initial_pose=p["initial_pose"],
                           **({"standby": True} if p["standby"] else {}), **p["world"])
        # a replica may drive what its primary may; its targets go to the standby rows (gambol/sim/layers.py)
        self.standby = frozenset(p["standby"])
        self.claims = dict(p["claims"])
        for replica, primary in p["standby"].items():
            if primary in self.claims:
                self.claims.setdefault(replica, self.claims[primary])
        for pair in p["watch"]:
            self.world.watch_contact(pair[0], pair[1])
        for sensor in p["sensors"]:
            self.world.add_sensor(**sensor)
        for cmd in p["modifiers"]:
            self.world.modifiers.apply(cmd["op"], cmd.get("body", ""), cmd.get("args", {}))
        self._configure_common()

    def _configure_multi(self) -> None:
        """Several characters in one scene (gambol.sim.multi): one World per character over one model; each
        entry's claims, sensors, watches and start-up modifiers are that character's."""
        from gambol.sim.multi import MultiWorld

        p = self.params
        raw = [{k: v for k, v in c.items() if k in ("id", "character", "pos", "heading_deg", "initial_pose",
                                                   "pushes")} for c in p["characters"]]
        mw = self.multi = self.world = MultiWorld(
            p["scene"], raw, physics_dt=1.0 / p["physics_rate"], control_dt=1.0 / p["control_rate"],
            ks_global=p["ks_global"], seed=p["seed"], nan_policy=p["nan_policy"], initial_pose=p["initial_pose"],
            **p["world"])
        self.OUTPUTS = {**{f"{c}/state": LATEST for c in mw.order}, "events": QUEUED}  # type: ignore[misc]
        self.standby = frozenset()
        self.claims = {}
        self.claims_by: dict[str, dict[str, list[str]]] = {}
        for c in p["characters"]:
            w = mw[c["id"]]
            self.claims_by[c["id"]] = dict(c.get("claims") or {})
            for pair in c.get("watch") or []:
                w.watch_contact(pair[0], pair[1])
            for sensor in c.get("sensors") or []:
                w.add_sensor(**sensor)
            for cmd in c.get("modifiers") or []:
                w.modifiers.apply(cmd["op"], cmd.get("body", ""), cmd.get("args", {}))
        for push in p["pushes"]:        # top-level pushes name `blue/Torso`: the character's own World
            cid = str(push.get("body", "")).split("/", 1)[0]
            if cid not in mw.worlds:
                raise ValueError(f"sim.pushes: body {push.get('body')!r}: with several characters name it "
                                 f"CHARACTER/BODY ({', '.join(mw.order)}), or put the push in the character's entry")
            w = mw[cid]
            w._schedule_push(0, {**push, "body": push["body"].split("/", 1)[1]})
        self._configure_common()

    def _configure_common(self) -> None:
        p = self.params
        # what the World did with what it was given (ball joints kept passive, an initial pose skipped, a fall
        # while settling, ...): each said once here and kept in the run report (node_reports.sim.load_warnings);
        # what a character.yaml asked for is a note (load_notes), not a warning
        warnings = list(self.world.load_warnings)
        self.report["load_warnings"] = warnings
        if self.world.load_notes:
            self.report["load_notes"] = list(self.world.load_notes)
        for message in warnings:
            self.log.warning("%s", message)
        self.participants: list[str] = list(self.config.get("lockstep_participants") or [])
        # lockstep: keep checking for the acks without blocking for a while (their answer comes within a few
        # hundred microseconds); realtime: block (the wait is the rest of the control period)
        self.spin = Spin(spin_setting(self.config, DEFAULT_SPIN_US if self.config.get("lockstep") else 0.0))
        self.stalled: set[str] = set()
        # graph.json says which participants have ended: the barrier stops waiting for them at once
        self.graph_watch = GraphWatch(self.run_dir) if self.config.get("run_dir") else None
        self.inbox: list[tuple[str, dict[str, Any]]] = []
        self.events_out: list[dict[str, Any]] = []  # drained from the World, not yet published
        self.hash = hashlib.sha256()
        self.late_ticks = 0
        self.ticks_run = 0
        self.rejected = 0
        self.rejected_by: dict[tuple[str, str], int] = {}
        self.stall_events = 0
        self.max_lateness = 0.0
        self.crashed = False
        self.pacing = Pacing(p["realtime_factor"], bool(self.config.get("lockstep")))  # pause/step/speed
        self.tick_s = 0.0  # wall time of the last physics tick (the cause of a resynchronisation)

    def activate(self) -> None:
        self.lockstep_clock = bool(self.config.get("lockstep"))
        self.wall_dt = 1.0 / self.params["control_rate"] / self.params["realtime_factor"]
        self.barrier: dict[str, Any] = {}
        self.t0 = time.monotonic()
        self.sim_time = self.world.time
        self.hb_period = float(self.config.get("heartbeat_s", 0.2))
        self.next_hb = time.monotonic() + self.hb_period
        # a flood on one connection waits for the next tick past its topic's burst (docs/protocol.md section 6);
        # the lockstep participants' connections are exempt: a tick needs all they sent before their ack
        assert self.bus is not None
        self.bus.tick_budget = True
        self.bus.exempt_peers = set(self.participants) if self.lockstep_clock else set()
        self.rss_start = _rss_mb()

    # -- commands ----------------------------------------------------------------------------------
    def _apply(self, topic: str, msg: dict[str, Any]) -> None:
        world, claims, base = self.world, self.claims, topic
        try:
            if self.multi is not None:
                cid, base = split_character_topic(topic)
                if cid in self.multi.worlds:
                    world, claims = self.multi[cid], self.claims_by.get(cid, {})
                elif base == "commands" and not Pacing.handles(msg):
                    for w in self.multi.worlds.values():     # a global command (reset): every character
                        self._apply_one(w, base, topic, msg, {})
                    return
            if base == "commands" and Pacing.handles(msg):
                self.pacing.apply(msg, self.world.emit)
                return
            self._apply_one(world, base, topic, msg, claims)
        except Exception as exc:  # last line of defence: a bug on one command's path refuses that command only
            op = _said(msg.get("op")) + (f" {_said(msg.get('name'))}" if msg.get("op") == "command" else "")
            try:
                why = f"{type(exc).__name__}: {' '.join(str(exc)[:200].split())}"  # one line
            except Exception:
                why = type(exc).__name__
            if self._reject(world, topic, msg, why, op=op):  # one line in the log; the traceback with --debug
                self.log.error("%s from '%s' (op %s) rejected: %s", topic, msg.get("source", ""), op, why,
                               exc_info=os.environ.get("GAMBOL_DEBUG", "") not in ("", "0"))

    def _apply_one(self, world: Any, base: str, topic: str, msg: dict[str, Any], claims: dict) -> None:
        try:
            apply_command(world, base, msg, claims, self.standby)
        except CommandError as exc:
            self._reject(world, topic, msg, str(exc), **bounds_fields(exc))

    def _reject(self, world: Any, topic: str, msg: dict[str, Any], why: str, **fields: Any) -> bool:
        """Count a refused command; True when it got its `error` event (not every one of a flood does)."""
        self.rejected += 1
        src = msg.get("source", "")
        n = self.rejected_by[(src, topic)] = self.rejected_by.get((src, topic), 0) + 1
        # every rejection is counted; a node that floods bad commands gets an event for its first 20 and then
        # one per 1000, so it cannot flood the report (and the sim's tick) with error events
        if n <= 20 or n % 1000 == 0:
            op = f" (op {fields['op']})" if "op" in fields else ""
            world.emit("error", message=f"{topic} from '{src}'{op} rejected: {why}", topic=topic, source=src,
                       rejected=n, **fields)
            return True
        return False

    # -- one tick ----------------------------------------------------------------------------------
    def _publish_state(self) -> None:
        w, bus = self.world, self.bus
        assert bus is not None
        if self.multi is not None:      # one State per character, each on its own topic, the same barrier
            # one mjData for all: its kinematics are refreshed for the first character's State, not again for each
            for i, cid in enumerate(self.multi.order):
                cw, topic = self.multi[cid], f"{cid}/state"
                bus.send_raw(topic, cw.state_message(bus.claim_seq(topic), cw.time, bus.node_id, self.barrier,
                                                     refresh=i == 0))
            self.multi.hash_state(self.hash)
            return
        bus.send_raw("state", w.state_message(bus.claim_seq("state"), w.time, bus.node_id, self.barrier))
        w.hash_state(self.hash)  # after the send: the hash is not on the path the controllers wait on

    def _publish_events(self) -> None:
        assert self.bus is not None
        events, self.events_out = self.events_out + self.world.drain_events(), []
        for ev in events:
            self.bus.publish("events", "Event", ev["t"], {"event": ev["event"], "t": ev["t"],
                                                          "data": {"node": self.id, **ev.get("data", {})}})

    def _wait_acks(self, tick: int) -> dict[str, Any]:
        """Lockstep: collect commands until every participant acked ``tick``; return the next barrier."""
        assert self.bus is not None
        waiting = {p for p in self.participants if p not in self.stalled}
        barrier: dict[str, Any] = {}
        start = time.monotonic()
        deadline = start + self.params["lockstep_timeout_s"]
        next_look = start + ENDED_LOOK_S
        while self._running:
            for topic, msg in self.bus.poll(5 if waiting else 0, self.spin.us(self.bus)):
                if topic == "_ack":
                    src = msg["source"]
                    # what the ack says was published, as far as it can be true (Bus.check_claims): a claim past
                    # what the sim received from it would make every participant wait for messages that never come
                    published, refused = self.bus.check_claims(src, msg["published"])
                    if refused:
                        by = self.report.setdefault("lockstep_refused_claims", {})
                        n = by[src] = by.get(src, 0) + len(refused)
                        if n == len(refused) or n % 1000 < len(refused):
                            why = "; ".join(refused)
                            self.log.warning("lockstep participant '%s' acked tick %s claiming %s: refused (%d so "
                                             "far)", src, msg["tick"], why, n)
                            self.world.emit("error", message=f"lockstep participant '{src}' acked tick {msg['tick']} "
                                            f"claiming {why}: refused, the barrier keeps what was received",
                                            node=src, refused=n)
                    if msg["tick"] == tick:
                        barrier[src] = published
                        waiting.discard(src)
                    if src in self.stalled and msg["tick"] >= tick - 1:
                        # answering the current (or the previous) tick again: wait for it from the next tick on
                        self.stalled.discard(src)
                        self.world.emit("node", node=src, what="lockstep_rejoined", tick=tick)
                elif topic != "_hb":
                    self.inbox.append((topic, msg))
            if not waiting:
                break
            now = time.monotonic()
            if now >= self.next_hb:  # waiting out a stalled participant: still alive, and saying so
                self._heartbeat()
                self.next_hb = now + self.hb_period
            if now >= next_look and self.graph_watch is not None:  # a wait past a normal answer's time
                next_look = now + ENDED_LOOK_S
                ended = self.graph_watch.ended()
                for p in sorted(waiting & ended.keys()):
                    waiting.discard(p)
                    self.stalled.add(p)
                    self.stall_events += 1
                    self.world.emit("error" if ended[p].failed else "warning",
                                    message=f"lockstep participant '{p}' has ended ({ended[p]}); stepping "
                                    "without it", node=p)
                if not waiting:
                    break
            if now > deadline:
                for p in sorted(waiting):
                    self.stalled.add(p)
                    self.stall_events += 1
                    self.world.emit("error", message=f"lockstep participant '{p}' did not answer tick {tick} in "
                                    f"{self.params['lockstep_timeout_s']} s; stepping without it", node=p)
                break
        return barrier

    def _wait_realtime(self) -> None:
        assert self.bus is not None
        deadline = self.t0 + (self.ticks_run + 1) * self.wall_dt
        slack = deadline - time.monotonic()  # what this tick's work left of its period
        # the runtime heartbeats between ticks; a period longer than the heartbeat's (slow motion: 1 s a tick at
        # speed 0.01) also heartbeats while it waits, as a pause does (_wait_paused)
        hb_at = time.monotonic() + self.hb_period
        while True:
            now = time.monotonic()
            left = deadline - now
            wait = min(left, hb_at - now)
            self.inbox.extend(m for m in self.bus.poll(max(0.0, wait * 1000.0)) if m[0] not in ("_hb", "_ack"))
            if left <= 0:
                break
            if time.monotonic() >= hb_at:
                self._heartbeat()
                hb_at = time.monotonic() + self.hb_period
        lateness = time.monotonic() - deadline
        self.max_lateness = max(self.max_lateness, lateness)
        if lateness > 0.5 * self.wall_dt:
            self.late_ticks += 1
        if self.priority == "realtime":
            self._watch_priority(slack)
        if lateness > 20 * self.wall_dt:  # far behind (a debugger, a stall): resynchronise, counted
            cause = (f"the last physics tick took {self.tick_s * 1e3:.0f} ms of a {self.wall_dt * 1e3:.0f} ms "
                     "period" if self.tick_s > self.wall_dt else "the process did not get the CPU (machine load)")
            self.world.emit("warning", message=f"realtime: {lateness * 1e3:.0f} ms behind; resynchronising",
                            cause=cause)
            self.log.warning("realtime: %.0f ms behind (%s); resynchronising", lateness * 1e3, cause)
            self.t0 = time.monotonic() - (self.ticks_run + 1) * self.wall_dt

    _rt_ticks = 0
    _rt_busy = 0

    def _watch_priority(self, slack: float) -> None:
        """Real-time scheduling is for a sim that sleeps between ticks. One whose own work takes most of its
        period (a heavy scene, a realtime_factor it cannot reach) would hold its CPU against every normal
        process: after a 200-tick window in which more than half the ticks left under a tenth of their period
        free, it goes back to normal."""
        self._rt_ticks += 1
        if slack < 0.1 * self.wall_dt:
            self._rt_busy += 1
        if self._rt_ticks < 200:
            return
        busy, self._rt_ticks, self._rt_busy = self._rt_busy, 0, 0
        if busy > 100:
            set_normal_priority()
            self.priority = f"normal (dropped real-time: {busy} of 200 ticks left under 10 % of their period free)"
            self.log.warning("priority: %s", self.priority)
            self.world.emit("warning", message=f"realtime: {self.priority}")

    def _apply_inbox(self) -> None:
        w = self.world
        # what the sim emitted so far stays in order; the pose events of this batch get the wall time at which
        # the sim applied them (CLOCK_MONOTONIC: latency benches)
        self.events_out.extend(w.drain_events())
        for topic, msg in self.inbox:
            if topic not in ("_hb", "_ack"):
                self._apply(topic, msg)
        self.inbox.clear()
        applied_at = time.monotonic()
        new = w.drain_events()
        for ev in new:
            if ev["event"] == "pose":
                ev["data"]["wall"] = applied_at
        self.events_out.extend(new)

    def tick(self) -> bool:
        """One control tick on the runtime's loop; False when the run is over (duration, halt, crash)."""
        w = self.world
        duration = self.params["duration"]
        if duration is not None and w.time >= duration - 1e-9:
            return False
        tick = w.tick_count
        self.bus.new_tick()  # type: ignore[union-attr]
        trace.mark("s_state0")
        self._publish_state()
        trace.mark("s_sent")
        self._publish_events()
        if self.lockstep_clock and self.participants:
            self.barrier = self._wait_acks(tick)
            self.inbox.sort(key=lambda tm: (tm[1]["source"], tm[0], tm[1]["seq"]))
        elif self.lockstep_clock:
            self.inbox.extend(self.bus.poll(0))  # type: ignore[union-attr]
        else:
            self._wait_realtime()
        trace.mark("s_acked")
        if self.inbox:
            self._apply_inbox()
        trace.mark("s_applied")
        if not self.lockstep_clock and (self.pacing.paused or self.pacing.changed):
            self._wait_paused()
            self.wall_dt = 1.0 / self.params["control_rate"] / self.pacing.factor
            self.t0 = time.monotonic() - self.ticks_run * self.wall_dt  # go on from now: no resynchronisation
            if not self._running:
                return False
        tick_t0 = time.monotonic()
        try:
            w.tick()
        except Exception as exc:  # a bug or a blow-up the World could not handle: say so, end cleanly
            self.log.exception("physics tick %d failed", w.tick_count)
            w.emit("error", message=f"physics tick failed: {type(exc).__name__}: {exc}")
            self.crashed = True
            return False
        self.ticks_run += 1
        self.tick_s = time.monotonic() - tick_t0
        self.sim_time = w.time
        if w.halted:
            self.log.error("physics halted: %s", w.halt_reason)
            return False
        return True

    def _wait_paused(self) -> None:
        """Realtime, paused (MuJoCo simulate's pause): answer commands and heartbeat until a resume or a step."""
        assert self.bus is not None
        self.pacing.changed = False
        while self._running and self.pacing.hold():
            for topic, msg in self.bus.poll(50):
                if topic not in ("_hb", "_ack"):
                    self._apply(topic, msg)
            self._publish_events()
            self._heartbeat()
        self.pacing.changed = False

    def deactivate(self) -> None:
        self._publish_state()
        self._publish_events()
        self._write_final(time.monotonic() - self.t0)
        w = self.world
        self.exit_code = 1 if self.crashed else 3 if w.halted and self.params["nan_policy"] == "stop" else 0

    def _write_final(self, wall: float) -> None:
        w = self.world
        self.report.update({
            "ticks": self.ticks_run, "late_ticks": self.late_ticks,
            "late_fraction": self.late_ticks / max(1, self.ticks_run), "max_lateness_ms": self.max_lateness * 1e3,
            "rejected_commands": self.rejected, "lockstep_stalls": self.stall_events,
            "pacing": dict(self.pacing.counts),
            # resident memory when the ticks began and at the end, and the peak (a flood must not leave it higher)
            "rss_mb": {"start": self.rss_start, "end": _rss_mb(), "peak": _rss_mb("VmHWM")},
            "state_hash": self.hash.hexdigest(), "standing_height": w.standing_height,
            # how the State messages were packed: "c" (gambol/sim/_statepack.c) or "python" (and why)
            "state_path": w.state_path, "state_path_note": w.state_path_note,
        })
        final = {
            "run_id": os.environ.get(RUN_ID_ENV),  # the report takes only its own run's final state
            "sim_time": w.time, "steps": w.step_count, "ticks": self.ticks_run, "wall_time": wall,
            "bodies": w.final_bodies(), "measurements": {**self.report, **w.measurements()},
        }
        tmp = self.run_dir / ".sim_final.json.tmp"
        tmp.write_text(json.dumps(final, default=lambda o: o.tolist() if isinstance(o, np.ndarray) else str(o)))
        tmp.replace(self.run_dir / "sim_final.json")


def _said(value: Any) -> str:
    """A name a sender wrote (an op), for an error text: as is if a short string, else shortened (short_repr)."""
    return value[:60] if isinstance(value, str) else short_repr(value, 60)


def _rss_mb(field: str = "VmRSS") -> float | None:
    """This process's resident memory (MB) from /proc/self/status (None where there is no /proc)."""
    try:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return round(int(line.split()[1]) / 1024.0, 1)
    except OSError:
        pass
    return None
