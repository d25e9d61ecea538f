"""SIMBICON-style feedback inside a sequence state (Yin, Loken and van de Panne 2007, as used in FIELD-NOTES).

balance:  theta_d = theta_d0 + cd*d + cv*v
    theta_d0 is the state's (blended) pose angle for the joint, d the horizontal distance from the reference
    (the stance foot's ankle, or the mean of several bodies) to the COM along the root's heading, v the COM
    velocity along it. With `frame: world` theta_d is the angle of the joint's child link in the world (the
    swing thigh against the vertical): the root's pitch is taken out, target = theta_d - s*pitch, s = the
    joint's pitch sign (+1 if a positive angle turns the child about the sideways axis, -1 if against it).

upright:  the root (pelvis) is held at a world pitch through one joint (the stance hip): target = q + s*e,
    e = (pitch - pitch_d) + kd/kp * pitch_rate, clamped so kp*pose_gain*|s*e| <= max_torque. The joint's
    gains become (kp, joint_kd) in that state, so the PD torque is a PD on the pelvis pitch: damping acts on
    the pitch rate, not on the hip's own velocity (which the stance leg's rotation would fight).

All of this is a few multiplications per term per tick; the state's pose drives everything else.
"""

from __future__ import annotations

import numpy as np

from .catalog import Catalog
from .model import Balance, Upright
from .view import StateView


def apply_feedback(terms: list[Balance | Upright], q: np.ndarray, ks: np.ndarray, kd: np.ndarray,
                   view: StateView, cat: Catalog, pose_gain: float,
                   lean: tuple[float, float, float] | None = None) -> None:
    """Adjust targets `q` (rad, catalog joint order) and gains in place for this tick.

    ``lean``: (offset, lowest, highest) in rad from the sequence's `steer`: every upright term aims at
    its pitch plus the offset, kept inside [lowest, highest]."""
    _fwd, _left, pitch, rate = view.frame()
    for term in terms:
        i = cat.joint_index(term.joint)
        s = cat.pitch_sign.get(term.joint, 0.0)
        if isinstance(term, Balance):
            d = view.along(view.com - view.mean_pos(term.ref), term.axis)
            v = view.along(view.com_vel, term.axis)
            theta = float(q[i]) + term.cd * d + term.cv * v
            theta = min(max(theta, term.lo), term.hi)
            if term.frame == "world":
                theta -= s * pitch
            q[i] = theta
        else:
            pitch_d = term.pitch
            if lean is not None:
                pitch_d = min(max(pitch_d + lean[0], lean[1]), lean[2])
            err = (pitch - pitch_d) + (term.kd / term.kp) * rate
            offset = s * err
            limit = term.max_torque / (term.kp * max(pose_gain, 1e-9))
            offset = min(max(offset, -limit), limit)
            q[i] = view.q(term.joint) + offset
            ks[i] = term.kp
            kd[i] = term.joint_kd
