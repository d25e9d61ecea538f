"""The input node (`node: input`): wires gambol.input.inputnode.InputNode (gamepads over SDL or HID, the
keyboard fallback, replayed pad sessions) to the node runtime. See docs/input.md and docs/play.md."""

from __future__ import annotations

from gambol.input.inputnode import InputNode, resolve_mapping, resolve_session

__all__ = ["InputNode", "resolve_mapping", "resolve_session", "NODE"]

NODE = InputNode
