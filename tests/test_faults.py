"""Faults in a running graph: a stalled lockstep participant, garbage on a topic, introspection."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap
from pathlib import Path


def _graph(tmp_path: Path, chaos: str, extra: str = "") -> Path:
    f = tmp_path / "chaos.yaml"
    f.write_text(textwrap.dedent(f"""\
        name: chaos
        nodes:
          - id: sim
            node: sim
            params: {{scene: flat, initial_pose: Stand, lockstep_timeout_s: 0.3}}
          - id: hold
            node: hold
            params: {{pose: Stand, layer: keyframe, expiry: 0.5}}
          - id: chaos
            node: chaos
            params: {chaos}
        {extra}"""))
    return f


def test_stalled_lockstep_participant_is_marked_and_the_run_goes_on(launch, tmp_path: Path) -> None:
    run = launch(str(_graph(tmp_path, "{hang_at: 0.5, hang_s: 0.6}")), "--headless", "--lockstep", "--duration", "20")
    assert run.wait(120) == 0, run.output()
    rep = run.report()
    assert rep["sim_time"] >= 20.0 - 1e-6
    stalls = [e for e in rep["events"] if e["kind"] == "error" and e.get("node") == "chaos"]
    assert stalls and "did not answer" in stalls[0]["message"]
    assert rep["measurements"]["lockstep_stalls"] >= 1
    rejoined = [e for e in rep["events"] if e["kind"] == "node" and e.get("what") == "lockstep_rejoined"]
    assert rejoined, "the participant rejoins once it answers again"

    assert rep["bodies"]["Pelvis"][2] > 0.9 * rep["measurements"]["standing_height"]


def test_a_hung_node_is_noticed_by_its_missing_heartbeats(launch, tmp_path: Path) -> None:
    run = launch(str(_graph(tmp_path, "{hang_at: 0.5, hang_s: 1.8}")), "--headless", "--duration", "4")
    assert run.wait(120) == 0, run.output()
    rep = run.report()
    node_events = [(e.get("what"), e["t"]) for e in rep["events"] if e["kind"] == "node" and e.get("node") == "chaos"]
    whats = [w for w, _ in node_events]
    assert "silent" in whats and "heard_again" in whats, node_events
    assert whats.index("silent") < whats.index("heard_again")


def test_garbage_on_a_topic_is_counted_and_the_sim_keeps_running(launch, tmp_path: Path) -> None:
    run = launch(str(_graph(tmp_path, "{garbage_at: 0.3, garbage_count: 4}")), "--headless", "--lockstep",
                 "--duration", "1")
    assert run.wait(120) == 0, run.output()
    rep = run.report()
    sim_targets = rep["topic_stats_by_node"]["sim"]["targets"]
    assert sim_targets["malformed"] == 8
    assert rep["ticks"] == 100
    out = run.output()
    assert "topic 'targets'" in out and "field 'layer'" in out


def test_introspection_of_a_running_graph(launch, tmp_path: Path) -> None:
    run = launch("hold", "--headless", "--duration", "30")
    g = run.wait_graph(predicate=lambda g: all(n["pid"] for n in g["nodes"].values()))
    rd = str(run.run_dir)

    def gambol(*args: str) -> str:
        out = subprocess.run([sys.executable, "-m", "gambol.cli", *args, "--run-dir", rd], capture_output=True,
                             text=True, timeout=60)
        assert out.returncode == 0, out.stderr
        return out.stdout

    nodes = gambol("node", "list")
    assert "sim" in nodes and "hold" in nodes and "True" in nodes
    topics = gambol("topic", "list")
    assert "state" in topics and "targets" in topics
    echo = gambol("topic", "echo", "state", "--count", "2", "--json").strip().splitlines()
    first = json.loads(echo[0])
    assert first["kind"] == "State" and "Pelvis" in first["body_names"]
    hz = json.loads(gambol("topic", "hz", "state", "--duration", "2", "--json").strip().splitlines()[-1])
    assert 60 < hz["rate_hz"] < 140, hz  # 100 Hz control in realtime
    mermaid = gambol("graph", "--format", "mermaid")
    assert "sim -->|state| hold" in mermaid and "hold -->|targets| sim" in mermaid
    assert g["nodes"]["sim"]["publishes"]["state"].startswith("ipc://")
    run.stop()
    assert run.leftover() == []


def test_the_sim_keeps_its_heartbeat_while_it_waits_out_a_stalled_participant(launch, tmp_path: Path) -> None:
    # chaos stalls 2.5 s, longer than the supervisor's silence threshold (peer_timeout_s 1.0), and the sim waits
    # for it (lockstep_timeout_s 4): before the fix the sim itself was reported silent while it waited
    f = tmp_path / "stall.yaml"
    f.write_text(textwrap.dedent("""\
        name: stall
        nodes:
          - id: sim
            node: sim
            params: {scene: flat, initial_pose: Stand, lockstep_timeout_s: 4.0}
          - id: hold
            node: hold
            params: {pose: Stand, layer: keyframe, expiry: 0.5}
          - id: chaos
            node: chaos
            params: {hang_at: 0.3, hang_s: 2.5}
        """))
    run = launch(str(f), "--headless", "--lockstep", "--duration", "1")
    assert run.wait(120) == 0, run.output()
    rep = run.report()
    silent = [e["node"] for e in rep["events"] if e["kind"] == "node" and e.get("what") == "silent"]
    assert "chaos" in silent, rep["events"]
    assert "sim" not in silent, [e for e in rep["events"] if e["kind"] == "node"]
    assert rep["measurements"]["lockstep_stalls"] == 0  # it waited the stall out, as configured


def test_a_node_killed_for_not_stopping_says_so_in_the_report(launch, tmp_path: Path) -> None:
    """A node stuck in a callback when the run ends is killed after the supervisor's grace (5 s): its report
    entry said only `exit_code: -9`; now its error says why it was killed."""
    run = launch(str(_graph(tmp_path, "{hang_at: 0.3, hang_s: 600}")), "--headless", "--duration", "1")
    assert run.wait(120) != 0, run.output()
    node = run.report()["nodes"]["chaos"]
    assert node["status"] == "failed" and node["exit_code"] == -9, node
    assert "did not stop in 5.0 s; killing it" in node["error"], node
