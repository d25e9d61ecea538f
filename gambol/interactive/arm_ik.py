"""The director's moving hand targets, solved on the shared model mirror (gambol.scripting.mirror).

A target follows the stick in the character's frontal plane (stick right = world -y, the character's
right, since it faces +x; stick up = +z); the arm chain is re-solved from the current pose every
`ik_period` s, with the gravity torque of the solved arm as feed-forward so PD does not sag below it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


class ArmIK:
    """Moving IK target for one hand (the director's per-hand state)."""

    def __init__(self, hand: str, effector: str, site: str, chain: list[str], start: np.ndarray) -> None:
        self.hand, self.effector, self.site, self.chain = hand, effector, site, chain
        self.start = start.copy()
        self.target = start.copy()
        self.velocity = np.zeros(3)
        self.last_move_t = -math.inf
        self.hold_until = -math.inf
        self.next_solve = -math.inf
        self.moved = 0.0
        self.error = float("nan")
        self.measured = start.copy()
        self.announced = False


class IKMirror:
    """The model mirror of the sim's scene and character, built on the first IK use (never stepped)."""

    def __init__(self, scene: str, character: str) -> None:
        self.scene, self.character = scene, character
        self._mirror: Any = None

    @property
    def mirror(self) -> Any:
        if self._mirror is None:
            from gambol.scripting.mirror import ModelMirror

            self._mirror = ModelMirror(self.scene, self.character)
        return self._mirror

    def _site_pos(self, state: dict[str, Any], site: str) -> np.ndarray:
        """Where the effector (a site, or a body: character files may name either) is in the posed mirror."""
        return np.array(self.mirror.position(state, site), dtype=float)

    def new_arm(self, hand: str, effector: str, state: dict[str, Any]) -> ArmIK:
        site, chain = self.mirror.world.effector(effector)
        return ArmIK(hand, effector, site, list(chain), self._site_pos(state, site))

    def solve(self, arm: ArmIK, state: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
        """(chain angles, gravity feed-forward torques) reaching ``arm.target`` from the state's pose; also
        notes where the simulated hand is now (``arm.measured``) and the IK's own error (``arm.error``)."""
        m = self.mirror
        arm.measured = self._site_pos(state, arm.site)  # where the simulated hand is now
        sol = m.solve_ik(state, arm.effector, arm.target, chain=arm.chain, iterations=30, tol=1e-3)
        q = np.array([sol.angles[j] for j in arm.chain])
        tau = m.gravity_torques(state, arm.chain, angles=dict(zip(arm.chain, q, strict=True)))
        arm.error = float(sol.error)
        return q, tau
