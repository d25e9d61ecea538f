"""A character's skeleton read from its compiled MJCF (through gambol.sim.model.CharacterModel): the body tree
with rest offsets, each body's hinge joints, its visible geoms (for glTF meshes), and the props.

One skeleton joint per MJCF body (a BVH JOINT, a glTF node), named after the body; its rest offset is the
body's position in its parent's frame, its rest rotation the body's ``quat`` there. A body's hinges (the
character's joints: waist_y, waist_x, waist_z in Torso) turn it about their axes in order, as MuJoCo composes
them, so a body's rotation relative to its parent can be split back into those joint angles
(:meth:`Skeleton.solve_hinges`): that is how an imported clip becomes joint targets.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .rot import axis_angle, quat_to_mat, rotvec

# geom groups a viewer shows by default; 3+ hold dormant machinery (the ski feet, sensors)
VISIBLE_GROUPS = (0, 1, 2)


@dataclass
class Geom:
    name: str
    kind: str                 # capsule | box | sphere | cylinder | ellipsoid
    size: np.ndarray          # MuJoCo's geom_size (radius, half-length / half-extents)
    pos: np.ndarray           # in the body frame
    quat: np.ndarray          # in the body frame (w, x, y, z)
    rgba: np.ndarray


@dataclass
class Bone:
    name: str                 # the MJCF body
    parent: int               # index into Skeleton.bones, -1 for the root
    offset: np.ndarray        # rest position in the parent's frame (m); world position for the root
    rest: np.ndarray          # rest rotation in the parent's frame (3x3)
    hinges: list[str] = field(default_factory=list)        # the character's joints in this body, in order
    axes: list[np.ndarray] = field(default_factory=list)   # their axes in the body frame
    geoms: list[Geom] = field(default_factory=list)
    children: list[int] = field(default_factory=list)
    tip: np.ndarray = field(default_factory=lambda: np.zeros(3))   # end of its longest geom (a BVH End Site)


@dataclass
class Prop:
    name: str
    geoms: list[Geom]


class Skeleton:
    """Bones in depth-first order (parents before children) plus the scene's movable props."""

    def __init__(self, bones: list[Bone], props: list[Prop], character: str, root_free: bool) -> None:
        self.bones = bones
        self.props = props
        self.character = character
        self.root_free = root_free
        self.index = {b.name: i for i, b in enumerate(bones)}
        self.joint_bone = {j: i for i, b in enumerate(bones) for j in b.hinges}

    @property
    def names(self) -> list[str]:
        return [b.name for b in self.bones]

    @classmethod
    def from_model(cls, cm: Any) -> Skeleton:
        """From a gambol.sim.model.CharacterModel (or a World: the same attributes)."""
        import mujoco

        m = cm.model
        char = [n for n in cm.character_bodies if n]
        ids = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in char}
        joints = set(cm.joint_names)
        bones: list[Bone] = []
        index: dict[int, int] = {}

        def visit(bid: int, parent: int) -> None:
            name = m.body(bid).name
            hinges, axes = [], []
            for k in range(m.body_jntnum[bid]):
                j = m.body_jntadr[bid] + k
                if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_HINGE and m.joint(j).name in joints:
                    hinges.append(m.joint(j).name)
                    axes.append(np.array(m.jnt_axis[j], dtype=float))
            geoms = _geoms(m, bid)
            bone = Bone(name, parent, np.array(m.body_pos[bid], dtype=float),
                        quat_to_mat(m.body_quat[bid]), hinges, axes, geoms, tip=_tip(geoms))
            index[bid] = len(bones)
            bones.append(bone)
            if parent >= 0:
                bones[parent].children.append(index[bid])
            for child in range(bid + 1, m.nbody):
                if m.body_parentid[child] == bid and m.body(child).name in ids:
                    visit(child, index[bid])

        root = ids[cm.character_root]
        visit(root, -1)
        props = [Prop(n, _geoms(m, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n))) for n in cm.prop_bodies]
        jnt = m.body_jntadr[root]
        free = bool(jnt >= 0 and m.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_FREE)
        return cls(bones, [p for p in props if p.geoms], cm.source.name, free)

    # -- poses from a State ----------------------------------------------------------------------------
    def world_poses(self, state: dict[str, Any], names: list[str] | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(positions (n, 3), rotation matrices (n, 3, 3)) of ``names`` (default: the bones) from a State."""
        names = self.names if names is None else names
        where = {n: i for i, n in enumerate(state["body_names"])}
        pos = np.asarray(state["body_pos"], dtype=float).reshape(-1, 3)
        quat = np.asarray(state["body_quat"], dtype=float).reshape(-1, 4)
        missing = [n for n in names if n not in where]
        if missing:
            raise ValueError(f"the state has no body {missing[0]!r} (bodies: {', '.join(state['body_names'])})")
        idx = [where[n] for n in names]
        norms = np.linalg.norm(quat[idx], axis=1)
        if not (norms > 1e-9).all():   # (a forged or broken State: no rotation, NaN everywhere after it)
            bad = names[int(np.argmin(norms > 1e-9))]
            raise ValueError(f"the state's body {bad!r} has a zero quaternion, not a rotation")
        return pos[idx], quat_to_mat(quat[idx])

    def local_rotations(self, rots: np.ndarray) -> np.ndarray:
        """Each bone's rotation relative to its parent's frame (the root's: its world rotation)."""
        out = np.empty_like(rots)
        for i, b in enumerate(self.bones):
            out[i] = rots[i] if b.parent < 0 else rots[b.parent].T @ rots[i]
        return out

    # -- hinge angles from a rotation --------------------------------------------------------------------
    def hinge_rotation(self, bone: int, q: np.ndarray) -> np.ndarray:
        b = self.bones[bone]
        r = b.rest.copy()
        for ax, a in zip(b.axes, q, strict=True):
            r = r @ axis_angle(ax, float(a))
        return r

    def solve_hinges(self, bone: int, local: np.ndarray, q0: np.ndarray | None = None,
                     iterations: int = 8) -> tuple[np.ndarray, float]:
        """The bone's hinge angles (rad) whose composed rotation is nearest ``local`` (rotation in the parent's
        frame), by Gauss-Newton from ``q0``; and the residual angle (rad) the hinges cannot reach."""
        b = self.bones[bone]
        n = len(b.axes)
        q = np.zeros(n) if q0 is None else np.array(q0, dtype=float)
        if n == 0:
            return q, float(np.linalg.norm(rotvec(b.rest.T @ local)))
        for _ in range(iterations):
            r = rotvec(self.hinge_rotation(bone, q).T @ local)
            if np.linalg.norm(r) < 1e-10:
                break
            # d R(q) / d q_i = R(q) [w_i]x, w_i: axis i carried through the later hinges into the body frame
            w = np.empty((3, n))
            tail = np.eye(3)
            for i in range(n - 1, -1, -1):
                w[:, i] = tail.T @ b.axes[i]
                tail = axis_angle(b.axes[i], float(q[i])) @ tail
            dq, *_ = np.linalg.lstsq(w, r, rcond=None)
            q = q + dq
        resid = float(np.linalg.norm(rotvec(self.hinge_rotation(bone, q).T @ local)))
        return q, resid


def _geoms(m: Any, bid: int) -> list[Geom]:
    import mujoco

    kinds = {mujoco.mjtGeom.mjGEOM_CAPSULE: "capsule", mujoco.mjtGeom.mjGEOM_BOX: "box",
             mujoco.mjtGeom.mjGEOM_SPHERE: "sphere", mujoco.mjtGeom.mjGEOM_CYLINDER: "cylinder",
             mujoco.mjtGeom.mjGEOM_ELLIPSOID: "ellipsoid"}
    out = []
    for g in range(m.ngeom):
        if m.geom_bodyid[g] != bid or int(m.geom_group[g]) not in VISIBLE_GROUPS:
            continue
        kind = kinds.get(int(m.geom_type[g]))
        if kind is None or m.geom_rgba[g][3] <= 0:
            continue
        out.append(Geom(m.geom(g).name or f"geom{g}", kind, np.array(m.geom_size[g], dtype=float),
                        np.array(m.geom_pos[g], dtype=float), np.array(m.geom_quat[g], dtype=float),
                        np.array(m.geom_rgba[g], dtype=float)))
    return out


def _tip(geoms: list[Geom]) -> np.ndarray:
    """The far end of the body's longest geom from the body origin (an End Site offset for leaf bones)."""
    best, far = np.zeros(3), 0.0
    for g in geoms:
        axis = quat_to_mat(g.quat)[:, 2]
        half = g.size[1] + g.size[0] if g.kind == "capsule" else (g.size[2] if g.kind == "box" else g.size[0])
        for end in (g.pos + axis * half, g.pos - axis * half):
            if np.linalg.norm(end) > far:
                best, far = end, float(np.linalg.norm(end))
    return best
