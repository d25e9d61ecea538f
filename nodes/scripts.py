"""The script host node (`node: scripts`): wires gambol.scripting.host.ScriptHost (Python controller scripts
with the paper's API, hot-reloaded) to the node runtime through gambol.scripting.scriptsnode.ScriptsNode.
See docs/scripting.md."""

from __future__ import annotations

from gambol.scripting.scriptsnode import SPEC_KEYS, ScriptsNode

__all__ = ["SPEC_KEYS", "ScriptsNode", "NODE"]

NODE = ScriptsNode
