"""Protective falling: once balance is lost, land on hands and knees instead of the head (docs/reactive.md).

Per tick while active:
  1. fall direction d (heading frame) from the COM velocity (helpers.fall_direction), latched when the fall
     is detected and then followed slowly (so the arms do not flail when the body turns on impact);
  2. a protective pose = a blend of four direction poses (forward, backward, left, right) with weights
     w_f = max(0, d_x)^2, w_b = max(0, -d_x)^2, w_l = max(0, d_y)^2, w_r = max(0, -d_y)^2 (sum 1): arms reach
     toward the fall, knees and hips bend (lower the fall height, knees land first forward);
  3. waist and neck from helpers.orient_upper_body (chest against the fall, head flexed away from the ground);
  4. targets blend in over `engage_blend` seconds (torques ramped, not stepped), at `pose_gain`;
  5. landed (pelvis below lying_height * standing_height): the last pose is held at landed_gain;
     settled (COM speed below settle_speed for settle_time, pelvis low): event `controller {what:
     fall_settled, lying: prone|supine|side}`; the chain then starts the get up.
Automatic activation: pelvis tilt > tilt_deg, or the capture point farther than cp_distance outside the
support, or the pelvis below drop_height * standing_height and falling faster than drop_speed.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from gambol.params import Param
from gambol.sim.roles import roles_of
from gambol.vec import norm

from .base import ReactiveController, Targets
from .character import by_roles, role_joint
from .geometry import GRAVITY, polygon_signed_distance, tilt_of
from .helpers import fall_direction, orient_upper_body
from .stateview import StateView

SIDES = ("right", "left")

# Degrees. Arms: shoulder_y + forward, shoulder_x + out, elbow + bend. Legs: hip_y + flex, knee + bend.
FORWARD = {"shoulder_y": 75.0, "shoulder_x": 20.0, "shoulder_z": 0.0, "elbow": 25.0,
           "hip_y": 45.0, "hip_x": 5.0, "hip_z": 0.0, "knee": 80.0, "ankle_y": 0.0, "ankle_x": 0.0}
BACKWARD = {"shoulder_y": -45.0, "shoulder_x": 35.0, "shoulder_z": 0.0, "elbow": 10.0,
            "hip_y": 80.0, "hip_x": 10.0, "hip_z": 0.0, "knee": 95.0, "ankle_y": 10.0, "ankle_x": 0.0}
# sideways: the arm on the falling side reaches out and down, the other arm crosses in front
SIDE_NEAR = {"shoulder_y": 30.0, "shoulder_x": 70.0, "shoulder_z": 0.0, "elbow": 15.0,
             "hip_y": 40.0, "hip_x": 0.0, "hip_z": 0.0, "knee": 70.0, "ankle_y": 0.0, "ankle_x": 0.0}
SIDE_FAR = {"shoulder_y": 60.0, "shoulder_x": 10.0, "shoulder_z": 0.0, "elbow": 40.0,
            "hip_y": 40.0, "hip_x": 10.0, "hip_z": 0.0, "knee": 70.0, "ankle_y": 0.0, "ankle_x": 0.0}


# Once down, the legs stretch out to this (deg): legs still tucked swing over the body and roll it backward or
# over onto the head (measured: the chain's -x and +-y falls). After a forward fall they stretch only once the
# chest is down: stretched while still on the knees they lever the body over its head (measured: the +x fall).
LYING_LEGS = {"hip_y": 5.0, "hip_x": 5.0, "hip_z": 0.0, "knee": 15.0, "ankle_y": 0.0, "ankle_x": 0.0}


def lying_side(view: StateView, torso: str = "Torso") -> str:
    """prone (chest down), supine (back down) or side, from the torso's forward axis."""
    fwd_z = float(view.rot(torso)[2, 0])
    if fwd_z < -0.5:
        return "prone"
    if fwd_z > 0.5:
        return "supine"
    return "side"


