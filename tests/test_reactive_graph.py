"""The reactive nodes in real graphs: balance.yaml with a push, a claims mismatch, a killed node, fall.yaml."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from gambol import launchfile
from gambol.sim.world import World

PUSH = "sim.pushes=[{t: 1.5, body: Torso, force: [0, -150, 0], duration: 0.2}]"


def _events(report: dict, kind: str) -> list[dict]:
    return [e for e in report["events"] if e["kind"] == kind]


def test_balance_launch_takes_a_push_in_lockstep(launch) -> None:
    run = launch("launch/balance.yaml", "--lockstep", "--headless", "--duration", "4", "--set", PUSH)
    assert run.wait(120) == 0, run.output(tail=True)
    r = run.report()
    assert r["sim_time"] >= 4.0 - 1e-6
    assert r["nodes"]["balance"]["exit_code"] == 0
    pushes = [e for e in _events(r, "physics") if e.get("kind") == "push" or e.get("force")]
    assert pushes, "the push from --set did not happen"
    assert not _events(r, "fall") and not _events(r, "error"), (_events(r, "fall"), _events(r, "error"))
    node = r["node_reports"]["balance"]
    assert node["updates"] >= 390 and node["update_us_mean"] > 0
    assert r["bodies"]["Pelvis"][2] > 0.9 * r["measurements"]["standing_height"]
    assert not run.leftover()


def test_claims_mismatch_is_rejected_and_reported(launch) -> None:
    run = launch("launch/balance.yaml", "--lockstep", "--headless", "--duration", "1",
                 "--set", "sim.claims={balance: ['*_ankle_*']}")
    assert run.wait(120) == 0, run.output(tail=True)
    r = run.report()
    errors = _events(r, "error")
    assert errors and any("does not claim" in e.get("message", "") for e in errors)
    assert r["measurements"]["rejected_commands"] > 0
    assert r["measurements"]["falls"] == 0        # the hold layer (PD on Stand) keeps standing


def test_a_killed_balance_node_lapses_to_the_lower_layers(launch, tmp_path) -> None:
    # realtime clock: the sim does not wait for the dead node; its targets lapse by expiry (0.1 s). The shipped
    # file respawns balance and runs a hot standby (tests/test_reactive_failover.py); without them, as here, a
    # dead node is isolated and hands back to the lower layers.
    from failover_support import without_recovery

    bare = without_recovery(Path("launch/balance.yaml"), tmp_path)
    run = launch(str(bare), "--headless", "--duration", "4", "--set", "sim.pushes=[]")
    g = run.wait_graph(60, lambda g: g["nodes"].get("balance", {}).get("pid"))
    # synchronise on messages, not on time: once 50 states went by, the balance node is driving the joints
    echo = subprocess.run([sys.executable, "-m", "gambol.cli", "topic", "echo", "targets", "--run-dir",
                           str(run.run_dir), "--count", "50"], capture_output=True, text=True, timeout=60)
    assert echo.returncode == 0, echo.stderr[-2000:]
    os.kill(g["nodes"]["balance"]["pid"], signal.SIGKILL)
    assert run.wait(120) == 1, run.output(tail=True)      # a node failed: the graph says so, and ran to the end
    r = run.report()
    assert r["sim_time"] >= 4.0 - 1e-6
    assert r["nodes"]["balance"]["status"] == "failed" and r["nodes"]["balance"]["exit_code"] == -signal.SIGKILL
    layer = [e for e in _events(r, "layer") if e.get("layer") == "reactive"]
    active = [e for e in layer if e.get("state") == "active"]
    lapsed = [e for e in layer if e.get("state") == "lapsed"]
    assert active and lapsed and lapsed[-1]["t"] > active[0]["t"], layer
    assert r["measurements"]["falls"] == 0


def test_fall_launch_falls_protectively_and_gets_up(launch) -> None:
    run = launch("launch/fall.yaml", "--lockstep", "--headless", "--set", 'sim.watch=[[Head, "*"]]')
    assert run.wait(240) == 0, run.output(tail=True)
    r = run.report()
    selected = [e for e in _events(r, "controller") if e.get("what") == "selected"]
    stages = [e["selected"] for e in selected]
    assert stages[:4] == ["balance", "fall", "getup", "balance"], stages
    # the watched head contacts: none with the ground (anything not the character) while balance and the fall
    # stage have it; the chain's fall used to put the head on the floor 0.8 s after the hands
    getup_at = next(e["t"] for e in selected if e["selected"] == "getup")
    character = set(World("flat").character_bodies)
    head_ground = [e for e in _events(r, "contact_begin") if "Head" in (e.get("a"), e.get("b"))
                   and not {e.get("a"), e.get("b")} <= character]
    assert not [e for e in head_ground if e["t"] < getup_at], head_ground
    assert _events(r, "fall"), "the push should knock it over"
    # the demo's push lands it prone: it gets up by its own torques (docs/reactive.md section 4), no help sent
    # and none in the sim's physics events but the demo's own push
    helps = [e for e in _events(r, "getup") if e.get("what") == "help"]
    assert not helps and not r["node_reports"]["reactive"]["stages"]["getup"]["help_s"], helps
    pushes = [e for e in _events(r, "physics") if e.get("op") == "push"]
    assert len(pushes) == len(launchfile.load(launchfile.find_launch_file("fall")).nodes[0].params["pushes"]), pushes
    assert r["bodies"]["Pelvis"][2] > 0.9 * r["measurements"]["standing_height"]
