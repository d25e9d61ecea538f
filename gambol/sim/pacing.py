"""Pause, single step and speed of the sim's realtime loop (MuJoCo `simulate`'s controls, as sim commands).

`ControllerCommand{target: sim, op: command, name: pause | resume | toggle_pause | step | speed, args}`:
- pause / resume / toggle_pause: the realtime loop stops ticking (it keeps answering commands and
  heartbeats) / goes on from where it stopped (no resynchronisation: the wall clock is re-based);
- step {ticks: 1}: while paused, run that many control ticks, then stay paused;
- speed {realtime_factor: F} or {factor: F} (simulated seconds per wall second, 0.01..16): slow motion.
Each change is an event `sim {what: pause | resume | step | speed, ...}` in the run's log and report; a bad value
(ticks NaN, inf, "x" or null; a factor that is not a finite number; args not a map) is refused with
`what: ignored` and a reason naming the arg and the value, and nothing changes. In
lockstep the clock belongs to the participants' acks: the command is answered with `what: ignored`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from gambol.sim.commands import short_repr

NAMES = ("pause", "resume", "toggle_pause", "step", "speed")
FACTOR_RANGE = (0.01, 16.0)


class Pacing:
    """The realtime loop's pause/step/speed state; `apply` takes the command, the loop asks `hold`."""

    def __init__(self, realtime_factor: float, lockstep: bool) -> None:
        self.factor = float(realtime_factor)
        self.lockstep = lockstep
        self.paused = False
        self.steps = 0              # ticks still to run while paused
        self.changed = False        # the loop must re-base its wall clock
        self.counts = {n: 0 for n in ("pause", "resume", "step", "speed", "ignored")}

    @staticmethod
    def handles(msg: dict[str, Any]) -> bool:
        return msg.get("target") in ("sim", "*") and msg.get("op") == "command" and msg.get("name") in NAMES

    def apply(self, msg: dict[str, Any], emit: Any) -> None:
        """Take one command; ``emit(kind, **data)`` logs what it did."""
        name, args = msg["name"], msg.get("args") or {}
        by = msg.get("source", "")

        def ignore(reason: str) -> None:        # a refused command: said, counted, the state unchanged
            self.counts["ignored"] += 1
            emit("sim", what="ignored", command=name, by=by, reason=reason)

        if self.lockstep:
            ignore("lockstep: the clock follows the acks")
            return
        if not isinstance(args, Mapping):
            ignore(f"{name}: args must be a map, got {short_repr(args)}")
            return
        if name == "toggle_pause":
            name = "resume" if self.paused else "pause"
        if name == "pause":
            self.paused, self.steps = True, 0
        elif name == "resume":
            self.paused, self.steps = False, 0
        elif name == "step":
            value = args.get("ticks", 1)
            try:
                ticks = max(1, int(value))      # NaN, inf, "x", null: refused (they used to end the sim)
            except (TypeError, ValueError, OverflowError):
                ignore(f"step needs args.ticks, a number of ticks, got {short_repr(value)}")
                return
            if not self.paused:  # simulate's single step pauses first
                self.paused = True
            self.steps += ticks
        elif name == "speed":
            key = "realtime_factor" if "realtime_factor" in args or "factor" not in args else "factor"
            value = args.get(key)
            try:
                factor = float(value)
            except (TypeError, ValueError, OverflowError):
                factor = math.nan
            if not math.isfinite(factor):       # NaN was taken as 0.01 and inf as 16
                ignore(f"speed needs args.{key}, a finite number, got {short_repr(value)}")
                return
            lo, hi = FACTOR_RANGE
            self.factor = min(hi, max(lo, factor))
        self.changed = True
        self.counts[name] += 1
        emit("sim", what=name, by=by, paused=self.paused, realtime_factor=self.factor,
             **({"ticks": self.steps} if name == "step" else {}))

    def hold(self) -> bool:
        """Whether the loop must wait instead of ticking now (paused with no single step pending)."""
        if not self.paused:
            return False
        if self.steps > 0:
            self.steps -= 1
            return False
        return True
