"""The model-only half of a character: the composed, compiled scene + character with its names, limits,
mirror map, roles, poses and kinematics, built without running any simulation (no settle).

`World` builds one and adds the physics on top; the sequencer, the script mirror, the renderer and the pose
tool use it alone, so that looking at a character never costs a settling simulation (and never differs from
what the World will start from: both place the initial pose with `stand_qpos`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from gambol.suggest import did_you_mean

from . import attach, modifiers
from .character import (
    build_joint_table,
    check_mirror_names,
    compile_spec,
    compose,
    lowest_point,
    mirror_map,
    resolve_character,
    resolve_scene,
)
from .poses import PoseLibrary, UnknownPoseError, pose_files_in, project_pose_files, read_pose_files
from .roles import RoleError, Roles

INTERNAL_PREFIX = "gambol_"


class UnknownBodyError(KeyError):
    def __init__(self, body: str, known: list[str], where: str = ""):
        self.body = body
        super().__init__(f"unknown body {body!r}{where}{did_you_mean(body, known)}; bodies: {', '.join(known)}")

    def __str__(self) -> str:
        return str(self.args[0])


def _modifier_cfg(comp: Any, cfg: dict[str, Any]) -> dict[str, Any]:
    """The character config the modifiers get: a character fixed to the world (no free joint, no `root:`) has
    them told its root (its top body); otherwise they would find none, or a prop's free joint."""
    if cfg.get("root"):
        return cfg
    body = comp.spec.body(comp.root_body)
    if body is not None and any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in body.joints):
        return cfg
    return {**cfg, "root": comp.root_body}


