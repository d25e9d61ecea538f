"""Cheap per-tick accessors over a decoded `State` (or ``World.state()``): bodies, COM, contacts, root frame.

Index maps are cached across ticks and rebuilt only when the name lists change; everything else is
computed on first use within the tick, so a state that checks nothing costs nothing.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gambol.vec import mean_rows, norm

from .catalog import ANY_BODY, ANY_CHARACTER, GROUND_NAMES


class Names:
    """name -> index for the body and joint lists of State, rebuilt when the lists change."""

    def __init__(self) -> None:
        self.bodies: list[str] = []
        self.body_index: dict[str, int] = {}
        self.joints: list[str] = []
        self.joint_index: dict[str, int] = {}
        self.character: set[str] = set()

    def update(self, state: dict[str, Any], character_bodies: list[str]) -> None:
        # each decoded State brings new lists with the same names: compared in place, not copied first
        bodies = state["body_names"]
        if bodies is not self.bodies and (bodies if type(bodies) is list else list(bodies)) != self.bodies:
            self.bodies = list(bodies)
            self.body_index = {n: i for i, n in enumerate(self.bodies)}
        joints = state["joint_names"]
        if joints is not self.joints and (joints if type(joints) is list else list(joints)) != self.joints:
            self.joints = list(joints)
            self.joint_index = {n: i for i, n in enumerate(self.joints)}
        if not self.character:
            self.character = set(character_bodies)


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    # plain floats: the same IEEE double products and sums as numpy's scalars, without their per-op cost
    w, x, y, z = q.tolist() if type(q) is np.ndarray else q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


class StateView:
    def __init__(self, state: dict[str, Any], names: Names, root: str) -> None:
        self.state = state
        self.names = names
        self.root = root
        self.time = float(state["time"])
        self._pos: np.ndarray | None = None
        self._quat: np.ndarray | None = None
        self._frame: tuple[np.ndarray, np.ndarray, float, float] | None = None
        self._pairs: list[tuple[str, str, float]] | None = None
        self._q: np.ndarray | None = None

    # -- bodies ------------------------------------------------------------------------------------
    def pos(self, body: str) -> np.ndarray:
        if self._pos is None:
            self._pos = np.asarray(self.state["body_pos"], dtype=float).reshape(-1, 3)
        return self._pos[self.names.body_index[body]]

    def quat(self, body: str) -> np.ndarray:
        if self._quat is None:
            self._quat = np.asarray(self.state["body_quat"], dtype=float).reshape(-1, 4)
        return self._quat[self.names.body_index[body]]

    def mean_pos(self, bodies: tuple[str, ...]) -> np.ndarray:
        if len(bodies) == 1:
            return self.pos(bodies[0])
        return mean_rows([self.pos(b) for b in bodies])

    @property
    def com(self) -> np.ndarray:
        return np.asarray(self.state["com"], dtype=float)

    @property
    def com_vel(self) -> np.ndarray:
        return np.asarray(self.state["com_vel"], dtype=float)

    def root_height(self) -> float:
        return float(self.pos(self.root)[2])

    # -- the root's heading frame --------------------------------------------------------------------
    def frame(self) -> tuple[np.ndarray, np.ndarray, float, float]:
        """(forward, left) horizontal unit vectors of the root's heading, its forward pitch (rad, + leans
        forward, about `left`) and the pitch rate (rad/s)."""
        if self._frame is None:
            rot = _quat_to_mat(self.quat(self.root))
            fwd = rot[:, 0].copy()
            fwd[2] = 0.0
            n = norm(fwd)
            if n < 1e-6:                    # lying flat: heading from the up axis instead
                fwd = rot[:, 2].copy()
                fwd[2] = 0.0
                n = norm(fwd) or 1.0
            fwd /= n
            left = np.array([-fwd[1], fwd[0], 0.0])
            up = rot[:, 2]
            # forward lean: the root's up axis tipped toward `forward`, measured about `left`
            pitch = math.atan2(float(up @ fwd), float(up[2]))
            rv = self.state.get("root_vel")
            rate = float(np.asarray(rv, dtype=float)[3:6] @ left) if rv is not None and len(rv) >= 6 else 0.0
            self._frame = (fwd, left, pitch, rate)
        return self._frame

    def attitude(self) -> tuple[float, float, float, float]:
        """(roll, roll rate, yaw, yaw rate) of the root, rad and rad/s: roll about the heading's forward axis
        (+ tilts the left side up), yaw the heading in the world (+ turns left, 0 = facing +x)."""
        fwd, left, _pitch, _rate = self.frame()
        up = _quat_to_mat(self.quat(self.root))[:, 2]
        roll = math.atan2(-float(up @ left), float(up[2]))
        rv = self.state.get("root_vel")
        w = np.asarray(rv, dtype=float)[3:6] if rv is not None and len(rv) >= 6 else np.zeros(3)
        return roll, float(w @ fwd), math.atan2(float(fwd[1]), float(fwd[0])), float(w[2])

    def along(self, vec: np.ndarray, axis: str) -> float:
        if axis in ("x", "y", "z"):
            return float(vec["xyz".index(axis)])
        if axis == "speed":
            return norm(vec[:2])
        fwd, left, _, _ = self.frame()
        if axis == "forward":
            return float(vec @ fwd)
        if axis == "left":
            return float(vec @ left)
        if axis == "up":
            return float(vec[2])
        raise ValueError(f"unknown axis {axis!r}")

    # -- joints --------------------------------------------------------------------------------------
    def q(self, joint: str) -> float:
        if self._q is None:
            self._q = np.asarray(self.state["q"], dtype=float)
        return float(self._q[self.names.joint_index[joint]])

    # -- contacts ------------------------------------------------------------------------------------
    def _contact_pairs(self) -> list[tuple[str, str, float]]:
        if self._pairs is None:
            self._pairs = [(c["a"], c["b"], float(c["force"])) for c in self.state.get("contacts") or ()]
        return self._pairs

    def _matches(self, want: str, body: str) -> bool:
        if want == ANY_BODY:
            return True
        if want in GROUND_NAMES:
            return body == "world"
        if want in ANY_CHARACTER:
            return body in self.names.character
        return want == body

    def contact_force(self, a: str, b: str) -> float:
        """Summed normal force (N) of the contacts between bodies matching a and b (0: none)."""
        total = 0.0
        for x, y, f in self._contact_pairs():
            if (self._matches(a, x) and self._matches(b, y)) or (self._matches(a, y) and self._matches(b, x)):
                total += f
        return total

    def load_on(self, body: str) -> float:
        """Summed normal force on a body from everything that is not the character."""
        total = 0.0
        char = self.names.character
        for x, y, f in self._contact_pairs():
            if x == body and y not in char or y == body and x not in char:
                total += f
        return total

    def touching(self, a: str, b: str) -> bool:
        for x, y, _f in self._contact_pairs():
            if (self._matches(a, x) and self._matches(b, y)) or (self._matches(a, y) and self._matches(b, x)):
                return True
        return False
