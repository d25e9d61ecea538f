"""The balance controller's ankle strategy for any humanoid its character file maps by role.

The full balance law (gambol.reactive.balance with legs.py) solves the gambol humanoid's legs analytically,
which only fits that joint layout. For any other character whose file maps the leg roles (gambol.sim.roles)
the balance controller runs this instead: COM feedback on the stand targets, read and written through the
roles and their signs (FIELD-NOTES: theta_d = theta_d0 + cd*d + cv*v stood indefinitely and took 100-150 N
pushes on a 70 kg humanoid). Per tick, with d and v the COM offset from its standing set-point and the COM
velocity in the heading frame (x forward, y left):

    c = clip(kp * d + kd * v, +-max)             (rad, per axis)
    ankle_flexion   = q0 - c_x                   (COM ahead: push the toes down)
    hip_flexion     = q0 + hip_share * c_x       (and bend at the hips toward the fall)
    hip_abduction   = q0 +- c_y                  (COM to the left: the left leg pushes out, the right comes in)
    ankle_inversion = q0 -+ ankle_roll * c_y

q0 are the applied targets of those joints at the first State (the pose it stands in); the set-point is the
COM offset from the middle of the feet at that moment. No stepping: a push too big for it is lost balance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from gambol.sim.roles import Roles
from gambol.vec import norm

from .stateview import StateView

SIDES = ("right", "left")
LEG_ROLES = ("hip_flexion", "hip_abduction", "knee_flexion", "ankle_flexion")


def required_roles() -> list[str]:
    """The roles the ankle strategy needs (checked at configure)."""
    out = ["bodies.pelvis", "bodies.right_foot", "bodies.left_foot"]
    out += [f"chains.{s}_leg.{r}" for s in SIDES for r in LEG_ROLES]
    return out


@dataclass
class AnkleStrategy:
    roles: Roles
    pelvis: str
    kp: float
    kd: float
    max_rad: float
    hip_share: float
    ankle_roll: float
    lost_tilt_deg: float
    lost_height: float
    q0: dict[str, float] = field(default_factory=dict)
    offset0: np.ndarray = field(default_factory=lambda: np.zeros(2))
    pelvis0: float = 0.0
    feet: tuple[str, str] = ("", "")

    def __post_init__(self) -> None:
        self.feet = (self.roles.body("right_foot"), self.roles.body("left_foot"))
        self.joints: dict[str, dict[str, tuple[str, float]]] = {
            s: {r: self.roles.joint(f"{s}_leg", r) for r in LEG_ROLES} for s in SIDES}
        for s in SIDES:
            if "ankle_inversion" in self.roles.chains.get(f"{s}_leg", {}):
                self.joints[s]["ankle_inversion"] = self.roles.joint(f"{s}_leg", "ankle_inversion")

    def joint_names(self) -> list[str]:
        return [j for s in SIDES for j, _ in self.joints[s].values()]

    def heading(self, view: StateView) -> tuple[np.ndarray, np.ndarray]:
        f = view.rot(self.pelvis) @ self.roles.forward_axis()
        f = np.array([f[0], f[1]])
        n = norm(f)
        f = f / n if n > 1e-9 else np.array([1.0, 0.0])
        return f, np.array([-f[1], f[0]])

    def errors(self, view: StateView) -> tuple[np.ndarray, np.ndarray]:
        fwd, left = self.heading(view)
        mid = 0.5 * (view.pos(self.feet[0])[:2] + view.pos(self.feet[1])[:2])
        off = view.com[:2] - mid
        vel = view.com_vel[:2]
        return np.array([off @ fwd, off @ left]), np.array([vel @ fwd, vel @ left])

    def start(self, view: StateView) -> None:
        """Take the stand targets and the COM set-point from the first State."""
        target = view.raw.get("target")
        target = np.asarray(target if target is not None else (), dtype=float)
        for j in self.joint_names():
            i = view.joint_names.index(j)
            self.q0[j] = float(target[i]) if len(target) > i else view.joint(j)
        self.offset0 = self.errors(view)[0]
        self.pelvis0 = float(view.pos(self.pelvis)[2])

    def tilt(self, view: StateView) -> float:
        """Angle (rad) between the pelvis's `up` role axis and the world vertical."""
        up = view.rot(self.pelvis) @ self.roles.up_axis()
        return math.acos(max(-1.0, min(1.0, float(up[2]))))

    def lost_reason(self, view: StateView) -> str:
        tilt = math.degrees(self.tilt(view))
        if tilt > self.lost_tilt_deg:
            return f"pelvis tilt {tilt:.0f} deg"
        z = float(view.pos(self.pelvis)[2])
        if z < self.lost_height * self.pelvis0:
            return f"pelvis height {z:.2f} m"
        return ""

    def targets(self, view: StateView) -> dict[str, float]:
        if not self.q0:
            self.start(view)
        d, v = self.errors(view)
        c = np.clip(self.kp * (d - self.offset0) + self.kd * v, -self.max_rad, self.max_rad)
        q: dict[str, float] = {}
        for side in SIDES:
            lat = 1.0 if side == "left" else -1.0
            for role, (joint, sign) in self.joints[side].items():
                if role == "ankle_flexion":
                    delta = -c[0]
                elif role == "hip_flexion":
                    delta = self.hip_share * c[0]
                elif role == "hip_abduction":
                    delta = lat * c[1]
                elif role == "ankle_inversion":
                    delta = -lat * self.ankle_roll * c[1]
                else:
                    delta = 0.0
                q[joint] = self.q0[joint] + sign * delta
        return q
