"""Set-ups for tests, the push bench and the docs: a character lying prone or supine, push directions.

`lay_down` touches the World's model directly, so it lives with the World (gambol.sim.scenarios); the
controllers never call MuJoCo.
"""

from __future__ import annotations

import math

from gambol.sim.scenarios import lay_down

__all__ = ["DIRECTIONS", "TURNED_DIRECTIONS", "lay_down", "push_spec"]

# the 8 horizontal push directions of `gambol bench push`, as names and unit vectors (world frame)
DIRECTIONS: dict[str, tuple[float, float]] = {
    "+x": (1.0, 0.0), "+x+y": (math.sqrt(0.5), math.sqrt(0.5)), "+y": (0.0, 1.0),
    "-x+y": (-math.sqrt(0.5), math.sqrt(0.5)), "-x": (-1.0, 0.0), "-x-y": (-math.sqrt(0.5), -math.sqrt(0.5)),
    "-y": (0.0, -1.0), "+x-y": (math.sqrt(0.5), -math.sqrt(0.5)),
}


# held out: the 8 directions turned by 22.5 deg, which no choice of the balance params looked at (named by
# their angle from +x towards +y; `gambol bench push --turned`)
TURNED_DIRECTIONS: dict[str, tuple[float, float]] = {
    f"{a:g}": (math.cos(math.radians(a)), math.sin(math.radians(a))) for a in (22.5 + 45.0 * i for i in range(8))}


def push_spec(direction: str, force: float, t: float = 2.0, duration: float = 0.2, body: str = "Torso") -> dict:
    """One entry of the sim's `pushes` param (``direction``: a name in DIRECTIONS or TURNED_DIRECTIONS)."""
    dx, dy = DIRECTIONS[direction] if direction in DIRECTIONS else TURNED_DIRECTIONS[direction]
    return {"t": t, "body": body, "force": [force * dx, force * dy, 0.0], "duration": duration}
