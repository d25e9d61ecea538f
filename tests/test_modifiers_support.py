"""Shared fixtures for the modifier tests (no tests in here).

Models: the gambol humanoid (gambol/assets/characters/humanoid/humanoid.xml) on a floor, and
dm_control's suite/humanoid.xml, each held standing by a plain PD written for the tests (MuJoCo
position-style actuators: kp on the error, kv applied implicitly), with the modifiers' and the
attachments' prepare_spec applied. `SimWorld` stands in for gambol.sim.world.World: it has the
attributes Modifiers/Attachments read and calls the substep hooks around mj_step.
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from gambol.sim import attach, modifiers

REPO = Path(__file__).resolve().parents[1]
GAMBOL_HUMANOID = REPO / "gambol" / "assets" / "characters" / "humanoid" / "humanoid.xml"
GAMBOL_CFG = GAMBOL_HUMANOID.parent / "character.yaml"


def dm_humanoid_path() -> Path:
    import dm_control

    return Path(os.path.dirname(dm_control.__file__)) / "suite" / "humanoid.xml"


class SimWorld:
    """The parts of World that Modifiers and Attachments use."""

    def __init__(self, spec: mujoco.MjSpec, cfg: dict, root: str, props: list[str], links: list[str] | None = None,
                 kp: dict[str, float] | None = None):
        modifiers.prepare_spec(spec, cfg)
        self.character_root = root
        self.character_bodies = [root] + [b.name for b in spec.body(root).find_all(mujoco.mjtObj.mjOBJ_BODY)]
        attach.prepare_spec(spec, links if links is not None else self.character_bodies, props)
        self.spec = spec
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.character_cfg = cfg
        self.body_names = [self.model.body(i).name for i in range(self.model.nbody)]
        self.events: list[tuple[str, dict]] = []
        self.control = None  # optional callable run before every substep
        self.kp = kp or {}
        self._set_pd()
        self.modifiers = modifiers.Modifiers(self)
        self.attachments = attach.Attachments(self)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def emit(self, kind: str, **data) -> None:
        self.events.append((kind, data))

    def _set_pd(self) -> None:
        m = self.model
        for i in range(m.nu):
            name = m.actuator(i).name
            kp = next((v for k, v in self.kp.items() if k in name), self.kp.get("*", 600.0))
            m.actuator_gainprm[i, :3] = (kp, 0.0, 0.0)
            m.actuator_biasprm[i, :3] = (0.0, -kp, -0.05 * kp)
            m.actuator_gaintype[i] = mujoco.mjtGain.mjGAIN_FIXED
            m.actuator_biastype[i] = mujoco.mjtBias.mjBIAS_AFFINE

    def step(self, n: int = 1) -> None:
        m, d, mods = self.model, self.data, self.modifiers
        for _ in range(n):
            if self.control is not None:
                self.control(self)
            mods.before_substep()
            mujoco.mj_step(m, d)
            mods.after_substep()

    def body(self, name: str) -> int:
        return self.model.body(name).id

    def blew_up(self) -> bool:
        return bool(self.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number) or not np.all(
            np.isfinite(self.data.qpos))


LEG_GAINS = {"ankle": 1500.0, "hip": 1500.0, "knee": 1500.0, "waist": 900.0, "*": 400.0}


def add_floor(spec: mujoco.MjSpec, contype: int = 1, conaffinity: int = 1) -> None:
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[30, 30, 0.1],
                            contype=contype, conaffinity=conaffinity)


def add_ball(spec: mujoco.MjSpec, name: str = "Ball", pos=(3.0, 0.0, 0.2), radius: float = 0.12,
             mass: float = 2.0, contype: int = 1, conaffinity: int = 1) -> None:
    body = spec.worldbody.add_body(name=name, pos=list(pos))
    body.add_freejoint()
    body.add_geom(name=name.lower(), type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0], mass=mass,
                  contype=contype, conaffinity=conaffinity, condim=3)


def gambol_cfg() -> dict:
    if GAMBOL_CFG.exists():
        import yaml

        with open(GAMBOL_CFG) as f:
            return yaml.safe_load(f) or {}
    return {"root": "Pelvis"}


def gambol_world(ball: bool = True, **kw) -> SimWorld:
    """The gambol humanoid on a floor (+ a 2 kg ball far away), PD-held at qpos0 (standing)."""
    spec = mujoco.MjSpec.from_file(str(GAMBOL_HUMANOID))
    # The character's collision bits: 1 static world, 2 character, 4 props (see humanoid.xml).
    add_floor(spec, contype=1, conaffinity=2 | 4 | 16 | 32)
    props = []
    if ball:
        add_ball(spec, contype=4, conaffinity=1 | 2 | 4 | 16 | 32)
        props.append("Ball")
    kw.setdefault("kp", LEG_GAINS)
    return SimWorld(spec, gambol_cfg(), "Pelvis", props, **kw)


def dm_world(ball: bool = True, **kw) -> SimWorld:
    """dm_control's humanoid, its motors replaced by PD actuators, dt 0.002, standing on the floor."""
    spec = mujoco.MjSpec.from_file(str(dm_humanoid_path()))
    spec.option.timestep = 0.002
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    for act in list(spec.actuators):
        spec.delete(act)
    for joint in spec.joints:
        if joint.type == mujoco.mjtJoint.mjJNT_HINGE:
            act = spec.add_actuator(name=joint.name, target=joint.name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            act.set_to_position(kp=1.0, kv=0.1)
            act.ctrllimited = False
            act.forcelimited = False
    props = []
    if ball:
        add_ball(spec, pos=(3.0, 0.0, 0.2), mass=1.0)
        props.append("Ball")
    kw.setdefault("kp", {"ankle": 1600.0, "hip": 1600.0, "knee": 1600.0, "abdomen": 1600.0, "*": 240.0})
    world = SimWorld(spec, {}, "torso", props, **kw)
    drop_to_floor(world)
    return world


def drop_to_floor(world: SimWorld) -> None:
    """Lower the character so its lowest point touches z = 0."""
    m, d = world.model, world.data
    mujoco.mj_forward(m, d)
    low = np.inf
    chars = {world.body(n) for n in world.character_bodies}
    for g in range(m.ngeom):
        if m.geom_bodyid[g] not in chars or not (m.geom_contype[g] or m.geom_conaffinity[g]):
            continue
        rot = d.geom_xmat[g].reshape(3, 3)
        c, h = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
        for s in np.array(np.meshgrid([-1, 1], [-1, 1], [-1, 1])).T.reshape(-1, 3):
            low = min(low, float((d.geom_xpos[g] + rot @ (c + h * s))[2]))
    adr = m.jnt_qposadr[m.body_jntadr[world.body(world.character_root)]]
    d.qpos[adr + 2] -= low
    mujoco.mj_forward(m, d)


def set_free_state(world: SimWorld, body: str, pos=None, vel=None) -> None:
    m, d = world.model, world.data
    j = m.body_jntadr[world.body(body)]
    qa, va = m.jnt_qposadr[j], m.jnt_dofadr[j]
    if pos is not None:
        d.qpos[qa:qa + 3] = pos
    if vel is not None:
        d.qvel[va:va + 3] = vel


def tilt_deg(world: SimWorld, body: str) -> float:
    """Angle between the body's z axis and the world's."""
    z = world.data.xmat[world.body(body)].reshape(3, 3)[2, 2]
    return float(np.degrees(np.arccos(np.clip(z, -1.0, 1.0))))


def roll_deg(world: SimWorld, body: str) -> float:
    """Sideways lean: the angle of the body's y axis out of the horizontal."""
    return float(np.degrees(np.arcsin(np.clip(world.data.xmat[world.body(body)].reshape(3, 3)[2, 1], -1, 1))))


def contact_forces(world: SimWorld):
    """[(geom0 name, geom1 name, normal force)] of the last step."""
    m, d = world.model, world.data
    f = np.zeros(6)
    out = []
    for i in range(d.ncon):
        if d.contact.efc_address[i] < 0:
            continue
        mujoco.mj_contactForce(m, d, i, f)
        g0, g1 = d.contact.geom[i]
        out.append((m.geom(g0).name, m.geom(g1).name, float(f[0])))
    return out
