"""Pictures and videos of poses and recorded runs (render, plot); their libraries come with the `media` extra."""

from __future__ import annotations

import importlib
from typing import Any


def require(module: str, what: str) -> Any:
    """``module`` imported, or a ValueError saying which extra brings it (a user without the `media` extra gets one
    line naming the command's need, not `No module named 'imageio'` and exit code 1)."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if exc.name is None or module.split(".")[0] != exc.name.split(".")[0]:
            raise   # the library is there; something it imports is missing: its own error says what
        raise ValueError(f"{what} needs {module.split('.')[0]}: pip install 'gambol[media]'") from None
