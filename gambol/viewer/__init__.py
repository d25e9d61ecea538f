"""The live viewer: MuJoCo's passive viewer window on the graph's `state` (`nodes/viewer.py` wires it)."""

from gambol.viewer.params import VIEWER_PARAMS
from gambol.viewer.window import ViewerWindow, has_display

__all__ = ["VIEWER_PARAMS", "ViewerWindow", "has_display"]
