"""Expert helpers that animators (and the script host) call without knowing how they work (paper section 5).

Each helper reads a :class:`~gambol.reactive.stateview.StateView` (or a State dict) and returns joint
targets in radians as ``{joint: angle}``; they never touch MuJoCo, so a script, a reactive controller and the
C++ port all get the same numbers.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gambol.vec import norm

from .geometry import clamp, rot2, yaw_of
from .stateview import StateView


def _view(state: StateView | dict[str, Any]) -> StateView:
    return state if isinstance(state, StateView) else StateView(state)


def heading_direction(state: StateView | dict[str, Any], direction_xy, pelvis: str = "Pelvis") -> np.ndarray:
    """A world-frame horizontal direction expressed in the character's heading frame (unit, x forward, y left)."""
    view = _view(state)
    d = rot2(yaw_of(view.rot(pelvis))).T @ np.asarray(direction_xy, dtype=float)[:2]
    n = norm(d)
    return d / n if n > 1e-9 else np.array([1.0, 0.0])


def fall_direction(state: StateView | dict[str, Any], pelvis: str = "Pelvis") -> np.ndarray:
    """Where the character is falling, as a unit vector in its heading frame: the horizontal COM velocity,
    or, when it is nearly still, the horizontal offset of the COM from the middle of the support."""
    view = _view(state)
    v = view.com_vel[:2]
    if norm(v) > 0.15:
        return heading_direction(view, v, pelvis)
    if len(view.support):
        return heading_direction(view, view.com[:2] - view.support.mean(axis=0), pelvis)
    return heading_direction(view, view.com[:2] - view.pos(pelvis)[:2] + 1e-6, pelvis)


def orient_upper_body(state: StateView | dict[str, Any], direction_xy=None, *, toward_ground: bool = False,
                      waist_deg: float = 25.0, neck_deg: float = 35.0, feedback: float = 0.5,
                      pelvis: str = "Pelvis", torso: str = "Torso",
                      joints: tuple[str, str, str, str] = ("waist_y", "waist_x", "neck_y", "neck_x")
                      ) -> dict[str, float]:
    """Turn the upper body toward or away from the ground while falling.

    ``direction_xy``: the fall direction (world frame, default: :func:`fall_direction`). Away from the ground
    (the protective default) the chest leans against the fall and the head is flexed away from the ground:
    chin tucked in a backward fall, head lifted in a forward fall, tilted to the other side in a sideways
    fall. ``toward_ground=True`` does the opposite (e.g. to roll over a shoulder). ``feedback`` adds the
    torso's own lean toward the fall to the waist lean (gain 1 + feedback * lean in rad, at most 2), so the
    helper works harder the more the torso has already turned toward the ground.
    Returns {waist_y, waist_x, neck_y, neck_x: rad}, within
    the humanoid's joint ranges (waist_y -30..90, waist_x -35..35, neck_y -45..60, neck_x -40..40 deg).

    Sign conventions (humanoid.xml): waist_y/neck_y + bend forward; waist_x/neck_x + lean/tilt left.
    """
    view = _view(state)
    d = fall_direction(view, pelvis) if direction_xy is None else heading_direction(view, direction_xy, pelvis)
    sign = 1.0 if toward_ground else -1.0
    # how far the torso already leans toward the fall (heading frame), used as feedback
    R_t = view.rot(torso)
    up = rot2(yaw_of(view.rot(pelvis))).T @ R_t[:2, 2]
    lean_toward = float(up @ d)                      # sin of the torso lean in the fall direction
    gain = min(2.0, 1.0 + feedback * max(0.0, math.asin(clamp(lean_toward, -1.0, 1.0))))
    w = math.radians(waist_deg) * gain
    n = math.radians(neck_deg)
    jy, jx, ny, nx = joints
    return {
        jy: clamp(sign * w * d[0], math.radians(-30), math.radians(90)),
        jx: clamp(sign * w * d[1], math.radians(-35), math.radians(35)),
        ny: clamp(sign * n * d[0], math.radians(-45), math.radians(60)),
        nx: clamp(sign * n * d[1], math.radians(-40), math.radians(40)),
    }
