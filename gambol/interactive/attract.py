"""Attract mode: with nobody at the pad, the playground plays the toolkit's tour by itself, in a loop.

    walk (walk3d) -> punch -> kick -> dunk (reset to the start, the JumpToDunk script: `score`)
    -> push (a shove on the torso) -> fall (the reactive chain's protective fall) -> getup -> stand

Each step starts with a `controller` event {what: attract, step}. The steps act through the director's
own handlers, so they are the same commands a pad sends (and the same events). Why this order: the walk,
the punch and the kick need no set-up; the dunk needs the start (the ball on its stand in reach, the
hoop ahead), so a reset puts the character and the ball back there first; the dunk's script owns the
legs, so the reactive chain is off during it (its fall detector would take the crouch before the jump
for a fall); the push comes last because the get-up takes ~10 s and the run should end standing.

Timing is simulated time only (the same in lockstep and realtime), so a lockstep run is reproducible.
The fall and the get-up are not timed: they follow the chain's `stage` events. Any user action ends
attract mode at once (`attract_off`); after `idle` s without one (0: never) it starts again from the top.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from gambol.control import Outbox

STEPS = ("walk", "punch", "kick", "dunk", "push", "fall", "getup", "stand")
ORDERABLE = ("walk", "punch", "kick", "dunk", "push")


@dataclass
class AttractPlan:
    """The tour's timings (s of simulated time) and what each step selects; the launch file may override
    any of them (director param `attract_plan`)."""

    start: float = 0.5            # s after attract mode begins before the first step (the window opens)
    order: tuple[str, ...] = ("punch", "kick", "walk", "dunk", "push")   # then fall, getup, stand
    sequence: str = "walk3d"
    walk: float = 3.0             # s of walking (the hoop's pole stands aside: the way ahead is clear)
    punch_sequence: str = "punch"  # gambol/assets/sequences/strikes.yaml; it stops by itself when done
    kick_sequence: str = "kick"
    punch: float = 2.5            # s for the punch sequence (2.3 s to its Done state)
    kick: float = 4.7             # s for the kick sequence (4.5 s to its Done state)
    slow: float = 1.5             # s of slowing down before the walk's stop
    slow_speed: float = -0.8      # the steer speed that slows it (m/s asked; the walk leans back)
    settle: float = 1.5           # s after the walk stops before the punch (the chain catches the stance)
    script: str = "JumpToDunk"
    dunk_delay: float = 0.3       # s after the reset before the script starts
    dunk: float = 5.5             # s the script runs (jump, dunk, landing, back up to Stand: ~5.3 s)
    after_dunk: float = 0.5       # s of balance between the dunk and the push
    push_direction: Any = "forward"   # +x, from behind: the character falls prone under the hoop, clear of
                                     # the pole and the ball's stand, and gets up in ~8 s
    push_force: float = 500.0     # N on the torso for the director's push_duration (0.2 s): past recovery
    fall_timeout: float = 3.0     # s to wait for the chain's fall stage after the push (none: the step
    getup_timeout: float = 20.0   # stand follows); s to wait for the get-up to end
    stand: float = 4.0            # s standing before the tour starts over

    @classmethod
    def from_params(cls, given: dict[str, Any] | None) -> AttractPlan:
        given = dict(given or {})
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(given) - known)
        if unknown:
            raise ValueError(f"attract_plan: unknown key(s) {unknown} (known: {', '.join(sorted(known))})")
        if "order" in given:
            order = tuple(str(s) for s in given["order"])
            bad = [s for s in order if s not in ORDERABLE]
            if bad:
                raise ValueError(f"attract_plan.order: unknown step(s) {bad} (steps: {', '.join(ORDERABLE)})")
            given["order"] = order
        return cls(**given)


class Attract:
    """The tour's state machine; `director` is the Director it drives (its handlers, its outbox)."""

    def __init__(self, plan: AttractPlan, idle: float = 0.0) -> None:
        self.plan = plan
        self.idle = float(idle)
        self.on = False
        self.step = ""                # the last step announced (STEPS)
        self.phases: list[tuple[str, float, Any]] = []   # (phase, duration, action) still to run
        self.phase = ""
        self.until = 0.0              # when the current phase ends
        self.waiting = False          # after the push: the chain's stage events move the tour on
        self.loops = 0
        self.steps_run: dict[str, int] = {s: 0 for s in STEPS}
        self.last_user_t = 0.0
        self.ended_by = ""
        self.walking = self.scripting = False

    # -- on / off ----------------------------------------------------------------------------------
    def begin(self, director: Any, out: Outbox, why: str) -> None:
        self.on, self.step, self.waiting = True, "", False
        self.phases = self._tour()
        self.phase, self.until = "start", director.time + self.plan.start
        director._event(out, "attract_on", "attract", reason=why, loop=self.loops)

    def end(self, director: Any, out: Outbox, by: str) -> None:
        """A user took over: undo what the tour holds, hand the character to the user."""
        if not self.on:
            return
        self.on, self.ended_by, self.phases = False, by, []
        if self.walking:
            out.command(director.sequencer, "deactivate", self.plan.sequence)
        if self.scripting:
            out.command(director.scripts, "deactivate", self.plan.script)
            out.physics("reset")  # the jump's planar mode, gravity scale and force cuts off
        self.walking = self.scripting = False
        director._resume_reactive(out, "attract mode ended")
        director._event(out, "attract_off", "attract", by=by, step=self.step, phase=self.phase)

    def user_action(self, director: Any, out: Outbox, by: str) -> None:
        self.last_user_t = director.time
        self.end(director, out, by)

    # -- the tour ----------------------------------------------------------------------------------
    def _tour(self) -> list[tuple[str, float, Any]]:
        p = self.plan
        steps = {
            "walk": [("walk", p.walk, self._walk), ("slow", p.slow, self._slow), ("settle", p.settle, self._halt)],
            # the moves book's punch and kick (gambol/assets/sequences/strikes.yaml): the kick runs in planar
            # mode (the library Kick pose selected in 3D falls, with or without the chain under it)
            "punch": [("punch", p.punch, lambda d, o: self._sequence(d, o, p.punch_sequence))],
            "kick": [("kick", p.kick, lambda d, o: self._sequence(d, o, p.kick_sequence))],
            # the chain off first (its last targets and releases land before the reset), then the reset to
            # the start (the ball back on its stand), then the script
            "dunk": [("dunk", 0.3, self._dunk_begin),
                     ("dunk_reset", p.dunk_delay, lambda d, o: d._a_reset(1.0, {}, o)),
                     ("dunk_script", p.dunk, self._script), ("after_dunk", p.after_dunk, self._end_script)],
            "push": [("push", p.fall_timeout, self._push)],
        }
        phases = []
        for i, name in enumerate(p.order):
            if name == "walk" and p.order[i + 1:i + 2] == ("dunk",):
                # the dunk's reset ends the walk (back to the start): no halt, which is the walk's weak point
                phases.append(steps["walk"][0])
            else:
                phases.extend(steps[name])
        return phases

    def _walk(self, d: Any, out: Outbox) -> None:
        self.walking = True
        d._a_select_sequence(1.0, {"sequence": self.plan.sequence}, out)
        d.walking = None                  # attract's walk is not resumed after a get-up

    def _slow(self, d: Any, out: Outbox) -> None:
        # slow down (the steer leans the walk back) before stopping: stopped at full speed (switched off, or
        # its own `stop` into stand3d) the capture point was outside the feet and the character fell
        out.command(d.sequencer, "command", "steer", speed=self.plan.slow_speed, turn=0.0)

    def _halt(self, d: Any, out: Outbox) -> None:
        # the walk off and the chain's balance stage forced on in the same tick: it steps to catch the stance
        out.command(d.sequencer, "deactivate", self.plan.sequence)
        out.command(d.reactive_selected, "select", "balance")
        self.walking = False

    def _dunk_begin(self, d: Any, out: Outbox) -> None:
        if self.walking:  # a walk still going: off (the reset that follows puts the character at the start)
            out.command(d.sequencer, "deactivate", self.plan.sequence)
            self.walking = False
        d._pause_reactive(out, "the dunk script has the legs")

    def _sequence(self, d: Any, out: Outbox, name: str) -> None:
        d._a_select_sequence(1.0, {"sequence": name}, out)  # the chain idles under it, as for pad x
        d.walking = None  # not resumed after a get-up

    def _script(self, d: Any, out: Outbox) -> None:
        self.scripting = True
        out.command(d.scripts, "select", self.plan.script)
        d._event(out, "select_script", self.plan.script, target=d.scripts, by="attract")

    def _end_script(self, d: Any, out: Outbox) -> None:
        out.command(d.scripts, "deactivate", self.plan.script)
        out.physics("reset")  # the jump leaves the character in its sagittal plane (planar): 3D again
        self.scripting = False
        d._resume_reactive(out, "the dunk ended")

    def _push(self, d: Any, out: Outbox) -> None:
        d._a_push(1.0, {"direction": self.plan.push_direction, "force": self.plan.push_force}, out)
        self.waiting = True

    def _announce(self, director: Any, out: Outbox, step: str, **data: Any) -> None:
        self.step = step
        self.steps_run[step] += 1
        director._event(out, "attract", "attract", step=step, loop=self.loops, **data)

    def tick(self, director: Any, out: Outbox) -> None:
        """Called every state (after the director's own updates)."""
        t = director.time
        if not self.on:
            if self.idle > 0 and director.mode == "interactive" and t - self.last_user_t >= self.idle - 1e-9:
                self.loops += 1
                self.begin(director, out, f"{self.idle:g} s without user input")
            return
        if t < self.until - 1e-9:
            return
        if self.waiting:  # the push, the fall or the get-up took longer than allowed: stand and go on
            self.waiting = False
            self._announce(director, out, "stand", reason=f"no {'fall' if self.step == 'push' else 'get-up'} "
                                                          f"in time after the {self.step}")
            self.phase, self.until = "stand", t + self.plan.stand
            return
        if self.phases:
            self.phase, duration, action = self.phases.pop(0)
            self.until = t + duration
            if self.phase in STEPS:
                data = {"push": {"force": self.plan.push_force, "direction": self.plan.push_direction},
                        "walk": {"sequence": self.plan.sequence}, "dunk": {"script": self.plan.script},
                        "punch": {"sequence": self.plan.punch_sequence}, "kick": {"sequence": self.plan.kick_sequence}}
                self._announce(director, out, self.phase, **data.get(self.phase, {}))
            action(director, out)
            return
        # the tour is over: start again from the top, at the start (a reset puts character and ball back; the
        # chain is switched off around it, so no stage it was in acts on the reset character)
        self.loops += 1
        director._pause_reactive(out, "the tour starts again")
        self.phases = [("restart", 0.3, lambda d, o: (d._a_reset(1.0, {}, o), d._resume_reactive(o, "reset done"))),
                       *self._tour()]
        self.phase, self.until = "restart_wait", t + 0.3

    def on_stage(self, director: Any, out: Outbox, stage: str, came_from: str) -> None:
        """The reactive chain changed stage (its `controller` event, in lockstep order)."""
        if not (self.on and self.waiting):
            return
        t = director.time
        if stage == "fall" and self.step == "push":
            self._announce(director, out, "fall")
            self.until = t + self.plan.getup_timeout
        elif stage == "getup" and self.step == "fall":
            self._announce(director, out, "getup")
            self.until = t + self.plan.getup_timeout
        elif stage == "balance" and came_from == "getup" and self.step == "getup":
            self.waiting = False
            self._announce(director, out, "stand")
            self.phase, self.until = "stand", t + self.plan.stand

    def summary(self) -> dict[str, Any]:
        return {"on": self.on, "step": self.step, "phase": self.phase, "loops": self.loops,
                "steps": dict(self.steps_run), "ended_by": self.ended_by}
