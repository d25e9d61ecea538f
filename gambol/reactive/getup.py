"""Get up from prone or supine to standing: a sequence of poses with feedback (docs/reactive.md).

A sequence is a list of phases. Each phase has a pose (deg; a key without a side prefix such as `knee` sets
both sides), a `blend` (s) to move there, a `hold` (s, minimum time), a `timeout` (s) and an `until` condition
read from the State:
    pelvis_above  pelvis higher than this fraction of standing_height
    torso_up      the torso's z axis has at least this vertical component (1 = upright)
    feet_down     both feet touch the ground
    only_feet     nothing but the feet touches the ground
    com_over_feet the COM (plus 0.3 s of its velocity) within this distance of the middle of the feet (m)
    still         COM speed below this (m/s)
    chest_down    the torso's forward axis points down at least this much (1 = face down)
Feedback inside a phase: `balance: k` adds k * (COM behind the feet, heading frame, m) to hip and ankle
flexion, so the body leans over its feet while it rises (rad per m; k = 0 turns it off); `stand: {to,
seconds}` rises with the balance controller's stance (feet flat, pelvis upright over the support) while
its pelvis height goes from where it is to `to` (fraction of standing_height); `head_up: true` (or deg) turns
the head away from the ground (fall.head_up); `mirror: right_up` mirrors the pose when the right side is up.
The default prone, side and supine sequences use no help at all (the body's own torques, within the
actuators' limits); param `assist` switches them to their assisted versions (docs/reactive.md section 4).
Physics help, where an animator would bend physics (all of it measured and reported in `help_s` and events):
    assist     the animator's hand: a PD force on a body (Pelvis, Head) toward a height and over the feet,
               sent as PhysicsCommand push, one `period` (0.05 s) push per period; impulse summed (N s)
    gravity    scale gravity while the phase runs (PhysicsCommand gravity), seconds per scale summed
    planar     planar mode on/off (PhysicsCommand planar), seconds summed
    help_push  one push {body, force (heading frame), duration} at the phase start
A phase that times out without meeting its condition moves on anyway (`on_timeout: next`) or restarts the
sequence (`on_timeout: restart`, and always for the last phase) up to `max_attempts`. Before the sequence the
character lies flat for `flatten_s`; the sequence is then chosen from the torso orientation (prone: chest
down, supine: back down, side: neither; the supine and side sequences roll onto the chest first, by the
body's own torques).
"""

from __future__ import annotations

import copy
import math
from typing import Any, ClassVar

import numpy as np

from gambol.params import Param, ParamError
from gambol.sim.roles import roles_of
from gambol.suggest import did_you_mean
from gambol.vec import mean_rows, norm

from .base import ReactiveController, Targets
from .character import CENTRAL_ROLES, by_roles, role_joint
from .fall import head_up, lying_side
from .geometry import clamp, rot2, yaw_of
from .stateview import StateView

SIDES = ("right", "left")

STAND_DEG = {"waist_y": 0.0, "waist_x": 0.0, "waist_z": 0.0, "neck_y": 0.0, "neck_x": 0.0,
             "shoulder_y": 4.0, "shoulder_x": 8.0, "shoulder_z": 0.0, "elbow": 12.0,
             "hip_y": 4.0, "hip_x": 0.0, "hip_z": 0.0, "knee": 8.0, "ankle_y": 6.0, "ankle_x": 0.0}

# The default sequences (docs/reactive.md). Degrees; keys without a side prefix set both sides. The `assist`
# entries are the animator's hand (see the module doc); they are measured and reported as help.
_LIFT_ASSIST = [{"body": "Pelvis", "height": 0.6, "kp": 2500, "kd": 300, "kp_xy": 1500, "kd_xy": 300, "max": 600},
                {"body": "Head", "height": 1.3, "kp": 600, "kd": 60, "over_feet": False, "max": 150}]
