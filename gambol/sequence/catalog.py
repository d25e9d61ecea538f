"""What a sequence file may name: the character's joints, poses and bodies, the scene's bodies.

Built once from a `CharacterModel` (gambol.sim.model: the sequencer node loads one at configure time, no
simulation) or a `World` (the in-process harness passes its own), then used for validation and, at run time, for the
joint order, the pose library and the mirror map. Nothing here touches MuJoCo after construction.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from gambol.sim.poses import Pose, PoseLibrary

GROUND_NAMES = ("world", "ground", "floor")   # all mean MuJoCo's world body (the floor plane lives there)
ANY_BODY = "*"
ANY_CHARACTER = ("skeleton", "@character")


@dataclass
class Catalog:
    character: str
    joint_names: list[str]
    lo: np.ndarray                    # rad
    hi: np.ndarray
    ks_joint: np.ndarray              # the character's ks per joint (N m/rad)
    pitch_sign: dict[str, float]      # +1 / -1: a positive angle pitches the child about +y (lateral axis); 0: no
    poses: PoseLibrary
    mirror: dict[str, tuple[str, float]]
    body_names: list[str]
    character_bodies: list[str]
    root: str
    standing_height: float
    mirror_pairs: tuple[tuple[str, str], ...] = (("right_", "left_"),)
    link_aliases: dict[str, str] | None = None
    roll_sign: dict[str, float] | None = None   # the same about +x (forward axis)
    yaw_sign: dict[str, float] | None = None    # the same about +z (up)

    @classmethod
    def from_world(cls, world: Any) -> Catalog:
        m = world.model
        signs: dict[str, float] = {}
        rolls: dict[str, float] = {}
        yaws: dict[str, float] = {}
        for name in world.joint_names:
            jid = m.joint(name).id
            axis = np.asarray(m.jnt_axis[jid], dtype=float)
            signs[name] = float(np.sign(axis[1])) if abs(axis[1]) > 0.9 else 0.0
            rolls[name] = float(np.sign(axis[0])) if abs(axis[0]) > 0.9 else 0.0
            yaws[name] = float(np.sign(axis[2])) if abs(axis[2]) > 0.9 else 0.0
        mirror_cfg = (world.character_cfg.get("mirror") or {}) if isinstance(world.character_cfg, dict) else {}
        pairs = tuple(tuple(p) for p in mirror_cfg.get("swap", [["right_", "left_"]]))
        return cls(character=str(world.source.name), joint_names=list(world.joint_names),
                   lo=np.asarray(world.joints.lo, dtype=float), hi=np.asarray(world.joints.hi, dtype=float),
                   ks_joint=np.asarray(world.joints.ks, dtype=float), pitch_sign=signs, poses=world.poses,
                   mirror=dict(world.mirror), body_names=list(world.body_names),
                   character_bodies=list(world.character_bodies), root=str(world.character_root),
                   standing_height=float(world.standing_height), mirror_pairs=pairs,  # type: ignore[arg-type]
                   link_aliases={str(k): str(v) for k, v in (world.character_cfg.get("link_aliases") or {}).items()},
                   roll_sign=rolls, yaw_sign=yaws)

    @classmethod
    def build(cls, scene: str = "flat", character: str = "humanoid") -> Catalog:
        from gambol.sim.model import CharacterModel

        return cls.from_world(CharacterModel(scene, character))

    # -- names -----------------------------------------------------------------------------------------
    def axis_sign(self, joint: str, axis: str) -> float:
        """+1 / -1 when the joint turns its child about the root frame's +y (pitch), +x (roll) or +z (yaw), else 0."""
        table = {"pitch": self.pitch_sign, "roll": self.roll_sign, "yaw": self.yaw_sign}[axis] or {}
        return float(table.get(joint, 0.0))

    def joint_index(self, name: str) -> int:
        return self.joint_names.index(name)

    def is_body(self, name: str) -> bool:
        return name in self.body_names or name in GROUND_NAMES or name == ANY_BODY or name in ANY_CHARACTER

    def link_body(self, name: str) -> str:
        """A link alias (RightArm) resolved to its body (RightHand)."""
        return (self.link_aliases or {}).get(name, name)

    def is_character_link(self, name: str) -> bool:
        return self.link_body(name) in self.character_bodies

    def mirror_joint(self, name: str) -> tuple[str, float]:
        return self.mirror.get(name, (name, 1.0))

    def mirror_name(self, name: str) -> str:
        """Right <-> left in a body or link name (RightFoot <-> LeftFoot, right_hand <-> left_hand)."""
        if name in self.mirror:
            return self.mirror[name][0]
        for a, b in self.mirror_pairs:
            for x, y in ((a, b), (b, a), (a.capitalize().rstrip("_"), b.capitalize().rstrip("_")),
                         (b.capitalize().rstrip("_"), a.capitalize().rstrip("_"))):
                if x and name.startswith(x):
                    return y + name[len(x):]
        return name

    def mirror_pose_arrays(self, joints: tuple[str, ...], q: np.ndarray, ks: np.ndarray, kd: np.ndarray
                           ) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
        out: dict[str, tuple[float, float, float]] = {}
        for j, v, s, d in zip(joints, q, ks, kd, strict=True):
            other, sign = self.mirror_joint(j)
            out[other] = (sign * float(v), float(s), float(d))
        order = tuple(j for j in self.joint_names if j in out)
        return (order, np.array([out[j][0] for j in order]), np.array([out[j][1] for j in order]),
                np.array([out[j][2] for j in order]))

    def pose(self, name: str) -> Pose:
        return self.poses.get(name)

    def clamp(self, joint: str, rad: float) -> float:
        i = self.joint_index(joint)
        return min(max(rad, float(self.lo[i])), float(self.hi[i]))

    def degrees_range(self, joint: str) -> tuple[float, float]:
        i = self.joint_index(joint)
        return math.degrees(self.lo[i]), math.degrees(self.hi[i])


def repose_states(book: Any, old: Pose | None, new: Pose) -> list[Any]:
    """A pose changed while running (the studio saved it: event `pose`): every state of ``book`` built from
    it takes the new angles and gains, in place. A state's own `joints:` overrides stay (a joint whose value is
    not the old pose's was set inline); joints the new pose adds to a state are not added (the state's joint
    set is fixed when the file loads). Returns the states changed."""
    fresh = {j: (float(q), float(s), float(d)) for j, q, s, d in zip(new.joints, new.q_rad, new.ks, new.kd,
                                                                       strict=True)}
    before = {} if old is None else {j: float(q) for j, q in zip(old.joints, old.q_rad, strict=True)}
    changed = []
    for seq in book.sequences.values():
        for st in seq.states.values():
            if st.pose != new.name or st.mirror_of:
                continue
            for k, j in enumerate(st.joints):
                if j in fresh and (j not in before or abs(float(st.q[k]) - before[j]) < 1e-9):
                    st.q[k], st.ks[k], st.kd[k] = fresh[j]
            st.pose_gain = float(new.pose_gain)
            changed.append(st)
    return changed
