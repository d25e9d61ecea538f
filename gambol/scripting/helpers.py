"""Expert helpers (paper section 5): parameterised motions an animator calls without knowing how they work.

    from gambol.scripting.helpers import crouch, keep_com_over_feet, look_at, orient_for_fall, reach_toward

    class Duck:
        def step(self):
            crouch(skeleton, 0.6)                 # 0 = standing, 1 = the library's deep Crouch
            keep_com_over_feet(skeleton)          # ankle/hip feedback on the centre of mass
            look_at(skeleton, getPosition("Ball"))

Every helper takes the controller's ``skeleton`` first and writes targets through the public skeleton API
(setJointAngles, setIKTarget), so it composes with poses: call it after setTargetPose in a step. Joints are
found by role (character.yaml `roles:`, gambol.sim.roles: the legs' hip/knee/ankle flexion, the spine, the
neck, the arms) with each role's sign, so the helpers work on any humanoid whose file maps them; a helper
that needs a role the file does not map raises ScriptAPIError naming the file and the role (never a silent
no-op). The camelCase twins (`crouchBy`, `keepCOMOverFeet`, ...) are the same functions.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from gambol.vec import mean_rows, norm

LEG_ROLES = ("hip_flexion", "knee_flexion", "ankle_flexion")
SIDES = ("right_", "left_")
# the deep crouch by roles (deg, anatomical) when the library has no `deep` pose: soles kept flat
ROLE_CROUCH_DEG = {"hip_flexion": 50.0, "knee_flexion": 90.0, "ankle_flexion": 40.0}


def _roles(skeleton: Any):
    return skeleton._ctx.mirror.world.roles


def _role(skeleton: Any, chain: str, role: str, who: str = "") -> tuple[str, float] | None:
    """(joint, sign) of a joint role, None when the file does not map it (or maps an unknown joint)."""
    roles = _roles(skeleton)
    table = roles.chains.get(chain) or {}
    if role not in table:
        return None
    joint, sign = table[role]
    return (joint, sign) if joint in skeleton._ctx.mirror.joint_index else None


def _need(skeleton: Any, chain: str, role: str, who: str) -> tuple[str, float]:
    found = _role(skeleton, chain, role)
    if found is None:
        from .api import ScriptAPIError

        roles = _roles(skeleton)
        raise ScriptAPIError(f"{who}: {roles.path}: character {roles.character!r} maps no role "
                             f"'chains.{chain}.{role}' (add it under `roles:`, see docs/character.md)")
    return found


def _leg_roles(skeleton: Any, who: str) -> list[tuple[str, str, str, float]]:
    """(side, role, joint, sign) of the legs' flexion joints, right leg first; every one is required."""
    return [(side, role, *_need(skeleton, side + "leg", role, who)) for side in SIDES for role in LEG_ROLES]


def _pose_angles(skeleton: Any, name: str) -> dict[str, float]:
    poses = skeleton._ctx.mirror.world.poses
    return poses.get(name).as_dict() if name in poses else {}


def _clip(skeleton: Any, name: str, value: float) -> float:
    m = skeleton._ctx.mirror
    i = m.joint_index[name]
    return float(np.clip(value, m.lo[i], m.hi[i]))


# ---- crouch ----------------------------------------------------------------------------------------------
def crouch(skeleton: Any, factor: float, blend: float = 0.2, lean_deg: float | None = None,
           stand: str = "Stand", deep: str = "Crouch") -> dict[str, float]:
    """Bend the legs (and lean the torso) by `factor`: 0 = the `stand` pose, 1 = the `deep` pose of the
    library (values in between interpolate, up to 1.2 extrapolates a little); a library without `deep`
    crouches by roles (hip 50, knee 90, ankle 40 deg of flexion at 1). Arms are left alone. lean_deg
    overrides the torso's forward lean (the spine's flexion role). Returns the angles set (rad)."""
    f = float(np.clip(factor, 0.0, 1.2))
    legs = _leg_roles(skeleton, "crouch")
    spine = _role(skeleton, "spine", "flexion")
    a, b = _pose_angles(skeleton, stand), _pose_angles(skeleton, deep)
    names = [joint for _side, _role_name, joint, _sign in legs] + ([spine[0]] if spine else [])
    out = {}
    if b:
        for n in names:
            if n in a and n in b:
                out[n] = _clip(skeleton, n, a[n] + f * (b[n] - a[n]))
    else:
        # no deep pose: the deep crouch is the stand pose (else the current targets) plus the role angles
        for _side, role, joint, sign in legs:
            start = a.get(joint, skeleton.get_joint_target(joint))
            out[joint] = _clip(skeleton, joint, start + f * sign * math.radians(ROLE_CROUCH_DEG[role]))
    if lean_deg is not None and spine and spine[0] in out:
        out[spine[0]] = _clip(skeleton, spine[0], spine[1] * math.radians(lean_deg))
    if not out:
        from .api import ScriptAPIError

        raise ScriptAPIError(f"crouch: poses {stand!r} and {deep!r} set none of the leg joints {names}")
    skeleton.set_joint_angles(out, blend=blend)
    return out


