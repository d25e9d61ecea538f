"""Sensors the sequencer evaluates on each `State` (declared in a sequence file's `sensors:` section).

Kinds and their parameters (lengths in m, forces in N, speeds in m/s):

- `height_below` / `height_above`: body, and height or fraction (of the standing height); hysteresis (0.01)
- `com_velocity`: axis (forward | left | up | x | y | z | speed), and above and/or below
- `region`: body, lo: [x, y, z], hi: [x, y, z] (world frame)
- `foot_loaded`: body, force (default 100): normal force on the body from anything not the character
- `contact`: a, b, min_force (default 0): summed normal force between the two bodies
- `near`: a, b, distance: the bodies' origins closer than this
- `sim`: written `from: sim`: the simulation's own sensor of that name (its `sensor` events)

A sensor's value is (active, number); transitions fire when it becomes active, or while it is (`level`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from gambol.vec import norm

from .view import StateView

KINDS = ("height_below", "height_above", "com_velocity", "region", "foot_loaded", "contact", "near", "sim")
AXES = ("forward", "left", "up", "x", "y", "z", "speed")

# parameter name -> (required?, kind of value) per sensor kind; `body`-like values are checked as bodies
PARAMS: dict[str, dict[str, tuple[bool, str]]] = {
    "height_below": {"body": (True, "body"), "height": (False, "number"), "fraction": (False, "number"),
                     "hysteresis": (False, "number")},
    "height_above": {"body": (True, "body"), "height": (False, "number"), "fraction": (False, "number"),
                     "hysteresis": (False, "number")},
    "com_velocity": {"axis": (False, "axis"), "above": (False, "number"), "below": (False, "number")},
    "region": {"body": (True, "body"), "lo": (True, "vec3"), "hi": (True, "vec3")},
    "foot_loaded": {"body": (True, "body"), "force": (False, "number")},
    "contact": {"a": (True, "body"), "b": (True, "body"), "min_force": (False, "number")},
    "near": {"a": (True, "body"), "b": (True, "body"), "distance": (True, "number")},
    "sim": {"event": (False, "str")},
}


def evaluate(kind: str, p: dict[str, Any], view: StateView, was_active: bool, standing_height: float
             ) -> tuple[bool, float]:
    """(active, value) of one sequencer-side sensor on this tick's state."""
    if kind in ("height_below", "height_above"):
        z = float(view.pos(p["body"])[2])
        h = float(p["height"]) if "height" in p else float(p["fraction"]) * standing_height
        hyst = float(p.get("hysteresis", 0.01))
        if kind == "height_below":
            return (z < h + hyst if was_active else z < h), z
        return (z > h - hyst if was_active else z > h), z
    if kind == "com_velocity":
        v = view.along(view.com_vel, p.get("axis", "forward"))
        on = True
        if "above" in p:
            on = on and v > float(p["above"])
        if "below" in p:
            on = on and v < float(p["below"])
        return on, v
    if kind == "region":
        pos = view.pos(p["body"])
        inside = bool(np.all(pos >= p["lo"]) and np.all(pos <= p["hi"]))
        return inside, float(pos[2])
    if kind == "foot_loaded":
        f = view.load_on(p["body"])
        return f >= float(p.get("force", 100.0)), f
    if kind == "contact":
        f = view.contact_force(p["a"], p["b"])
        touching = view.touching(p["a"], p["b"])
        return touching and f >= float(p.get("min_force", 0.0)), f
    if kind == "near":
        dist = norm(view.pos(p["a"]) - view.pos(p["b"]))
        return dist < float(p["distance"]), dist
    raise ValueError(f"sensor kind {kind!r} is not evaluated by the sequencer")
