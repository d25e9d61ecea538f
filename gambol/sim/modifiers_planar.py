"""Planar (2D) mode: constrain the character's root to a vertical plane, switchable at run time.

Model side (`add_rail`): a mocap body gives the plane's frame; under it a light "rail" body with
slide x, slide z and hinge y (the in-plane motions), welded to the root by an equality that is
compiled inactive. With the weld on, the root can move and pitch in the plane but cannot translate
along the plane normal, roll or yaw out of it: a sideways push cannot topple the character.

Switching on while tilted: the weld targets the upright in-plane pose, but starts soft (time
constant `SOFT_TIMECONST`) and stiffens geometrically to `STIFF_TIMECONST` over `ramp` seconds, so
the out-of-plane tilt and velocity are taken out smoothly instead of in one step (measured on the
dm_control humanoid switched on at 12 degrees of roll while falling sideways: peak weld force
5.4 kN / root acceleration 821 m/s^2 for an instant stiff switch, 0.43 kN / 19 m/s^2 with the 0.6 s
ramp). The target keeps the root's heading relative to the plane and makes it upright in it.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from gambol.sim.modifiers_base import (
    PLANAR_EQ,
    RAIL,
    RAIL_BASE,
    WELD_IDENTITY,
    WELD_SOLIMP,
    ModifierError,
    free_joint_adr,
    log_blend,
    mat_to_quat,
    quat_axis_angle,
    quat_conj,
    quat_mul,
    quat_to_mat,
    unit,
)

STIFF_TIMECONST = 0.005  # s; at least 2 substeps (MuJoCo clamps to 2*timestep anyway)
SOFT_TIMECONST = 0.2  # s, the weld's time constant at the moment of switching on
DEFAULT_RAMP = 0.6  # s to go from soft to stiff
AUTO_TILT_DEG = 2.0  # automatic ramp: below these the root counts as upright and still
AUTO_SPEED = 0.05  # m/s along the normal
AUTO_SPIN = 0.2  # rad/s out of the plane
RAIL_MASS = 0.1  # kg: small next to a character, so planar mode hardly changes in-plane dynamics
RAIL_INERTIA = 1e-3  # kg m^2


def add_rail(spec: mujoco.MjSpec, root: str) -> None:
    """Add the plane frame, the rail and the inactive weld rail -> root (idempotent)."""
    if spec.body(RAIL_BASE) is not None:
        return
    base = spec.worldbody.add_body(name=RAIL_BASE, mocap=True)
    # gravcomp keeps the idle rail from falling forever along its slide-z.
    rail = base.add_body(name=RAIL, gravcomp=1.0, mass=RAIL_MASS, inertia=[RAIL_INERTIA] * 3,
                         explicitinertial=True)
    rail.add_joint(name=RAIL + "_x", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0])
    rail.add_joint(name=RAIL + "_z", type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[0, 0, 1])
    rail.add_joint(name=RAIL + "_pitch", type=mujoco.mjtJoint.mjJNT_HINGE, axis=[0, 1, 0])
    eq = spec.add_equality(name=PLANAR_EQ, type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                           name1=RAIL, name2=root, active=False, solref=[STIFF_TIMECONST, 1.0],
                           solimp=list(WELD_SOLIMP))
    eq.data = np.array(WELD_IDENTITY)


class Planar:
    """Run-time side of planar mode for one World."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, root: int, forward: np.ndarray,
                 prefix: str = ""):
        """``prefix``: one character of several (docs/multi.md): its own rail, `red/gambol_rail`."""
        self.model, self.data = model, data
        self.root = root
        self.forward = unit(np.asarray(forward, float))
        self.eq = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_EQUALITY, prefix + PLANAR_EQ)
        base = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, prefix + RAIL_BASE)
        rail = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, prefix + RAIL)
        self.available = self.eq >= 0 and base >= 0 and rail >= 0
        if not self.available:
            return
        self.mocap = int(model.body_mocapid[base])
        self.rail_q = int(model.jnt_qposadr[model.body_jntadr[rail]])
        self.rail_v = int(model.jnt_dofadr[model.body_jntadr[rail]])
        self.root_adr = free_joint_adr(model, root)
        self.stiff = max(STIFF_TIMECONST, 2.0 * float(model.opt.timestep))
        self.on = False
        self.normal = np.zeros(3)
        self.ramp = 0.0
        self.t_on = 0.0

    def check(self) -> None:
        if not self.available:
            raise ModifierError("planar: this model was compiled without the planar rail "
                                "(call gambol.sim.modifiers.prepare_spec before compiling)")
        if self.root_adr is None:
            raise ModifierError(f"planar: the root body {self.model.body(self.root).name!r} has no free joint")

    def switch_on(self, normal: np.ndarray | None, ramp: float | None) -> dict:
        """Place the plane through the root (normal given, or the root's facing rotated 90 degrees
        about z), start the rail in the root's in-plane state and turn the weld on, soft.
        ramp None = automatic: DEFAULT_RAMP if the root is tilted or moving out of the plane, else 0."""
        self.check()
        m, d = self.model, self.data
        qa, va = self.root_adr
        pos = d.qpos[qa:qa + 3].copy()
        quat = unit(d.qpos[qa + 3:qa + 7].copy())
        rot = quat_to_mat(quat)
        lin_vel = d.qvel[va:va + 3].copy()  # free joint: world-frame linear velocity
        ang_vel = rot @ d.qvel[va + 3:va + 6]  # free joint: body-frame angular velocity
        up = np.array([0.0, 0.0, 1.0])
        if normal is None:
            facing = rot @ self.forward
            facing[2] = 0.0
            if np.linalg.norm(facing) < 1e-6:  # lying face down or up: use the root's up axis
                facing = rot[:, 2].copy()
                facing[2] = 0.0
            if np.linalg.norm(facing) < 1e-6:
                facing = np.array([1.0, 0.0, 0.0])
            facing = unit(facing)
            n = unit(np.cross(up, facing))
        else:
            n = unit(np.asarray(normal, float))
            facing = rot @ self.forward
            facing = facing - (facing @ n) * n
            if np.linalg.norm(facing) < 1e-6:
                facing = np.cross(n, up)
            if np.linalg.norm(facing) < 1e-6:
                raise ModifierError("planar: normal must not be vertical")
            facing = unit(facing)
        frame = np.column_stack([facing, n, np.cross(facing, n)])  # plane x, normal, plane z
        d.mocap_pos[self.mocap] = pos
        d.mocap_quat[self.mocap] = mat_to_quat(frame)
        # Rail pitch = the root's up axis projected into the plane: the weld then only has to remove
        # the out-of-plane part (roll/yaw), the in-plane lean is kept as it is.
        up_local = frame.T @ rot[:, 2]
        pitch = math.atan2(up_local[0], up_local[2])
        d.qpos[self.rail_q:self.rail_q + 3] = (0.0, 0.0, pitch)
        d.qvel[self.rail_v:self.rail_v + 3] = (lin_vel @ frame[:, 0], lin_vel @ frame[:, 2], ang_vel @ n)
        rail_quat = quat_mul(d.mocap_quat[self.mocap], quat_axis_angle(np.array([0.0, 1.0, 0.0]), pitch))
        # The target keeps the root's heading relative to the plane (zero for the default normal,
        # which is built from the facing) and straightens the rest: a given normal constrains the
        # motion to that plane, it does not twist the character round to face along it.
        fwd = quat_to_mat(rail_quat).T @ (rot @ self.forward)
        heading = math.atan2(float(fwd[1]), float(fwd[0])) if math.hypot(fwd[0], fwd[1]) > 1e-6 else 0.0
        target = quat_axis_angle(np.array([0.0, 0.0, 1.0]), heading)
        off = quat_mul(quat_conj(quat_mul(rail_quat, target)), quat)  # what the weld has to take out
        out_of_plane = 2.0 * math.degrees(math.acos(min(1.0, abs(float(off[0])))))
        if ramp is None:  # upright and still: nothing to take out, so stiff at once
            spin = math.hypot(float(ang_vel @ frame[:, 0]), float(ang_vel @ frame[:, 2]))
            calm = out_of_plane < AUTO_TILT_DEG and abs(float(lin_vel @ n)) < AUTO_SPEED and spin < AUTO_SPIN
            ramp = 0.0 if calm else DEFAULT_RAMP
        # Target: root frame = rail frame turned by the heading (upright), root origin on the rail origin.
        m.eq_data[self.eq] = WELD_IDENTITY
        m.eq_data[self.eq, 6:10] = target
        m.eq_solref[self.eq, 0] = SOFT_TIMECONST if ramp > 0 else self.stiff
        d.eq_active[self.eq] = 1
        self.on, self.normal, self.ramp, self.t_on = True, n, ramp, float(d.time)
        return {"normal": [round(float(x), 6) + 0.0 for x in n], "ramp": ramp, "tilt_deg": round(out_of_plane, 2)}

    def switch_off(self) -> None:
        if not self.available:
            return
        self.data.eq_active[self.eq] = 0
        self.data.qvel[self.rail_v:self.rail_v + 3] = 0.0  # an idle rail should not drift
        self.model.eq_solref[self.eq, 0] = self.stiff
        self.on = False

    def ramping(self) -> bool:
        return self.on and self.ramp > 0 and self.data.time - self.t_on < self.ramp

    def tick(self) -> bool:
        """Before a substep while ramping: stiffen the weld. Returns False once fully stiff."""
        if not self.on:
            return False
        x = (self.data.time - self.t_on) / self.ramp if self.ramp > 0 else 1.0
        self.model.eq_solref[self.eq, 0] = log_blend(SOFT_TIMECONST, self.stiff, x)
        return x < 1.0

    def settings(self) -> dict:
        return {"normal": [round(float(x), 6) + 0.0 for x in self.normal], "ramp": self.ramp,
                "ramping": self.ramping()}

    def constraint_force(self) -> tuple[float, float]:
        """(|force| N, |torque| N m) the planar weld applied in the last step (for measurements)."""
        d = self.data
        if not self.on:
            return 0.0, 0.0
        rows = np.flatnonzero((d.efc_type[:d.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY)
                              & (d.efc_id[:d.nefc] == self.eq))
        if rows.size < 6:
            return 0.0, 0.0
        f = d.efc_force[rows]
        return float(np.linalg.norm(f[:3])), float(np.linalg.norm(f[3:6]))
