"""A read-only view of one `State` message with the lookups the reactive controllers need.

It reads only the fields of `State` (messages/schema.yaml): joint angles and velocities by name, body
positions and orientations by name, the COM and its velocity, the support polygon, contacts and the
standing height. The C++ port builds the same view from its decoded State.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from .geometry import quat_to_mat, yaw_of


class StateView:
    """Lookups over a decoded State dict (a bus message or ``World.state()``)."""

    __slots__ = ("raw", "time", "joint_names", "q", "dq", "body_names", "_pos", "_quat", "com", "com_vel",
                 "support", "contacts", "standing_height", "_jidx", "_bidx", "_mats")

    def __init__(self, state: dict[str, Any], index_cache: dict | None = None):
        self.raw = state
        self.time = float(state["time"])
        self.joint_names: list[str] = list(state["joint_names"])
        self.q = np.asarray(state["q"], dtype=float)
        self.dq = np.asarray(state["dq"], dtype=float)
        self.body_names: list[str] = list(state["body_names"])
        self._pos = np.asarray(state["body_pos"], dtype=float).reshape(-1, 3)
        self._quat = np.asarray(state["body_quat"], dtype=float).reshape(-1, 4)
        self.com = np.asarray(state["com"], dtype=float).reshape(3)
        self.com_vel = np.asarray(state["com_vel"], dtype=float).reshape(3)
        sup = state.get("support")
        self.support = np.zeros((0, 2)) if sup is None or len(sup) == 0 else np.asarray(sup, dtype=float).reshape(-1, 2)
        self.contacts: list[dict[str, Any]] = list(state.get("contacts") or [])
        self.standing_height = float(state.get("standing_height") or 0.0)
        cache = index_cache if index_cache is not None else {}
        # the index maps change only with the name lists (compared as lists: no tuple built per tick)
        if cache.get("jkey") != self.joint_names:
            cache["jkey"] = list(self.joint_names)
            cache["jidx"] = {n: i for i, n in enumerate(self.joint_names)}
        if cache.get("bkey") != self.body_names:
            cache["bkey"] = list(self.body_names)
            cache["bidx"] = {n: i for i, n in enumerate(self.body_names)}
        self._jidx: dict[str, int] = cache["jidx"]
        self._bidx: dict[str, int] = cache["bidx"]
        self._mats: dict[str, np.ndarray] = {}

    # -- joints -------------------------------------------------------------------------------------
    def driven_below(self, claims: Callable[[str], bool], layer: str = "reactive") -> bool:
        """Whether a layer below ``layer`` (keyframe, script) drives any joint ``claims(joint)`` accepts now
        (the State's `owner`): a sequence or a script has the legs, so a reactive stage should not take them."""
        owner = self.raw.get("owner")
        layers = list(self.raw.get("layers") or [])
        if owner is None or layer not in layers:
            return False
        top = layers.index(layer)
        return any(0 <= int(o) < top and claims(j) for j, o in zip(self.joint_names, owner, strict=False))

    def has_joint(self, name: str) -> bool:
        return name in self._jidx

    def joint(self, name: str) -> float:
        """Angle (rad) of a joint by name; KeyError names the joint."""
        try:
            return float(self.q[self._jidx[name]])
        except KeyError:
            raise KeyError(f"State has no joint {name!r}") from None

    def joint_vel(self, name: str) -> float:
        try:
            return float(self.dq[self._jidx[name]])
        except KeyError:
            raise KeyError(f"State has no joint {name!r}") from None

    # -- bodies -------------------------------------------------------------------------------------
    def has_body(self, name: str) -> bool:
        return name in self._bidx

    def _body(self, name: str) -> int:
        try:
            return self._bidx[name]
        except KeyError:
            raise KeyError(f"State has no body {name!r}") from None

    def pos(self, name: str) -> np.ndarray:
        """World position (m) of a body's frame origin."""
        return self._pos[self._body(name)].copy()

    def rot(self, name: str) -> np.ndarray:
        """World rotation matrix of a body's frame (cached per view)."""
        m = self._mats.get(name)
        if m is None:
            m = quat_to_mat(self._quat[self._body(name)])
            self._mats[name] = m
        return m

    def yaw(self, name: str) -> float:
        return yaw_of(self.rot(name))

    # -- contacts -----------------------------------------------------------------------------------
    def touching(self, body: str, ignore: frozenset[str] | set[str] = frozenset()) -> bool:
        """True if `body` touches any body not in `ignore` (e.g. the ground, a prop)."""
        for c in self.contacts:
            a, b = c["a"], c["b"]
            if a == body and b not in ignore:
                return True
            if b == body and a not in ignore:
                return True
        return False

    def contact_force(self, body: str, ignore: frozenset[str] | set[str] = frozenset()) -> float:
        total = 0.0
        for c in self.contacts:
            a, b = c["a"], c["b"]
            if (a == body and b not in ignore) or (b == body and a not in ignore):
                total += float(c["force"])
        return total

    def bodies_touching_ground(self, character: set[str] | frozenset[str]) -> set[str]:
        """Character bodies that touch something outside the character (the floor, props)."""
        out: set[str] = set()
        for c in self.contacts:
            a, b = c["a"], c["b"]
            if a in character and b not in character:
                out.add(a)
            elif b in character and a not in character:
                out.add(b)
        return out