# ---- balance ---------------------------------------------------------------------------------------------
def support_center(skeleton: Any) -> np.ndarray:
    """Middle of the feet (x, y): the mean of the feet's effector sites (mid-sole), else of the feet
    bodies. (Not the support polygon: it jumps to the toes the moment the heels lift, which would make a
    balance loop chase its own tail.)"""
    ctx = skeleton._ctx
    feet = [str(f) for f in (ctx.mirror.world.character_cfg.get("feet")
                             or _roles(skeleton).side_bodies("foot").values())]
    points = []
    for foot in feet:
        try:
            site, _chain = ctx.mirror.world.effector(foot)
            points.append(skeleton.get_link_position(site)[:2])
        except (KeyError, ValueError):
            if foot in skeleton.bodies:
                points.append(skeleton.get_link_position(foot)[:2])
    if points:
        return mean_rows(points)
    poly = skeleton.get_support_polygon()
    return poly.mean(axis=0) if len(poly) else skeleton.get_com()[:2]


def keep_com_over_feet(skeleton: Any, cd: float = 1.2, cv: float = 0.25, hip_share: float = 0.5,
                       max_deg: float = 20.0, target: Any = (0.0, 0.0), upright_gain: float = 0.0,
                       upright_pitch_deg: float = 0.0) -> np.ndarray:
    """Balance by feedback on the centre of mass: tilt the ankles (and hips) so the COM comes back over
    the middle of the feet. The correction theta = -(cd * d + cv * v), with d and v the COM offset and
    velocity in the character's heading frame, split between ankles and hips (`hip_share`) and clipped
    to `max_deg`, is added on top of the controller's targets as joint offsets (setJointOffsets), so
    poses and blends go on underneath. `target`: where the COM should be relative to the middle of the
    feet (m, forward and left). upright_gain > 0: the hips hold the root at `upright_pitch_deg` instead
    (hip offset = gain * pitch error: the stance-hip strategy that stops a trunk tipping over after a
    landing) and the ankles alone move the COM. Call it every step. Returns d (m, forward and left, from
    the target)."""
    fwd = skeleton.get_facing()
    left = np.array([-fwd[1], fwd[0]])
    tgt = np.asarray(target, dtype=float).reshape(2)
    off = skeleton.get_com()[:2] - support_center(skeleton) - tgt[0] * fwd[:2] - tgt[1] * left
    vel = skeleton.get_com_velocity()[:2]
    d = np.array([off @ fwd[:2], off @ left])
    v = np.array([vel @ fwd[:2], vel @ left])
    lim = math.radians(max_deg)
    corr = np.clip(cd * d + cv * v, -lim, lim)     # rad per m: COM ahead -> lean back
    out = {}
    if upright_gain > 0:
        pitch_err = math.radians(upright_pitch_deg) - root_pitch(skeleton)
        hip = float(np.clip(upright_gain * pitch_err, -2 * lim, 2 * lim))
        ankle = -corr[0] * 2
    else:
        hip = -corr[0] * hip_share * 2
        ankle = -corr[0] * (1 - hip_share) * 2
    for side in SIDES:
        chain = side + "leg"
        ank, hp, ab = (_role(skeleton, chain, r) for r in ("ankle_flexion", "hip_flexion", "hip_abduction"))
        if ank:
            out[ank[0]] = ank[1] * ankle
        if hp:
            out[hp[0]] = hp[1] * hip
        # sideways: COM to the left -> the left leg pushes out (abduction), the right one comes in
        if ab:
            out[ab[0]] = ab[1] * (1.0 if side == "left_" else -1.0) * corr[1]
    if not out:
        _need(skeleton, "right_leg", "ankle_flexion", "keepCOMOverFeet")
    skeleton.set_joint_offsets(out)
    return d


# ---- landing -----------------------------------------------------------------------------------------------
def root_pitch(skeleton: Any) -> float:
    """Forward tilt of the root (rad, + = leaning forward) in the character's heading frame."""
    qw, qx, qy, qz = skeleton.get_link_orientation(skeleton._ctx.mirror.root)
    up = np.array([2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx), 1 - 2 * (qx * qx + qy * qy)])
    return math.atan2(float(up[:2] @ skeleton.get_facing()[:2]), float(up[2]))


