"""Characters and scenes: find the files, read character.yaml (gambol.sim.charconfig, which needs no MuJoCo),
compose scene + character into one model.

Any MJCF character works: joints, limits, actuators and names are read from the file. A character with a
`character.yaml` (the shipped humanoid) gets its gains, aliases, mirror map and poses from it; any other gets
defaults derived from its masses (see `derive_joint_defaults`).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

# Finding and reading the files needs no MuJoCo: that part is gambol.sim.charconfig, re-exported here.
from gambol.sim.charconfig import (  # noqa: F401 - re-exports
    ASSETS,
    CHARACTERS_DIR,
    CONFIG_KEYS,
    JOINT_KEYS,
    SCENES_DIR,
    CharacterError,
    CharacterSource,
    _line,
    _load_config,
    _source_from_yaml,
    check_mirror_names,
    mirror_map,
    resolve_character,
    resolve_scene,
    yaml_error,
)
from gambol.suggest import did_you_mean

GRAVITY = 9.81
PD_PREFIX = "pd_"
DEFAULT_LIMIT_SPRINGS = {"kse": 10.0, "kse2": 10.0, "kde": 2.0, "exp_clip": 4.0, "margin_deg": 25.0}


# --------------------------------------------------------------------------------------------------------
# Composition
# --------------------------------------------------------------------------------------------------------

@dataclass
class Composition:
    spec: mujoco.MjSpec
    character_bodies: list[str]
    prop_bodies: list[str]
    root_body: str
    hinge_joints: list[str]
    pd_actuators: dict[str, str]      # joint -> actuator name
    warnings: list[str]
    # what gambol did that the character.yaml asked for (PD actuators for the joints it sets gains of): said in
    # the run report's load_notes, not as a warning
    notes: list[str] = field(default_factory=list)
    # several characters in one scene (gambol.sim.multi): the model names of this character's joints and
    # actuators carry this prefix (`red/`); hinge_joints and pd_actuators stay unprefixed, bodies are prefixed
    prefix: str = ""


def _quiet_mujoco(fn, *args, **kwargs):
    """Run a MuJoCo spec call, collecting its warnings (empty attach prefix, option conflicts) instead of
    printing them to stderr; the World keeps them in `load_warnings`."""
    collected: list[str] = []
    old = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(collected.append)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result = fn(*args, **kwargs)
    finally:
        mujoco.set_mju_user_warning(old)
    return result, collected


def _body_tree_names(body: mujoco.MjsBody) -> list[str]:
    out = [body.name]
    for child in body.bodies:
        out.extend(_body_tree_names(child))
    return out


_ASSET_LISTS = ("textures", "materials", "meshes", "hfields", "skins")


def _rename_conflicting_assets(parent: mujoco.MjSpec, child: mujoco.MjSpec, tag: str) -> list[str]:
    """Give the child's assets that clash with the parent's a prefix and fix the references to them.

    Only assets (textures, materials, meshes, hfields) are renamed; bodies, joints, sites keep their names.
    """
    renamed: list[str] = []
    taken = {a.name for kind in _ASSET_LISTS for a in getattr(parent, kind) if a.name}
    mapping: dict[str, dict[str, str]] = {}
    for kind in _ASSET_LISTS:
        mapping[kind] = {}
        for asset in getattr(child, kind):
            if asset.name and asset.name in taken:
                new = f"{tag}_{asset.name}"
                mapping[kind][asset.name] = new
                asset.name = new
                renamed.append(new)
    tex, mat = mapping["textures"], mapping["materials"]
    if tex:
        for material in child.materials:
            material.textures = [tex.get(t, t) for t in material.textures]
    for element_list in (child.geoms, child.sites, child.tendons, child.skins):
        for element in element_list:
            if getattr(element, "material", "") in mat:
                element.material = mat[element.material]
    for geom in child.geoms:
        if geom.meshname in mapping["meshes"]:
            geom.meshname = mapping["meshes"][geom.meshname]
        if geom.hfieldname in mapping["hfields"]:
            geom.hfieldname = mapping["hfields"][geom.hfieldname]
    return renamed


def _is_pd_actuator(act: mujoco.MjsActuator) -> bool:
    return (act.trntype == mujoco.mjtTrn.mjTRN_JOINT and act.gaintype == mujoco.mjtGain.mjGAIN_FIXED
            and act.biastype == mujoco.mjtBias.mjBIAS_AFFINE and act.dyntype == mujoco.mjtDyn.mjDYN_NONE)


def _load_character(scene: mujoco.MjSpec, source: CharacterSource, messages: list[str],
                    notes: list[str] | None = None) -> tuple[mujoco.MjSpec, str, list[str], list[str], dict[str, str]]:
    """The character's spec ready to attach: floor and lights dropped, assets that clash renamed, every hinge
    with a PD actuator. Returns (spec, root, bodies, hinge joints, {joint: PD actuator}), names unprefixed."""
    try:
        char, msg = _quiet_mujoco(mujoco.MjSpec.from_file, str(source.mjcf))
    except ValueError as exc:   # not XML, an empty file, a missing <include>: MuJoCo's words, on one line
        text = " ".join(str(exc).split())
        raise CharacterError(f"{source.mjcf}: MuJoCo cannot read this MJCF file: {text}") from None
    messages += msg
    # The scene owns the floor and the lights: a character file's own floor would double it.
    for element in list(char.worldbody.geoms) + list(char.worldbody.lights):
        char.delete(element)
    char.option.timestep = scene.option.timestep  # silence the option-conflict warning; set below anyway
    renamed = _rename_conflicting_assets(scene, char, source.name)
    if renamed:
        messages.append(f"renamed character assets that clash with the scene: {', '.join(renamed)}")

    top = list(char.worldbody.bodies)
    if not top:
        raise CharacterError(f"{source.mjcf}: the character has no bodies")
    character_bodies = [name for body in top for name in _body_tree_names(body)]
    named_root = source.cfg.get("root")
    if named_root and named_root not in character_bodies:
        raise yaml_error(source.cfg_path or source.mjcf, _line(source.cfg, "root"),
                         f"root: {named_root!r} is not a body of {source.mjcf.name}"
                         f"{did_you_mean(str(named_root), character_bodies)}")
    free = [b for b in char.bodies if any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in b.joints)]
    root = named_root or _find_free_root(top) or top[0].name
    if len(free) > 1 and not named_root:
        messages.append(f"{len(free)} bodies have a free joint ({', '.join(b.name or '?' for b in free)}): the "
                        f"root is {root!r}, the others move with the character (name another with `root:` in "
                        f"character.yaml)")

    hinge_joints = [j.name for j in char.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE and j.name]
    unnamed = [j for j in char.joints if j.type == mujoco.mjtJoint.mjJNT_HINGE and not j.name]
    if unnamed:
        messages.append(f"{len(unnamed)} unnamed hinge joints are left passive")
    passive = [j for j in char.joints if j.type in (mujoco.mjtJoint.mjJNT_BALL, mujoco.mjtJoint.mjJNT_SLIDE)]
    if not hinge_joints:
        kinds = f" (it has {_joint_kinds(passive)} joints: gambol drives hinges only)" if passive else ""
        raise CharacterError(f"{source.mjcf}: the character has no named hinge joints to drive{kinds}; give each "
                             f"moving part a named <joint type=\"hinge\"> (a ball joint = three hinges about "
                             f"x, y, z on the same body)")
    if passive:
        names = ", ".join(j.name or "?" for j in passive[:8]) + (" ..." if len(passive) > 8 else "")
        messages.append(f"{_joint_kinds(passive)} joints are left passive (gambol drives hinges only): {names}")

    pd: dict[str, str] = {}
    for act in char.actuators:
        if _is_pd_actuator(act) and act.target in hinge_joints and act.target not in pd:
            act.gear = [1.0, 0, 0, 0, 0, 0]   # the World writes kp/kv for torque = kp*(ctrl-q) - kv*qdot
            act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
            if not act.forcerange[0] < act.forcerange[1]:
                # a <position>/<velocity> actuator without forcerange: MuJoCo refuses a force limit of (0, 0);
                # the real limits are written after compiling (as for the actuators added below)
                act.forcerange = [-1.0, 1.0]
            act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
            if not act.name:
                act.name = f"{PD_PREFIX}{act.target}"
            pd[act.target] = act.name
    names_taken = {a.name for a in char.actuators}
    added = 0
    for joint in hinge_joints:
        if joint in pd:
            continue
        name = f"{PD_PREFIX}{joint}"
        while name in names_taken:
            name = f"gambol_{name}"
        act = char.add_actuator(name=name, target=joint)
        act.trntype = mujoco.mjtTrn.mjTRN_JOINT
        act.dyntype = mujoco.mjtDyn.mjDYN_NONE
        act.gaintype = mujoco.mjtGain.mjGAIN_FIXED
        act.biastype = mujoco.mjtBias.mjBIAS_AFFINE
        act.gainprm = [0.0] * 10
        act.biasprm = [0.0] * 10
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_FALSE
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = [-1.0, 1.0]   # real limits are written after compiling
        pd[joint] = name
        names_taken.add(name)
        added += 1
    if added:
        # asked for when a character.yaml sets the gains of its joints (dm_humanoid's: its motors are too weak to
        # stand): a note; for a bare MJCF a warning (its own motors are left at ctrl 0)
        asked = source.cfg_path is not None and bool(source.cfg.get("defaults") or source.cfg.get("joints"))
        said = notes if asked and notes is not None else messages
        said.append(f"added {added} PD actuators (the file had none of the right kind for those joints)")
    return char, str(root), character_bodies, hinge_joints, pd


def _joint_kinds(joints: list) -> str:
    """`2 ball and 1 slide` for a list of MjsJoint."""
    kinds = [(sum(j.type == t for j in joints), n) for t, n in ((mujoco.mjtJoint.mjJNT_BALL, "ball"),
                                                                 (mujoco.mjtJoint.mjJNT_SLIDE, "slide"))]
    return " and ".join(f"{k} {n}" for k, n in kinds if k)


def compose(scene_path: Path, source: CharacterSource, physics_dt: float) -> Composition:
    """Attach the character to the scene (names unchanged), make sure every hinge has a PD actuator."""
    messages: list[str] = []
    notes: list[str] = []
    scene, msg = _quiet_mujoco(mujoco.MjSpec.from_file, str(scene_path))
    messages += msg
    char, root, character_bodies, hinge_joints, pd = _load_character(scene, source, messages, notes)
    scene_bodies = [name for body in scene.worldbody.bodies for name in _body_tree_names(body)]
    clash = sorted(set(character_bodies) & set(scene_bodies))
    if clash:
        raise CharacterError(f"{source.mjcf}: body names used by both scene {scene_path.name} and the character: "
                             f"{', '.join(clash)} (rename them in the character file)")

    frame = scene.worldbody.add_frame()
    _, msg = _quiet_mujoco(scene.attach, char, prefix="", frame=frame)
    messages += [m for m in msg if "empty prefix" not in m and "Attach conflict" not in m]
    scene.option.timestep = physics_dt
    scene.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    return Composition(spec=scene, character_bodies=character_bodies, prop_bodies=scene_bodies,
                       root_body=str(root), hinge_joints=hinge_joints, pd_actuators=pd, warnings=messages,
                       notes=notes)


def _find_free_root(bodies: list[mujoco.MjsBody]) -> str | None:
    for body in bodies:
        if any(j.type == mujoco.mjtJoint.mjJNT_FREE for j in body.joints):
            return body.name
        found = _find_free_root(list(body.bodies))
        if found:
            return found
    return None


def compile_spec(spec: mujoco.MjSpec, what: str = "") -> tuple[mujoco.MjModel, list[str]]:
    """``what``: the files composed (`scene flat.xml with character /x/y.xml`), named in the error."""
    try:
        return _quiet_mujoco(spec.compile)
    except ValueError as exc:
        text = " ".join(str(exc).split())
        where = f"{what}: " if what else ""
        raise CharacterError(f"{where}MuJoCo could not compile the composed model: {text}") from exc


# --------------------------------------------------------------------------------------------------------
# Joint table
# --------------------------------------------------------------------------------------------------------

@dataclass
class JointTable:
    """Per actuated hinge (state order): ids, addresses, true limits and control defaults."""

    names: list[str]
    jnt_ids: np.ndarray
    qadr: np.ndarray
    dadr: np.ndarray
    act_ids: np.ndarray
    lo: np.ndarray            # true (unwidened) limits, rad; -inf/inf when unlimited
    hi: np.ndarray
    limited: np.ndarray       # bool
    ks: np.ndarray            # ks_joint N m/rad
    kd: np.ndarray            # kd_joint N m s/rad
    torque: np.ndarray        # torque limit N m
    limbs: dict[str, list[str]]

    def index(self, name: str) -> int:
        return self.names.index(name)


def derive_joint_defaults(model: mujoco.MjModel, jnt_ids: np.ndarray, existing_limits: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gains for a character without character.yaml.

    ks = 2 * g * max(m_sub*l_sub, m_rest*l_rest): twice the gravity stiffness of the heavier side of the
    joint (the limb hanging from it, or the rest of the body standing on it); kd = 0.1*ks; torque limit from
    the file's own motors (gear * ctrlrange) when it has them, else ks * 1 rad.
    """
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    ks = np.zeros(len(jnt_ids))
    for i, jid in enumerate(jnt_ids):
        body = model.jnt_bodyid[jid]
        root = model.body_rootid[body]
        anchor = data.xanchor[jid]
        m_sub = model.body_subtreemass[body]
        l_sub = np.linalg.norm(data.subtree_com[body] - anchor)
        m_all = model.body_subtreemass[root]
        m_rest = m_all - m_sub
        if m_rest > 1e-9:
            com_rest = (data.subtree_com[root] * m_all - data.subtree_com[body] * m_sub) / m_rest
            l_rest = np.linalg.norm(com_rest - anchor)
        else:
            l_rest = 0.0
        ks[i] = max(2.0 * GRAVITY * max(m_sub * l_sub, m_rest * l_rest), 1.0)
    kd = 0.1 * ks
    torque = np.where(existing_limits > 0, existing_limits, ks * 1.0)
    return ks, kd, torque


