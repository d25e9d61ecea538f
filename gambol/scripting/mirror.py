"""A kinematic copy of the simulated world inside the script host.

The script host loads the same scene and character as the simulation node (a `CharacterModel`: the model
without a simulation, gambol.sim.model) and
poses it from each `State`: character joints from `q`, every free body (the character's root, the Ball)
from `body_pos`/`body_quat`. That gives scripts what State does not carry (sites, geoms, Jacobians) and
lets IK run on a scratch `MjData` without touching anything live.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from gambol.sim.ik import ik_solve


@dataclass
class IKSolution:
    angles: dict[str, float]   # joint -> rad
    error: float               # distance site -> target after solving (m), in the mirror
    iterations: int
    reached: bool
    site: str
    chain: list[str]


class ModelMirror:
    """Kinematics of the live world, rebuilt from `State` messages (one pose per state tick)."""

    def __init__(self, scene: str = "flat", character: str = "humanoid", world_kwargs: dict[str, Any] | None = None,
                 characters: list[dict[str, Any]] | None = None, character_id: str = ""):
        """``characters`` / ``character_id``: a scene of several characters (the sim's `characters`), seen from
        one of them (docs/multi.md): its own bodies by their plain names, the others' as `blue/Head`."""
        from gambol.sim.model import CharacterModel

        # the mirror never steps: only the options that shape the model matter (no settling simulation)
        kwargs = {k: v for k, v in (world_kwargs or {}).items() if k in ("physics_dt", "gravity", "strict_poses")}
        self.others: dict[str, set[str]] = {}      # other characters -> their bodies (names as seen from here)
        self.character_id = character_id if characters else ""
        if characters:
            from gambol.sim.multi import character_model

            cm = self.character_model = character_model(scene, characters, character_id, **{
                k: v for k, v in kwargs.items() if k in ("physics_dt", "gravity")})
            for cid, comp in cm.shared_build.comps.items():
                if cid != character_id:
                    self.others[cid] = set(comp.character_bodies)
        else:
            self.character_model = CharacterModel(scene, character, **kwargs)
        self.world = self.character_model          # the static facts, under the name scripts' helpers use
        self.model: mujoco.MjModel = self.world.model
        self.data = mujoco.MjData(self.model)        # posed from State
        self.scratch = mujoco.MjData(self.model)     # IK and dynamics work
        m = self.model
        w = self.world
        self.joint_names: list[str] = list(w.joint_names)
        self.joint_index = {n: i for i, n in enumerate(self.joint_names)}
        self.qadr = np.asarray(w.joints.qadr)
        self.dadr = np.asarray(w.joints.dadr)
        self.lo = np.asarray(w.joints.lo, dtype=float)
        self.hi = np.asarray(w.joints.hi, dtype=float)
        self.ks_joint = np.asarray(w.joints.ks, dtype=float)
        self.kd_joint = np.asarray(w.joints.kd, dtype=float)
        self.kd_sqrt = str(w.character_cfg.get("kd_scaling", "none")) == "sqrt"
        view = w.view_name
        self.character_bodies: list[str] = [view(n) for n in w.character_bodies]
        self.character_set = set(self.character_bodies)
        self.prop_bodies: list[str] = list(w.prop_bodies)
        self.root = view(w.character_root)
        self.gravity0 = m.opt.gravity.copy()
        # free bodies: name -> (qpos address, body id)
        self.free_bodies: dict[str, tuple[int, int]] = {}
        for j in range(m.njnt):
            if m.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
                b = int(m.jnt_bodyid[j])
                if m.body(b).name:
                    self.free_bodies[view(m.body(b).name)] = (int(m.jnt_qposadr[j]), b)
        self.ranges = {n: (float(self.lo[i]), float(self.hi[i])) for i, n in enumerate(self.joint_names)}
        self._tick = None
        self._body_index: dict[str, int] = {}
        self._names_key: tuple | None = None

    # ---- names ---------------------------------------------------------------------------------------
    # (a name that is no string is no body, site or geom: mujoco.mj_name2id(model, type, None) crashes the process)
    def body_id(self, name: str) -> int:
        if not isinstance(name, str):
            return -1
        if self.others or self.character_model.prefix:     # names as this character sees them
            try:
                return self.character_model.body_id(name)
            except KeyError:
                return -1
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)

    def site_id(self, name: str) -> int:
        return self.character_model.site_id(name) if isinstance(name, str) else -1

    def geom_id(self, name: str) -> int:
        return mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_GEOM, name) if isinstance(name, str) else -1

    def link_body(self, link: str) -> str:
        """A link name with character aliases applied, but only when it is not a body itself."""
        if self.body_id(link) >= 0:
            return link
        return self.world.link_body(link)

    def known_names(self) -> list[str]:
        m = self.model
        view = self.character_model.view_name
        bodies = [view(m.body(i).name) for i in range(1, m.nbody)
                  if m.body(i).name and not m.body(i).name.startswith("gambol_")]
        sites = [view(m.site(i).name) for i in range(m.nsite) if m.site(i).name]
        return bodies + sites

    # ---- posing from State ---------------------------------------------------------------------------
    def update(self, state: dict[str, Any]) -> None:
        """Pose the mirror from a State (cheap when called twice for the same tick)."""
        tick = (state.get("tick"), state.get("time"))
        if tick == self._tick:
            return
        self._tick = tick
        d, m = self.data, self.model
        names = state.get("joint_names") or []
        q = np.asarray(state.get("q", ()), dtype=float)
        if tuple(names) == tuple(self.joint_names):
            d.qpos[self.qadr] = q
        else:
            for name, value in zip(names, q, strict=False):
                i = self.joint_index.get(name)
                if i is not None:
                    d.qpos[self.qadr[i]] = value
        bnames = state.get("body_names") or []
        key = tuple(bnames)
        if key != self._names_key:
            self._names_key = key
            self._body_index = {n: i for i, n in enumerate(bnames)}
        pos = np.asarray(state.get("body_pos", ()), dtype=float).reshape(-1, 3)
        quat = np.asarray(state.get("body_quat", ()), dtype=float).reshape(-1, 4)
        for name, (adr, _b) in self.free_bodies.items():
            i = self._body_index.get(name)
            if i is not None and i < len(pos):
                d.qpos[adr:adr + 3] = pos[i]
                if i < len(quat):
                    d.qpos[adr + 3:adr + 7] = quat[i]
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)

    def state_body_pos(self, state: dict[str, Any], name: str) -> np.ndarray | None:
        bnames = state.get("body_names") or []
        if tuple(bnames) != self._names_key:
            self._names_key = tuple(bnames)
            self._body_index = {n: i for i, n in enumerate(bnames)}
        i = self._body_index.get(name)
        if i is None:
            return None
        pos = state.get("body_pos")
        return np.asarray(pos[3 * i:3 * i + 3], dtype=float).copy()

    def position(self, state: dict[str, Any], name: str) -> np.ndarray:
        """World position of a body (exact, from State), site or geom (from the posed mirror)."""
        if not isinstance(name, str):
            raise KeyError(f"getPosition: expected a body, site or geom name, got {type(name).__name__}")
        p = self.state_body_pos(state, name)
        if p is not None:
            return p
        self.update(state)
        sid = self.site_id(name)
        if sid >= 0:
            return self.data.site_xpos[sid].copy()
        gid = self.geom_id(name)
        if gid >= 0:
            return self.data.geom_xpos[gid].copy()
        alias = self.world.link_body(name)
        if alias != name:
            p = self.state_body_pos(state, alias)
            if p is not None:
                return p
        bid = self.body_id(name)
        if bid >= 0:
            return self.data.xpos[bid].copy()
        raise KeyError(f"getPosition: unknown name {name!r}; bodies and sites: {', '.join(self.known_names())}")

    # ---- contacts by geometry (geom names) --------------------------------------------------------------
    def geom_contacts(self, state: dict[str, Any]) -> set[tuple[int, int]]:
        """Geom pairs that touch or overlap in the posed mirror (collision detection only)."""
        self.update(state)
        m, d = self.model, self.scratch
        d.qpos[:] = self.data.qpos
        mujoco.mj_fwdPosition(m, d)
        out = set()
        for i in range(d.ncon):
            c = d.contact[i]
            if c.dist <= 1e-3:
                g1, g2 = int(c.geom[0]), int(c.geom[1])
                out.add((g1, g2) if g1 < g2 else (g2, g1))
        return out

    # ---- IK ------------------------------------------------------------------------------------------
    def solve_ik(self, state: dict[str, Any], effector: str, target, chain: list[str] | None = None,
                 seed: dict[str, float] | None = None, **options: Any) -> IKSolution:
        """DLS IK from the current pose (State q; `seed` overrides chain joints) on the scratch data."""
        self.update(state)
        site, default_chain = self.world.effector(effector)
        joints = list(default_chain if chain is None else chain)
        for j in joints:
            if j not in self.joint_index:
                raise KeyError(f"IK chain joint {j!r} is not an actuated joint; joints: {', '.join(self.joint_names)}")
        q0 = self.data.qpos.copy()
        if seed:
            for name, value in seed.items():
                q0[self.qadr[self.joint_index[name]]] = value
        # re-solved every step from the current pose, so a few dozen iterations per step are plenty (an
        # unreachable target would otherwise cost the full count every step)
        opts = {"iterations": 30, "tol": 5e-4, "damping": 0.05, "max_step": 0.2}
        opts.update(options)
        p = self.character_model.prefix
        if p:   # one of several characters: the model's names carry its prefix
            res = ik_solve(self.model, q0, site if site.startswith(p) else p + site, np.asarray(target, dtype=float),
                           [p + j for j in joints], ranges={p + j: r for j, r in self.ranges.items()},
                           data=self.scratch, **opts)
            res.angles = {j[len(p):]: a for j, a in res.angles.items()}
        else:
            res = ik_solve(self.model, q0, site, np.asarray(target, dtype=float), joints, ranges=self.ranges,
                           data=self.scratch, **opts)
        return IKSolution(res.angles, res.error, res.iterations, res.reached, site, joints)

    def gravity_torques(self, state: dict[str, Any], joints: list[str], angles: dict[str, float] | None = None,
                        gravity_scale: float = 1.0, loads: list[tuple[str, str]] | None = None) -> np.ndarray:
        """Torques (N m) that hold `joints` still against gravity at the given angles (the current pose
        elsewhere), for a character whose root is supported. `loads`: (link body, prop body) pairs whose
        prop weight hangs on the link (attachments)."""
        self.update(state)
        m, d = self.model, self.scratch
        d.qpos[:] = self.data.qpos
        if angles:
            for name, value in angles.items():
                d.qpos[self.qadr[self.joint_index[name]]] = value
        d.qvel[:] = 0.0
        d.qacc[:] = 0.0
        saved = m.opt.gravity.copy()
        m.opt.gravity[:] = self.gravity0 * gravity_scale
        try:
            mujoco.mj_kinematics(m, d)
            mujoco.mj_comPos(m, d)
            out = np.zeros(m.nv)
            mujoco.mj_rne(m, d, 0, out)
            dofs = np.array([self.dadr[self.joint_index[j]] for j in joints], dtype=int)
            tau = out[dofs].copy()
            for link, prop in loads or ():
                lb, pb = self.body_id(link), self.body_id(prop)
                if lb < 0 or pb < 0:
                    continue
                jac = np.zeros((3, m.nv))
                # the prop's weight acts at its centre of mass (where the weld holds it now)
                mujoco.mj_jac(m, d, jac, None, d.xipos[pb], lb)
                weight = float(m.body_subtreemass[pb]) * (self.gravity0 * gravity_scale)
                tau -= jac[:, dofs].T @ weight
        finally:
            m.opt.gravity[:] = saved
        return tau

    # ---- gains ---------------------------------------------------------------------------------------
    def final_kd(self, i: int, kd_joint: float, pose_gain: float) -> float:
        """kd as the sim would compute it for a pose gain (kd_scaling: sqrt scales kd with sqrt(gain))."""
        return kd_joint * math.sqrt(pose_gain) if self.kd_sqrt else kd_joint
