"""World.tick's per-tick bookkeeping in C (gambol/sim/_simtick.c), when the extension was built: the limit
springs (arming and the per-substep torques), the stability check, and LayerStack's streaming fast path.

``kernel(world)`` returns a ``_simtick.Kernel`` for the World (its joint tables copied once, mjData read in
place) or None, and then the World runs the Python reference in world.py: the limit-spring arming test and the
stability check give the same answers either way (tests/test_simtick.py runs both on the same inputs and
compares the trajectories bit for bit). ``GAMBOL_PY_TICK=1`` forces the Python path (A/B benchmarks,
debugging).
"""

from __future__ import annotations

import os
from typing import TYPE_CHECKING, Any

import mujoco

if TYPE_CHECKING:
    from gambol.sim.world import World

try:
    from gambol.sim import _simtick
except ImportError:  # built without a C compiler: the Python path
    _simtick = None  # type: ignore[assignment]

DISABLE_ENV = "GAMBOL_PY_TICK"


def why_not() -> str:
    """Why the C kernel is not used ('' when it is)."""
    if os.environ.get(DISABLE_ENV, "") not in ("", "0"):
        return f"{DISABLE_ENV} is set"
    if _simtick is None:
        return "not built"
    if _simtick.MJ_VERSION_HEADER != mujoco.mj_version():
        return (f"built against MuJoCo headers {_simtick.MJ_VERSION_HEADER}, running MuJoCo {mujoco.mj_version()}"
                " (reinstall gambol to rebuild it)")
    return ""


def available() -> bool:
    return not why_not()


def within(arr: Any, lo: float, hi: float) -> bool:
    """Every entry of a C-contiguous float64 array in [lo, hi] (NaN is not)."""
    return _simtick.within(arr, lo, hi)


def rows(q: Any, expire: Any, applied_q: Any) -> Any:
    """A LayerStack's streaming fast path (``_simtick.Rows`` over its q / expiry rows and applied q), or None."""
    if not available():
        return None
    return _simtick.Rows(q, expire, applied_q, int(q.shape[0]), int(q.shape[1]))


def kernel(world: World) -> Any:
    """The C kernel of ``world`` (its qpos / qvel addresses, limit middles and half-widths), or None."""
    if not available():
        return None
    jt, sp = world.joints, world.spring
    return _simtick.Kernel(world.data, world.data._address, int(world.model.nv), [int(i) for i in jt.qadr],
                           [int(i) for i in jt.dadr], [float(v) for v in world._mid],
                           [float(v) for v in world._half], float(world._arm_horizon),
                           [float(v) for v in jt.lo], [float(v) for v in jt.hi], float(sp["kse"]),
                           float(sp["kse2"]), float(sp["kde"]), float(sp["exp_clip"]))
