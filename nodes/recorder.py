"""The recorder node (`gambol launch FILE --record OUT.log`): wires gambol.recorder.Recorder (every message of
the subscribed topics, byte for byte, into a seekable log) to the node runtime. See docs/recording.md."""

from __future__ import annotations

from gambol.recorder import Recorder

__all__ = ["Recorder", "NODE"]

NODE = Recorder
