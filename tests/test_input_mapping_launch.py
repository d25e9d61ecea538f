"""The input node's `mapping`, `backends` and `replay` params are checked at launch (InputNode.check), before
any node starts: a bad mapping file (empty, binary, an unknown key, missing) or an unknown backend is one line
naming the mapping's file(:line) and the launch file's line or the `--set` argument, exit 2, no run."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from gambol import launchfile

ROOT = Path(__file__).resolve().parents[1]
LAUNCH = """name: t
duration: 1
nodes:
  - id: sim
    node: sim
    params: {scene: flat}
  - id: input
    node: input
    params: {backends: [sdl]}
"""


def _files(tmp_path: Path) -> dict[str, tuple[Path, str]]:
    """name -> (mapping file, what the message must hold after `FILE`)."""
    out = {}
    for name, data, words in [
        ("empty", b"", ":1: a mapping file is a YAML mapping"),
        ("binary", bytes(range(128, 256)) * 4, ": not a YAML text file"),
        ("unknown_key", b"buttons:\n  zz_button: {action: jump}\n", ":1: unknown top-level key 'buttons'"),
        ("bad_action", b"bindings:\n  - {button: a, action: reset}\n  - {button: b, action: moonwalk}\n",
         ":3: unknown action 'moonwalk'"),
    ]:
        p = tmp_path / f"{name}.yaml"
        p.write_bytes(data)
        out[name] = (p, words)
    out["missing"] = (tmp_path / "missing.yaml", ": cannot read")
    return out


def _load(tmp_path: Path, *sets: str) -> str:
    path = tmp_path / "launch.yaml"
    path.write_text(LAUNCH)
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(path, launchfile.parse_set(list(sets)))
    msg = str(err.value)
    assert "\n" not in msg and "Traceback" not in msg, msg
    return msg


@pytest.mark.parametrize("name", ["empty", "binary", "unknown_key", "bad_action", "missing"])
def test_bad_mapping_set_is_refused_at_launch(tmp_path: Path, name: str) -> None:
    mapping, words = _files(tmp_path)[name]
    arg = f"input.mapping={mapping}"
    msg = _load(tmp_path, arg)
    assert msg.startswith(f"--set {arg!r}: node 'input': {mapping}{words}"), msg


def test_bad_mapping_in_the_launch_file_names_its_line(tmp_path: Path) -> None:
    mapping, words = _files(tmp_path)["bad_action"]
    path = tmp_path / "launch.yaml"
    path.write_text(LAUNCH.replace("{backends: [sdl]}", f"{{backends: [sdl], mapping: {mapping}}}"))
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(path)
    assert str(err.value).startswith(f"{path}:9: node 'input': {mapping}{words}"), err.value


@pytest.mark.parametrize("arg, words", [
    ("input.backends=[telepathy]", "unknown input backend(s) ['telepathy'] (known: sdl, hid, keyboard)"),
    ("input.replay=/nonexistent/session.yaml", "replay session '/nonexistent/session.yaml' not found"),
    ("input.mapping=no_such_mapping", "no mapping 'no_such_mapping': not a file, nor a shipped mapping"),
])
def test_bad_backend_replay_or_name_is_refused_at_launch(tmp_path: Path, arg: str, words: str) -> None:
    msg = _load(tmp_path, arg)
    assert msg.startswith(f"--set {arg!r}: node 'input': {words}"), msg


def test_good_mappings_still_launch(tmp_path: Path) -> None:
    good = tmp_path / "good.yaml"
    good.write_text("bindings:\n  - {button: a, action: reset}\n")
    path = tmp_path / "launch.yaml"
    path.write_text(LAUNCH)
    for sets in ([], [f"input.mapping={good}"], ["input.mapping=default"], ["input.backends=[sdl, keyboard]"]):
        graph = launchfile.load(path, launchfile.parse_set(sets))
        assert [n.id for n in graph.nodes] == ["sim", "input"]


def test_cli_refuses_before_any_node_starts(tmp_path: Path) -> None:
    mapping = tmp_path / "empty.yaml"
    mapping.write_bytes(b"")
    run_dir = tmp_path / "run"
    arg = f"input.mapping={mapping}"
    out = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", "play", "--headless", "--lockstep",
                          "--duration", "1", "--run-dir", str(run_dir), "--set", arg],
                         capture_output=True, text=True, timeout=180, cwd=ROOT)
    assert out.returncode == 2, out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
    assert f"--set {arg!r}: node 'input': {mapping}:1: " in lines[0], lines[0]
    assert not run_dir.exists(), "a run dir was made: the graph started"
