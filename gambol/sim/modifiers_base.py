"""Shared pieces of the physics modifiers and attachments: the error type, argument checking,
quaternion helpers and the names of the model elements that `prepare_spec` adds.

Everything a modifier adds to the model is named with the prefix `gambol_` so that World can leave
those bodies out of reports (`is_internal_name`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import mujoco
import numpy as np

from gambol.sim.commands import short_repr  # bounded repr of what a sender wrote, in the error texts

INTERNAL_PREFIX = "gambol_"
RAIL_BASE = "gambol_planar_base"  # mocap body: the plane's frame, placed when planar is switched on
RAIL = "gambol_planar_rail"  # slide x, slide z, hinge y inside that frame
PLANAR_EQ = "gambol_planar"  # weld rail -> character root, inactive until planar is on
HOLD_EQ_PREFIX = "gambol_hold:"  # weld body -> world per character body, for cut_forces mode "hold"
ATTACH_EQ_PREFIX = "gambol_attach:"  # weld link -> prop, "gambol_attach:<link>:<prop>"

# Weld data layout (mjNEQDATA = 12 in MuJoCo 4.0): [0:3] point in body2's frame, [3:6] point in
# body1's frame, [6:10] relative quaternion (body1 * rel = body2), [10] torque scale, [11] a flag:
# 1 = "relpose not given, recompute at qpos0" (mj_setConst then overwrites [3:10]), so our welds are
# always compiled with an explicit relpose (flag 0) and their data written at run time stays put.
WELD_IDENTITY = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0)
# Stiff but soft-constraint-friendly settings for our welds. dmax 0.9999 matters: the regulariser
# uses body_invweight0, which for a light helper body (the rail) is large and would otherwise make
# the weld spongy (measured: 2.7 degrees of steady roll error with the default 0.95/0.99).
WELD_SOLIMP = (0.99, 0.9999, 0.001, 0.5, 2.0)


def is_internal_name(name: str) -> bool:
    """True for bodies, joints and equalities added by the modifiers (not part of any scene)."""
    # several characters (docs/multi.md): each one's machinery carries its prefix, `red/gambol_rail`
    return name.startswith(INTERNAL_PREFIX) or ("/" in name and name.rsplit("/", 1)[-1].startswith(INTERNAL_PREFIX))


class ModifierError(ValueError):
    """A physics command or attachment request was rejected; the message says what and why."""


class Args:
    """Reads and checks the `args` map of one command; unknown keys are an error (typos)."""

    def __init__(self, op: str, args: Mapping[str, Any] | None):
        if args is None:
            args = {}
        if not isinstance(args, Mapping):
            raise ModifierError(f"{op}: args must be a map, got {type(args).__name__}")
        self.op = op
        self.args = dict(args)
        self.used: set[str] = set()

    def has(self, key: str) -> bool:
        return key in self.args

    def raw(self, key: str, default: Any = None) -> Any:
        self.used.add(key)
        return self.args.get(key, default)

    def boolean(self, key: str, default: bool | None = None) -> bool:
        value = self.raw(key, default)
        if value is None:
            raise ModifierError(f"{self.op}: args.{key} is required (true or false)")
        if not isinstance(value, bool):
            raise ModifierError(f"{self.op}: args.{key} must be true or false, got {short_repr(value)}")
        return value

    def number(self, key: str, default: float | None = None, lo: float = -math.inf,
               hi: float = math.inf, lo_open: bool = False) -> float:
        value = self.raw(key, default)
        if value is None:
            raise ModifierError(f"{self.op}: args.{key} is required (a number)")
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise ModifierError(f"{self.op}: args.{key} must be a number, got {short_repr(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise ModifierError(f"{self.op}: args.{key} must be finite, got {value}")
        if value < lo or value > hi or (lo_open and value == lo):
            left = "(" if lo_open else "["
            raise ModifierError(f"{self.op}: args.{key} = {value:g} is outside {left}{lo:g}, {hi:g}]")
        return value

    def vector(self, key: str, default: Any = None, size: int = 3, nonzero: bool = True) -> np.ndarray | None:
        value = self.raw(key, default)
        if value is None:
            return None
        if isinstance(value, str) or not isinstance(value, Iterable):
            raise ModifierError(f"{self.op}: args.{key} must be a list of {size} numbers, got {short_repr(value)}")
        items = list(value)
        if len(items) != size or any(isinstance(v, bool) or not isinstance(v, int | float) for v in items):
            raise ModifierError(f"{self.op}: args.{key} must be a list of {size} numbers, got {short_repr(value)}")
        vec = np.array(items, dtype=float)
        if not np.all(np.isfinite(vec)):
            raise ModifierError(f"{self.op}: args.{key} must be finite, got {items}")
        if nonzero and np.linalg.norm(vec) < 1e-9:
            raise ModifierError(f"{self.op}: args.{key} must not be the zero vector")
        return vec

    def choice(self, key: str, choices: Iterable[str], default: str | None = None) -> str:
        options = list(choices)
        value = self.raw(key, default)
        if value is None:
            raise ModifierError(f"{self.op}: args.{key} is required, one of {', '.join(options)}")
        if value not in options:
            raise ModifierError(f"{self.op}: args.{key} = {short_repr(value)} is not one of {', '.join(options)}")
        return value

    def finish(self) -> None:
        extra = sorted(set(self.args) - self.used)
        if extra:
            raise ModifierError(f"{self.op}: unknown args {', '.join(map(str, extra))}")


# --- quaternions (w, x, y, z), thin wrappers over MuJoCo's own routines ---------------------------

def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    mujoco.mju_mulQuat(out, np.asarray(a, float), np.asarray(b, float))
    return out


def quat_conj(a: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    mujoco.mju_negQuat(out, np.asarray(a, float))
    return out


def quat_axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    out = np.empty(4)
    mujoco.mju_axisAngle2Quat(out, np.asarray(axis, float), float(angle))
    return out


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    out = np.empty(9)
    mujoco.mju_quat2Mat(out, np.asarray(q, float))
    return out.reshape(3, 3)


def mat_to_quat(mat: np.ndarray) -> np.ndarray:
    out = np.empty(4)
    mujoco.mju_mat2Quat(out, np.ascontiguousarray(mat, dtype=float).ravel())
    return out


def unit(v: np.ndarray) -> np.ndarray:
    n = float(np.linalg.norm(v))
    return v / n if n > 1e-12 else v


def free_joint_adr(model: mujoco.MjModel, body: int) -> tuple[int, int] | None:
    """(qpos address, dof address) of the body's free joint, or None if it has none."""
    for j in range(model.body_jntadr[body], model.body_jntadr[body] + model.body_jntnum[body]):
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            return int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j])
    return None