def _segment(skeleton: Any, joint: str) -> tuple[str, float]:
    """(body the joint moves, length from that body's origin to its child's) for a leg joint."""
    m = skeleton._ctx.mirror
    jid = m.model.joint(joint).id
    body = int(m.model.jnt_bodyid[jid])
    children = [b for b in range(m.model.nbody) if int(m.model.body_parentid[b]) == body]
    length = norm(m.model.body_pos[children[0]]) if children else 0.0
    return m.model.body(body).name, length


def place_feet_under_com(skeleton: Any, lead: float = 0.05, knee_deg: float | None = None, blend: float = 0.05,
                         flat_feet: bool = True) -> dict[str, float]:
    """While in the air, swing the legs so the feet come down under the centre of mass (`lead` m ahead
    of it), whatever the body's tilt: for a landing that does not tip over. Sets hip_y (and ankle_y for
    feet level with the ground; knee_deg, default the current target). Returns the angles set (rad)."""
    fwd = skeleton.get_facing()[:2]
    pitch = root_pitch(skeleton)
    com = skeleton.get_com()
    out: dict[str, float] = {}
    for side in SIDES:
        found = [_role(skeleton, side + "leg", r) for r in LEG_ROLES]
        if not all(found):
            continue
        (hip_j, hs), (knee_j, ks), (ankle_j, as_) = found     # joint names and role signs
        thigh, l1 = _segment(skeleton, hip_j)
        _shin, l2 = _segment(skeleton, knee_j)
        # angles below are anatomical (+ = flexion); a joint's value is sign * angle
        k = math.radians(knee_deg) if knee_deg is not None else ks * skeleton.get_joint_target(knee_j)
        # the knee may lag its target: place the foot with the knee as it is now, re-solved every step
        k_now = ks * skeleton.get_joint_angle(knee_j)
        want = float((com[:2] - skeleton.get_link_position(thigh)[:2]) @ fwd) + lead
        m = skeleton._ctx.mirror
        i = m.joint_index[hip_j]
        lo, hi = sorted((hs * float(m.lo[i]), hs * float(m.hi[i])))
        grid = np.linspace(lo, hi, 181)
        # thigh angle from straight down, forward positive: hip flexion minus the root's forward tilt
        reach = l1 * np.sin(grid - pitch) + l2 * np.sin(grid - pitch - k_now)
        h = float(grid[int(np.argmin(np.abs(reach - want)))])
        out[hip_j] = hs * h
        out[knee_j] = _clip(skeleton, knee_j, ks * k)
        if flat_feet:
            out[ankle_j] = _clip(skeleton, ankle_j, as_ * (pitch - h + k_now))
    if not out:
        _leg_roles(skeleton, "placeFeetUnderCOM")
    if out:
        skeleton.set_joint_angles(out, blend=blend)
    return out


# ---- falling -----------------------------------------------------------------------------------------------
def fall_direction(skeleton: Any) -> np.ndarray:
    """Unit horizontal direction the character is falling in (COM velocity, else COM offset from support)."""
    v = skeleton.get_com_velocity()[:2]
    if norm(v) < 0.05:
        v = skeleton.get_com()[:2] - support_center(skeleton)
    n = norm(v)
    return v / n if n > 1e-6 else skeleton.get_facing()[:2]


def orient_for_fall(skeleton: Any, toward_ground: bool = False, amount: float = 1.0, blend: float = 0.15,
                    arms: bool = True, **options: Any) -> dict[str, float]:
    """Orient the upper body during a fall (the paper's example of an expert helper): away from the ground
    (the protective default: chest against the fall, head away from the ground) or toward it (e.g. to roll
    over a shoulder). The trunk and head angles come from gambol.reactive.helpers.orient_upper_body (the
    reactive controllers use the same helper; `options` go to it); with `arms`, the arms reach toward the
    ground ahead of the fall to take the impact. amount in [0, 1] scales everything. Returns the angles
    set (rad)."""
    from gambol.reactive.helpers import orient_upper_body

    a = float(np.clip(amount, 0.0, 1.0))
    out = {n: _clip(skeleton, n, v * a) for n, v in
           orient_upper_body(skeleton._ctx.state, toward_ground=toward_ground, **options).items()
           if n in skeleton.joints}
    if arms:
        fwd = skeleton.get_facing()[:2]
        left = np.array([-fwd[1], fwd[0]])
        fall = fall_direction(skeleton)
        ahead, side = float(fall @ fwd), float(fall @ left)
        for sd, sign in (("right_", -1.0), ("left_", 1.0)):
            deg = {"shoulder_flexion": 100.0 * max(ahead, 0.2) - 40.0 * max(-ahead, 0.0),
                   "shoulder_abduction": 15.0 + 40.0 * max(0.0, sign * side), "elbow_flexion": 15.0}
            for role, v in deg.items():
                found = _role(skeleton, sd + "arm", role)
                if found:
                    out[found[0]] = _clip(skeleton, found[0], found[1] * math.radians(v) * a)
    skeleton.set_joint_angles(out, blend=blend)
    return out