def _motor_limits(model: mujoco.MjModel, jnt_ids: np.ndarray, pd_act_ids: set[int]) -> np.ndarray:
    """Largest torque the file's own (non-PD) joint actuators can apply to each joint; 0 if none."""
    out = np.zeros(len(jnt_ids))
    index = {int(j): i for i, j in enumerate(jnt_ids)}
    for a in range(model.nu):
        if a in pd_act_ids or model.actuator_trntype[a] != mujoco.mjtTrn.mjTRN_JOINT:
            continue
        i = index.get(int(model.actuator_trnid[a, 0]))
        if i is None:
            continue
        gear = abs(model.actuator_gear[a, 0])
        if model.actuator_forcelimited[a]:
            limit = max(abs(model.actuator_forcerange[a]).max() * gear, 0.0)
        elif model.actuator_ctrllimited[a]:
            limit = abs(model.actuator_ctrlrange[a]).max() * gear * abs(model.actuator_gainprm[a, 0])
        else:
            continue
        out[i] = max(out[i], limit)
    return out


def build_joint_table(model: mujoco.MjModel, comp: Composition, source: CharacterSource) -> JointTable:
    names = [n for n in comp.hinge_joints]
    pre = comp.prefix
    jnt_ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, pre + n) for n in names], dtype=int)
    act_ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_ACTUATOR, pre + comp.pd_actuators[n])
                        for n in names], dtype=int)
    qadr = model.jnt_qposadr[jnt_ids].astype(int)
    dadr = model.jnt_dofadr[jnt_ids].astype(int)
    limited = model.jnt_limited[jnt_ids].astype(bool)
    lo = np.where(limited, model.jnt_range[jnt_ids, 0], -np.inf)
    hi = np.where(limited, model.jnt_range[jnt_ids, 1], np.inf)

    cfg = source.cfg
    joint_cfg = cfg.get("joints") or {}
    path = source.cfg_path
    for name in joint_cfg:
        if name not in names:
            raise yaml_error(path or source.mjcf, _line(joint_cfg, name),
                            f"joint {name!r} is not a hinge joint of {source.mjcf.name}")
    existing = _motor_limits(model, jnt_ids, set(int(a) for a in act_ids))
    ks_d, kd_d, tq_d = derive_joint_defaults(model, jnt_ids, existing)
    defaults = cfg.get("defaults") or {}
    ks = np.empty(len(names))
    kd = np.empty(len(names))
    torque = np.empty(len(names))
    limbs: dict[str, list[str]] = {}
    for i, name in enumerate(names):
        settings = joint_cfg.get(name, {})
        ks[i] = float(settings.get("ks", defaults.get("ks", ks_d[i])))
        kd[i] = float(settings.get("kd", defaults.get("kd", kd_d[i])))
        torque[i] = float(settings.get("torque", defaults.get("torque", tq_d[i])))
        if "limb" in settings:
            limbs.setdefault(str(settings["limb"]), []).append(name)
    return JointTable(names=names, jnt_ids=jnt_ids, qadr=qadr, dadr=dadr, act_ids=act_ids, lo=lo, hi=hi,
                      limited=limited, ks=ks, kd=kd, torque=torque, limbs=limbs)


