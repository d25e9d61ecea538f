"""Build hook for the optional C extensions: gambol.sim._statepack (the State message packed in C),
gambol.sim._simtick (World.tick's per-tick bookkeeping) and gambol._msgcheck (a received message's checks).

Everything else is in pyproject.toml (but the license, see there). The extensions need only MuJoCo's and numpy's
headers (from their wheels, build requirements) and a C compiler; `optional=True` means a machine without a
compiler still installs the package, which then packs the State, does the tick's bookkeeping and checks messages
in Python (slower, the same results; `gambol bench sim` and `gambol bench demos` report which path ran).
"""

from __future__ import annotations

import os

from setuptools import Extension, setup


def _mujoco_include() -> list[str]:
    try:
        import mujoco
    except ImportError:
        return []
    inc = os.path.join(os.path.dirname(mujoco.__file__), "include")
    return [inc] if os.path.isdir(inc) else []


def _numpy_include() -> list[str]:
    try:
        import numpy
    except ImportError:
        return []
    return [numpy.get_include()]


setup(
    license="Apache-2.0",  # pyproject.toml: dynamic (setuptools 65 to 84+ take it from here without a warning)
    ext_modules=[
        Extension(
            "gambol.sim._statepack",
            sources=["gambol/sim/_statepack.c"],
            include_dirs=_mujoco_include(),
            # no FMA contraction: the sums must round exactly as the Python reference's do
            extra_compile_args=["-O2", "-ffp-contract=off", "-std=c11"],
            optional=True,
        ),
        Extension(
            # World.tick's per-tick bookkeeping (limit-spring arming, stability check); the same arithmetic
            # as the Python reference in world.py, so the same contraction rule
            "gambol.sim._simtick",
            sources=["gambol/sim/_simtick.c"],
            include_dirs=_mujoco_include(),
            extra_compile_args=["-O2", "-ffp-contract=off", "-std=c11"],
            optional=True,
        ),
        Extension(
            # gambol.codec's fast path: the exact-type checks of a decoded message (no float arithmetic)
            "gambol._msgcheck",
            sources=["gambol/_msgcheck.c"],
            include_dirs=_numpy_include(),
            extra_compile_args=["-O2", "-std=c11"],
            optional=True,
        ),
    ]
)
