"""Standing balance with ankle, hip and stepping strategies (docs/reactive.md gives every equation).

Per tick, from the State only:
  1. heading yaw of the pelvis; feet on the ground (contacts); support reference r = mean sole centre of the
     loaded feet; COM error e = H^T (com_xy - r) - com_offset and velocity v = H^T com_vel_xy (heading frame);
  2. capture point xi = com_xy + com_vel_xy / omega, omega = sqrt(g / (com_z - ground_z));
  3. STAND: desired pelvis position p* = pelvis + H (-kp_com e - kd_com v) (ankle strategy), height
     pelvis_height * standing_height above the ground, orientation upright at the heading plus a hip-strategy
     pitch/roll (hip_p e + hip_d v, clamped); both legs solved by analytic IK with the soles kept flat;
     if xi is outside the support polygon by more than step_margin: SWING;
  4. SWING: the swing foot follows a raised path from lift-off to a landing point near the capture point
     (re-planned every tick, kept within max_step and never crossing the stance foot); the stance leg holds
     the pelvis up and upright; touchdown (after half the swing time) or a time-out returns to STAND;
  5. lost: pelvis tilt > lost_tilt_deg, pelvis below lost_height * standing_height, or (out of steps) the
     capture point farther than lost_cp_distance from the support: event `controller {what: lost_balance}`;
     with automatic activation it then releases its joints (the fall controller's cue).
"""

from __future__ import annotations

import fnmatch
import math
import reprlib
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from gambol.control import params_from_yaml
from gambol.params import Param, ParamError
from gambol.sim.roles import roles_of
from gambol.vec import mean_rows, norm

from .ankle import AnkleStrategy
from .ankle import required_roles as ankle_roles
from .base import ReactiveController, Targets
from .geometry import (
    GRAVITY,
    clamp,
    convex_hull,
    polygon_signed_distance,
    rot2,
    rot_x,
    rot_y,
    rot_z,
    smoothstep,
    tilt_of,
    yaw_of,
)
from .legs import FULL_LEG_ROLES, LegModel, LegNames
from .stateview import StateView

STAND, SWING = "stand", "swing"


def _shown(value: Any) -> str:
    """A value for an error message, shortened (a params file may hold anything, aliases expanded)."""
    text = reprlib.repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


