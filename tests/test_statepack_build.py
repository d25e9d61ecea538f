"""pip builds the C State packer as optional: without a compiler the Python path runs. Where a compiler is,
it must have been built (and for the running MuJoCo), so CI cannot pass on the Python path unnoticed."""

from __future__ import annotations

import os
import shutil

import pytest

from gambol.sim import statepack


def test_the_extension_is_built_where_a_compiler_is() -> None:
    if os.environ.get(statepack.DISABLE_ENV, "") not in ("", "0"):
        pytest.skip(f"{statepack.DISABLE_ENV} is set")
    if not (shutil.which("cc") or shutil.which("gcc")):
        pytest.skip("no C compiler here: the Python path is expected")
    assert statepack.available(), f"a C compiler is here but the C State packer is not usable: {statepack.why_not()}"