class CharacterModel:
    """Scene + character compiled, never stepped. Attribute names match `World`'s for the static facts."""

    # several characters in one scene (gambol.sim.multi): the id of this one ("" alone) and its name prefix
    character_id: str = ""
    prefix: str = ""

    def __init__(self, scene: str | Path = "flat", character: str | Path = "humanoid", *,
                 physics_dt: float = 0.002, gravity: list[float] | None = None, strict_poses: bool = False,
                 shared: Any = None, character_id: str = ""):
        """``shared`` (a gambol.sim.multi.SceneBuild) and ``character_id``: this character inside a scene of
        several, compiled once; names are then seen from this character (its own bodies unprefixed, the
        others' as `blue/Head`)."""
        self.physics_dt = float(physics_dt)
        if shared is not None:
            self.scene_path = shared.scene_path
            self.source = shared.sources[character_id]
            comp = shared.comps[character_id]
            self.character_id = character_id
            self.prefix = comp.prefix
            self.shared_build = shared
        else:
            self.scene_path = resolve_scene(scene)
            self.source = resolve_character(character)
            comp = compose(self.scene_path, self.source, self.physics_dt)
        self.character_cfg: dict[str, Any] = self.source.cfg
        self._view: dict[str, int] = {}
        self.composition = comp
        self.load_warnings: list[str] = list(comp.warnings)
        self.load_notes: list[str] = list(comp.notes)
        if shared is not None:
            self.spec = shared.spec
            self.model = shared.model
        else:
            if gravity is not None:
                comp.spec.option.gravity = list(map(float, gravity))
            modifiers.prepare_spec(comp.spec, _modifier_cfg(comp, self.character_cfg))
            attach.prepare_spec(comp.spec, list(comp.character_bodies), list(comp.prop_bodies))
            self.spec = comp.spec
            self.model, msgs = compile_spec(comp.spec, f"scene {self.scene_path.name} with character "
                                                       f"{self.source.mjcf}")
            self.load_warnings += msgs
        m = self.model

        # ---- names and ids ------------------------------------------------------------------------------
        self.character_root: str = comp.root_body
        self.root_id = self._body_id(self.character_root)
        # bodies named gambol_* are toolkit machinery (the modifiers' planar rail): not part of any report
        all_named = [(i, m.body(i).name) for i in range(1, m.nbody)
                     if m.body(i).name and not modifiers.is_internal_name(m.body(i).name)]
        if self.prefix:
            # this character's bodies by their own names; the model's names (`red/Head`) resolve too
            all_named = [(i, self.view_name(n)) for i, n in all_named]
            self._view = {n: i for i, n in all_named}
        self.body_names: list[str] = [n for _, n in all_named]
        self._body_ids = np.array([i for i, _ in all_named], dtype=int)
        self.character_bodies: list[str] = [n for n in comp.character_bodies if n]
        self.prop_bodies: list[str] = [n for n in self.body_names if n not in set(self.character_bodies)]
        if self.prefix:
            # model names (modifiers look bodies up in the model); props are the scene's own bodies only
            others = set(shared.all_character_bodies)
            self.prop_bodies = [n for n in comp.prop_bodies if n and n not in others]
            self.other_bodies = [n for n in shared.all_character_bodies if n not in set(self.character_bodies)]
        self._char_mask = np.zeros(m.nbody, dtype=bool)
        self._char_mask[[self._body_id(n) for n in self.character_bodies]] = True
        self._root_free_qadr: int | None = None
        self._root_free_dadr: int | None = None
        jnt = m.body_jntadr[self.root_id]
        if jnt >= 0 and m.jnt_type[jnt] == mujoco.mjtJoint.mjJNT_FREE:
            self._root_free_qadr = int(m.jnt_qposadr[jnt])
            self._root_free_dadr = int(m.jnt_dofadr[jnt])

        # ---- joints, limits, mirror, roles, poses -----------------------------------------------------
        self.joints = build_joint_table(m, comp, self.source)
        self.joint_names: list[str] = list(self.joints.names)
        self._joint_index = {n: i for i, n in enumerate(self.joint_names)}
        self.n_joints = len(self.joint_names)
        check_mirror_names(self.source, self.joint_names)
        self.mirror = mirror_map(self.character_cfg, self.joint_names)
        self.roles = Roles.from_source(self.source)
        self.roles.check_names([self.view_name(n) for n in self.character_bodies], self.joint_names,
                               [self.view_name(n) for n in self._site_names()])
        self.poses = PoseLibrary(self.joint_names, self.joints.lo, self.joints.hi, self.mirror,
                                 strict=strict_poses, aliases=self.roles.joint_aliases())
        shipped = self.source.poses_dir
        self.poses.load_parsed((read_pose_files(pose_files_in(shipped)) if shipped is not None and shipped.is_dir()
                                else []) + project_pose_files(self.source.name))
        self._stand_height: float | None = None

    @classmethod
    def load(cls, character: str | Path = "humanoid", scene: str | Path = "flat", **kwargs: Any) -> CharacterModel:
        return cls(scene, character, **kwargs)

    # -- names -------------------------------------------------------------------------------------------
    def _site_names(self) -> list[str]:
        return [self.model.site(i).name for i in range(self.model.nsite) if self.model.site(i).name]

    def view_name(self, model_name: str) -> str:
        """A model name as this character sees it: its own `red/Head` is `Head`; others' stay prefixed."""
        p = self.prefix
        return model_name[len(p):] if p and model_name.startswith(p) else model_name

    def model_name(self, name: str) -> str:
        """The model's name for a name as this character sees it (own `Head` -> `red/Head`)."""
        if not self.prefix or not name or name.startswith(self.prefix):
            return name
        bid = self._view.get(name)
        if bid is not None:
            return self.model.body(bid).name
        if mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, self.prefix + name) >= 0:
            return self.prefix + name
        return name

    def _body_id(self, name: str, where: str = "") -> int:
        if self._view and name in self._view:
            return self._view[name]
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name) if name else -1
        if bid < 0:
            known = [self.model.body(i).name for i in range(1, self.model.nbody)]
            raise UnknownBodyError(name, known, where)
        return bid

    def body_id(self, name: str) -> int:
        return self._body_id(name)

    def site_id(self, name: str) -> int:
        if self.prefix and name and not name.startswith(self.prefix):
            sid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, self.prefix + name)
            if sid >= 0:
                return sid
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name) if name else -1

    def joint_index(self, name: str) -> int:
        from .world import UnknownJointError

        try:
            return self._joint_index[name]
        except KeyError:
            raise UnknownJointError(name, self.joint_names) from None

    def link_body(self, link: str) -> str:
        """A link name with its alias (`link_aliases:`) or role (`right_hand` -> its body) resolved."""
        aliased = (self.character_cfg.get("link_aliases") or {}).get(link)
        if aliased is not None:
            return str(aliased)
        if link not in self.body_names and self.roles.has_body(link):
            return self.roles.body(link)
        return str(link)

    # -- effectors -----------------------------------------------------------------------------------------
    def effector(self, name: str) -> tuple[str, list[str]]:
        """(site or body, chain) of an effector: a name from `effectors:`, a role (`right_hand`), a link or its
        alias (`RightArm`), a site name or a body name (chain: every joint between it and the root)."""
        effectors = self.character_cfg.get("effectors") or {}
        if name in effectors:
            e = effectors[name]
            return str(e.get("site") or e.get("body") or e["link"]), list(e["chain"])
        body = self.link_body(name)
        for e in effectors.values():
            if str(e.get("link", "")) == body:
                return str(e.get("site") or e.get("body") or e["link"]), list(e["chain"])
        if self.roles.has_site(name):
            target = self.roles.site(name)
        elif self.site_id(name) >= 0:
            target = name
        elif body in self.character_bodies:
            target = body
        else:
            raise KeyError(f"unknown effector {name!r}; effectors: {', '.join(effectors) or '-'}; roles: "
                           f"{', '.join(self.roles.body_roles()) or '-'}; or any site or body of the character")
        return target, self.chain_to(target)

    def chain_to(self, site_or_body: str) -> list[str]:
        """Every actuated joint between a site's (or a body's) body and the root, root first."""
        sid = self.site_id(site_or_body)
        b = int(self.model.site_bodyid[sid]) if sid >= 0 else self._body_id(site_or_body)
        chain: list[str] = []
        while b > 0:
            for j in range(self.model.body_jntnum[b]):
                nm = self.view_name(self.model.joint(self.model.body_jntadr[b] + j).name)
                if nm in self._joint_index:
                    chain.insert(0, nm)
            b = int(self.model.body_parentid[b])
        return chain

    def ranges(self) -> dict[str, tuple[float, float]]:
        jt = self.joints
        return {n: (float(jt.lo[i]), float(jt.hi[i])) for n, i in self._joint_index.items()}

    # -- kinematic placement ---------------------------------------------------------------------------------
    def place_on_ground(self, data: mujoco.MjData) -> None:
        """Shift a free-floating character vertically so its lowest collision geom touches z = 0."""
        if self._root_free_qadr is None:
            return
        m, d = self.model, data
        world_geoms = np.nonzero(m.geom_bodyid == 0)[0]
        if len(world_geoms) == 0:
            return
        w_type = np.bitwise_or.reduce(m.geom_contype[world_geoms])
        w_aff = np.bitwise_or.reduce(m.geom_conaffinity[world_geoms])
        char_geoms = np.nonzero(self._char_mask[m.geom_bodyid])[0]
        touches = ((m.geom_contype[char_geoms] & w_aff) | (m.geom_conaffinity[char_geoms] & w_type)) != 0
        geoms = char_geoms[touches]
        if len(geoms) == 0:
            return
        mujoco.mj_kinematics(m, d)
        low = lowest_point(m, d, geoms)
        d.qpos[self._root_free_qadr + 2] -= low

    def pose_angles(self, name: str | None) -> dict[str, float]:
        """{joint: rad} of a library pose (empty for none)."""
        if not name:
            return {}
        if name not in self.poses:
            if self.poses.poses:
                raise UnknownPoseError(str(name), self.poses.names())
            return {}
        return self.poses.get(str(name)).as_dict()

    def stand_qpos(self, data: mujoco.MjData, angles: dict[str, float] | None = None) -> None:
        """The start placement the World uses: qpos0 (the file's own root orientation), the joint angles
        set, lowest point on the floor. Writes `data.qpos` and runs mj_forward."""
        if self.prefix:     # one of several characters: only its own coordinates (the others keep theirs)
            own = self.own_qpos()
            data.qpos[own] = self.model.qpos0[own]
            data.qvel[self.own_qvel()] = 0.0
        else:
            data.qpos[:] = self.model.qpos0
            data.qvel[:] = 0.0
        jt = self.joints
        for j, q in (angles or {}).items():
            data.qpos[jt.qadr[self.joint_index(j)]] = q
        self.place_on_ground(data)
        mujoco.mj_forward(self.model, data)

    def own_qpos(self) -> np.ndarray:
        """Indices of qpos that belong to this character's joints."""
        return self._own_coords()[0]

    def own_qvel(self) -> np.ndarray:
        return self._own_coords()[1]

    def _own_coords(self) -> tuple[np.ndarray, np.ndarray]:
        cached = self.__dict__.get("_coords")
        if cached is None:
            m = self.model
            q: list[int] = []
            v: list[int] = []
            for j in range(m.njnt):
                if self._char_mask[m.jnt_bodyid[j]]:
                    nq = {0: 7, 1: 4}.get(int(m.jnt_type[j]), 1)
                    nv = {0: 6, 1: 3}.get(int(m.jnt_type[j]), 1)
                    q += range(int(m.jnt_qposadr[j]), int(m.jnt_qposadr[j]) + nq)
                    v += range(int(m.jnt_dofadr[j]), int(m.jnt_dofadr[j]) + nv)
            cached = self._coords = (np.array(q, dtype=int), np.array(v, dtype=int))
        return cached

    def initial_pose_name(self) -> str:
        return str(self.character_cfg.get("initial_pose") or "")

    def stand_height(self) -> float:
        """Root height of the initial pose placed on the floor, from kinematics (no settling): the standing
        height a fall is measured against when character.yaml gives none."""
        if self._stand_height is None:
            d = mujoco.MjData(self.model)
            name = self.initial_pose_name()
            self.stand_qpos(d, self.pose_angles(name) if name in self.poses else {})
            self._stand_height = float(d.xpos[self.root_id, 2])
        return self._stand_height

    @property
    def standing_height(self) -> float:
        """character.yaml's `standing_height`, else the initial pose's root height from kinematics."""
        configured = self.character_cfg.get("standing_height")
        return float(configured) if configured is not None else self.stand_height()

    def forward_world(self, data: mujoco.MjData) -> np.ndarray:
        """Unit xy direction the character faces (its `forward` role axis of the root, on the ground)."""
        R = data.xmat[self.root_id].reshape(3, 3)
        f = R @ self.roles.forward_axis()
        f[2] = 0.0
        n = float(np.linalg.norm(f))
        return f / n if n > 1e-9 else np.array([1.0, 0.0, 0.0])

    def solve_ik(self, effector: str, target_xyz, qfull: np.ndarray, joints: list[str] | None = None,
                 **options: Any):
        """IK (gambol.sim.ik.ik_solve) for an effector from the full qpos `qfull`; returns an IKResult."""
        from .ik import ik_solve

        target, chain = self.effector(effector)
        chain = chain if joints is None else list(joints)
        for j in chain:
            self.joint_index(j)
        p = self.prefix
        if p:       # the model's names carry the prefix; the answer is in this character's joint names
            site = target if target.startswith(p) else p + target
            res = ik_solve(self.model, qfull, site, target_xyz, [p + j for j in chain],
                           ranges={p + j: r for j, r in self.ranges().items()}, **options)
            res.angles = {self.view_name(j): a for j, a in res.angles.items()}
            return res
        return ik_solve(self.model, qfull, target, target_xyz, chain, ranges=self.ranges(), **options)

    def describe(self) -> dict[str, Any]:
        import math

        jt = self.joints
        return {
            "character": self.source.name, "scene": self.scene_path.stem, "root": self.character_root,
            "mass": float(self.model.body_subtreemass[self.root_id]),
            "joints": [{"name": n, "lo_deg": math.degrees(jt.lo[i]), "hi_deg": math.degrees(jt.hi[i]),
                        "ks": float(jt.ks[i]), "kd": float(jt.kd[i]), "torque": float(jt.torque[i])}
                       for i, n in enumerate(jt.names)],
            "character_bodies": self.character_bodies, "prop_bodies": self.prop_bodies,
        }


class PosedModel:
    """A CharacterModel with one MjData placed in a pose (default: the initial pose, as the World starts it
    before settling): what a viewer, renderer or pose tool needs. Other attributes read through to the model."""

    def __init__(self, character_model: CharacterModel, angles: dict[str, float] | None = None):
        self.character_model = character_model
        self.data = mujoco.MjData(character_model.model)
        if angles is None:
            name = character_model.initial_pose_name()
            angles = character_model.pose_angles(name) if name in character_model.poses else {}
        character_model.stand_qpos(self.data, angles)

    def __getattr__(self, name: str) -> Any:
        if name == "character_model":      # not set yet (copy, pickle): no recursion
            raise AttributeError(name)
        return getattr(self.character_model, name)

    def root_height(self) -> float:
        return float(self.data.xpos[self.character_model.root_id, 2])

    def site_position(self, name: str) -> np.ndarray:
        mujoco.mj_kinematics(self.model, self.data)
        return self.data.site_xpos[self.character_model.site_id(name)].copy()


__all__ = ["CharacterModel", "PosedModel", "RoleError", "UnknownBodyError"]
