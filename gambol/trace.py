"""Per-tick timestamps for finding where a lockstep tick's wall time goes (GAMBOL_TRACE_DIR).

Off unless the environment variable is set; then ``mark(label)`` appends (label, CLOCK_MONOTONIC ns) and
the node writes ``DIR/ID.trace.json`` at exit. All processes share CLOCK_MONOTONIC, so timelines align.
"""

from __future__ import annotations

import json
import os
import time

_DIR = os.environ.get("GAMBOL_TRACE_DIR")
_marks: list[tuple[str, int]] = []
_clock = time.monotonic_ns
enabled = bool(_DIR)


def mark(label: str) -> None:
    if enabled:
        _marks.append((label, _clock()))


def dump(node_id: str) -> None:
    if enabled and _DIR:
        os.makedirs(_DIR, exist_ok=True)
        with open(os.path.join(_DIR, f"{node_id}.trace.json"), "w") as fh:
            json.dump(_marks, fh)