_RISE_ASSIST = [{"body": "Pelvis", "height": 0.96, "kp": 600, "kd": 200, "kp_xy": 1000, "kd_xy": 300, "max": 250}]
_CROUCH = {"waist_y": 30, "shoulder_y": 35, "elbow": 20, "hip_y": 55, "knee": 90, "ankle_y": 30}
_STANDING = {"pelvis_above": 0.9, "torso_up": 0.9, "only_feet": True}
_TAIL: list[dict[str, Any]] = [
    {"name": "lift", "blend": 1.5, "hold": 1.5, "timeout": 3.0, "balance": 2.0, "assist": _LIFT_ASSIST, "head_up": True,
     "until": {"only_feet": True, "com_over_feet": 0.06}, "pose": _CROUCH},
    {"name": "rise", "blend": 0.5, "hold": 1.0, "timeout": 5.0, "stand": {"to": 0.963, "seconds": 2.5},
     "assist": _RISE_ASSIST, "until": _STANDING, "pose": {}},
    {"name": "settle", "blend": 0.5, "hold": 0.5, "timeout": 3.0, "stand": {"to": 0.963, "seconds": 0.1},
     "until": {**_STANDING, "com_over_feet": 0.06, "still": 0.2}, "pose": {}},
]
PRONE_ASSISTED: list[dict[str, Any]] = [
    {"name": "hands_under", "blend": 0.4, "hold": 0.5, "timeout": 1.0, "head_up": True,
     "pose": {"shoulder_y": 30, "shoulder_x": 25, "elbow": 100, "hip_y": 0, "knee": 0, "ankle_y": 0, "neck_y": -30}},
    {"name": "push_up", "blend": 0.8, "hold": 1.0, "timeout": 2.0, "head_up": True,
     "pose": {"shoulder_y": 90, "shoulder_x": 20, "elbow": 0, "hip_y": 90, "knee": 100, "ankle_y": 0, "waist_y": -25,
              "neck_y": -30}},
    *_TAIL,
]
# From prone by the body's own torques (no help of any kind; issue 18 item 1), measured phase by phase in
# docs/reactive.md section 4: arms overhead along the floor, knees drawn under into the child's pose, hands
# in, the arms push the chest up into a kneel sitting on the heels, toes tucked, hands down in front (a crouch
# on hands and feet, the COM still ~0.4 m ahead of the feet), then a quick hop of the feet in toward the
# hands (blend 0.15 s at twice the gain: the hands carry the weight, so the unloaded feet can move) that lands
# in a deep squat with the COM over the feet; from there the rise is a chain of ever higher squats, each with
# the balance lean (hip and ankle flexion against the COM's offset from the feet) and the last with the
# balance controller's stance.
PRONE: list[dict[str, Any]] = [
    {"name": "arms_up", "blend": 0.39, "hold": 0.39, "timeout": 2.0, "head_up": True,
     "pose": {"shoulder_y": 0, "shoulder_x": 150, "elbow": 10, "hip_y": 0, "knee": 0, "ankle_y": 0, "neck_y": -30,
              "waist_y": -20}},
    # the knees come under while the straight arms (forward, shoulder_y 135) prop the chest and the back is
    # arched (waist_y -30): the head stays off the floor (it touched for 21 ticks with the arms overhead,
    # shoulder_x 150, and the waist flexed 30: the torso tipped head-down as the hips rose)
    {"name": "knees_under", "blend": 0.49, "hold": 0.59, "timeout": 2.0, "head_up": True,
     "pose": {"shoulder_y": 135, "shoulder_x": 15, "elbow": 10, "hip_y": 110, "knee": 140, "ankle_y": 0,
              "waist_y": -30}},
    {"name": "hands_in", "blend": 0.39, "hold": 0.49, "timeout": 2.0, "head_up": True,
     "pose": {"shoulder_y": 120, "shoulder_x": 15, "elbow": 10, "hip_y": 120, "knee": 150, "ankle_y": 0,
              "waist_y": 0}},
    {"name": "kneel_up", "blend": 0.73, "hold": 0.73, "timeout": 3.0, "head_up": True,
     "pose": {"shoulder_y": 60, "shoulder_x": 15, "elbow": 0, "hip_y": 60, "knee": 150, "ankle_y": 30, "waist_y": 0}},
    {"name": "toes", "blend": 0.39, "hold": 0.49, "timeout": 2.0,
     "pose": {"shoulder_y": 60, "shoulder_x": 10, "elbow": 10, "hip_y": 70, "knee": 150, "ankle_y": 30, "waist_y": 10}},
    {"name": "hands_down", "blend": 0.73, "hold": 0.73, "timeout": 1.5, "balance": 2.0,
     "pose": {"shoulder_y": 90, "shoulder_x": 10, "elbow": 0, "hip_y": 110, "knee": 130, "ankle_y": 30, "waist_y": 30}},
    {"name": "hop_in", "blend": 0.15, "hold": 0.6, "timeout": 1.0, "gain": 2.5,
     "pose": {"shoulder_y": 90, "shoulder_x": 10, "elbow": 0, "hip_y": 120, "knee": 150, "ankle_y": 30, "waist_y": 40}},
    {"name": "squat", "blend": 0.49, "hold": 0.49, "timeout": 1.5, "balance": 2.0,
     "until": {"only_feet": True, "com_over_feet": 0.1},
     "pose": {"shoulder_y": 110, "shoulder_x": 10, "elbow": 0, "hip_y": 115, "knee": 140, "ankle_y": 30,
              "waist_y": 20}},
    {"name": "half_squat", "blend": 0.73, "hold": 0.73, "timeout": 3.0, "balance": 1.5,
     "until": {"only_feet": True, "pelvis_above": 0.65},
     "pose": {"shoulder_y": 90, "shoulder_x": 10, "elbow": 0, "hip_y": 70, "knee": 80, "ankle_y": 20, "waist_y": 25}},
    {"name": "high_squat", "blend": 0.73, "hold": 0.73, "timeout": 3.0, "balance": 2.0,
     "until": {"only_feet": True, "pelvis_above": 0.85},
     "pose": {"shoulder_y": 60, "shoulder_x": 10, "elbow": 10, "hip_y": 35, "knee": 40, "ankle_y": 10, "waist_y": 10}},
    {"name": "rise", "blend": 0.73, "hold": 0.73, "timeout": 3.5, "balance": 2.0, "until": _STANDING, "pose": {}},
    {"name": "settle", "blend": 0.5, "hold": 0.5, "timeout": 3.0, "stand": {"to": 0.963, "seconds": 0.1},
     "until": {**_STANDING, "com_over_feet": 0.06, "still": 0.2}, "pose": {}},
]
# On the side (what lay_down side leaves, and a backward fall did before the landing stretched the legs): the
# body rolls itself onto its chest by its own torques, then the prone sequence runs. Written for the left side
# up (the upper arm reaches forward, the upper leg forward and across, the waist twists and leans toward the
# chest); `mirror: right_up` mirrors it when the right side is up. Measured from lay_down side: chest down
# (torso forward axis z -0.89) within 1 s, no help. The animator's push the sequence used before
# (`help_push` {body: Torso, force: [220, 0, 0], duration: 0.3}) is still a phase key.
ROLL: dict[str, Any] = {"name": "roll", "blend": 0.4, "hold": 0.6, "timeout": 2.5, "until": {"chest_down": 0.6},
                        "mirror": "right_up", "head_up": True,
                        "pose": {"left_shoulder_y": 60, "left_shoulder_x": -20, "left_hip_y": 45, "left_hip_x": -20,
                                 "left_knee": 60, "waist_z": -45, "waist_x": -35, "waist_y": 20}}
