"""Joint targets a script holds on the `script` layer, blended in the host and renewed every tick.

Each controller has a :class:`TargetBook` for its character. The host blends in simulated time (a pose
change ramps from what the joint was commanded to the new angle over `blend` seconds), merges the books of
all controllers on a character into one `PoseTarget` per tick (later controllers win per joint) and sends it
with an expiry: a controller that stops or a host that dies lets its joints lapse to the layer below.
Gains are sent per joint (ks_joint * pose_gain, kd) with pose_gain 1, so one message can carry joints of
different poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


class TargetBook:
    """Per-joint targets of one controller on one character (arrays over the character's joints)."""

    def __init__(self, n: int):
        self.n = n
        self.driven = np.zeros(n, dtype=bool)
        self.goal = np.zeros(n)
        self.src = np.zeros(n)
        self.t0 = np.zeros(n)
        self.dur = np.zeros(n)
        self.ks = np.zeros(n)
        self.kd = np.zeros(n)
        self.tau = np.zeros(n)
        self.offset = np.zeros(n)          # added to the (blended) goals: helpers' feedback corrections
        self.ks_override = np.full(n, np.nan)
        self.kd_override = np.full(n, np.nan)
        self.gain_scale = 1.0
        self.pose = ""
        self.pose_at = -math.inf        # sim time the pose was named (the most recently posed book names it)
        self.version = 0

    def values(self, now: float) -> np.ndarray:
        """Commanded angles now (blends included), for every joint (undriven: meaningless)."""
        out = self.goal.copy()
        moving = self.dur > 0
        if moving.any():
            frac = np.clip((now - self.t0[moving]) / self.dur[moving], 0.0, 1.0)
            out[moving] = self.src[moving] + (self.goal[moving] - self.src[moving]) * frac
            done = frac >= 1.0
            if done.any():
                idx = np.nonzero(moving)[0][done]
                self.dur[idx] = 0.0
        return out

    def set(self, idx: np.ndarray, q: np.ndarray, ks: np.ndarray, kd: np.ndarray, now: float, blend: float,
            applied: np.ndarray | None, tau: np.ndarray | None = None) -> None:
        """New goals for joints `idx`. The blend starts from this book's current value, or from the applied
        (sim) target for joints this book did not drive yet."""
        idx = np.asarray(idx, dtype=int)
        if not len(idx):
            return
        current = self.values(now)[idx]
        if applied is not None and len(applied) == self.n:
            fresh = ~self.driven[idx]
            current = np.where(fresh, applied[idx], current)
        blend = max(float(blend), 0.0)
        if blend > 0:
            self.src[idx] = current
            self.t0[idx] = now
            self.dur[idx] = blend
        else:
            self.dur[idx] = 0.0
        self.goal[idx] = q
        self.ks[idx] = ks
        self.kd[idx] = kd
        self.tau[idx] = 0.0 if tau is None else tau
        self.driven[idx] = True
        self.version += 1

    def name_pose(self, name: str, now: float) -> None:
        self.pose = name
        self.pose_at = now

    def set_tau(self, idx: np.ndarray, tau: np.ndarray) -> None:
        self.tau[np.asarray(idx, dtype=int)] = tau

    def release(self, idx: np.ndarray | None = None) -> np.ndarray:
        """Stop driving joints (default: all); returns the joints that were driven."""
        sel = np.arange(self.n) if idx is None else np.asarray(idx, dtype=int)
        was = sel[self.driven[sel]]
        self.driven[was] = False
        self.dur[was] = 0.0
        self.offset[sel] = 0.0
        self.version += 1
        return was


@dataclass
class Merged:
    """One `PoseTarget` worth of script-layer targets for a character."""

    joints: list[str]
    q: np.ndarray
    ks: np.ndarray
    kd: np.ndarray
    tau: np.ndarray
    pose: str


def merge(books: list[TargetBook], names: list[str], now: float) -> Merged | None:
    """Union of the books' driven joints; a later book wins a joint it shares with an earlier one."""
    n = len(names)
    owner = np.full(n, -1)
    for k, book in enumerate(books):
        owner[book.driven] = k
    idx = np.nonzero(owner >= 0)[0]
    if not len(idx):
        return None
    q = np.zeros(len(idx))
    ks = np.zeros(len(idx))
    kd = np.zeros(len(idx))
    tau = np.zeros(len(idx))
    pose, newest = "", -math.inf
    for k, book in enumerate(books):
        mine = owner[idx] == k
        if not mine.any():
            continue
        j = idx[mine]
        vals = book.values(now)
        q[mine] = vals[j] + book.offset[j]
        ks[mine] = np.where(np.isnan(book.ks_override[j]), book.ks[j], book.ks_override[j]) * book.gain_scale
        kd[mine] = np.where(np.isnan(book.kd_override[j]), book.kd[j], book.kd_override[j])
        tau[mine] = book.tau[j]
        if book.pose and book.pose_at >= newest:
            pose, newest = book.pose, book.pose_at
    return Merged([names[i] for i in idx], q, ks, kd, tau, pose)