def head_up(view: StateView, torso: str = "Torso", deg: float = 45.0) -> dict[str, float]:
    """Neck targets that turn the head away from the ground, from the torso's orientation: the world's up in
    the torso frame u; neck_y = deg * u_x (prone: extension, supine: chin tucked), neck_x = deg * u_y (on the
    side: tilted away from the floor), within the humanoid's neck ranges (-45..60, -40..40 deg)."""
    u = view.rot(torso).T @ np.array([0.0, 0.0, 1.0])
    a = math.radians(deg)
    return {"neck_y": min(max(a * float(u[0]), math.radians(-45)), math.radians(60)),
            "neck_x": min(max(a * float(u[1]), math.radians(-40)), math.radians(40))}


class ProtectiveFallController(ReactiveController):
    """Arms toward the fall, knees bent, upper body and head turned away from the ground."""

    name: ClassVar[str] = "fall"
    CLAIMS: ClassVar[tuple[str, ...]] = ("*",)
    PARAMS: ClassVar[dict[str, Param]] = {
        "character": Param("str", "humanoid", "character (name or character.yaml) whose roles name the parts"),
        "pelvis": Param("str", "", "pelvis body (default: the character's `pelvis` role)"),
        "torso": Param("str", "", "upper body (default: the `torso` role)"),
        "tilt_deg": Param("float", 25.0, "automatic: pelvis tilt that means a fall (deg)", min=1.0, max=90.0),
        "cp_distance": Param("float", 0.3, "automatic: capture point this far outside the support (m)", min=0.0),
        "drop_height": Param("float", 0.8, "automatic: pelvis below this fraction of standing_height ...",
                             min=0.0, max=1.0),
        "drop_speed": Param("float", 0.6, "... and falling faster than this (m/s)", min=0.0),
        "engage_blend": Param("float", 0.15, "s over which the protective targets blend in (ramped torques)",
                              min=0.0),
        "pose_gain": Param("float", 1.0, "ks_pose of the protective pose", min=0.05),
        "turn_rate": Param("float", 2.0, "how fast the latched fall direction follows the COM (1/s)", min=0.0),
        "waist_deg": Param("float", 35.0, "orient_upper_body: chest lean against the fall (deg)"),
        "neck_deg": Param("float", 50.0, "orient_upper_body: head flexed away from the ground (deg)"),
        "landed_gain": Param("float", 0.5, "ks_pose once the pelvis is down (lying_height): relax", min=0.05),
        "landed_legs_s": Param("float", 0.1, "s over which the legs stretch out once down with the back toward the "
                               "ground (LYING_LEGS; landed on the knees they stay bent)", min=0.0),
        "landed_legs_prone_s": Param("float", 0.6, "... after a forward fall, once the chest is down", min=0.0),
        "landed_clear_m": Param("float", 1.0, "... but not while another character's body is this close to the legs "
                                "(m, horizontal; they would reach into it)", min=0.0),
        "head_up_deg": Param("float", 45.0, "once down, the neck turns the head away from the ground by up to this "
                             "(extension prone, chin tuck supine, tilt on the side)", min=0.0, max=60.0),
        "settle_speed": Param("float", 0.15, "COM speed below which the body counts as still (m/s)", min=0.0),
        "settle_time": Param("float", 0.4, "s of stillness that ends the fall", min=0.0),
        "lying_height": Param("float", 0.45, "pelvis below this fraction of standing_height counts as lying"),
    }

    def configure(self) -> None:
        # bodies and joints by role, checked now: a missing role names the character file and the role
        p = self.params
        self.roles = roles_of(p["character"])
        up = self.roles.up_axis()
        # the pelvis's up axis (character.yaml `up`): z on most characters, y on dm_cmu's root
        self._up = None if np.array_equal(up, (0.0, 0.0, 1.0)) else up
        who = f"controller {self.label!r}"
        p["pelvis"] = p["pelvis"] or self.roles.body("pelvis", who)
        p["torso"] = p["torso"] or self.roles.body("torso", who)
        # the pose tables are in the gambol humanoid's names: identity there, by role elsewhere
        self.native = all(role_joint(self.roles, n) == (n, 1.0) for n in self._table_names())
        self._lying_legs = self._legs_by_role(LYING_LEGS)
        self._leg_bodies = frozenset(self.roles.bodies[f"{s}_{part}"] for s in SIDES
                                     for part in ("thigh", "shin", "foot") if f"{s}_{part}" in self.roles.bodies)
        self.reset()

    def _legs_by_role(self, table: dict[str, float]) -> dict[str, float]:
        legs = {f"{side}_{key}": deg for side in SIDES for key, deg in table.items()}
        if self.native:
            return legs
        return {found[0]: found[1] * deg for n, deg in legs.items() if (found := role_joint(self.roles, n))}

    @staticmethod
    def _table_names() -> list[str]:
        return [f"{side}_{key}" for side in SIDES for key in FORWARD] + ["waist_y", "waist_x", "neck_y", "neck_x",
                                                                         "waist_z"]

    def reset(self) -> None:
        self.direction = np.array([1.0, 0.0])
        self.t_start = 0.0
        self.still_since: float | None = None
        self.settled = False
        self.lying = ""
        self.first_ground: dict[str, float] = {}
        self.landed: dict[str, float] | None = None
        self.stretch_t: float | None = None
        self.stretch_s = 0.1
        self.stretch_cap: float | None = None
        self.last_q: dict[str, float] = {}

    # -- detection ------------------------------------------------------------------------------------------
    def fall_reason(self, view: StateView) -> str:
        p = self.params
        pel = p["pelvis"]
        if self._up is None:
            tilt = math.degrees(tilt_of(view.rot(pel)))
        else:
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, float((view.rot(pel) @ self._up)[2])))))
        if tilt > p["tilt_deg"]:
            return f"pelvis tilt {tilt:.0f} deg"
        h = view.standing_height or 1.0
        z = float(view.pos(pel)[2])
        if z < p["drop_height"] * h and view.com_vel[2] < -p["drop_speed"]:
            return f"pelvis dropping ({z:.2f} m, {view.com_vel[2]:.2f} m/s)"
        if len(view.support) >= 3:
            omega = math.sqrt(GRAVITY / max(0.2, float(view.com[2])))
            cp = view.com[:2] + view.com_vel[:2] / omega
            out = polygon_signed_distance(view.support, cp)
            if out > p["cp_distance"]:
                return f"capture point {out:.2f} m outside the support"
        return ""

    def auto_condition(self, view: StateView) -> str | None:
        if not self.active:
            # lying still already (after its own fall, or put down): the tilt is no fall; activating would
            # settle and deactivate again at once, over and over
            return "activate" if self.fall_reason(view) and not self._lying_still(view) else None
        return "deactivate" if self.settled else None

    def _lying_still(self, view: StateView) -> bool:
        h = view.standing_height or 1.0
        return float(view.pos(self.params["pelvis"])[2]) < self.params["lying_height"] * h and \
            norm(view.com_vel) < self.params["settle_speed"]

    def on_activate(self, view: StateView | None, reason: str) -> None:
        self.reset()
        if view is not None:
            self.t_start = view.time
            self.direction = fall_direction(view, self.params["pelvis"])

    # -- control ----------------------------------------------------------------------------------------------
    def pose_weights(self) -> dict[str, float]:
        d = self.direction
        w = {"forward": max(0.0, d[0]) ** 2, "backward": max(0.0, -d[0]) ** 2,
             "left": max(0.0, d[1]) ** 2, "right": max(0.0, -d[1]) ** 2}
        total = sum(w.values()) or 1.0
        return {k: v / total for k, v in w.items()}

    def update(self, view: StateView) -> Targets | None:
        p = self.params
        self._watch_settle(view)
        h = view.standing_height or 1.0
        if self.landed is not None or float(view.pos(p["pelvis"])[2]) < p["lying_height"] * h:
            # on the ground: hold the landing pose (following the COM now would rock the body back and forth)
            if self.landed is None:
                self.landed = dict(self.last_q)
            q = dict(self.landed)
            if self.stretch_t is None:
                # Stretch the legs out (LYING_LEGS) over landed_legs_s: at once on the back or the side (tucked
                # legs roll the body backward), but after a forward fall only once the chest is down (stretched
                # while still on the knees they lever the body over its head), and slower (the pelvis lowers
                # onto the ground instead of pitching the torso head down)
                forward = float(self.direction[0]) > 0.7
                if not forward:
                    self.stretch_t, self.stretch_s = view.time, p["landed_legs_s"]
                elif float(view.rot(p["torso"])[2, 0]) < -0.6:
                    self.stretch_t, self.stretch_s = view.time, p["landed_legs_prone_s"]
            if self.stretch_cap is None and self._other_character_near_legs(view):
                # another character within landed_clear_m of the legs (or touching them): stretched, the legs
                # reach into it and the two lie tangled (spar: red's stretched legs under blue's, neither got up
                # again); they stay as far as they got
                self.stretch_cap = 0.0 if self.stretch_t is None else \
                    min(1.0, (view.time - self.stretch_t) / max(1e-6, self.stretch_s))
            if self.stretch_t is not None:
                frac = min(1.0, (view.time - self.stretch_t) / max(1e-6, self.stretch_s))
                if self.stretch_cap is not None:
                    frac = min(frac, self.stretch_cap)
                for name, deg in self._lying_legs.items():
                    if name in q:
                        q[name] += (math.radians(deg) - q[name]) * frac
            q.update(head_up(view, p["torso"], p["head_up_deg"]) if self.native else
                     by_roles(self.roles, head_up(view, p["torso"], p["head_up_deg"])))
            return Targets(q=q, pose_gain=p["landed_gain"], pose="protective_fall")
        dt = 0.01
        # follow the fall direction slowly (the COM velocity turns around at impact)
        now_dir = fall_direction(view, p["pelvis"])
        a = min(1.0, p["turn_rate"] * dt)
        d = (1.0 - a) * self.direction + a * now_dir
        n = norm(d)
        self.direction = d / n if n > 1e-9 else self.direction
        w = self.pose_weights()
        q: dict[str, float] = {}
        for side in SIDES:
            near_w = w["left"] if side == "left" else w["right"]
            far_w = w["right"] if side == "left" else w["left"]
            for key in FORWARD:
                deg = (w["forward"] * FORWARD[key] + w["backward"] * BACKWARD[key] + near_w * SIDE_NEAR[key]
                       + far_w * SIDE_FAR[key])
                q[f"{side}_{key}"] = math.radians(deg)
        q.update(orient_upper_body(view, None if self.direction is None else self._world_dir(view),
                                   waist_deg=p["waist_deg"], neck_deg=p["neck_deg"], pelvis=p["pelvis"],
                                   torso=p["torso"]))
        q["waist_z"] = 0.0
        if not self.native:
            q = by_roles(self.roles, q)
        self.last_q = q
        return Targets(q=q, pose_gain=p["pose_gain"], pose="protective_fall")

    def _world_dir(self, view: StateView) -> np.ndarray:
        from .geometry import rot2, yaw_of
        return rot2(yaw_of(view.rot(self.params["pelvis"]))) @ self.direction

    def _other_character_near_legs(self, view: StateView) -> bool:
        """A body of another character (seen from this one they are prefixed, `blue/LeftShin`; docs/multi.md)
        within landed_clear_m of a leg body, horizontally. Never true with one character in the scene."""
        others = [n for n in view.body_names if "/" in n]
        if not others:
            return False
        legs = np.array([view.pos(n)[:2] for n in self._leg_bodies if n in view.body_names])
        if not len(legs):
            return False
        clear = self.params["landed_clear_m"]
        return any(float(np.min(np.linalg.norm(legs - view.pos(n)[:2], axis=1))) < clear for n in others)

    def _watch_settle(self, view: StateView) -> None:
        p = self.params
        h = view.standing_height or 1.0
        low = float(view.pos(p["pelvis"])[2]) < p["lying_height"] * h
        still = norm(view.com_vel) < p["settle_speed"]
        if low and still:
            if self.still_since is None:
                self.still_since = view.time
            elif view.time - self.still_since >= p["settle_time"] and not self.settled:
                self.settled = True
                self.lying = lying_side(view, p["torso"])
        else:
            self.still_since = None
