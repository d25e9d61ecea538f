"""Set-ups that touch a World's model directly (test fixtures and benches, not controllers)."""

from __future__ import annotations

import math

import mujoco
import numpy as np


def lay_down(world, how: str, settle_ticks: int = 100) -> None:
    """Put the character on the floor, `prone` (face down), `supine` (face up), `side` (on its right side) or
    `side_left` (on its left side), and let it settle with the held pose (the lower layers' hold).
    Deterministic: the same world gives the same lying state."""
    if how not in ("prone", "supine", "side", "side_left"):
        raise ValueError(f"lay_down: how must be prone, supine, side or side_left, not {how!r}")
    m, d = world.model, world.data
    qadr = world._root_free_qadr
    if qadr is None:
        raise ValueError("lay_down needs a character with a free root joint")
    d.qpos[qadr:qadr + 3] = [0.0, 0.0, 0.5]
    if how in ("side", "side_left"):    # about +x (side: the left side up, lying on the right) or -x
        sign = 1.0 if how == "side" else -1.0
        d.qpos[qadr + 3:qadr + 7] = [math.cos(math.pi / 4), sign * math.sin(math.pi / 4), 0.0, 0.0]
    else:
        angle = math.pi / 2 if how == "prone" else -math.pi / 2     # about +y: forward axis down (prone) or up
        d.qpos[qadr + 3:qadr + 7] = [math.cos(angle / 2), 0.0, math.sin(angle / 2), 0.0]
    d.qvel[:] = 0.0
    mujoco.mj_kinematics(m, d)
    # lowest point of the character's collision geoms -> on the floor
    char = np.nonzero(world._char_mask[m.geom_bodyid])[0]
    low = min(float(d.geom_xpos[g][2]) - float(m.geom_rbound[g]) for g in char)
    d.qpos[qadr + 2] -= low - 0.01
    mujoco.mj_forward(m, d)
    for _ in range(settle_ticks):
        world.tick()
