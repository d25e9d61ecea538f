"""The simulation node: owns MuJoCo, the character and the scene; everything else drives it by messages.

Two clocks (docs/clocks.md):
- realtime: control ticks are paced to the wall clock; commands are applied at the next tick
  boundary in arrival order; late ticks are counted.
- lockstep: after publishing the state of tick k the node waits until every lockstep participant
  acked tick k, applies that tick's commands sorted by (source, topic, seq), then steps. Same launch
  file and inputs give the same trajectory, bit for bit.
"""

from __future__ import annotations

import hashlib
import json
import os
import signal
import time
from typing import Any

import numpy as np

from gambol import trace
from gambol.node import DEFAULT_SPIN_US, LATEST, QUEUED, RUN_ID_ENV, Node, Param, Spin, spin_setting
from gambol.sim.commands import CommandError, apply_command, bounds_fields


class SimNode(Node):
    """Physics, PD pose control, layers, modifiers, attachments, pushes; publishes `state` and `events`."""

    PARAMS = {
        "scene": Param("str", "flat", "scene name (gambol/assets/scenes) or MJCF path"),
        "character": Param("str", "humanoid", "character name (gambol/assets/characters) or MJCF path"),
        "physics_rate": Param("float", 500.0, "physics steps per second", min=10.0),
        "control_rate": Param("float", 100.0, "control ticks (state messages) per second", min=1.0),
        "ks_global": Param("float", 1.0, "ks_global of paper eq. 3", min=0.0),
        "seed": Param("int", 0, "seed for every random choice in the sim"),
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
        "standby": Param("dict", {}, "hot standbys: {replica node id: primary node id}; the launch key `standby: 1` "
                         "fills it (docs/reactive.md)"),
    }
    INPUTS = {"targets": False, "physics": False, "attach": False, "commands": False}
    OUTPUTS = {"state": LATEST, "events": QUEUED}
    LOCKSTEP = False

    @classmethod
    def check(cls, params: dict[str, Any]) -> None:
        """Before anything starts (gambol launch): scene, character, poses, push bodies, rates, world keys."""
        from gambol.sim.check import check_sim_params

        check_sim_params(params)

    def configure(self) -> None:
        from gambol.sim.world import World

        p = self.params
        ratio = p["physics_rate"] / p["control_rate"]
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ValueError(f"control period must be a whole multiple of the physics step: physics_rate "
                             f"{p['physics_rate']} / control_rate {p['control_rate']} = {ratio:g}")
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
        self.participants: list[str] = list(self.config.get("lockstep_participants") or [])
        # lockstep: keep checking for the acks without blocking for a while (their answer comes within a few
        # hundred microseconds); realtime: block (the wait is the rest of the control period)
        self.spin = Spin(spin_setting(self.config, DEFAULT_SPIN_US if self.config.get("lockstep") else 0.0))
        self.stalled: set[str] = set()
        self.inbox: list[tuple[str, dict[str, Any]]] = []
        self.hash = hashlib.sha256()
        self.late_ticks = 0
        self.ticks_run = 0
        self.rejected = 0
        self.stall_events = 0
        self.max_lateness = 0.0
        self.crashed = False

    # -- commands ----------------------------------------------------------------------------------
    def _apply(self, topic: str, msg: dict[str, Any]) -> None:
        try:
            apply_command(self.world, topic, msg, self.claims, self.standby)
        except CommandError as exc:
            self.rejected += 1
            self.world.emit("error", message=f"{topic} from '{msg['source']}' rejected: {exc}", topic=topic,
                            source=msg["source"], **bounds_fields(exc))

    # -- the loop ----------------------------------------------------------------------------------
    def _publish_state(self, barrier: dict[str, Any]) -> None:
        w, bus = self.world, self.bus
        bus.send_raw("state", w.state_message(bus.claim_seq("state"), w.time, bus.node_id, barrier))
        w.hash_state(self.hash)  # after the send: the hash is not on the path the controllers wait on

    def _publish_events(self) -> None:
        for ev in self.world.drain_events():
            self.bus.publish("events", "Event", ev["t"], {"event": ev["event"], "t": ev["t"],
                                                          "data": {"node": self.id, **ev.get("data", {})}})

    def _wait_acks(self, tick: int) -> dict[str, Any]:
        """Lockstep: collect commands until every participant acked ``tick``; return the next barrier."""
        waiting = {p for p in self.participants if p not in self.stalled}
        barrier: dict[str, Any] = {}
        deadline = time.monotonic() + self.params["lockstep_timeout_s"]
        while self._running:
            for topic, msg in self.bus.poll(5 if waiting else 0, self.spin.us(self.bus)):
                if topic == "_ack":
                    src = msg["source"]
                    if msg["tick"] == tick:
                        barrier[src] = msg["published"]
                        waiting.discard(src)
                    if src in self.stalled and msg["tick"] >= tick - 1:
                        # answering the current (or the previous) tick again: wait for it from the next tick on
                        self.stalled.discard(src)
                        self.world.emit("node", node=src, what="lockstep_rejoined", tick=tick)
                elif topic != "_hb":
                    self.inbox.append((topic, msg))
            if not waiting:
                break
            if time.monotonic() > deadline:
                for p in sorted(waiting):
                    self.stalled.add(p)
                    self.stall_events += 1
                    self.world.emit("error", message=f"lockstep participant '{p}' did not answer tick {tick} in "
                                    f"{self.params['lockstep_timeout_s']} s; stepping without it", node=p)
                break
        return barrier

    def run(self) -> int:
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, self._on_signal)  # before it is active: leave at once (orphans, gambol.node)
        self.configure()
        self.bus = self._make_bus()
        self.place_main_thread()
        short = self.wait_subscribers(self.config.get("expect") or {},
                                      float(self.config.get("handshake_timeout_s", 20.0)))
        if short:
            self.log.warning("handshake timed out; subscribers missing per topic: %s", short)
        self._status = "active"
        self._heartbeat()
        lockstep = bool(self.config.get("lockstep"))
        w = self.world
        control_dt = 1.0 / self.params["control_rate"]
        wall_dt = control_dt / self.params["realtime_factor"]
        duration = self.params["duration"]
        hb_period = float(self.config.get("heartbeat_s", 0.2))
        next_hb = time.monotonic() + hb_period
        barrier: dict[str, Any] = {}
        t0 = time.monotonic()
        self.sim_time = w.time
        while self._running:
            if duration is not None and w.time >= duration - 1e-9:
                break
            tick = w.tick_count
            trace.mark("s_state0")
            self._publish_state(barrier)
            trace.mark("s_sent")
            self._publish_events()
            if lockstep and self.participants:
                barrier = self._wait_acks(tick)
                self.inbox.sort(key=lambda tm: (tm[1]["source"], tm[0], tm[1]["seq"]))
            elif lockstep:
                self.inbox.extend(self.bus.poll(0))
            else:
                deadline = t0 + (self.ticks_run + 1) * wall_dt
                while True:
                    left = deadline - time.monotonic()
                    self.inbox.extend(m for m in self.bus.poll(max(0.0, left * 1000.0)) if m[0] not in ("_hb", "_ack"))
                    if left <= 0:
                        break
                lateness = time.monotonic() - deadline
                self.max_lateness = max(self.max_lateness, lateness)
                if lateness > 0.5 * wall_dt:
                    self.late_ticks += 1
                if lateness > 20 * wall_dt:  # far behind (a debugger, a stall): resynchronise, counted
                    w.emit("error", message=f"realtime: {lateness * 1e3:.0f} ms behind; resynchronising")
                    t0 = time.monotonic() - (self.ticks_run + 1) * wall_dt
            trace.mark("s_acked")
            if self.inbox:
                first_new = len(w._events)
                for topic, msg in self.inbox:
                    if topic not in ("_hb", "_ack"):
                        self._apply(topic, msg)
                self.inbox.clear()
                applied_at = time.monotonic()
                for ev in w._events[first_new:]:  # when the sim applied it (CLOCK_MONOTONIC: latency benches)
                    if ev["event"] == "pose":
                        ev["data"]["wall"] = applied_at
            trace.mark("s_applied")
            try:
                w.tick()
            except Exception as exc:  # a bug or a blow-up the World could not handle: say so, end cleanly
                self.log.exception("physics tick %d failed", w.tick_count)
                w.emit("error", message=f"physics tick failed: {type(exc).__name__}: {exc}")
                self.crashed = True
                break
            self.ticks_run += 1
            self.sim_time = w.time
            if w.halted:
                self.log.error("physics halted: %s", w.halt_reason)
                break
            now = time.monotonic()
            if now >= next_hb:
                self._heartbeat()
                next_hb = now + hb_period
        self._publish_state(barrier)
        self._publish_events()
        wall = time.monotonic() - t0
        self._status = "finalizing"
        self._heartbeat()
        self._write_final(wall)
        trace.dump(self.id)
        self.write_stats()
        self.bus.close()
        if self.crashed:
            return 1
        return 3 if w.halted and self.params["nan_policy"] == "stop" else 0

    def _write_final(self, wall: float) -> None:
        w = self.world
        self.report.update({
            "ticks": self.ticks_run, "late_ticks": self.late_ticks,
            "late_fraction": self.late_ticks / max(1, self.ticks_run), "max_lateness_ms": self.max_lateness * 1e3,
            "rejected_commands": self.rejected, "lockstep_stalls": self.stall_events,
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


NODE = SimNode
