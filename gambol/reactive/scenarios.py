"""Set-ups for tests, the push bench and the docs: a character lying prone or supine, push directions.

`lay_down` touches the World's model directly, so it lives with the World (gambol.sim.scenarios); the
controllers never call MuJoCo.
"""

from __future__ import annotations

import math

from gambol.sim.scenarios import lay_down

__all__ = ["DIRECTIONS", "lay_down", "push_spec"]

# the 8 horizontal push directions of `gambol bench push`, as names and unit vectors (world frame)
DIRECTIONS: dict[str, tuple[float, float]] = {
    "+x": (1.0, 0.0), "+x+y": (math.sqrt(0.5), math.sqrt(0.5)), "+y": (0.0, 1.0),
    "-x+y": (-math.sqrt(0.5), math.sqrt(0.5)), "-x": (-1.0, 0.0), "-x-y": (-math.sqrt(0.5), -math.sqrt(0.5)),
    "-y": (0.0, -1.0), "+x-y": (math.sqrt(0.5), -math.sqrt(0.5)),
}


def push_spec(direction: str, force: float, t: float = 2.0, duration: float = 0.2, body: str = "Torso") -> dict:
    """One entry of the sim's `pushes` param."""
    dx, dy = DIRECTIONS[direction]
    return {"t": t, "body": body, "force": [force * dx, force * dy, 0.0], "duration": duration}
