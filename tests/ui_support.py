"""The desktop tools the window tests drive a real window with (Xvfb, xdotool, ImageMagick's `import`, xwininfo).

Without them a test cannot run as a person uses the window: it is skipped on a developer's machine and fails in
CI (CI=1), where .ci/run installs every one of them, so a missing tool is never a silent pass."""

from __future__ import annotations

import os
import shutil

import pytest


def need_commands(*names: str, install: str) -> None:
    missing = [n for n in names if shutil.which(n) is None]
    if not missing:
        return
    why = f"{', '.join(missing)} not installed (apt-get install {install})"
    if os.environ.get("CI"):
        pytest.fail(f"{why}; .ci/run installs every one of them")
    pytest.skip(why)
