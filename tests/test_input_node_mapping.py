"""Bad input for the input node: a mapping naming an unknown action or button refuses to start, with
file and line, and the graph reports it."""

from __future__ import annotations

from pathlib import Path

import pytest
from gambol.nodes.input import InputNode

GOOD = """\
version: 1
bindings:
  - {button: a, action: select_pose, args: {pose: Punch}}
  - {button: start, action: toggle_mode}
"""


def _bad(tmp_path: Path, line: str) -> tuple[Path, int]:
    text = GOOD + line + "\n"
    path = tmp_path / "bad_mapping.yaml"
    path.write_text(text)
    return path, text.count("\n")  # the bad binding is the last line


def _configure(path: Path) -> InputNode:
    node = InputNode({"id": "input", "params": {"mapping": str(path), "backends": ["sdl"]}})
    node.configure()
    return node


def test_good_mapping_configures(tmp_path):
    path = tmp_path / "good.yaml"
    path.write_text(GOOD)
    node = _configure(path)
    try:
        assert node.config_error is None and node.source is not None
    finally:
        node.source.close()


@pytest.mark.parametrize("binding, words", [
    ("  - {button: a, action: moonwalk}", ["moonwalk", "action"]),
    ("  - {button: zz_top, action: reset}", ["zz_top", "button"]),
])
def test_unknown_action_or_button_is_refused_with_file_and_line(tmp_path, binding, words):
    path, line = _bad(tmp_path, binding)
    node = _configure(path)
    assert node.source is None
    assert f"{path}:{line}" in node.config_error
    for w in words:
        assert w in node.config_error


def test_graph_reports_a_bad_mapping(tmp_path, launch):
    path, line = _bad(tmp_path, "  - {button: b, action: moonwalk}")
    launch_file = tmp_path / "bad.yaml"
    launch_file.write_text(f"""\
name: bad_mapping
nodes:
  - id: sim
    node: sim
    params: {{scene: flat}}
  - id: input
    node: input
    ends_graph: true          # as in launch/play.yaml: no pad mapping, no play
    params: {{mapping: {path}, backends: [sdl]}}
""")
    run = launch(str(launch_file), "--headless", "--lockstep", "--duration", "0.5", env={"SDL_VIDEODRIVER": "dummy"})
    # refused at launch (InputNode.check), before any node starts: one line naming the launch file's line and
    # the mapping's file:line, exit 2, no run (tests/test_input_mapping_launch.py)
    assert run.wait(120) == 2
    out = run.output()
    assert f"{launch_file}:9: node 'input': {path}:{line}: " in out and "moonwalk" in out, out
    assert "Traceback" not in out and not run.report_path.exists()
    assert not run.leftover()
