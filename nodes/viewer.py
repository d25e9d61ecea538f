"""The viewer node: MuJoCo's own viewer on the live `state`, with an overlay of what drives the character,
a key and pad cheat sheet, and `simulate`'s pause, single step, reset, slow motion and drag-to-push sent
to the sim as commands (docs/viewer.md).

A shim: the window, drawing and controls are `gambol.viewer`.
"""

from __future__ import annotations

from gambol.node import QUEUED
from gambol.viewer import VIEWER_PARAMS, ViewerWindow, has_display  # noqa: F401  (has_display: re-exported)


class Viewer(ViewerWindow):
    """MuJoCo viewer window on the live state, with an overlay of layers, poses, controllers, modifiers, actions."""

    PARAMS = VIEWER_PARAMS
    INPUTS = {"state": True, "events": False, "targets": False, "actions": False, "commands": False}
    OUTPUTS = {"commands": QUEUED, "physics": QUEUED}   # pause/step/speed/reset to the sim; drags: pushes
    LOCKSTEP = False

    @classmethod
    def wire_topics(cls, params: dict) -> tuple[list[str], list[str]] | None:
        """Several characters (param `characters`): every CHARACTER/state in, the clock's commands out."""
        ids = [str(c.get("id")) for c in params.get("characters") or [] if isinstance(c, dict)]
        if not ids:
            return None
        return [f"{c}/state" for c in ids] + ["events"], ["commands"]


NODE = Viewer
