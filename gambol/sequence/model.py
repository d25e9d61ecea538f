"""The parsed form of a sequence file: plain dataclasses, built and checked by gambol.sequence.loader.

Names (poses, joints, bodies, sensors, states) are already resolved and known to exist when these are
built; mirrored states are expanded into full states. Angles are radians here (files say degrees).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

# trigger kinds of a transition (one per transition, or none: then `after` alone is a timer)
TRIGGERS = ("contact", "sensor", "action", "command", "event")
CONTACT_PHASES = ("begin", "end", "touching", "apart")


@dataclass(frozen=True)
class Guard:
    """`if: flag` / `if: not flag`: the action or transition counts only when the flag has that value."""

    flag: str
    value: bool = True


@dataclass
class Action:
    """Something sent on entering or leaving a state (or a sequence)."""

    kind: str                       # physics | attach | detach | push | command | event
    fields: dict[str, Any]          # message fields (PhysicsCommand: op, body, args; Attach: link, obj; ...)
    where: str = ""
    guard: Guard | None = None


@dataclass
class Contact:
    a: str                          # body name, `*`, `world` (the ground) or `skeleton` (any character body)
    b: str
    min_force: float = 0.0          # N: "in contact" means the summed normal force is at least this (and > 0)
    phase: str = "begin"            # begin | end (edges) | touching | apart (levels)


@dataclass
class Trigger:
    kind: str                       # one of TRIGGERS
    name: str = ""                  # sensor / action / command / event name
    contact: Contact | None = None
    level: bool = False             # sensors: fire while active (True) or when it becomes active (False)
    active: bool = True             # sensors: wait for active (True) or inactive (False)
    match: dict[str, Any] = field(default_factory=dict)   # action args / event data that must match

    @property
    def instant(self) -> bool:
        """Can this trigger be true on the very first tick in a state (a level condition)?"""
        if self.kind == "contact":
            return self.contact is not None and self.contact.phase in ("touching", "apart")
        if self.kind == "sensor":
            return self.level
        return False


@dataclass
class Transition:
    to: str                         # state name in the same sequence ("" when `sequence` is set)
    sequence: str = ""              # switch to this sequence (its start state) instead
    after: float | None = None      # seconds in the state before it may fire (alone: a timer)
    trigger: Trigger | None = None
    guard: Guard | None = None
    where: str = ""

    @property
    def instant(self) -> bool:
        if self.after is not None and self.after > 0:
            return False
        return self.trigger is None or self.trigger.instant

    def describe(self) -> str:
        t = self.trigger
        if t is None:
            return f"timer {self.after:g} s"
        if t.kind == "contact" and t.contact is not None:
            c = t.contact
            return f"contact {c.phase} {c.a}/{c.b}" + (f" >= {c.min_force:g} N" if c.min_force else "")
        return f"{t.kind} {t.name}"


@dataclass
class Balance:
    """SIMBICON balance feedback on one joint: theta_d = theta_d0 + cd*d + cv*v (rad, m, m/s).

    d: COM minus the reference point (mean of `ref` bodies) along `axis` of the root's heading frame,
    v: COM velocity along it. frame world: theta_d is the child link's angle in the world (pitch
    compensated), as SIMBICON's swing hip; joint: the joint angle itself (e.g. an ankle strategy)."""

    joint: str
    ref: tuple[str, ...]
    cd: float
    cv: float
    axis: str = "forward"           # forward | left
    frame: str = "world"            # world | joint
    lo: float = -np.inf             # clamp theta_d (rad)
    hi: float = np.inf
    # a dead band (rad) on the offset cd*d + cv*v: only the part outside [band_lo, band_hi] is added, so a term
    # whose band holds the undisturbed gait's offsets acts on a push alone (walk3d's torso lean); None: no band
    band: tuple[float, float] | None = None


