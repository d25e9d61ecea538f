"""A peer that has ended is not waited for: a controller whose configure failed never subscribes, so the sim's
handshake sat out its whole timeout (20 s by default) and its lockstep barrier another `lockstep_timeout_s`;
a participant that crashed mid-run held the barrier for `lockstep_timeout_s`. The sim reads the run's graph.json
(the supervisor rewrites it on every status change) and steps without them at once, saying so."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

from gambol import inprocess
from gambol.rundirs import GraphWatch

ROOT = Path(__file__).resolve().parents[1]
# far longer than the runs below take when they do not wait: sitting either out would fail the wall-time checks
HANDSHAKE_S = 120
LOCKSTEP_S = 60

ROLELESS = ('<mujoco><worldbody><body name="a" pos="0 0 1"><freejoint/><geom size="0.1"/><body name="b">'
            '<joint name="h" type="hinge" axis="0 1 0"/><geom size="0.05" pos="0 0 -0.2"/></body></body>'
            '</worldbody></mujoco>')


def _refusing_graph(tmp_path: Path) -> Path:
    """balance needs roles (bodies.pelvis, ...) this character has none of: its configure exits 2."""
    char = tmp_path / "roleless.xml"
    char.write_text(ROLELESS)
    lf = tmp_path / "graph.yaml"
    lf.write_text(textwrap.dedent(f"""\
        name: refused
        duration: 0.3
        handshake_timeout_s: {HANDSHAKE_S}
        nodes:
          - id: sim
            node: sim
            params: {{scene: flat, character: {char}, lockstep_timeout_s: {LOCKSTEP_S}}}
          - id: balance
            node: balance
            params: {{character: {char}}}
        """))
    return lf


def _launch(tmp_path: Path, lf: Path, *extra: str) -> tuple[subprocess.CompletedProcess, dict]:
    report = tmp_path / "report.json"
    env = {**os.environ, "MUJOCO_GL": "egl", "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    r = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", str(lf), "--headless", "--lockstep",
                        "--run-dir", str(tmp_path / "run"), "--report", str(report), *extra],
                       capture_output=True, text=True, timeout=HANDSHAKE_S + LOCKSTEP_S + 120, cwd=ROOT, env=env)
    return r, json.loads(report.read_text()) if report.exists() else {}


def _ended_events(report: dict, node: str) -> list[dict]:
    return [e for e in report["events"] if e.get("node") == node and "has ended" in str(e.get("message", ""))]


def _check_stepped_without(report: dict) -> None:
    assert report["nodes"]["balance"]["exit_code"] == 2, report["nodes"]
    ended = _ended_events(report, "balance")
    assert len(ended) == 1 and ended[0]["kind"] == "error", report["events"]
    assert "failed, exit code 2" in ended[0]["message"], ended
    assert not [e for e in report["events"] if "did not answer" in str(e.get("message", ""))], report["events"]
    assert report["sim_time"] >= 0.3 - 1e-9, report["sim_time"]
    # neither the handshake's timeout nor the barrier's was sat out
    assert report["wall_time"] < min(HANDSHAKE_S, LOCKSTEP_S), report["wall_time"]


def test_the_sim_does_not_wait_for_a_controller_whose_configure_failed(tmp_path: Path) -> None:
    r, report = _launch(tmp_path, _refusing_graph(tmp_path))
    assert r.returncode == 1, r.stderr
    _check_stepped_without(report)
    assert "handshake timed out" not in r.stderr, r.stderr
    assert "handshake: not waiting for 'balance' (it failed, exit code 2)" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr, r.stderr


def test_in_process_the_sim_does_not_wait_for_a_controller_whose_configure_failed(tmp_path: Path) -> None:
    report = inprocess.run(_refusing_graph(tmp_path), run_dir=tmp_path / "run")
    assert report["exit_code"] == 1
    _check_stepped_without(report)


def test_a_participant_that_crashed_mid_run_is_not_waited_for(tmp_path: Path) -> None:
    lf = tmp_path / "crash.yaml"
    lf.write_text(textwrap.dedent(f"""\
        name: crash
        duration: 1.0
        nodes:
          - id: sim
            node: sim
            params: {{scene: flat, initial_pose: Stand, lockstep_timeout_s: {LOCKSTEP_S}}}
          - id: hold
            node: hold
            params: {{pose: Stand, layer: keyframe, expiry: 0.5}}
          - id: chaos
            node: chaos
            params: {{crash_at: 0.4, exit_code: 3}}
        """))
    r, report = _launch(tmp_path, lf)
    assert r.returncode == 1, r.stderr
    assert report["nodes"]["chaos"]["exit_code"] == 3, report["nodes"]
    ended = _ended_events(report, "chaos")
    assert len(ended) == 1 and "failed, exit code 3" in ended[0]["message"], report["events"]
    assert ended[0]["t"] >= 0.4 - 1e-9, ended
    assert report["sim_time"] >= 1.0 - 1e-9
    assert report["wall_time"] < LOCKSTEP_S, report["wall_time"]
    assert report["measurements"]["lockstep_stalls"] == 1
    # the other participant went on being waited for, tick by tick: it answered every one
    assert not _ended_events(report, "hold")


def _write_graph(run_dir: Path, nodes: dict) -> None:
    tmp = run_dir / ".graph.json.tmp"
    tmp.write_text(json.dumps({"nodes": nodes}))
    tmp.replace(run_dir / "graph.json")


def test_graph_watch_subtracts_only_ended_subscribers_of_this_endpoint(tmp_path: Path) -> None:
    me, other = "ipc://me.pub", "ipc://other.pub"
    watch = GraphWatch(tmp_path)
    expect = {"state": 3, "_hb": 2}
    assert watch.expected_now(expect, me) == (expect, {})  # no graph.json yet: nothing is known to have ended
    _write_graph(tmp_path, {
        "a": {"status": "failed", "exit_code": 2, "subscribes": {"state": [me], "_hb": [me, other]}},
        "b": {"status": "respawning", "exit_code": 1, "subscribes": {"state": [me]}},   # coming back: waited for
        "c": {"status": "exited", "exit_code": 0, "subscribes": {"state": [other]}},    # not a subscriber of mine
        "d": {"status": "running", "subscribes": {"state": [me]}},
    })
    now, gone = watch.expected_now(expect, me)
    assert now == {"state": 2, "_hb": 1} and gone == {"a": "failed, exit code 2"}
    assert {k: str(v) for k, v in watch.ended().items()} == {"a": "failed, exit code 2", "c": "exited, exit code 0"}
    assert watch.ended()["a"].failed and not watch.ended()["c"].failed
    # a broken or half-written file keeps what was known rather than guessing
    (tmp_path / "graph.json").write_text("{not json")
    assert {k: str(v) for k, v in watch.ended().items()} == {"a": "failed, exit code 2", "c": "exited, exit code 0"}
    _write_graph(tmp_path, {"a": {"status": "running", "subscribes": {"state": [me]}}})  # respawned
    assert watch.expected_now(expect, me) == (expect, {})


def test_the_handshake_subtracts_an_ended_subscriber_once_however_long_it_waits(tmp_path: Path) -> None:
    """The sim waits for two subscribers of `state`; one has ended. Each slice of the handshake must wait for the
    other one still, not subtract the ended one again (which would stop waiting for the live one too)."""
    from gambol.node import Node

    me = "ipc://me.pub"
    _write_graph(tmp_path, {"gone": {"status": "failed", "exit_code": 2, "subscribes": {"state": [me]}},
                            "late": {"status": "running", "subscribes": {"state": [me]}}})
    asked: list[dict] = []

    class Bus:   # never sees a subscriber: the handshake runs its slices until its timeout
        def wait_subscribers(self, expect: dict, timeout_s: float) -> dict:
            asked.append(dict(expect))
            return {t: n for t, n in expect.items() if n}

    node = Node({"id": "sim", "run_dir": str(tmp_path), "bind": me})
    node.bus = Bus()
    short = node.wait_subscribers({"state": 2}, 0.6)
    assert len(asked) >= 3, asked
    assert asked[0] == {"state": 2} and all(a == {"state": 1} for a in asked[1:]), asked
    assert short == {"state": 1}


SLOW_NODE = '''
import time
from gambol.node import QUEUED, Node
class Slow(Node):
    INPUTS = {"state": True}
    OUTPUTS = {"targets": QUEUED}
    def configure(self):
        time.sleep(60)   # a configure that takes long (a big file to read, a model to build)
'''


def test_a_long_handshake_names_the_node_it_waits_for(tmp_path: Path) -> None:
    """A node slow to configure holds the sim's handshake: the sim says after a while whom it waits for (the
    graph's nodes that subscribe to what is missing) and how long it will, and names them again at the timeout,
    instead of only counting missing subscribers per topic."""
    name = f"slowcfg_{os.getpid()}"
    (tmp_path / f"{name}.py").write_text(SLOW_NODE)
    lf = tmp_path / "graph.yaml"
    lf.write_text(textwrap.dedent(f"""\
        name: slow
        duration: 0.2
        handshake_timeout_s: 4
        lockstep_timeout_s: 0.5
        nodes:
          - id: sim
            node: sim
            params: {{scene: flat}}
          - id: ctl
            node: {name}
        """))
    r, _report = _launch(tmp_path, lf)
    out = r.stdout + r.stderr
    assert "handshake: still waiting for subscribers" in out and "(subscribers expected from: ctl)" in out, out
    assert "up to " in out and "s more (handshake_timeout_s)" in out, out
    timed_out = [ln for ln in out.splitlines() if "handshake timed out" in ln]
    assert timed_out and "(subscribers expected from: ctl)" in timed_out[0], out
