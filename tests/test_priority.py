"""Scheduling priority (gambol.node.apply_priority, issue 20): the nodes on the live input path (sim, input,
director) ask for round-robin real-time scheduling in realtime graphs driven from a pad (an input node in the
graph), never in lockstep; a launch file's
`priority:` and GAMBOL_PRIORITY choose otherwise; a system that refuses gets normal priority and one line."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gambol import launchfile, supervisor
from gambol.node import PRIORITY_ENV, Node, set_realtime_priority


def _realtime_allowed() -> bool:
    """Whether this system lets a process ask for real-time scheduling (root here: yes); a child tries."""
    probe = subprocess.run([sys.executable, "-c", "from gambol.node import set_realtime_priority as s; print(s())"],
                           capture_output=True, text=True, timeout=60)
    return probe.stdout.strip() == "realtime"


PAD_GRAPH = """\
name: padded
nodes:
  - id: sim
    node: sim
    params: {scene: flat, initial_pose: Stand, realtime_factor: RTF}
  - id: input
    node: input
    params: {backends: [sdl]}
  - id: hold
    node: hold
"""


def _pad_graph(tmp_path: Path, rtf: float = 1.0) -> launchfile.Graph:
    """A realtime graph with a pad's input node (no pad plugged: it waits for one), so its live path counts."""
    path = tmp_path / "padded.yaml"
    path.write_text(PAD_GRAPH.replace("RTF", repr(rtf)))
    return launchfile.load(path)


class _LiveNode(Node):
    REALTIME_PRIORITY = True


@pytest.fixture
def calls(monkeypatch):
    got: list[tuple[int, int, int]] = []
    monkeypatch.delenv(PRIORITY_ENV, raising=False)
    monkeypatch.setattr(os, "sched_setscheduler", lambda tid, policy, param: got.append(
        (tid, policy, param.sched_priority)))
    return got


def test_live_path_nodes_ask_for_round_robin_in_realtime_graphs_only(calls) -> None:
    node = _LiveNode({"id": "sim", "live_input": True})
    node.apply_priority()
    assert node.priority == "realtime"
    assert calls and {c[1] for c in calls} == {os.SCHED_RR} and calls[0][0] == 0
    # every thread of the process, so ZeroMQ's I/O threads too
    assert {c[0] for c in calls[1:]} == {int(t) for t in os.listdir("/proc/self/task")}
    calls.clear()
    for config in ({"id": "sim", "live_input": True, "lockstep": True},
                   {"id": "sim", "live_input": True, "in_process": True},
                   {"id": "sim", "live_input": True, "priority": "normal"},
                   {"id": "sim"}):   # a realtime graph with no pad's input node: nothing to be fast for
        node = _LiveNode(config)
        node.apply_priority()
        assert node.priority == "normal" and not calls, config
    node = Node({"id": "ctl"})          # not on the live path: normal unless asked
    node.apply_priority()
    assert node.priority == "normal" and not calls
    node = Node({"id": "ctl", "priority": "realtime", "lockstep": True})   # asked for, even in lockstep
    node.apply_priority()
    assert node.priority == "realtime" and calls


def test_the_environment_overrides_the_launch_file(calls, monkeypatch, caplog) -> None:
    monkeypatch.setenv(PRIORITY_ENV, "normal")
    node = _LiveNode({"id": "sim", "priority": "realtime", "live_input": True})
    node.apply_priority()
    assert node.priority == "normal" and not calls
    monkeypatch.setenv(PRIORITY_ENV, "realtiem")   # a typo: said, and the launch file's choice stands
    node = _LiveNode({"id": "sim", "priority": "realtime"})
    with caplog.at_level("WARNING"):
        node.apply_priority()
    assert "GAMBOL_PRIORITY='realtiem' is not one of auto, normal, realtime: ignored" in caplog.text
    assert node.priority == "realtime" and calls


def test_a_refusing_system_gives_normal_priority_and_says_why(monkeypatch, caplog) -> None:
    def refuse(tid, policy, param):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.delenv(PRIORITY_ENV, raising=False)
    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    assert set_realtime_priority().startswith("normal (real-time scheduling refused: Operation not permitted")
    node = _LiveNode({"id": "sim", "live_input": True})
    with caplog.at_level("INFO"):
        node.apply_priority()
    assert node.priority.startswith("normal (") and "rtprio" in caplog.text


