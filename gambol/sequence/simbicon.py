"""SIMBICON-style feedback inside a sequence state (Yin, Loken and van de Panne 2007, as used in FIELD-NOTES).

balance:  theta_d = theta_d0 + cd*d + cv*v
    (with `band: [lo, hi]` only the part of cd*d + cv*v outside the band is added: a term that is silent in the
    undisturbed gait and acts on a push)
    theta_d0 is the state's (blended) pose angle for the joint, d the horizontal distance from the reference
    (the stance foot's ankle, or the mean of several bodies) to the COM along the root's heading, v the COM
    velocity along it. With `frame: world` theta_d is the angle of the joint's child link in the world (the
    swing thigh against the vertical): the root's pitch is taken out, target = theta_d - s*pitch, s = the
    joint's pitch sign (+1 if a positive angle turns the child about the sideways axis, -1 if against it).

upright:  the root (pelvis) is held at a world pitch through one joint (the stance hip): target = q + s*e,
    e = (pitch - pitch_d) + kd/kp * pitch_rate, clamped so kp*pose_gain*|s*e| <= max_torque. The joint's
    gains become (kp, joint_kd) in that state, so the PD torque is a PD on the pelvis pitch: damping acts on
    the pitch rate, not on the hip's own velocity (which the stance leg's rotation would fight).
    The same about the other axes, for walking in 3D: roll (the stance hip_x keeps the pelvis level
    sideways) and yaw (the stance hip_z holds the heading goal of `Heading`). s is the sign with which the
    joint turns its child about that axis: with the foot planted, the pelvis turns the other way.

All of this is a few multiplications per term per tick; the state's pose drives everything else.
"""

from __future__ import annotations

import math

import numpy as np

from .catalog import Catalog
from .model import Balance, Upright
from .view import StateView


def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


class Heading:
    """The heading that `yaw` upright terms hold: a goal (rad, world; the `steer` turn moves it) and a trim
    learned from where the body actually travels, so a gait that drifts sideways still goes toward the goal."""

    MAX_TRIM = 0.6   # rad
    TAU = 0.5        # s, smoothing of the travel velocity
    MIN_SPEED = 0.2  # m/s: slower than this the travel direction means nothing
    MAX_ERROR = 0.35  # rad: a larger gap between goal and travel is a turn under way, not drift: no trimming

    def __init__(self, goal: float) -> None:
        self.goal = goal
        self.trim = 0.0
        self.vel = np.zeros(2)
        self.t: float | None = None
        self.turning = False  # the sequencer sets it while a turn request moves the goal

    def track(self, view: StateView, gain: float) -> None:
        """Once per tick: smooth the travel velocity and trim toward the goal direction (not while turning:
        the travel direction lags the heading then, and trimming on that lag overshoots the turn)."""
        dt = 0.0 if self.t is None else max(0.0, view.time - self.t)
        self.t = view.time
        if dt <= 0.0:
            return
        a = min(1.0, dt / self.TAU)
        self.vel += a * (np.asarray(view.com_vel[:2], dtype=float) - self.vel)
        if gain > 0.0 and not self.turning and float(np.hypot(*self.vel)) > self.MIN_SPEED:
            error = _wrap(self.goal - math.atan2(float(self.vel[1]), float(self.vel[0])))
            if abs(error) < self.MAX_ERROR:
                self.trim = min(max(self.trim + gain * error * dt, -self.MAX_TRIM), self.MAX_TRIM)


def apply_feedback(terms: list[Balance | Upright], q: np.ndarray, ks: np.ndarray, kd: np.ndarray,
                   view: StateView, cat: Catalog, pose_gain: float,
                   lean: tuple[float, float, float] | None = None, heading: Heading | None = None) -> int:
    """Adjust targets `q` (rad, catalog joint order) and gains in place for this tick; returns how many banded
    balance terms acted (their offset left the band: a push response).

    ``lean``: (offset, lowest, highest) in rad from the sequence's `steer`: every pitch upright term aims at
    its pitch plus the offset, kept inside [lowest, highest]. ``heading``: what yaw upright terms hold."""
    _fwd, _left, pitch, rate = view.frame()
    attitude = view.attitude() if any(isinstance(t, Upright) and t.axis != "pitch" for t in terms) else None
    acted = 0
    for term in terms:
        i = cat.joint_index(term.joint)
        if isinstance(term, Balance):
            d = view.along(view.com - view.mean_pos(term.ref), term.axis)
            v = view.along(view.com_vel, term.axis)
            if term.band is None:
                theta = float(q[i]) + term.cd * d + term.cv * v
            else:  # only what lies outside the band: the undisturbed gait's offsets add nothing
                s = term.cd * d + term.cv * v
                excess = s - min(max(s, term.band[0]), term.band[1])
                acted += excess != 0.0
                theta = float(q[i]) + excess
            theta = min(max(theta, term.lo), term.hi)
            if term.frame == "world":
                theta -= cat.pitch_sign.get(term.joint, 0.0) * pitch
            q[i] = theta
            continue
        # upright: the error of the root's attitude about the term's axis, with its rate
        if term.axis == "pitch":
            pitch_d = term.pitch
            if lean is not None:
                pitch_d = min(max(pitch_d + lean[0], lean[1]), lean[2])
            err = (pitch - pitch_d) + (term.kd / term.kp) * rate
        else:
            assert attitude is not None
            roll, roll_rate, yaw, yaw_rate = attitude
            if term.axis == "roll":
                err = (roll - term.pitch) + (term.kd / term.kp) * roll_rate
            elif heading is None:
                continue  # no heading to hold: the pose's angle stays
            else:
                heading.track(view, term.track)
                err = _wrap(yaw - (heading.goal + heading.trim)) + (term.kd / term.kp) * yaw_rate
        limit = term.max_torque / (term.kp * max(pose_gain, 1e-9))
        if term.add:  # on top of a tracked clip's angle, which the joint keeps following
            q[i] = float(q[i]) + min(max(cat.axis_sign(term.joint, term.axis) * term.gain * err, -limit), limit)
        else:
            q[i] = view.q(term.joint) + min(max(cat.axis_sign(term.joint, term.axis) * err, -limit), limit)
        ks[i] = term.kp
        kd[i] = term.joint_kd
    return acted
