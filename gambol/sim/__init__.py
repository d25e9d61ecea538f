"""gambol's physics engine: `World` (scene + character + layered PD pose control), poses, IK.

Imported lazily so `import gambol.sim.poses` (say) does not pay for the whole engine.
"""

from __future__ import annotations

from typing import Any

__all__ = ["World", "LAYERS", "PoseLibrary", "Pose", "solve_ik"]


def __getattr__(name: str) -> Any:
    if name in ("World", "LAYERS"):
        from . import world
        return getattr(world, name)
    if name in ("PoseLibrary", "Pose"):
        from . import poses
        return getattr(poses, name)
    if name == "solve_ik":
        from .ik import solve_ik
        return solve_ik
    raise AttributeError(name)