@dataclass
class Upright:
    """Hold the root (pelvis) attitude in the world through one joint (SIMBICON's stance hip):
    target = q + s*((angle - angle_d) + kd/kp * rate), |target - q| <= max_torque / (kp*pose_gain).

    axis pitch: the forward lean (`pitch` is its goal; a hip_y); roll: the sideways tilt (`pitch` holds the roll
    goal; a hip_x); yaw: the heading (a hip_z), whose goal is the sequencer's heading: it starts where the root
    faces, the `steer` turn moves it, and with `track` > 0 it is trimmed so the body travels that way, not only
    faces it (the gait's sideways drift: rad of trim per rad of travel-direction error per second)."""

    joint: str
    pitch: float = 0.0              # desired lean (rad): forward for axis pitch, sideways for roll; unused for yaw
    kp: float = 800.0               # N m/rad, becomes the joint's ks_joint in this state
    kd: float = 100.0               # N m s/rad on the rate
    joint_kd: float = 10.0          # the joint's own damping while upright control runs
    max_torque: float = 300.0       # N m
    axis: str = "pitch"             # pitch | roll | yaw
    track: float = 0.0              # yaw only: travel-direction trim gain (1/s); 0 holds the heading alone
    add: bool = False               # the correction adds to the pose's angle (a tracked clip) instead of to q
    gain: float = 1.0               # add only: rad of joint correction per rad of attitude error


@dataclass
class StateSpec:
    name: str
    where: str
    pose: str = ""                  # pose library name (for events); may be empty when only `joints` are set
    joints: tuple[str, ...] = ()    # joints this state sets
    q: np.ndarray = field(default_factory=lambda: np.zeros(0))      # rad, per `joints`
    ks: np.ndarray = field(default_factory=lambda: np.zeros(0))     # ks_joint per `joints` (NaN: default)
    kd: np.ndarray = field(default_factory=lambda: np.zeros(0))
    pose_gain: float = 1.0
    blend: float = 0.1
    feedback: list[Balance | Upright] = field(default_factory=list)
    enter: list[Action] = field(default_factory=list)
    exit: list[Action] = field(default_factory=list)
    transitions: list[Transition] = field(default_factory=list)
    stop: bool = False
    release: bool = False
    key: tuple[str, ...] = ()       # joints whose tracking is measured in the report
    mirror_of: str = ""
    pose_label: str = ""            # what the PoseTarget's `pose` field says
    clip: Any = None                # a gambol.motion.clip.Clip streamed every tick (`clip:`), or None
    clip_loop: bool = False
    clip_from: float = 0.0          # s into the clip where the state starts streaming it
    clip_lead: bool = False         # targets run ahead by the clip's per-joint `lead` (PD lag compensation)
    clip_follow: tuple[float, float] | None = None   # (kx rad/m, kv rad/(m/s)): lean to follow the clip's root


@dataclass
class SensorSpec:
    name: str
    kind: str                       # sequencer-side kinds (gambol.sequence.conditions.KINDS) or `sim`
    where: str
    params: dict[str, Any] = field(default_factory=dict)
    event: str = "sensor"           # kind of the sim's event for `from: sim` sensors


@dataclass
class SteerSpec:
    """What the `steer` command (the left stick, through the director) changes while a sequence runs.

    The walk's speed follows its forward lean (measured for walk2d: -4 deg 0.15 m/s, 0 deg 0.33, 4 deg 0.48,
    8 deg 0.66), so a `speed` command leans every `upright` term: pitch_d = pitch + lean_per_speed * speed,
    kept inside `lean_range`. `speed` is the stick's signed request (y * max_speed): 0 is the walk's own
    speed, positive faster, negative slower. `turn` has nothing to act on in a planar walk."""

    lean_per_speed: float           # rad of extra lean per unit of `speed`
    lean_lo: float                  # rad: the lean (the upright term's pitch plus the offset) stays inside
    lean_hi: float
    where: str = ""
    turn_rate: float = 0.0          # rad/s the heading goal turns per unit of `turn` (a `yaw` upright follows it)


@dataclass
class SequenceSpec:
    name: str
    where: str
    file: str
    start: str
    states: dict[str, StateSpec]
    transitions: list[Transition] = field(default_factory=list)   # checked in every state, after its own
    enter: list[Action] = field(default_factory=list)
    exit: list[Action] = field(default_factory=list)
    sensors: dict[str, SensorSpec] = field(default_factory=dict)
    expiry: float = 0.3
    layer: str = "keyframe"
    doc: str = ""
    steer: SteerSpec | None = None


@dataclass
class Book:
    """Every sequence loaded for one sequencer, with the flags that guard actions and transitions."""

    sequences: dict[str, SequenceSpec]
    flags: dict[str, bool]
    files: list[str]
    first: str = ""