class BalanceController(ReactiveController):
    """COM-over-support balance: ankle and hip strategies, capture-point stepping."""

    name: ClassVar[str] = "balance"
    CLAIMS: ClassVar[tuple[str, ...]] = ("*_hip_*", "*_knee", "*_ankle_*", "waist_*")
    # One schema for both languages: balance.params.yaml is read here and turned into the C++ port's params
    # struct at build time (cpp/tools/gen_params.py, cpp/nodes/balance/node.cmake).
    PARAMS: ClassVar[dict[str, Param]] = params_from_yaml(Path(__file__).with_name("balance.params.yaml"))

    # -- setup ------------------------------------------------------------------------------------------
    def configure(self) -> None:
        p = self.params
        self._check_shapes()
        self.crossovers = 0     # crossover steps taken (tests look at it)
        self.rear_steps = 0     # steps out of a split stance by the rear foot (rear_step; tests look at it)
        self.outside_plans = 0  # landing plans that land_outside moved (tests look at it)
        self.load_touchdowns = 0  # swings ended early by load_touchdown (tests look at it)
        self.reach_leans = 0    # swing ticks with the pelvis pitched by reach_lean_deg (tests look at it)
        # names through the character's roles, checked here: a missing role is a RoleError naming the
        # character file and the role now, never a KeyError in the middle of a run
        roles = self.roles = roles_of(p["character"])
        who = f"controller {self.label!r}"
        roles.require(["bodies.pelvis", "bodies.right_foot", "bodies.left_foot"], who)
        p["pelvis"] = p["pelvis"] or roles.body("pelvis", who)
        self.strategy = p["strategy"]
        if self.strategy == "auto":
            full = [f"chains.{s}_leg.{r}" for s in ("right", "left") for r in FULL_LEG_ROLES]
            mapped = all(r in roles.chains.get(f"{s}_leg", {}) for s in ("right", "left") for r in FULL_LEG_ROLES)
            self.strategy = "full" if mapped and all(
                roles.joint(*f.split(".")[1:])[1] > 0 for f in full) else "ankle"
        self.ankle: AnkleStrategy | None = None
        if self.strategy == "ankle":
            roles.require(ankle_roles(), who)
            self.ankle = AnkleStrategy(roles, p["pelvis"], p["ankle_kp"], p["ankle_kd"],
                                       math.radians(p["ankle_max_deg"]), p["ankle_hip_share"], p["ankle_roll"],
                                       p["lost_tilt_deg"], p["lost_height"])
            if not self.params["claims"]:
                self.claims = self.ankle.joint_names()
                self._claim_cache.clear()
            self.legs_names = {}
            self.feet_bodies = frozenset(self.ankle.feet)
            self.leg_bodies = frozenset(roles.bodies[f"{s}_{part}"] for s in ("right", "left")
                                        for part in ("thigh", "shin", "foot") if f"{s}_{part}" in roles.bodies)
            self.posture = {}
            self.reset()
            return
        roles.require([f"chains.{s}_leg.{r}" for s in ("right", "left") for r in FULL_LEG_ROLES] +
                      [f"bodies.{s}_{part}" for s in ("right", "left") for part in ("thigh", "shin", "foot")], who)
        self.legs_names = {s: LegNames.from_roles(roles, s) for s in ("right", "left")}
        self.leg_bodies = frozenset(b for n in self.legs_names.values() for b in (n.thigh, n.shin, n.foot))
        self.feet_bodies = frozenset(n.foot for n in self.legs_names.values())
        self.sole_center = np.asarray(p["sole_center"], dtype=float)
        self.sole_half = np.asarray(p["sole_half"], dtype=float)
        if self.sole_center.shape != (3,) or self.sole_half.shape != (2,):
            raise ValueError(f"{self.label}: sole_center needs 3 numbers and sole_half 2")
        for j in p["posture"]:
            if not any(fnmatch.fnmatchcase(str(j), pat) for pat in self.claims):
                raise ParamError(f"{self.label}: param 'posture': joint {_shown(j)} is not among its claims "
                                 f"({', '.join(self.claims)}): it could not drive it", "posture")
        self.posture = {j: math.radians(float(v)) for j, v in p["posture"].items()}
        from .character import joint_gains
        self.gains = joint_gains(p["character"])
        self.legs: dict[str, LegModel] = {}
        self.reset()

    def _check_shapes(self) -> None:
        """The list and map params are numbers of a fixed count (the schema only knows `list` and `dict`):
        refused here, naming the param, rather than broadcast or failing in the middle of a run."""
        p = self.params

        def finite(x: Any) -> bool:
            return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

        # (the sole message is the C++ port's, cpp/nodes/balance/balance.cpp: tests/test_cpp_balance_parity.py)
        sole = "sole_center needs 3 numbers and sole_half 2 (finite, sole_half > 0)"
        for name, n, what in (("sole_center", 3, sole), ("sole_half", 2, sole),
                              ("com_offset", 2, "expected 2 finite numbers, x, y (m)")):
            v = p[name]
            if len(v) != n or not all(finite(x) for x in v) or (name == "sole_half" and min(v) <= 0.0):
                raise ParamError(f"{self.label}: param {name!r}: {what}; got {_shown(v)}", name)
        for j, v in p["posture"].items():
            if not finite(v) or abs(v) > 180.0:
                raise ParamError(f"{self.label}: param 'posture': joint {_shown(j)}: expected degrees, a finite "
                                 f"number within -180..180, got {_shown(v)}", "posture")

    def reset(self) -> None:
        self.mode = STAND
        self.steps = 0
        self.swing_side = ""
        self.swing_t0 = 0.0
        self.swing_from = np.zeros(3)
        self.land_target = np.zeros(3)
        self.stand_since = -math.inf
        self.still_since = math.inf
        self.anchor: dict[str, np.ndarray] = {}
        self.lost = False
        self.settle_from_next = False
        self.closing = False
        self.crossing = False
        self.cross_side = 0.0
        self.last: dict[str, Any] = {}

    def on_activate(self, view: StateView | None, reason: str) -> None:
        self.reset()
        # the settle time runs from the first State it controls: the view at hand may be the last one it saw
        # before it was switched off (an interactive switch arrives between States)
        self.settle_from_next = view is not None

    # -- helpers ------------------------------------------------------------------------------------------
    def _model(self, view: StateView) -> None:
        if not self.legs:
            for s, n in self.legs_names.items():
                self.legs[s] = LegModel.from_state(view, n, self.params["pelvis"])

    def feet_down(self, view: StateView) -> list[str]:
        if self.ankle is not None:
            return [s for s, f in zip(("right", "left"), self.ankle.feet, strict=True)
                    if view.touching(f, self.leg_bodies)]
        return [s for s, n in self.legs_names.items() if view.touching(n.foot, self.leg_bodies)]

    def sole_world(self, view: StateView, side: str) -> np.ndarray:
        foot = self.legs_names[side].foot
        return view.pos(foot) + view.rot(foot) @ self.sole_center

    def sole_polygon(self, view: StateView, sides: list[str]) -> np.ndarray:
        """Support polygon from the sole rectangles of the given feet (when the State has none)."""
        pts = []
        hx, hy = self.sole_half
        for s in sides:
            foot = self.legs_names[s].foot
            R, p = view.rot(foot), view.pos(foot)
            for dx in (-hx, hx):
                for dy in (-hy, hy):
                    pts.append((p + R @ (self.sole_center + np.array([dx, dy, 0.0])))[:2])
        return convex_hull(np.array(pts)) if pts else np.zeros((0, 2))

    def lost_reason(self, view: StateView, cp_out: float) -> str:
        if self.ankle is not None:      # the pelvis role need not be the root, nor its z axis up (dm_cmu)
            return self.ankle.lost_reason(view)
        p = self.params
        pel = p["pelvis"]
        tilt = math.degrees(tilt_of(view.rot(pel)))
        h = view.standing_height or 1.0
        if tilt > p["lost_tilt_deg"]:
            return f"pelvis tilt {tilt:.0f} deg"
        if view.pos(pel)[2] < p["lost_height"] * h:
            return f"pelvis height {view.pos(pel)[2]:.2f} m"
        if self.mode == STAND and cp_out > p["lost_cp_distance"] and (
                not p["stepping"] or self.steps >= p["max_steps"]):
            return f"capture point {cp_out:.2f} m outside the support"
        return ""

    # -- activation -----------------------------------------------------------------------------------------
    def auto_condition(self, view: StateView) -> str | None:
        if self.active:
            return "deactivate" if self.lost else None
        pel = self.params["pelvis"]
        h = view.standing_height or 1.0
        if self.ankle is not None:      # the pelvis role need not be the root, nor its z axis up
            upright = self.ankle.tilt(view) < math.radians(15.0)
            high = not self.ankle.pelvis0 or view.pos(pel)[2] > self.params["rearm_height"] * self.ankle.pelvis0
        else:
            upright = tilt_of(view.rot(pel)) < math.radians(15.0)
            high = view.pos(pel)[2] > self.params["rearm_height"] * h
        slow = norm(view.com_vel) < 0.3
        if upright and high and slow and len(self.feet_down(view)) == 2 and \
                not (view.bodies_touching_ground(self._nonfeet(view)) - self.feet_bodies):
            return "activate"
        return None

    def _nonfeet(self, view: StateView) -> set[str]:
        # every body of the character but the feet: the character's bodies are those named in the legs
        # plus the upper body chain (State lists props too, so we name ours)
        return set(self.leg_bodies) | {self.params["pelvis"]} | set(self.roles.bodies.values())

    # -- the control law ----------------------------------------------------------------------------------
    def update(self, view: StateView) -> Targets | None:
        if self.ankle is not None:
            return self._update_ankle(view)
        self._model(view)
        if self.settle_from_next:
            self.stand_since = view.time
            self.settle_from_next = False
        p = self.params
        pel = p["pelvis"]
        Rp = view.rot(pel)
        pelvis = view.pos(pel)
        yaw = yaw_of(Rp)
        H2 = rot2(yaw)
        Hz = rot_z(yaw)
        down = self.feet_down(view)
        soles = {s: self.sole_world(view, s) for s in self.legs_names}
        ground_z = min(sole[2] for sole in soles.values())
        # the reference is the middle of the soles that are on (or within near_ground of) the ground
        ref_sides = [s for s in self.legs_names if s in down or soles[s][2] < ground_z + p["near_ground"]]
        if len(ref_sides) == 2 and p["lunge_hold"] and self._far_apart(soles, H2):
            # a lunge after a long step: hold the COM over the foot that caught it until the closing step
            ref_sides = [min(ref_sides, key=lambda s: norm(soles[s][:2] - view.com[:2]))]
        ref = mean_rows([soles[s] for s in ref_sides])
        self._update_anchors(view, down, ground_z)
        e = H2.T @ (view.com[:2] - ref[:2]) - np.asarray(p["com_offset"], dtype=float)
        v = H2.T @ view.com_vel[:2]
        height = max(0.2, float(view.com[2] - ground_z))
        omega = math.sqrt(GRAVITY / height)
        cp = view.com[:2] + view.com_vel[:2] / omega
        poly = view.support if len(view.support) >= 3 else self.sole_polygon(view, ref_sides)
        cp_out = polygon_signed_distance(poly, cp)
        self.last = {"mode": self.mode, "cp": cp, "cp_out": cp_out, "e": e, "v": v, "down": down, "omega": omega}

        reason = self.lost_reason(view, cp_out)
        if reason and not self.lost:
            self.lost = True
            self.lost_why = reason
        if self.lost:
            return None     # no targets: automatic mode releases next tick, otherwise they lapse by expiry

        q: dict[str, float] = {}
        for j, v_ in self.posture.items():
            q[j] = v_
        stand_h = (view.standing_height or pelvis[2]) * p["pelvis_height"]

        if self.mode == STAND:
            # standing still again for rest_time: the step count (and the full hip strategy) is restored
            if cp_out < 0.0 and norm(view.com_vel[:2]) < 0.05:
                if self.still_since == math.inf:
                    self.still_since = view.time
                elif view.time - self.still_since >= p["rest_time"]:
                    self.steps = 0
            else:
                self.still_since = math.inf
            settled = view.time - self.stand_since >= p["settle_time"]
            if p["stepping"] and settled and self.steps < p["max_steps"] and len(down) >= 1:
                # the first step from quiet stance may start before the capture point leaves the support
                # (first_step_margin < 0: the push is still on and the sooner the foot moves the shorter the
                # step); later steps wait until it is step_margin outside the (wider) stance
                # a fast push (COM speed over early_speed) gets its first step at early_margin: early for big
                # pushes only, so a small push that the ankles can take is not answered by a step
                if self.steps == 0:
                    fast = norm(view.com_vel[:2]) > p["early_speed"]
                    margin = p["early_margin"] if fast else p["first_step_margin"]
                else:
                    margin = p["step_margin"]
                    if p["rear_step"] and self._far_apart(soles, H2):
                        # a split stance sinks the pelvis (both legs must reach): the rear foot steps up at the
                        # early margin, not when the capture point has left the long support
                        margin = min(margin, p["early_margin"])
                if cp_out > margin:
                    self._start_swing(view, cp, down, H2)
                else:
                    self._maybe_close(view, cp, down, H2, soles)
        ks = None
        if self.mode == SWING:
            self._swing(view, q, cp, H2, Hz, Rp, pelvis, ground_z, stand_h)
        else:
            self._stand(view, q, e, v, H2, yaw, pelvis, ground_z, stand_h)
        if self.mode == SWING and p["swing_gain"] != 1.0:
            n = self.legs_names[self.swing_side]
            ks = {j: p["swing_gain"] * self.gains[j][0] for j in (n.hip_y, n.hip_x, n.knee) if j in self.gains}
        return Targets(q=q, ks=ks, pose="balance")

    def _update_ankle(self, view: StateView) -> Targets | None:
        """The ankle strategy (gambol.reactive.ankle) for characters the full law does not fit."""
        assert self.ankle is not None
        if not self.ankle.q0:
            self.ankle.start(view)
        reason = self.ankle.lost_reason(view)
        if reason and not self.lost:
            self.lost = True
            self.lost_why = reason
        if self.lost:
            return None
        return Targets(q=self.ankle.targets(view), pose="balance")

    # STAND: both legs hold the pelvis at p*, upright plus the hip strategy -----------------------------
    def _stand(self, view: StateView, q: dict[str, float], e: np.ndarray, v: np.ndarray, H2: np.ndarray,
               yaw: float, pelvis: np.ndarray, ground_z: float, stand_h: float) -> None:
        p = self.params
        shift = -p["kp_com"] * e - p["kd_com"] * v
        n = norm(shift)
        if n > p["max_shift"]:
            shift *= p["max_shift"] / n
        target = pelvis.copy()
        target[:2] += H2 @ shift
        target[2] = self._reachable_height(view, target, ground_z, stand_h, list(self.legs))
        # the hip strategy throws the trunk toward the fall (its reaction slows the COM); after a step the
        # character stands in a new, wider stance and the trunk is kept upright (hip_after_step scales it)
        lim = math.radians(p["hip_max_deg"])
        k = 1.0 if self.steps == 0 else p["hip_after_step"]
        pitch = clamp(k * (p["hip_p"] * e[0] + p["hip_d"] * v[0]), -math.radians(p["hip_max_back_deg"]), lim)
        roll = clamp(k * (p["hip_p"] * e[1] + p["hip_d"] * v[1]), -lim, lim)
        R_des = rot_z(yaw) @ rot_y(pitch) @ rot_x(-roll)
        for side, leg in self.legs.items():
            self._leg_to(view, q, leg, self.anchor[side], target, R_des)

    def _leg_to(self, view: StateView, q: dict[str, float], leg: LegModel, ankle_world: np.ndarray,
                pelvis_pos: np.ndarray, R_pelvis: np.ndarray, toe_off: bool = True) -> None:
        d = R_pelvis.T @ (ankle_world - pelvis_pos)
        hy, hx, kn = leg.solve(d)
        ay, ax = leg.flat_ankle(R_pelvis, hy, hx, 0.0, kn)
        if toe_off:
            # out of reach: the straight leg ends short of the ground; keep the toe down instead (heel rise)
            excess = norm(d - leg.hip) - 0.995 * (leg.l1 + leg.l2)
            if excess > 0.0:
                ay -= math.asin(min(1.0, excess / self.params["toe_length"]))
        n = leg.names
        q[n.hip_y], q[n.hip_x], q[n.hip_z], q[n.knee] = hy, hx, 0.0, kn
        q[n.ankle_y], q[n.ankle_x] = clamp(ay, -0.87, 0.52), clamp(ax, -0.44, 0.52)

    # SWING ---------------------------------------------------------------------------------------------
    def _far_apart(self, soles: dict[str, np.ndarray], H2: np.ndarray) -> bool:
        apart = np.abs(H2.T @ (soles["right"][:2] - soles["left"][:2]))
        return bool(apart[0] >= self.params["close_distance"] or apart[1] >= self.params["close_width"])

    def _maybe_close(self, view: StateView, cp: np.ndarray, down: list[str], H2: np.ndarray,
                     soles: dict[str, np.ndarray]) -> None:
        """After a long step the feet are far apart: once the capture point is over one foot, bring the other
        up beside it (a closing step), so the character ends in a normal stance."""
        p = self.params
        rel = {s: H2.T @ (soles[s][:2] - cp) for s in soles}
        apart = np.abs(rel["right"] - rel["left"])
        if apart[0] < p["close_distance"] and apart[1] < p["close_width"]:
            return
        if norm(view.com_vel[:2]) > p["close_speed"]:
            return
        planted = min(rel, key=lambda s: norm(rel[s]))
        if planted not in down or polygon_signed_distance(self.sole_polygon(view, [planted]), cp) > 0.0:
            return
        self._begin(view, "left" if planted == "right" else "right", closing=True)

    def _begin(self, view: StateView, side: str, closing: bool = False) -> None:
        self.mode = SWING
        self.closing = closing
        self.crossing = False
        self.cross_side = 0.0
        self.swing_side = side
        self.swing_t0 = view.time
        self.swing_from = view.pos(self.legs_names[side].foot)
        self.steps += 1
        self.land_target = self.swing_from.copy()

    def _start_swing(self, view: StateView, cp: np.ndarray, down: list[str], H2: np.ndarray) -> None:
        # the foot on the side the capture point went; straight ahead/behind: the less loaded foot
        mid = mean_rows([self.sole_world(view, s)[:2] for s in self.legs_names])
        lateral = float((H2.T @ (cp - mid))[1])
        v_lat = float((H2.T @ view.com_vel[:2])[1])
        soles = {s: self.sole_world(view, s) for s in self.legs_names}
        if self.params["rear_step"] and self._far_apart(soles, H2):
            # a split stance after a long step: the foot nearer the capture point holds it, the far (rear) one
            # steps up; stepping the front foot on lengthens the split and the pelvis sinks to reach both feet
            side = max(soles, key=lambda s: norm(soles[s][:2] - cp))
            self.rear_steps += 1
        elif abs(lateral) > 0.04:
            side = "left" if lateral > 0 else "right"
        elif self.params["side_step"] and abs(v_lat) > 0.1:
            # an early first step (the push still on, xi not yet off centre): the foot on the side the body
            # is moving to steps out (a loaded side step), not the unloaded one, which could only step inward
            side = "left" if v_lat > 0 else "right"
        else:
            loads = {s: view.contact_force(self.legs_names[s].foot, self.leg_bodies) for s in self.legs_names}
            side = "right" if loads["right"] <= loads["left"] else "left"
        other = "left" if side == "right" else "right"
        # cannot stand on a foot that is in the air; one within near_ground of the ground (rolled onto its edge
        # by the push, it counts for the support reference too) can still take the weight of a side step
        ground_z = min(self.sole_world(view, s)[2] for s in self.legs_names)

        def planted(s: str) -> bool:
            return s in down or (self.params["side_step"] and
                                 self.sole_world(view, s)[2] < ground_z + self.params["near_ground"])

        if not planted(other):
            side, other = other, side
            if not planted(other):
                return
        self._begin(view, side)
        # the capture point beyond the stance foot, away from the swing side: a crossover step (the swing foot
        # passes in front of, or behind, the stance foot to land past it), decided once per step
        rel = H2.T @ (cp - self.sole_world(view, other)[:2])
        toward = rel[1] if side == "right" else -rel[1]
        self.crossing = bool(self.params["crossover"] and toward > self.params["cross_trigger"])
        self.crossovers += self.crossing

    def _plan_landing(self, view: StateView, cp: np.ndarray, H2: np.ndarray, ground_z: float, s: float,
                      omega: float) -> np.ndarray:
        p = self.params
        stance = "left" if self.swing_side == "right" else "right"
        st = self.sole_world(view, stance)
        # where the capture point will be at touchdown: it diverges from the stance sole centre as
        # xi(t) = c + (xi - c) exp(omega t) (linear inverted pendulum with the COP at c)
        t_left = max(0.0, (1.0 - s)) * p["swing_time"]
        cp = st[:2] + (cp - st[:2]) * math.exp(omega * t_left)
        rel = H2.T @ (cp - st[:2])                       # capture point from the stance sole, heading frame
        if self.closing:
            # a closing step lands level with the capture point, at the nominal stance width
            rel = np.array([clamp(float(rel[0]), -p["max_step_back"], p["max_step"]),
                            -p["stance_width"] if self.swing_side == "right" else p["stance_width"]])
            sole = st[:2] + H2 @ rel
            off = H2 @ self.sole_center[:2]
            return np.array([sole[0] - off[0], sole[1] - off[1], ground_z - self.sole_center[2]])
        dist = norm(rel)
        if dist > 1e-6:
            # beyond the capture point, the more the faster the COM: a foot at the capture point only stops the
            # body in the ideal pendulum (late touchdown, a soft knee and the swing's own reaction leave speed)
            beyond = p["step_bias"] + p["step_gain"] * norm(view.com_vel[:2])
            rel = rel * ((dist + beyond) / dist)
        rel[0] = clamp(rel[0], -p["max_step_back"], p["max_step"])
        w, wmax = p["min_width"], p["max_width"]
        if self.crossing:
            # across the stance foot: at least cross_ahead in front of it (behind it when the capture point
            # is behind) so the lower legs pass each other, at most cross_width past it
            ahead = p["cross_ahead"]
            if self.cross_side == 0.0:      # in front or behind: chosen at the first plan, then kept
                self.cross_side = 1.0 if rel[0] >= -0.5 * ahead else -1.0
            rel[0] = max(rel[0], ahead) if self.cross_side > 0.0 else min(rel[0], -ahead)
            rel[0] = clamp(rel[0], -p["max_step_back"], p["max_step"])
            cw = p["cross_width"]
            rel[1] = clamp(rel[1], -wmax, cw) if self.swing_side == "right" else clamp(rel[1], -cw, wmax)
        else:
            lat = rel[1]
            if p["land_outside"] > 0.0:
                # outside the capture point sideways: a foot landed at (or, clamped by min_width, inside) the
                # capture point leaves the COM to roll back over it and out past the new foot
                rel[1] = rel[1] - p["land_outside"] if self.swing_side == "right" else rel[1] + p["land_outside"]
            rel[1] = clamp(rel[1], -wmax, -w) if self.swing_side == "right" else clamp(rel[1], w, wmax)
            unshifted = clamp(lat, -wmax, -w) if self.swing_side == "right" else clamp(lat, w, wmax)
            self.outside_plans += rel[1] != unshifted
        sole = st[:2] + H2 @ rel
        # ankle above the sole centre (foot flat, heading yaw)
        off = H2 @ self.sole_center[:2]
        return np.array([sole[0] - off[0], sole[1] - off[1], ground_z - self.sole_center[2]])

    def _swing(self, view: StateView, q: dict[str, float], cp: np.ndarray, H2: np.ndarray, Hz: np.ndarray,
               Rp: np.ndarray, pelvis: np.ndarray, ground_z: float, stand_h: float) -> None:
        p = self.params
        s = (view.time - self.swing_t0) / p["swing_time"]
        swing = self.legs[self.swing_side]
        stance_side = "left" if self.swing_side == "right" else "right"
        stance = self.legs[stance_side]
        touched = view.touching(swing.names.foot, self.leg_bodies)
        near = norm(view.pos(swing.names.foot)[:2] - self.land_target[:2]) < 0.06
        loaded = False
        if touched and p["load_touchdown"] > 0.0 and s >= 0.3:
            # the body came down on the swing foot short of its target (it tips toward the swing side): that
            # foot is the support now; swinging it on drags it, loaded, along the ground and spins the body
            f_sw = view.contact_force(swing.names.foot, self.leg_bodies)
            f_st = view.contact_force(stance.names.foot, self.leg_bodies)
            loaded = f_sw > p["load_touchdown"] * (f_sw + f_st)
        if (touched and ((s >= 0.5 and near) or s >= 0.9 or loaded)) or s >= 1.6:
            self.load_touchdowns += loaded and not ((s >= 0.5 and near) or s >= 0.9)
            self.mode = STAND
            self.stand_since = view.time
            self._stand(view, q, *self._errors(view), H2, yaw_of(Rp), pelvis, ground_z, stand_h)
            return
        if s < 1.0:
            self.land_target = self._plan_landing(view, cp, H2, ground_z, s, self.last["omega"])
        k = smoothstep((s - 0.1) / 0.8)
        foot = self.swing_from + (self.land_target - self.swing_from) * k
        if self.crossing:
            # fore-aft first, sideways later: the foot clears the stance foot before it crosses its line
            d = self.land_target - self.swing_from
            kx, ky = smoothstep((s - 0.05) / 0.5), smoothstep((s - 0.3) / 0.6)
            foot = self.swing_from + Hz @ (np.array([kx, ky, k]) * (Hz.T @ d))
        lift = p["swing_height"] * math.sin(math.pi * min(s, 1.0))
        foot[2] = self.land_target[2] + lift - (0.03 if s >= 1.0 else 0.0)
        self._leg_to(view, q, swing, foot, pelvis, Rp, toe_off=False)
        # stance: hold the pelvis up and upright, damping the COM velocity a little
        target = pelvis.copy()
        target[:2] -= p["swing_kd"] * view.com_vel[:2]
        target[2] = self._reachable_height(view, target, ground_z, stand_h, [stance_side])
        R_stance = Hz if p["reach_lean_deg"] <= 0.0 else Hz @ rot_y(self._reach_lean(view, H2, pelvis))
        self._leg_to(view, q, stance, self.anchor[stance_side], target, R_stance)

    def _reach_lean(self, view: StateView, H2: np.ndarray, pelvis: np.ndarray) -> float:
        """Forward pelvis pitch of a swing that lands behind a body moving backward (reach_lean_deg).

        A backward step is limited by the swing hip's extension (-30 deg on the humanoid), not by the leg's
        length: pitched forward, the pelvis carries that limit round so the foot reaches farther back, and
        the trunk's weight goes forward, against the motion."""
        p = self.params
        if float((H2.T @ view.com_vel[:2])[0]) > 0.0:
            return 0.0
        behind = -float((H2.T @ (self.land_target[:2] - pelvis[:2]))[0])
        self.reach_leans += behind > p["reach_lean_from"]
        return math.radians(p["reach_lean_deg"]) * clamp((behind - p["reach_lean_from"]) / p["reach_lean_span"],
                                                          0.0, 1.0)

    def _reachable_height(self, view: StateView, pelvis_target: np.ndarray, ground_z: float, stand_h: float,
                          sides: list[str]) -> float:
        """Pelvis height: standing height, lowered so every listed leg reaches its foot with a bent knee."""
        z = ground_z + stand_h
        R_yaw = rot_z(view.yaw(self.params["pelvis"]))  # the same for every side: built once
        for s in sides:
            leg = self.legs[s]
            hip = pelvis_target + R_yaw @ leg.hip    # upright pelvis
            ankle = self.anchor[s]
            reach = 0.97 * (leg.l1 + leg.l2)
            dxy = norm(ankle[:2] - hip[:2])
            if dxy < reach:
                z = min(z, ankle[2] + math.sqrt(reach * reach - dxy * dxy) - leg.hip[2])
        return z

    def _update_anchors(self, view: StateView, down: list[str], ground_z: float) -> None:
        """Where each foot should stand: its place on the ground while it touches it, else where it last did
        (a lifted or rolled foot is pressed back flat onto that spot)."""
        z = ground_z - self.sole_center[2]
        for side, n in self.legs_names.items():
            if side == self.swing_side and self.mode == SWING:
                continue
            if side in down or side not in self.anchor:
                pos = view.pos(n.foot)
                self.anchor[side] = np.array([pos[0], pos[1], z])
            else:
                self.anchor[side][2] = z

    def _errors(self, view: StateView) -> tuple[np.ndarray, np.ndarray]:
        return self.last["e"], self.last["v"]