SIDE: list[dict[str, Any]] = [ROLL, *PRONE]
SIDE_ASSISTED: list[dict[str, Any]] = [ROLL, *PRONE_ASSISTED]
# On the back, assisted (param `assist`): the same roll reaching further (arm 120, hip 90 and knee 90 deg, the
# leg across), which stops on the side, then the assisted prone phases lift from there. It replaced sit_up ->
# tuck -> lift, whose pelvis assist tipped the tucked body backward over its head (18 ticks of head contact
# from lay_down supine, 8-11 after the backward falls; now none), for 10-15 % more assist impulse
# (section 8 of docs/reactive.md).
ROLL_BACK: dict[str, Any] = {**ROLL, "name": "roll_over", "timeout": 3.0, "mirror": "",
                             "pose": {**ROLL["pose"], "left_shoulder_y": 120, "left_hip_y": 90, "left_hip_x": -30,
                                      "left_knee": 90}}
SUPINE_ASSISTED: list[dict[str, Any]] = [ROLL_BACK, *PRONE_ASSISTED]
# From the back by the body's own torques (issue 18 item 1): a wind-up, then the roll onto the chest, then the
# prone sequence. ROLL_BACK alone stops a third of the way (torso forward axis z +0.59) and rolls back; a
# pumping swing gets past the side: `wind` first draws the left knee up and out (hip 80, abducted 22, knee
# 116), the left arm up (shoulder_y 52) and the right arm and leg out to the side, so the body rocks onto its
# left a little, then `roll_over` swings the left leg across and down (knee 43), the left arm across
# (shoulder_z -34), the right arm back overhead (shoulder_y -59) and the waist flexes, leans and twists
# (waist_y 60, waist_x -29, waist_z -33): the rebound and the swing carry the body past its right side, three
# quarters over (torso forward axis z -0.48), propped on the left hand; the until (0.6) is not met there, so the
# phase waits out its timeout and arms_up, taking the arms overhead, lets the body onto its chest (handing over
# sooner, at 0.45, lost a walking fall in high_squat). Found by CMA-ES over both poses, their blends and the
# gain (objective: chest down 1 s after the prone sequence starts, from lay_down supine), rounded to whole
# degrees; measured in docs/reactive.md section 8 (from lay_down supine and after the backward falls).
WIND: dict[str, Any] = {"name": "wind", "blend": 0.22, "hold": 0.9, "timeout": 3.0, "head_up": True, "gain": 1.05,
                        "pose": {"left_shoulder_y": 52, "left_shoulder_x": 11, "left_shoulder_z": 37, "left_elbow": 47,
                                 "right_shoulder_y": -12, "right_shoulder_x": -29, "left_hip_y": 80, "left_hip_x": 22,
                                 "left_hip_z": 18, "left_knee": 116, "right_hip_y": 4, "right_hip_x": 40,
                                 "right_knee": 12, "waist_z": 10, "waist_x": 3, "waist_y": -12}}
