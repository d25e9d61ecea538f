"""A node whose callback raises: the graph runs on, the user sees one line per distinct error (no traceback
unless --debug), every raise is counted, and the node (so the run) fails at the end (gambol/node.py)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gambol.node import Node


class RaisesEveryState(Node):
    """Raises on every State: the same bug (one type, one line) with a message that changes every tick."""

    INPUTS = {"state": True}
    LOCKSTEP = True

    def on_state(self, msg: dict[str, Any]) -> None:
        raise ValueError(f"bad state at t={msg['time']:.3f}")


GRAPH = """name: raising
duration: 0.5
nodes:
  - id: sim
    node: sim
    params: {scene: flat, initial_pose: Stand, seed: 0}
  - id: bad
    node: tests.test_node_callback_errors
"""


def _run(launch, tmp_path: Path, *flags: str, env: dict[str, str] | None = None) -> Any:
    graph = tmp_path / "raising.yaml"
    graph.write_text(GRAPH)
    run = launch(str(graph), "--headless", "--lockstep", *flags, env=env)
    rc = run.wait(180)
    return run, rc


def test_a_callback_that_raises_every_tick_is_one_line_and_fails_the_node(launch, tmp_path: Path) -> None:
    run, rc = _run(launch, tmp_path)
    out = run.output()
    assert rc == 1, out[-3000:]
    assert "Traceback" not in out, out[-3000:]
    lines = [ln for ln in out.splitlines() if "callback on topic 'state' raised ValueError" in ln]
    assert len(lines) == 1, lines[:5]
    assert "test_node_callback_errors.py:" in lines[0], lines[0]   # where it was raised
    rep = run.report()
    assert rep["sim_time"] >= 0.5 - 1e-6                          # the graph ran on to its end
    assert rep["nodes"]["bad"]["exit_code"] == 1, rep["nodes"]["bad"]
    errors = [e for e in rep["events"] if e["kind"] == "error" and e.get("topic") == "state"]
    assert 1 <= len(errors) <= 20, len(errors)                     # the report keeps the first ones, not all


def test_with_debug_the_traceback_is_shown(launch, tmp_path: Path) -> None:
    import os

    run, rc = _run(launch, tmp_path, env={**os.environ, "GAMBOL_DEBUG": "1"})
    assert rc == 1
    assert "Traceback (most recent call last)" in run.output()
