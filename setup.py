"""Build hook for the one optional C extension, gambol.sim._statepack (the State message packed in C).

Everything else is in pyproject.toml. The extension needs only MuJoCo's headers (from the mujoco wheel, a
build requirement) and a C compiler; `optional=True` means a machine without a compiler still installs the
package, which then packs the State in Python (slower; `gambol bench sim` reports which path ran).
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


setup(
    ext_modules=[
        Extension(
            "gambol.sim._statepack",
            sources=["gambol/sim/_statepack.c"],
            include_dirs=_mujoco_include(),
            # no FMA contraction: the sums must round exactly as the Python reference's do
            extra_compile_args=["-O2", "-ffp-contract=off", "-std=c11"],
            optional=True,
        )
    ]
)
