"""The viewer's `simulate`-like controls, turned into graph commands (so they are logged and replayable).

Keys (GLFW key codes, as MuJoCo's viewer hands them to its key callback), the same as MuJoCo `simulate`'s:

    Space      pause / resume            -> ControllerCommand{target: sim, op: command, name: toggle_pause}
    Right      single step (pauses)      -> ... name: step {ticks: 1}
    Backspace  reset                     -> ... name: reset
    -  /  =    slower / faster (x1/16..1) -> ... name: speed {realtime_factor}
    H          the controls cheat sheet (drawn by the viewer itself)

Drag to perturb, as in `simulate`: double-click a body to select it, then Ctrl + right-drag pulls it. The
pull is MuJoCo's own perturbation force (`mjv_applyPerturbForce`, a spring to the mouse point scaled by the
body's mass), sent as `PhysicsCommand push {body, force, duration}` every `push_period` s while dragging:
the sim applies it, the run log has it, a replay repeats it.

The key callback and the drawing run on the viewer's threads; sockets belong to the node's thread, so
both only queue commands here and the node sends them (`take`).
"""

from __future__ import annotations

import threading
from collections import deque
from typing import Any

import numpy as np

KEY_SPACE, KEY_RIGHT, KEY_BACKSPACE, KEY_MINUS, KEY_EQUAL, KEY_H = 32, 262, 259, 45, 61, 72
SPEEDS = (1.0 / 16, 1.0 / 8, 1.0 / 4, 1.0 / 2, 1.0)
KEY_HELP = (("Space", "pause"), ("Right", "step"), ("Backspace", "reset"), ("- / =", "slower / faster"),
            ("double-click", "select body"), ("Ctrl+right-drag", "push it"), ("H", "hide this"))
MAX_PUSH_N = 600.0   # a drag is a shove, not a launch: the spring force is clipped to this


class Controls:
    """Queue of commands from keys and drags; the viewer node sends them from its own thread."""

    def __init__(self, sim: str = "sim", realtime_factor: float = 1.0, push_period: float = 0.1) -> None:
        self.sim = sim
        self.factor = float(realtime_factor)
        self.push_period = float(push_period)
        self.help = True
        self._queue: deque[tuple[str, str, dict[str, Any]]] = deque()
        self._lock = threading.Lock()
        self._next_push = 0.0
        self._selected = -1  # the body MuJoCo's viewer has selected (pert.select), as last seen
        self.selections: deque[str] = deque(maxlen=16)  # names of newly selected bodies, for the node's log
        self.counts = {"keys": 0, "pushes": 0, "commands": 0, "help_toggles": 0, "selections": 0}

    # -- keys (viewer's UI thread) -----------------------------------------------------------------
    def on_key(self, key: int) -> None:
        self.counts["keys"] += 1
        if key == KEY_SPACE:
            self._command("toggle_pause")
        elif key == KEY_RIGHT:
            self._command("step", ticks=1)
        elif key == KEY_BACKSPACE:
            self._command("reset")
        elif key in (KEY_MINUS, KEY_EQUAL):
            i = min(range(len(SPEEDS)), key=lambda k: abs(SPEEDS[k] - self.factor))
            i = max(0, i - 1) if key == KEY_MINUS else min(len(SPEEDS) - 1, i + 1)
            self.factor = SPEEDS[i]
            self._command("speed", realtime_factor=self.factor)
        elif key == KEY_H:
            self.help = not self.help
            self.counts["help_toggles"] += 1

    def _command(self, name: str, **args: Any) -> None:
        with self._lock:
            self._queue.append(("commands", "ControllerCommand",
                                {"target": self.sim, "op": "command", "name": name, "args": args}))

    # -- drags (viewer's drawing thread, after a sync) ---------------------------------------------------
    def perturb(self, model: Any, data: Any, scratch: Any, pert: Any, now: float, paused: bool = False) -> None:
        """While a body is dragged (`pert.active` with translation), queue a push of MuJoCo's perturbation
        force on it every `push_period` wall seconds. Not while the sim is paused: the pushes would pile up
        and all act at once on the resume."""
        import mujoco

        select = int(pert.select)
        if select != self._selected:
            # a person sees what they picked: the node logs each new selection (a double-click on empty
            # space clears it, select 0, which is not logged)
            self._selected = select
            if 0 < select < model.nbody:
                with self._lock:
                    self.selections.append(model.body(select).name)
                    self.counts["selections"] += 1
        if paused or not (int(pert.active) & int(mujoco.mjtPertBit.mjPERT_TRANSLATE)) or select <= 0:
            return
        if now < self._next_push:
            return
        self._next_push = now + self.push_period
        scratch.qpos[:] = data.qpos
        mujoco.mj_kinematics(model, scratch)
        mujoco.mj_comPos(model, scratch)
        scratch.xfrc_applied[:] = 0.0
        mujoco.mjv_applyPerturbForce(model, scratch, pert)
        body = int(pert.select)
        force = np.array(scratch.xfrc_applied[body, :3], dtype=float)
        n = float(np.linalg.norm(force))
        if not n > 1e-6:
            return
        if n > MAX_PUSH_N:
            force *= MAX_PUSH_N / n
        name = model.body(body).name
        with self._lock:
            self._queue.append(("physics", "PhysicsCommand", {
                "op": "push", "body": name,
                "args": {"force": [round(float(f), 3) for f in force], "duration": self.push_period}}))
            self.counts["pushes"] += 1

    # -- the node's thread ---------------------------------------------------------------------------
    def take(self) -> list[tuple[str, str, dict[str, Any]]]:
        with self._lock:
            out = list(self._queue)
            self._queue.clear()
        self.counts["commands"] += len(out)
        return out