# ---- looking and reaching -----------------------------------------------------------------------------------
def look_at(skeleton: Any, position: Any, blend: float = 0.1, turn_waist: bool = True) -> dict[str, float]:
    """Turn the head toward a position: pitch with the neck's flexion role (else the spine's), yaw with the
    spine's rotation role (the humanoid's neck has no yaw). Returns the angles set (rad)."""
    p = np.asarray(position, dtype=float).reshape(3)
    roles = _roles(skeleton)
    head = skeleton.get_link_position(roles.body("head", "lookAt"))
    fwd = skeleton.get_facing()
    left = np.array([-fwd[1], fwd[0], 0.0])
    d = p - head
    x, y, z = float(d @ fwd), float(d @ left), float(d[2])
    out = {}
    turn = _role(skeleton, "spine", "rotation")
    if turn_waist and turn:
        out[turn[0]] = _clip(skeleton, turn[0], turn[1] * math.atan2(y, max(x, 1e-6)))
    horiz = math.hypot(x, y)
    nod = _role(skeleton, "neck", "flexion") or _role(skeleton, "spine", "flexion")
    if nod:
        out[nod[0]] = _clip(skeleton, nod[0], -nod[1] * math.atan2(z, max(horiz, 1e-6)))   # + flexion looks down
    if not out:
        _need(skeleton, "neck", "flexion", "lookAt")
    skeleton.set_joint_angles(out, blend=blend)
    return out


def reach_toward(skeleton: Any, position: Any, effector: str = "right_hand", reach: float | None = None,
                 shoulder: str | None = None) -> float:
    """Reach a hand toward a position: IK to it if within reach, else to the nearest reachable point on
    the line toward it (the arm ends stretched, never blows up). `effector`: a hand role (right_hand,
    left_hand), an effector, link or site; `shoulder`: the body the reach is measured from (default the
    upper-arm role of that side). Returns the distance left (m)."""
    p = np.asarray(position, dtype=float).reshape(3)
    side = "right" if effector.lower().startswith("right") else "left"
    sh = shoulder or _roles(skeleton).body(f"{side}_upper_arm", "reachToward")
    origin = skeleton.get_link_position(sh)
    if reach is None:
        reach = _arm_length(skeleton, sh, effector)
    d = p - origin
    n = norm(d)
    goal = p if n <= reach or n < 1e-9 else origin + d * (reach * 0.999 / n)
    skeleton.set_ik_target(goal, effector=effector)
    return norm(p - goal)


def _arm_length(skeleton: Any, shoulder: str, effector: str) -> float:
    ctx = skeleton._ctx
    site, _chain = ctx.mirror.world.effector(effector)
    m = ctx.mirror
    total = 0.0
    b = int(m.model.site_bodyid[m.site_id(site)])
    total += norm(m.model.site_pos[m.site_id(site)])
    stop = m.body_id(shoulder)
    while b > 0 and b != stop:
        total += norm(m.model.body_pos[b])
        b = int(m.model.body_parentid[b])
    return total


# camelCase twins, as for the rest of the script API
crouchBy = crouch  # noqa: N816
keepCOMOverFeet = keep_com_over_feet  # noqa: N816
orientForFall = orient_for_fall  # noqa: N816
lookAt = look_at  # noqa: N816
reachToward = reach_toward  # noqa: N816
supportCenter = support_center  # noqa: N816
fallDirection = fall_direction  # noqa: N816
placeFeetUnderCOM = place_feet_under_com  # noqa: N816
rootPitch = root_pitch  # noqa: N816

__all__ = ["crouch", "keep_com_over_feet", "orient_for_fall", "look_at", "reach_toward", "support_center",
           "fall_direction", "crouchBy", "keepCOMOverFeet", "orientForFall", "lookAt", "reachToward",
           "supportCenter", "fallDirection", "place_feet_under_com", "root_pitch", "placeFeetUnderCOM", "rootPitch"]