def limit_spring_params(cfg: dict[str, Any]) -> dict[str, float]:
    params = dict(DEFAULT_LIMIT_SPRINGS)
    params.update({k: float(v) for k, v in (cfg.get("limit_springs") or {}).items()})
    return params


def lowest_point(model: mujoco.MjModel, data: mujoco.MjData, geom_ids: np.ndarray) -> float:
    """Lowest world z of the given geoms (spheres, capsules, boxes, cylinders, ellipsoids; others by AABB)."""
    low = math.inf
    for g in geom_ids:
        size = model.geom_size[g]
        pos = data.geom_xpos[g]
        mat = data.geom_xmat[g].reshape(3, 3)
        kind = model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            z = pos[2] - size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            z = pos[2] - abs(mat[2, 2]) * size[1] - size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            z = pos[2] - float(np.abs(mat[2]) @ size)
        elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            z = pos[2] - abs(mat[2, 2]) * size[1] - math.hypot(mat[2, 0], mat[2, 1]) * size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_ELLIPSOID:
            z = pos[2] - float(np.sqrt((mat[2] ** 2) @ (size ** 2)))
        else:
            aabb = model.geom_aabb[g]
            z = pos[2] - float(np.abs(mat[2]) @ aabb[3:]) + float(mat[2] @ aabb[:3])
        low = min(low, z)
    return low