def test_launch_key_priority_is_checked_with_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "g.yaml"
    path.write_text(textwrap.dedent("""\
        name: g
        nodes:
          - id: sim
            node: sim
            priority: urgent
        """))
    with pytest.raises(launchfile.LaunchError, match=r"g.yaml:5: 'priority' must be auto, normal or realtime"):
        launchfile.load(path)
    path.write_text(path.read_text().replace("urgent", "normal"))
    assert launchfile.load(path).nodes[0].priority == "normal"


def test_a_realtime_graph_reports_what_each_node_ran_at(tmp_path: Path, monkeypatch) -> None:
    """The real thing: a realtime hold graph; the sim (live path) runs at real-time priority where the system
    allows it (a child process tries first; elsewhere the sim says why not), the hold controller at normal."""
    monkeypatch.delenv(PRIORITY_ENV, raising=False)
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    rc, rep = supervisor.run_graph(_pad_graph(tmp_path), tmp_path / "run", headless=True, duration=0.5, quiet=True,
                                   echo_logs=False)
    assert rc == 0, rep["nodes"]
    runtime = rep["node_runtime"]
    allowed = _realtime_allowed()
    sim = runtime["sim"]["priority"]
    assert sim == "realtime" if allowed else sim.startswith("normal ("), sim
    inp = runtime["input"]["priority"]
    assert inp == "realtime" if allowed else inp.startswith("normal ("), inp
    assert runtime["hold"]["priority"] == "normal"
    # no pad's input node, or lockstep: normal priority
    rc, rep = supervisor.run_graph(launchfile.load(launchfile.find_launch_file("hold")), tmp_path / "nopad",
                                   headless=True, duration=0.5, quiet=True, echo_logs=False)
    assert rc == 0 and rep["node_runtime"]["sim"]["priority"] == "normal"
    rc, rep = supervisor.run_graph(launchfile.load(launchfile.find_launch_file("hold"), lockstep=True),
                                   tmp_path / "lock", headless=True, duration=0.5, quiet=True, echo_logs=False)
    assert rc == 0 and rep["node_runtime"]["sim"]["priority"] == "normal"


def test_a_sim_that_cannot_keep_up_gives_real_time_back(tmp_path: Path, monkeypatch) -> None:
    """A realtime sim asked for more than it can do (100x real time) has no slack in its ticks: after one
    200-tick window it goes back to normal priority instead of holding its CPU against the machine, and says so."""
    monkeypatch.delenv(PRIORITY_ENV, raising=False)
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    rc, rep = supervisor.run_graph(_pad_graph(tmp_path, 100.0), tmp_path / "run", headless=True, duration=4.0,
                                   quiet=True, echo_logs=False)
    assert rc == 0, rep["nodes"]
    sim = rep["node_runtime"]["sim"]["priority"]
    assert sim.startswith("normal ("), sim
    if _realtime_allowed():   # it had real-time scheduling to give back
        assert "dropped real-time" in sim
        assert any("dropped real-time" in e.get("message", "") for e in rep["events"] if e["kind"] == "warning")


def test_a_cpp_node_takes_the_launch_files_priority(tmp_path: Path, monkeypatch) -> None:
    """C++ nodes read the same key (cpp/include/gambol/node.hpp apply_priority) and report what they ran at."""
    from cpp_support import built_bin_dir

    binary = built_bin_dir() / "gambol_nod"
    monkeypatch.delenv(PRIORITY_ENV, raising=False)
    monkeypatch.setenv("MUJOCO_GL", "egl")
    path = tmp_path / "nod.yaml"
    path.write_text(textwrap.dedent(f"""\
        name: nod
        nodes:
          - id: sim
            node: sim
            params: {{scene: flat, initial_pose: Stand}}
          - id: nod
            exec: {binary}
            priority: realtime
          - id: nod2
            exec: {binary}
        """))
    rc, rep = supervisor.run_graph(launchfile.load(path), tmp_path / "run", headless=True, duration=0.5,
                                   quiet=True, echo_logs=False)
    assert rc == 0, rep["nodes"]
    got = rep["node_runtime"]["nod"]["priority"]
    assert got == "realtime" if _realtime_allowed() else got.startswith("normal ("), got
    assert rep["node_runtime"]["nod2"]["priority"] == "normal"   # auto: C++ controllers are not on the live path
