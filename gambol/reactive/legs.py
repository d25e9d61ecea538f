"""Analytic leg kinematics of the gambol humanoid (pure numpy, no MuJoCo).

Joint axes, from humanoid.xml (the same sign means the same anatomical motion on both sides):
  hip_y   axis (0,-1,0)            + flexion (thigh forward)
  hip_x   axis (-1,0,0) right, (1,0,0) left   + abduction (leg out sideways)
  hip_z   axis (0,0,-1) right, (0,0,1) left   + outward rotation (kept at 0 by the controllers)
  knee    axis (0,1,0)             + flexion
  ankle_y axis (0,-1,0)            + dorsiflexion (toes up)
  ankle_x axis (1,0,0) right, (-1,0,0) left   + inversion
Rotations of the joints of one body compose in order (outermost first): R_hip = Ry(-hy) Rx(sx*hx) Rz(sz*hz)
with sx = sz = -1 for the right leg, +1 for the left; R_knee = Ry(kn); R_ankle = Ry(-ay) Rx(sa*ax) with
sa = +1 right, -1 left. Segment offsets point straight down their parent's -z (true for this character);
their lengths and the hip offsets are measured once from a State (`LegModel.from_state`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gambol.sim.roles import Roles
from gambol.vec import norm

from .geometry import rot_x, rot_y, rot_z
from .stateview import StateView

# the leg roles the analytic model needs (gambol.sim.roles), in LegNames order
FULL_LEG_ROLES = ("hip_flexion", "hip_abduction", "hip_rotation", "knee_flexion", "ankle_flexion", "ankle_inversion")


@dataclass(frozen=True)
class LegNames:
    side: str                   # "right" | "left"
    thigh: str
    shin: str
    foot: str
    hip_y: str
    hip_x: str
    hip_z: str
    knee: str
    ankle_y: str
    ankle_x: str

    @property
    def joints(self) -> tuple[str, ...]:
        return (self.hip_y, self.hip_x, self.hip_z, self.knee, self.ankle_y, self.ankle_x)

    @classmethod
    def from_roles(cls, roles: Roles, side: str) -> LegNames:
        """The leg of one side by role (character.yaml `roles:`): bodies thigh, shin, foot and the joints of
        the full balance law (their signs must be + : this model's equations are the gambol humanoid's)."""
        j = {r: roles.joint(f"{side}_leg", r)[0] for r in FULL_LEG_ROLES}
        return cls(side, roles.body(f"{side}_thigh"), roles.body(f"{side}_shin"), roles.body(f"{side}_foot"),
                   j["hip_flexion"], j["hip_abduction"], j["hip_rotation"], j["knee_flexion"], j["ankle_flexion"],
                   j["ankle_inversion"])

    @classmethod
    def humanoid(cls, side: str) -> LegNames:
        cap = side.capitalize()
        return cls(side, f"{cap}Thigh", f"{cap}Shin", f"{cap}Foot", f"{side}_hip_y", f"{side}_hip_x",
                   f"{side}_hip_z", f"{side}_knee", f"{side}_ankle_y", f"{side}_ankle_x")


@dataclass
class LegModel:
    names: LegNames
    hip: np.ndarray            # hip joint centre in the pelvis frame (m)
    l1: float                  # hip -> knee (m)
    l2: float                  # knee -> ankle (m)

    @property
    def sx(self) -> float:
        return -1.0 if self.names.side == "right" else 1.0

    @classmethod
    def from_state(cls, view: StateView, names: LegNames, pelvis: str) -> LegModel:
        Rp = view.rot(pelvis)
        hip = Rp.T @ (view.pos(names.thigh) - view.pos(pelvis))
        l1 = norm(view.pos(names.shin) - view.pos(names.thigh))
        l2 = norm(view.pos(names.foot) - view.pos(names.shin))
        return cls(names, hip, l1, l2)

    # -- forward ------------------------------------------------------------------------------------
    def hip_rot(self, hy: float, hx: float, hz: float = 0.0) -> np.ndarray:
        s = self.sx
        return rot_y(-hy) @ rot_x(s * hx) @ rot_z(s * hz)

    def ankle_in_pelvis(self, hy: float, hx: float, hz: float, kn: float) -> np.ndarray:
        """Ankle (foot body origin) in the pelvis frame for the given joint angles."""
        Rh = self.hip_rot(hy, hx, hz)
        return self.hip + Rh @ (np.array([0.0, 0.0, -self.l1]) + rot_y(kn) @ np.array([0.0, 0.0, -self.l2]))

    def foot_rot(self, hy: float, hx: float, hz: float, kn: float, ay: float, ax: float) -> np.ndarray:
        """Foot orientation in the pelvis frame."""
        sa = -self.sx
        return self.hip_rot(hy, hx, hz) @ rot_y(kn) @ rot_y(-ay) @ rot_x(sa * ax)

    # -- inverse ------------------------------------------------------------------------------------
    def solve(self, ankle_pelvis: np.ndarray, max_extension: float = 0.995, min_length: float = 0.35
              ) -> tuple[float, float, float]:
        """(hip_y, hip_x, knee) that put the ankle at `ankle_pelvis` (pelvis frame), hip_z = 0.

        The hip-ankle distance is clamped to [min_length, max_extension*(l1+l2)] so the knee never locks."""
        d = np.asarray(ankle_pelvis, dtype=float) - self.hip
        length = norm(d)
        lo = max(min_length, abs(self.l1 - self.l2) + 1e-3)
        hi = max_extension * (self.l1 + self.l2)
        target = min(max(length, lo), hi)
        if length < 1e-9:
            d = np.array([0.0, 0.0, -target])
        else:
            d = d * (target / length)
        ck = (target * target - self.l1 ** 2 - self.l2 ** 2) / (2.0 * self.l1 * self.l2)
        kn = math.acos(max(-1.0, min(1.0, ck)))
        reach = self.l1 + self.l2 * math.cos(kn)          # -v_z: hip->ankle height in the thigh plane
        vx = -self.l2 * math.sin(kn)
        sb = max(-1.0, min(1.0, d[1] / reach))
        b = math.asin(sb)
        cb = math.cos(b)
        a = math.atan2(d[0], d[2]) - math.atan2(vx, -cb * reach)
        a = (a + math.pi) % (2.0 * math.pi) - math.pi
        return -a, self.sx * b, kn

    def flat_ankle(self, R_pelvis_world: np.ndarray, hy: float, hx: float, hz: float, kn: float,
                   normal_world: np.ndarray | None = None) -> tuple[float, float]:
        """(ankle_y, ankle_x) that make the sole normal (foot z) point along `normal_world` (default up)."""
        n_w = np.array([0.0, 0.0, 1.0]) if normal_world is None else np.asarray(normal_world, dtype=float)
        R_shin = R_pelvis_world @ self.hip_rot(hy, hx, hz) @ rot_y(kn)
        n = R_shin.T @ n_w
        beta = -math.asin(max(-1.0, min(1.0, float(n[1]))))
        alpha = math.atan2(float(n[0]), float(n[2]))
        sa = -self.sx
        return -alpha, sa * beta