ROLL_OVER: dict[str, Any] = {"name": "roll_over", "blend": 0.32, "hold": 0.3, "timeout": 2.5, "head_up": True,
                             "gain": 1.05, "until": {"chest_down": 0.6},
                             "pose": {"left_shoulder_y": 66, "left_shoulder_x": 7, "left_shoulder_z": -34,
                                      "left_elbow": 52, "right_shoulder_y": -59, "right_shoulder_x": -19,
                                      "left_hip_y": 64, "left_hip_x": 24, "left_hip_z": 19, "left_knee": 43,
                                      "right_hip_y": -9, "right_hip_x": -5, "right_knee": 11, "waist_z": -33,
                                      "waist_x": -29, "waist_y": 60}}
SUPINE: list[dict[str, Any]] = [WIND, ROLL_OVER, *PRONE]
ASSISTED = {"prone": PRONE_ASSISTED, "supine": SUPINE_ASSISTED, "side": SIDE_ASSISTED}


def mirrored(pose: dict[str, float]) -> dict[str, float]:
    """A pose table (gambol humanoid names, deg) for the other side: right_ and left_ swapped, the sideways
    central joints negated (character.yaml `mirror`; the limbs' axes are mirrored, so their signs stay)."""
    out: dict[str, float] = {}
    for key, value in pose.items():
        if key.startswith("right_"):
            out["left_" + key[6:]] = value
        elif key.startswith("left_"):
            out["right_" + key[5:]] = value
        else:
            out[key] = -value if key in ("waist_x", "waist_z", "neck_x") else value
    return out


