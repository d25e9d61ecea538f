"""Issue 17 item 5 (docs/nodes.md): every mistake is refused before any process starts, as one `file:line`
line (a --set override: naming the --set argument), never a traceback."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

from gambol import launchfile

ROOT = Path(__file__).resolve().parents[1]
BASE = """name: t
duration: 1
nodes:
  - id: sim
    node: sim
    params:
      scene: flat
      initial_pose: Stand
"""


def _line(text: str, needle: str) -> int:
    return next(i for i, ln in enumerate(text.splitlines(), 1) if needle in ln)


# (name, launch file text, the text of the line to be named, words the message must hold)
CASES = [
    ("scene", BASE.replace("scene: flat", "scene: nowhere"), "scene: nowhere", "unknown scene 'nowhere'"),
    ("pose", BASE.replace("initial_pose: Stand", "initial_pose: Nope"), "initial_pose: Nope", "unknown pose 'Nope'"),
    ("push_body", BASE + "      pushes:\n        - t: 1\n          body: Nobody\n          force: [1, 0, 0]\n",
     "body: Nobody", "unknown body 'Nobody'"),
    ("push_force", BASE + "      pushes: [{t: 1, body: Torso, force: [.inf, 0, 0]}]\n", "pushes:",
     "three finite numbers"),
    ("rate", BASE + "      control_rate: 70\n", "control_rate: 70", "does not divide physics_rate"),
    ("world", BASE + "      world: {bogus: 1}\n", "world:", "unknown world key 'bogus'"),
    ("env_list", BASE + "    env: [A, B]\n", "env:", "'env' must be a mapping"),
    ("inputs_5", BASE + "    inputs: 5\n", "inputs: 5", "'inputs' must be a list"),
    ("backoff_list", BASE + "    respawn: {policy: on-failure, backoff_s: [1]}\n", "respawn:", "backoff_s"),
    ("deep", BASE.replace("duration: 1", "duration: " + "[" * 5000 + "]" * 5000), "duration:", "nested deeper"),
    ("negative_duration", BASE.replace("duration: 1", "duration: -1"), "duration: -1", "finite number > 0"),
    ("infinite_duration", BASE.replace("duration: 1", "duration: .inf"), "duration: .inf", "finite number > 0"),
    ("nan_param", BASE + "      ks_global: .nan\n", "ks_global", "finite"),
    ("params_list", BASE.replace("    params:\n      scene: flat\n      initial_pose: Stand\n", "    params: [1]\n"),
     "params: [1]", "'params' must be a mapping"),
    ("flag", BASE + "    gui: maybe\n", "gui: maybe", "true or false"),
]


@pytest.mark.parametrize("name,text,needle,words", CASES, ids=[c[0] for c in CASES])
def test_refused_in_process_with_file_and_line(tmp_path: Path, name: str, text: str, needle: str,
                                               words: str) -> None:
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(path)
    msg = str(err.value)
    assert msg.startswith(f"{path}:{_line(text, needle)}: "), msg
    assert words in msg, msg


def test_binary_and_empty_files_name_the_file(tmp_path: Path) -> None:
    binary = tmp_path / "junk.yaml"
    binary.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe")
    with pytest.raises(launchfile.LaunchError, match=rf"^{binary}: not a YAML text file"):
        launchfile.load(binary)
    empty = tmp_path / "empty.yaml"
    empty.write_text("")
    with pytest.raises(launchfile.LaunchError, match=rf"^{empty}:1: "):
        launchfile.load(empty)


SET_CASES = [
    ("sim.scene=nowhere", "unknown scene"),
    ("sim.initial_pose=Nope", "unknown pose"),
    ("sim.pushes=[{t: 1, body: X, force: [1, 0, 0]}]", "unknown body 'X'"),
    ("sim.control_rate=70", "does not divide"),
    ("sim.duration=-1", "duration must be"),
    ("sim.bogus=1", "unknown param 'bogus'"),
    ("sim.physics_rat=500", "unknown param 'physics_rat' (did you mean 'physics_rate'?)"),
    ("sim.world={bogus: 1}", "unknown world key"),
    ("nobody.x=1", "no node 'nobody'"),
]


@pytest.mark.parametrize("item,words", SET_CASES, ids=[c[0].split("=")[0] for c in SET_CASES])
def test_set_mistakes_blame_the_set_argument(tmp_path: Path, item: str, words: str) -> None:
    path = tmp_path / "ok.yaml"
    path.write_text(BASE)
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(path, launchfile.parse_set([item]))
    msg = str(err.value)
    assert msg.startswith(f"--set {item!r}: "), msg
    assert words in msg and f"{path}:" not in msg, msg


def test_shipped_launch_files_still_validate() -> None:
    for name in launchfile.shipped_launch_files():
        if name == "balance_cpp.yaml" and not (ROOT / "cpp" / "build" / "bin" / "gambol_balance").exists():
            continue
        launchfile.load(launchfile.find_launch_file(name))


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gambol.cli", *args], capture_output=True, text=True, timeout=180,
                          cwd=ROOT)


@pytest.mark.parametrize("name", ["scene", "push_body", "env_list", "deep", "negative_duration"])
def test_cli_refuses_before_anything_starts(tmp_path: Path, name: str) -> None:
    text = next(c[1] for c in CASES if c[0] == name)
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    run_dir = tmp_path / "run"
    for cmd in (["launch", str(path), "--headless", "--run-dir", str(run_dir)], ["graph", str(path)]):
        out = _cli(*cmd)
        assert out.returncode == 2, out.stderr
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in out.stderr, out.stderr
        assert f"{path}:{_line(text, next(c[2] for c in CASES if c[0] == name))}: " in lines[0], lines[0]
    assert not run_dir.exists(), "a run dir was made: the graph started"


def test_cli_options_checked_before_start(tmp_path: Path) -> None:
    path = tmp_path / "ok.yaml"
    path.write_text(BASE)
    run_dir = tmp_path / "run"
    blocker = tmp_path / "afile"
    blocker.write_text("")
    for args, words in ((["--record", str(blocker / "log.mcap")], "--record"),
                        (["--report", str(tmp_path)], "--report"),
                        (["--duration", "-1"], "--duration"), (["--duration", "inf"], "--duration"),
                        (["--set", "sim.scene=nowhere"], "--set 'sim.scene=nowhere'")):
        out = _cli("launch", str(path), "--headless", "--run-dir", str(run_dir), *args)
        assert out.returncode == 2, (args, out.stderr)
        lines = out.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"gambol launch: {words}"), (args, out.stderr)
    assert not run_dir.exists()


def test_pose_check_prints_file_line(tmp_path: Path) -> None:
    """`gambol pose check` on a character whose pose file is broken: one file:line line, no traceback."""
    import shutil

    char = tmp_path / "char"
    shutil.copytree(ROOT / "gambol" / "assets" / "characters" / "humanoid", char)
    bad = char / "poses" / "zz_bad.yaml"
    for text, words in (("Bad: {joints: {right_knee: 1e308}}\nWorse: {joints: {right_knee: [1]}}\n",
                         "angle must be a number, got [1]"),
                        ("", "the pose file is empty")):
        bad.write_text(text)
        out = _cli("pose", "--character", str(char), "check")
        assert out.returncode == 2, out.stderr[-2000:]
        lines = out.stderr.strip().splitlines()
        assert "Traceback" not in out.stderr and lines[-1].startswith("gambol pose"), out.stderr[-2000:]
        assert re.search(rf" {re.escape(str(bad))}:[1-9]\d*: ", lines[-1]), lines[-1]
        assert words in lines[-1], lines[-1]


def test_a_folder_named_like_a_demo_does_not_hide_it(tmp_path: Path, monkeypatch) -> None:
    """`gambol launch spar` from a folder that has a `spar/` (a run's output, say) runs the shipped demo; a folder
    that names no launch file at all is one clear line, not 'Is a directory'."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "spar").mkdir()
    assert launchfile.find_launch_file("spar").name == "spar.yaml"
    (tmp_path / "outputs").mkdir()
    with pytest.raises(launchfile.LaunchError, match=r"^outputs: a folder, not a launch file \(shipped ones: "):
        launchfile.find_launch_file("outputs")