class Poses:
    """World poses of bodies at the *current* qpos, computed on a scratch MjData so the world's data
    (whose xpos/xquat still describe the start of the last step) is not touched."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.scratch = mujoco.MjData(model)

    def update(self, data: mujoco.MjData) -> None:
        self.scratch.qpos[:] = data.qpos
        self.scratch.mocap_pos[:] = data.mocap_pos
        self.scratch.mocap_quat[:] = data.mocap_quat
        mujoco.mj_kinematics(self.model, self.scratch)

    def pos(self, body: int) -> np.ndarray:
        return self.scratch.xpos[body].copy()

    def quat(self, body: int) -> np.ndarray:
        return self.scratch.xquat[body].copy()


def log_blend(a: float, b: float, x: float) -> float:
    """Geometric interpolation a -> b for x in [0, 1] (time constants change by orders of size)."""
    x = min(1.0, max(0.0, x))
    return math.exp((1.0 - x) * math.log(a) + x * math.log(b))


def body_lookup(model: mujoco.MjModel, name: str, what: str = "body",
                allowed: Iterable[int] | None = None) -> int:
    """Body id by exact name, or a ModifierError that lists the valid names."""
    if not isinstance(name, str) or not name:
        raise ModifierError(f"{what} name must be a non-empty string, got {short_repr(name)}")
    bid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    allowed_set = None if allowed is None else set(allowed)
    if bid < 0 or (allowed_set is not None and bid not in allowed_set) or is_internal_name(name):
        pool = sorted(allowed_set) if allowed_set is not None else range(1, model.nbody)
        names = [model.body(i).name for i in pool if not is_internal_name(model.body(i).name)]
        shown = ", ".join(names[:30]) + (" ..." if len(names) > 30 else "")
        raise ModifierError(f"unknown {what} {short_repr(name)}; known: {shown}")
    return bid