class GetUpController(ReactiveController):
    """From lying (prone or supine) to standing by a sequence of poses with feedback."""

    name: ClassVar[str] = "getup"
    CLAIMS: ClassVar[tuple[str, ...]] = ("*",)
    PARAMS: ClassVar[dict[str, Param]] = {
        "character": Param("str", "humanoid", "character (name or character.yaml) whose roles name the parts"),
        "pelvis": Param("str", "", "pelvis body (default: the character's `pelvis` role)"),
        "torso": Param("str", "", "upper body (default: the `torso` role)"),
        "feet": Param("list", [], "foot bodies (default: the `right_foot`, `left_foot` roles)"),
        "prone": Param("list", copy.deepcopy(PRONE), "phases from prone (see the module doc)"),
        "supine": Param("list", copy.deepcopy(SUPINE), "phases from supine"),
        "side": Param("list", copy.deepcopy(SIDE), "phases from lying on the side (default: roll, then prone's)"),
        "assist": Param("bool", False, "the animator's hand: the default prone, side and supine sequences with "
                        "the helper forces (pelvis and head assist in lift and rise, measured in help_s); off: the "
                        "body's own torques only. Sequences given in prone/supine/side are used as given"),
        "pose_gain": Param("float", 1.0, "ks_pose of the get-up poses", min=0.05),
        "stand_params": Param("dict", {},
                              "params of the balance stance used by `stand` phases (gambol.reactive.balance)"),
        "flatten_s": Param("float", 0.5, "s to lie flat before the sequence (0: start at once)", min=0.0),
        "max_attempts": Param("int", 3, "restarts before giving up", min=1),
        "lying_height": Param("float", 0.45, "automatic: pelvis below this fraction of standing_height ...",
                              min=0.0, max=1.0),
        "still_speed": Param("float", 0.15, "... and the COM slower than this (m/s) for still_time", min=0.0),
        "still_time": Param("float", 0.5, "s", min=0.0),
        "engage_blend": Param("float", 0.2, "s to blend in from the lower layers", min=0.0),
        "head_up_deg": Param("float", 45.0, "neck feedback of the flatten phase and of phases with `head_up: true` "
                             "(fall.head_up: the head turned away from the ground)", min=0.0, max=60.0),
    }

    _PHASE_KEYS = {"name", "pose", "blend", "hold", "timeout", "until", "balance", "gravity", "on_timeout", "gain",
                   "help_push", "planar", "assist", "stand", "head_up", "mirror"}
    _UNTIL_KEYS = {"pelvis_above", "torso_up", "feet_down", "still", "com_over_feet", "only_feet", "chest_down"}

    def configure(self) -> None:
        if self.params["assist"]:
            defaults = {"prone": PRONE, "supine": SUPINE, "side": SIDE}
            for which, seq in ASSISTED.items():
                if self.params[which] == defaults[which]:   # not set by the user: the assisted default
                    self.params[which] = copy.deepcopy(seq)
        for which in ("prone", "supine", "side"):
            if not self.params[which]:
                raise ParamError(f"{self.label}: {which}: a sequence needs at least one phase", which)
            for i, ph in enumerate(self.params[which]):
                if not isinstance(ph, dict) or "pose" not in ph:
                    raise ParamError(f"{self.label}: {which}[{i}] must be a map with a pose", which)
                bad = set(ph) - self._PHASE_KEYS
                if bad:
                    raise ParamError(f"{self.label}: {which}[{i}] ({ph.get('name', '?')}): unknown key "
                                     f"{sorted(bad, key=str)[0]!r} (known: {', '.join(sorted(self._PHASE_KEYS))})",
                                     which)
                self._check_phase(which, i, ph)
                bad = set(ph.get("until") or {}) - self._UNTIL_KEYS
                if bad:
                    raise ParamError(f"{self.label}: {which}[{i}] until: unknown condition "
                                     f"{sorted(bad, key=str)[0]!r} (known: {', '.join(sorted(self._UNTIL_KEYS))})",
                                     which)
        # bodies by role, checked now (a missing role: RoleError naming the character file and the role)
        p = self.params
        roles = self.roles = roles_of(p["character"])
        who = f"controller {self.label!r}"
        roles.require(["bodies.pelvis", "bodies.torso", "bodies.right_foot", "bodies.left_foot"], who)
        p["pelvis"] = p["pelvis"] or roles.body("pelvis", who)
        p["torso"] = p["torso"] or roles.body("torso", who)
        p["feet"] = list(p["feet"] or (roles.body("right_foot", who), roles.body("left_foot", who)))
        self._body_set = frozenset(roles.bodies.values()) | {p["pelvis"], p["torso"], *p["feet"]}
        self._legs = frozenset(roles.bodies[f"{s}_{part}"] for s in SIDES for part in ("thigh", "shin", "foot")
                               if f"{s}_{part}" in roles.bodies)
        # the phase tables are in the gambol humanoid's names: identity there, moved by role elsewhere
        self.native = all(role_joint(roles, f"{side}_{key}") == (f"{side}_{key}", 1.0) for side in SIDES
                          for key in STAND_DEG if key not in CENTRAL_ROLES) and all(
            role_joint(roles, k) in (None, (k, 1.0)) for k in CENTRAL_ROLES)
        self.reset()

    def _check_phase(self, which: str, i: int, ph: dict[str, Any]) -> None:
        """A phase's values, checked at configure (they are read only once the get-up runs, seconds after a
        fall: a bad one then faults the chain with the character on the floor). ParamError naming the param."""
        where = f"{self.label}: {which}[{i}] ({ph.get('name', '?')})"

        def number(x: Any) -> bool:
            return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)

        pose = ph["pose"]
        if not isinstance(pose, dict):
            raise ParamError(f"{where}: pose must be a map JOINT: degrees, got {type(pose).__name__}", which)
        for key, v in pose.items():
            k = str(key)
            base = k[6:] if k.startswith("right_") else k[5:] if k.startswith("left_") else k
            if base not in STAND_DEG:
                names = [*STAND_DEG, *(f"{s}_{n}" for s in SIDES for n in STAND_DEG if n not in CENTRAL_ROLES)]
                raise ParamError(f"{where}: pose: unknown joint {key!r}{did_you_mean(k, names)} (the gambol "
                                 f"humanoid's names, with or without right_/left_: {', '.join(STAND_DEG)})", which)
            if not number(v) or abs(v) > 360.0:
                raise ParamError(f"{where}: pose: {key!r} must be a finite number of degrees within -360..360, "
                                 f"got {v!r}", which)
        for key in ("blend", "hold", "timeout", "gain", "balance", "gravity"):
            if key in ph and (not number(ph[key]) or (key != "balance" and ph[key] < 0.0)):
                raise ParamError(f"{where}: {key} must be a finite number" + ("" if key == "balance" else " >= 0")
                                 + f", got {ph[key]!r}", which)
        if ph.get("on_timeout", "next") not in ("next", "restart"):
            raise ParamError(f"{where}: on_timeout must be next or restart, got {ph['on_timeout']!r}", which)
        until = ph.get("until") or {}
        if not isinstance(until, dict):
            raise ParamError(f"{where}: until must be a map CONDITION: value, got {type(until).__name__}", which)
        for key, v in until.items():
            if key not in self._UNTIL_KEYS:
                continue                        # (an unknown condition: said next, with the known ones)
            if key in ("feet_down", "only_feet") and not isinstance(v, bool):
                raise ParamError(f"{where}: until {key} must be true or false, got {v!r}", which)
            if key not in ("feet_down", "only_feet") and not number(v):
                raise ParamError(f"{where}: until {key} must be a finite number, got {v!r}", which)

    def _role_body(self, name: str) -> str:
        """A body named in a phase table (`Pelvis`, `Head`, `Torso`): its role's body on this character."""
        role = {"Pelvis": "pelvis", "Torso": "torso", "Head": "head"}.get(name)
        return self.roles.bodies.get(role, name) if role else name

    def reset(self) -> None:
        self.sequence: list[dict[str, Any]] = []
        self.which = ""
        self.phase = 0
        self.phase_t0 = 0.0
        self.t_start = 0.0
        self.done = False
        self.standing = False     # activated while already standing: done at once, nothing sent
        self.failed = False
        self.attempts = 0
        self.gravity = 1.0
        self.gravity_since = 0.0
        self.planar = False
        self.planar_since = 0.0
        self.assist_t: dict[int, float] = {}
        self.stand_ctl = None
        self.stand_phase = -1
        self.stand_from = 0.0
        self._pending_planar: list[bool] = []
        self.help_s: dict[str, float] = {}
        self.still_since: float | None = None
        self.log: list[dict[str, Any]] = []
        self._pending_events: list[tuple[str, dict[str, Any]]] = []
        self._pending_physics: list[float] = []
        self._pending_pushes: list[tuple[str, list[float], float]] = []

    # -- activation ---------------------------------------------------------------------------------------
    def lying_still(self, view: StateView) -> bool:
        p = self.params
        h = view.standing_height or 1.0
        low = float(view.pos(p["pelvis"])[2]) < p["lying_height"] * h
        still = norm(view.com_vel) < p["still_speed"]
        if low and still:
            if self.still_since is None:
                self.still_since = view.time
            return view.time - self.still_since >= p["still_time"]
        self.still_since = None
        return False

    def auto_condition(self, view: StateView) -> str | None:
        if not self.active:
            return "activate" if self.lying_still(view) else None
        return "deactivate" if (self.done or self.failed) else None

    def on_activate(self, view: StateView | None, reason: str) -> None:
        self.reset()
        if view is not None:
            self.t_start = view.time
            self._begin(view)

    def _begin(self, view: StateView) -> None:
        """Start the get-up, unless the character already stands (the sequences' own end condition: it would lie
        down first, the flatten phase throws a standing body to the floor): then it is done at once, sends no
        targets and says so (event getup {what: getup_done, reason: already standing})."""
        if self.condition_met(view, _STANDING):
            self.done = self.standing = True
            self._pending_events.append(("getup_done", {"sequence": "", "seconds": 0.0,
                                                        "reason": "already standing"}))
            return
        self.start_sequence(view)

    def on_deactivate(self, view: StateView | None, reason: str) -> None:
        if self.gravity != 1.0:
            self._set_gravity(1.0, view.time if view else 0.0)
        if self.planar:
            self._set_planar(False, view.time if view else 0.0)

    def start_sequence(self, view: StateView) -> None:
        if self.params["flatten_s"] > 0.0 and self.which != "flatten":
            # first lie flat (arms along the body, legs straight): whatever the fall left, the get-up then
            # starts from a plain prone or supine position
            self.which = "flatten"
            self.sequence = [{"name": "flatten", "blend": 0.5, "hold": self.params["flatten_s"],
                              "timeout": self.params["flatten_s"] + 2.0, "until": {"still": 0.2},
                              "head_up": self.params["head_up_deg"],
                              "pose": {"shoulder_x": 5, "elbow": 5, "knee": 2, "ankle_y": 0}}]
            self._enter(0, view)
            return
        self.which = lying_side(view, self.params["torso"])  # prone, supine or side
        self.sequence = self.params[self.which]
        self.attempts += 1
        self._enter(0, view)

    def _enter(self, i: int, view: StateView) -> None:
        self.phase = i
        self.phase_t0 = view.time
        self.start_ramp(view, float(self.sequence[i].get("blend", 0.5)))
        ph = self.sequence[i]
        self.log.append({"t": view.time, "phase": ph.get("name", str(i)), "sequence": self.which})
        self._pending_events.append(("phase", {"phase": ph.get("name", str(i)), "sequence": self.which,
                                               "attempt": self.attempts}))
        g = float(ph.get("gravity", 1.0))
        if g != self.gravity:
            self._set_gravity(g, view.time)
        if "planar" in ph and bool(ph["planar"]) != self.planar:
            self._set_planar(bool(ph["planar"]), view.time)
        hp = ph.get("help_push")
        if hp:
            # a helper force given in the heading frame (x forward), applied once for its duration
            f = np.asarray(hp.get("force", [0.0, 0.0, 0.0]), dtype=float)
            H = rot2(yaw_of(view.rot(self.params["pelvis"])))
            fw = [*(H @ f[:2]), float(f[2])]
            dur = float(hp.get("duration", 0.3))
            body = self._role_body(str(hp.get("body", self.params["pelvis"])))
            self._pending_pushes.append((body, fw, dur))
            key = f"push_{body}_Ns"
            self.help_s[key] = round(self.help_s.get(key, 0.0) + norm(fw) * dur, 6)
            self._pending_events.append(("help", {"op": "push", "body": body, "force": [round(x, 3) for x in fw],
                                                  "duration": dur}))

    def _stand_targets(self, view: StateView, spec: dict[str, Any]) -> dict[str, float]:
        """Rise with the balance controller's stance (feet flat, pelvis upright over the support) while its
        pelvis height goes from where it is at the phase start to `to` (fraction of standing) in `seconds`."""
        from .balance import BalanceController

        if self.stand_ctl is None:
            self.stand_ctl = BalanceController({"stepping": False, "activation": "interactive", "hip_p": 0.0,
                                                "hip_d": 0.0, "character": self.params["character"],
                                                **self.params["stand_params"]},
                                               label=f"{self.label}.stand")
        bc = self.stand_ctl
        h = view.standing_height or 1.0
        if self.stand_phase != self.phase:
            self.stand_phase = self.phase
            self.stand_from = float(view.pos(self.params["pelvis"])[2]) / h
            bc.reset()
        frac = min(1.0, (view.time - self.phase_t0) / max(1e-6, float(spec.get("seconds", 2.0))))
        to = float(spec.get("to", 0.963))
        bc.params["pelvis_height"] = self.stand_from + (to - self.stand_from) * frac
        t = bc.update(view)
        return dict(t.q) if t is not None else {}

    def _assist(self, view: StateView, a: dict[str, Any], slot: int = 0) -> None:
        """A helper force (the animator's hand) on one body, as short pushes every `period` seconds:
        vertical PD toward `height` * standing_height, horizontal PD moving the body over the feet,
        clamped to `max` N. The impulse is summed in the report (help_s: assist_<body>_Ns)."""
        period = float(a.get("period", 0.05))
        if view.time - self.assist_t.get(slot, -1e9) < period - 1e-9:
            return
        self.assist_t[slot] = view.time
        body = self._role_body(str(a.get("body", self.params["pelvis"])))
        h = view.standing_height or 1.0
        pos = view.pos(body)
        vel = view.com_vel
        fz = float(a.get("kp", 1500.0)) * (float(a.get("height", 0.5)) * h - pos[2]) \
            - float(a.get("kd", 200.0)) * vel[2]
        fz = max(0.0, fz)
        fxy = np.zeros(2)
        if a.get("over_feet", True):
            feet = mean_rows([view.pos(f) for f in self.params["feet"]])
            H = rot2(yaw_of(view.rot(self.params["pelvis"])))
            target = feet[:2] + H @ np.array([float(a.get("ahead", 0.05)), 0.0])
            fxy = float(a.get("kp_xy", 800.0)) * (target - view.com[:2]) - float(a.get("kd_xy", 150.0)) * vel[:2]
        f = np.array([fxy[0], fxy[1], fz])
        n = norm(f)
        fmax = float(a.get("max", 300.0))
        if n > fmax:
            f *= fmax / n
            n = fmax
        if n < 1.0:
            return
        self._pending_pushes.append((body, [float(x) for x in f], period))
        key = f"assist_{body}_Ns"
        self.help_s[key] = round(self.help_s.get(key, 0.0) + n * period, 6)
        self.help_s["assist_peak_N"] = round(max(self.help_s.get("assist_peak_N", 0.0), n), 3)

    def _set_planar(self, on: bool, t: float) -> None:
        if self.planar:
            self.help_s["planar"] = round(self.help_s.get("planar", 0.0) + (t - self.planar_since), 6)
        self.planar = on
        self.planar_since = t
        self._pending_planar.append(on)
        self._pending_events.append(("help", {"op": "planar", "on": on}))

    def _set_gravity(self, scale: float, t: float) -> None:
        if self.gravity != 1.0:
            key = f"gravity_{self.gravity:g}"
            self.help_s[key] = round(self.help_s.get(key, 0.0) + (t - self.gravity_since), 6)
        self.gravity = scale
        self.gravity_since = t
        self._pending_physics.append(scale)
        self._pending_events.append(("help", {"op": "gravity", "scale": scale}))

    # -- conditions ---------------------------------------------------------------------------------------
    def condition_met(self, view: StateView, until: dict[str, Any]) -> bool:
        p = self.params
        h = view.standing_height or 1.0
        if "pelvis_above" in until and float(view.pos(p["pelvis"])[2]) < float(until["pelvis_above"]) * h:
            return False
        if "torso_up" in until and float(view.rot(p["torso"])[2, 2]) < float(until["torso_up"]):
            return False
        if until.get("feet_down") and not all(view.touching(f, self._own_legs()) for f in p["feet"]):
            return False
        if "chest_down" in until and -float(view.rot(p["torso"])[2, 0]) < float(until["chest_down"]):
            return False
        if "still" in until and norm(view.com_vel) > float(until["still"]):
            return False
        if "com_over_feet" in until and abs(self._com_behind_feet(view)) > float(until["com_over_feet"]):
            return False
        if until.get("only_feet"):
            touching = view.bodies_touching_ground(self._character(view))
            if not touching or not touching <= set(p["feet"]):
                return False
        return True

    def _character(self, view: StateView) -> frozenset[str]:
        return frozenset(n for n in view.body_names if n in self._body_set)

    def _own_legs(self) -> frozenset[str]:
        return self._legs

    # -- control ------------------------------------------------------------------------------------------
    def update(self, view: StateView) -> Targets | None:
        if not self.sequence and not self.standing:
            self._begin(view)
        if self.standing:
            return None
        ph = self.sequence[self.phase]
        t_in = view.time - self.phase_t0
        if t_in >= float(ph.get("hold", 0.5)) and self.condition_met(view, ph.get("until") or {}):
            if self.phase + 1 < len(self.sequence):
                self._enter(self.phase + 1, view)
            elif self.which == "flatten":
                self.start_sequence(view)
            else:
                self.done = True
                self._pending_events.append(("getup_done", {"sequence": self.which,
                                                            "seconds": round(view.time - self.t_start, 3)}))
        elif t_in > float(ph.get("timeout", 5.0)):
            if self.which == "flatten":
                self.start_sequence(view)
            elif ph.get("on_timeout", "next") == "restart" or self.phase + 1 >= len(self.sequence):
                if self.attempts >= self.params["max_attempts"]:
                    self.failed = True
                    self._pending_events.append(("getup_failed", {"sequence": self.which,
                                                                  "phase": ph.get("name", "")}))
                else:
                    self.start_sequence(view)
            else:
                self._enter(self.phase + 1, view)
        ph = self.sequence[self.phase]
        assists = ph.get("assist") or []
        for i, a in enumerate(assists if isinstance(assists, list) else [assists]):
            self._assist(view, a, i)
        q = self.pose_targets(view, ph)
        if ph.get("head_up"):
            # the neck turns the head away from the ground (fall.head_up), after the phase's pose
            deg = self.params["head_up_deg"] if ph["head_up"] is True else float(ph["head_up"])
            up = head_up(view, self.params["torso"], deg)
            q.update(up if self.native else by_roles(self.roles, up))
        if ph.get("stand"):
            q.update(self._stand_targets(view, ph["stand"]))
        return Targets(q=q, pose_gain=float(ph.get("gain", self.params["pose_gain"])),
                       pose=f"getup:{ph.get('name', self.phase)}")

    def pose_targets(self, view: StateView, ph: dict[str, Any]) -> dict[str, float]:
        deg = dict(STAND_DEG)
        pose = {k: float(v) for k, v in (ph.get("pose") or {}).items()}
        if ph.get("mirror") == "right_up" and float(view.rot(self.params["torso"])[2, 1]) < 0.0:
            pose = mirrored(pose)      # the torso's left axis points down: the right side is up
        deg.update(pose)
        if not self.native:
            return by_roles(self.roles, self._humanoid_targets(view, ph, deg))
        q: dict[str, float] = {}
        for key, value in deg.items():
            if view.has_joint(key):
                q[key] = math.radians(value)
            else:
                for side in SIDES:
                    name = f"{side}_{key}"
                    if view.has_joint(name):
                        q[name] = math.radians(value)
        k = float(ph.get("balance", 0.0))
        if k:
            e = self._com_behind_feet(view)
            lean = clamp(-k * e, -0.5, 0.5)
            for side in SIDES:
                for j in (f"{side}_hip_y", f"{side}_ankle_y"):
                    if j in q:
                        q[j] += lean
        return q

    def _humanoid_targets(self, view: StateView, ph: dict[str, Any], deg: dict[str, float]) -> dict[str, float]:
        """The phase's targets in the gambol humanoid's names (by_roles moves them to this character)."""
        q: dict[str, float] = {}
        for key, value in deg.items():
            sided = key.startswith(("right_", "left_"))
            names = [key] if key in CENTRAL_ROLES or sided else [f"{side}_{key}" for side in SIDES]
            for name in names:
                q[name] = math.radians(value)
        k = float(ph.get("balance", 0.0))
        if k:
            lean = clamp(-k * self._com_behind_feet(view), -0.5, 0.5)
            for side in SIDES:
                for j in (f"{side}_hip_y", f"{side}_ankle_y"):
                    q[j] += lean
        return q

    def _com_behind_feet(self, view: StateView) -> float:
        p = self.params
        feet = mean_rows([view.pos(f) for f in p["feet"]])
        H = rot2(yaw_of(view.rot(p["pelvis"])))
        e = H.T @ (view.com[:2] - feet[:2] - H @ np.array([0.05, 0.0]))
        v = H.T @ view.com_vel[:2]
        return float(e[0] + 0.3 * v[0])

    # -- Controller protocol: flush events and physics after the base sent the targets ---------------------
    def step(self, state: dict[str, Any], out) -> None:
        super().step(state, out)
        t = float(state["time"])
        for scale in self._pending_physics:
            out.physics("gravity", scale=scale)
        self._pending_physics.clear()
        for on in self._pending_planar:
            out.physics("planar", on=on)
        self._pending_planar.clear()
        for body, force, duration in self._pending_pushes:
            out.push(body, force, duration)
        self._pending_pushes.clear()
        for what, data in self._pending_events:
            out.event("getup", t, controller=self.label, what=what, **data)
        self._pending_events.clear()

    def stats(self) -> dict[str, Any]:
        out = super().stats()
        out.update({"sequence": self.which, "phases": self.log[-20:], "help_s": dict(self.help_s),
                    "done": self.done, "failed": self.failed, "attempts": self.attempts})
        return out
