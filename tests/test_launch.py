"""Launch files: every mistake fails before anything starts, naming file and line; supervision."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gambol import launchfile

GOOD = """\
name: t
nodes:
  - id: talker
    node: talker
    params: {rate: 20}
  - id: listener
    node: listener
"""

MISTAKES = {
    "unknown node": ("  - id: x\n    node: no_such_node\n", 9, "unknown node 'no_such_node'"),
    "unknown param": ("  - id: x\n    node: talker\n    params:\n      rat: 3\n", 11, "unknown param 'rat'"),
    "ill-typed param": ("  - id: x\n    node: talker\n    params:\n      rate: fast\n", 11, "expected float"),
    "param out of range": ("  - id: x\n    node: talker\n    params:\n      rate: -1\n", 11, "below the minimum"),
    "duplicate id": ("  - id: talker\n    node: talker\n", 8, "duplicate node id 'talker'"),
    "unknown key": ("  - id: x\n    node: talker\n    respawns: never\n", 10, "unknown node key 'respawns'"),
    "bad respawn": ("  - id: x\n    node: talker\n    respawn: sometimes\n", 10, "respawn is never"),
    "missing exec": ("  - id: x\n    exec: ./build/nope\n", 9, "executable './build/nope' not found"),
    "node and exec": ("  - id: x\n    node: talker\n    exec: ls\n", 8, "exactly one of"),
}


@pytest.mark.parametrize("name", sorted(MISTAKES))
def test_each_mistake_names_file_and_line(tmp_path: Path, name: str) -> None:
    extra, line, text = MISTAKES[name]
    f = tmp_path / "bad.yaml"
    f.write_text(GOOD + extra)
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(f)
    assert f"{f}:{line}:" in str(err.value), str(err.value)
    assert text in str(err.value)


def test_missing_input_and_bad_yaml(tmp_path: Path) -> None:
    f = tmp_path / "lonely.yaml"
    f.write_text("nodes:\n  - id: listener\n    node: listener\n")
    with pytest.raises(launchfile.LaunchError, match=r"lonely.yaml:2: node 'listener' needs topic 'chatter'"):
        launchfile.load(f)
    f.write_text("nodes:\n  - id: a\n    node: talker\n   params: [\n")
    with pytest.raises(launchfile.LaunchError, match=r"lonely.yaml:4:"):
        launchfile.load(f)


def test_set_overrides_are_validated(tmp_path: Path) -> None:
    f = tmp_path / "g.yaml"
    f.write_text(GOOD)
    g = launchfile.load(f, launchfile.parse_set(["talker.rate=5"]))
    assert g.node("talker").params["rate"] == 5.0
    with pytest.raises(launchfile.LaunchError, match="no node 'nobody'"):
        launchfile.load(f, launchfile.parse_set(["nobody.rate=5"]))
    with pytest.raises(launchfile.LaunchError, match="expected float"):
        launchfile.load(f, launchfile.parse_set(["talker.rate=[1, 2]"]))


def test_cli_refuses_a_bad_file_before_starting_anything(tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(GOOD + MISTAKES["unknown param"][0])
    run_dir = tmp_path / "run"
    out = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", str(f), "--run-dir", str(run_dir)],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert f"{f}:11:" in out.stderr
    assert not run_dir.exists(), "nothing may start for a bad launch file"


def test_sigkilled_child_is_respawned_and_counted_and_ctrl_c_leaves_nothing(launch, tmp_path: Path) -> None:
    f = tmp_path / "respawn.yaml"
    f.write_text(textwrap.dedent("""\
        name: respawn
        nodes:
          - id: talker
            node: talker
            params: {rate: 50}
            respawn: {policy: on-failure, max_retries: 2, backoff_s: 0.1}
          - id: listener
            node: listener
        """))
    run = launch(str(f))
    g = run.wait_graph(predicate=lambda g: all(n["status"] == "running" for n in g["nodes"].values()))
    first_pid = g["nodes"]["talker"]["pid"]
    os.kill(first_pid, signal.SIGKILL)
    g = run.wait_graph(predicate=lambda g: g["nodes"]["talker"]["restarts"] == 1
                       and g["nodes"]["talker"]["status"] == "running")
    assert g["nodes"]["talker"]["pid"] != first_pid
    from gambol.bus import Bus

    probe = Bus("probe", None, {"chatter": g["topics"]["chatter"]["endpoints"]})
    try:  # the respawned talker is back on the bus
        got: list = []
        for _ in range(200):
            got += probe.poll(50)
            if got:
                break
        assert got, "no chatter from the respawned talker"
    finally:
        probe.close()
    run.proc.send_signal(signal.SIGINT)  # Ctrl-C
    assert run.wait(60) == 0, run.output()
    rep = run.report()
    assert rep["nodes"]["talker"]["restarts"] == 1
    kinds = [(e["kind"], e.get("what")) for e in rep["events"]]
    assert ("node", "respawned") in kinds
    assert rep["topics"]["chatter"]["published"] > 0
    assert run.leftover() == [], "Ctrl-C must end every node"


def test_supervisor_killed_hard_takes_its_nodes_with_it(launch, tmp_path: Path) -> None:
    f = tmp_path / "g.yaml"
    f.write_text(GOOD)
    run = launch(str(f))
    run.wait_graph(predicate=lambda g: all(n["status"] == "running" for n in g["nodes"].values()))
    run.proc.kill()  # SIGKILL the supervisor: PR_SET_PDEATHSIG ends the children
    run.proc.wait()
    import time

    deadline = time.monotonic() + 15
    while run.leftover() and time.monotonic() < deadline:
        time.sleep(0.05)  # waiting for the kernel to deliver the death signal
    assert run.leftover() == []


def test_a_broken_sequence_file_fails_the_launch_naming_both_files(tmp_path: Path) -> None:
    seq = tmp_path / "bad_seq.yaml"
    seq.write_text(textwrap.dedent("""\
        sequences:
          wave:
            start: up
            states:
              up:
                pose: NoSuchPose
                transitions:
                  - {after: 1.0, to: up}
        """))
    f = tmp_path / "g.yaml"
    f.write_text(textwrap.dedent(f"""\
        nodes:
          - id: sim
            node: sim
          - id: sequencer
            node: sequencer
            params:
              sequences: [{seq}]
        """))
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(f)
    msg = str(err.value)
    assert f"{f}:6:" in msg and "bad_seq.yaml:" in msg and "NoSuchPose" in msg, msg


def test_yaml_word_keys_stay_words(tmp_path: Path) -> None:
    f = tmp_path / "g.yaml"
    f.write_text(GOOD.replace("params: {rate: 20}", "params: {rate: 20}") +
                 "  - id: sim\n    node: sim\n    params:\n      modifiers: [{op: planar, args: {on: true}}]\n")
    g = launchfile.load(f)
    assert g.node("sim").params["modifiers"][0]["args"] == {"on": True}
