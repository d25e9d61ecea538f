"""A reactive node that dies mid-recovery (issue 17 item 9): the shipped reactive launch files respawn their
controller on failure, a restarted controller picks up the character's current state at once, and balance.yaml
runs a hot standby (`standby: 1`) whose targets the sim takes when the primary's lapse.

The requirement: kill the balance node at 10 moments spread over a 150 N push recovery (realtime,
launch/balance.yaml): the character stands at the end in all 10 (from the report's falls and final pelvis
height). On the old file (no standby; the respawned node needed ~1.1 s to send again) kills at 2.3 and 2.7 s fell.
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import numpy as np
import pytest
from failover_support import without_recovery

from gambol import codec
from gambol.launchfile import LaunchError, load
from gambol.reactive.balance import BalanceController
from gambol.reactive.chain import ReactiveChain
from gambol.sim.harness import Harness
from gambol.sim.world import World

ROOT = Path(__file__).resolve().parents[1]
BALANCE = ROOT / "launch" / "balance.yaml"
PUSH_T = 2.0
# spread over the recovery from the 150 N x 0.2 s push at 2.0 s (the push itself, the hip strategy's trunk
# throw and the settling back upright)
KILL_TIMES = [2.0, 2.15, 2.3, 2.45, 2.6, 2.75, 2.9, 3.1, 3.3, 3.6]


# -- the layer stack's standby rows ---------------------------------------------------------------------------
def _owner(w: World, joint: str) -> int:
    return int(w.layer_stack.owner[w.joint_index(joint)])


def test_standby_targets_take_over_when_the_primary_lapses_and_keep_the_lead() -> None:
    w = World("flat", standby=True)
    reactive = w.layers.index("reactive")
    legs = ["right_knee", "left_knee"]

    def send(q: float, standby: bool, expiry: float = 0.05) -> None:
        w.set_targets("reactive", legs, [q, q], expiry=expiry, source="b_standby" if standby else "b",
                      standby=standby)

    send(0.2, False)
    send(0.4, True)
    w.tick()
    assert _owner(w, "right_knee") == reactive
    assert w.layer_stack.applied.q[w.joint_index("right_knee")] == pytest.approx(0.2)   # the primary's
    for _ in range(15):                      # the primary stops; the standby keeps sending
        send(0.4, True)
        w.tick()
    ev = [e["data"] for e in w.drain_events() if e["event"] == "layer"]
    assert {"layer": "reactive", "state": "failover", "to": "b_standby", "from": "b"}.items() <= \
        next(e for e in ev if e["state"] == "failover").items()
    assert not [e for e in ev if e["state"] == "lapsed"], "the layer never lapsed: the standby drove it"
    assert _owner(w, "right_knee") == reactive
    assert w.layer_stack.applied.q[w.joint_index("right_knee")] == pytest.approx(0.4)
    for _ in range(5):                       # the primary is back: the standby keeps the lead (no switch back)
        send(0.2, False)
        send(0.4, True)
        w.tick()
    assert w.layer_stack.applied.q[w.joint_index("right_knee")] == pytest.approx(0.4)
    for _ in range(15):                      # now the standby dies: the first one takes over again
        send(0.2, False)
        w.tick()
    assert w.layer_stack.applied.q[w.joint_index("right_knee")] == pytest.approx(0.2)
    assert w.state()["owner"][w.joint_index("right_knee")] == reactive     # public layer index, not a row


def test_a_standby_that_starts_first_does_not_take_the_lead() -> None:
    w = World("flat", standby=True)
    legs = ["right_knee", "left_knee"]
    w.set_targets("reactive", legs, [0.4, 0.4], expiry=0, source="b_standby", standby=True)
    w.tick()
    assert w.layer_stack.applied.q[w.joint_index("right_knee")] == pytest.approx(0.4)   # it drives meanwhile
    w.set_targets("reactive", legs, [0.2, 0.2], expiry=0, source="b")
    for _ in range(30):
        w.tick()
    assert w.layer_stack.applied.q[w.joint_index("right_knee")] == pytest.approx(0.2)   # the primary leads
    assert not [e for e in w.drain_events() if e["event"] == "layer" and e["data"]["state"] == "failover"]


def test_a_world_without_standby_rows_refuses_standby_targets() -> None:
    with pytest.raises(ValueError, match="no standby rows"):
        World("flat").set_targets("reactive", ["right_knee"], [0.1], source="x", standby=True)


def test_the_launch_key_adds_a_replica_and_tells_the_sim(tmp_path: Path) -> None:
    g = load(BALANCE)
    ids = [n.id for n in g.nodes]
    assert ids == ["sim", "balance", "balance_standby"]
    primary, replica = g.node("balance"), g.node("balance_standby")
    assert replica.argv == primary.argv and replica.params == primary.params
    assert replica.respawn == primary.respawn and primary.respawn.policy == "on-failure"
    assert g.node("sim").params["standby"] == {"balance_standby": "balance"}
    for bad, needle in (("2", "standby is 0 or 1"), ("yes", "standby is 0 or 1")):
        f = tmp_path / "bad.yaml"
        f.write_text(BALANCE.read_text().replace("standby: 1", f"standby: {bad}"))
        with pytest.raises(LaunchError, match=needle) as err:
            load(f)
        assert f"{f}:" in str(err.value)


@pytest.mark.parametrize("name", ["balance", "balance_cpp", "fall", "play"])
def test_shipped_reactive_files_respawn_their_controller(name: str) -> None:
    if name == "balance_cpp":
        from cpp_support import built_bin_dir

        built_bin_dir()         # the launch file names the C++ binary: validation needs it built
    g = load(ROOT / "launch" / f"{name}.yaml")
    ctl = g.node("fall" if name == "play" else "reactive" if name == "fall" else "balance")
    assert ctl.respawn.policy == "on-failure" and ctl.respawn.max_retries >= 3, ctl.respawn


# -- a restarted controller picks up the current state at once ------------------------------------------------
def _restart_run(make, kill: float, gap: float = 0.1) -> tuple[World, object]:
    """A 150 N push at 2 s; the controller is dropped at ``kill`` (its targets lapse after their expiry) and a new
    instance, with no memory of the old one, takes over ``gap`` s later."""
    w = World("flat", initial_pose="Stand", pushes=[{"t": PUSH_T, "body": "Torso", "force": [150, 0, 0],
                                                     "duration": 0.2}])
    h = Harness(w, [("reactive", make())])
    h.run(kill)
    h.controllers.clear()
    h.runtimes.clear()
    h.run(gap)
    fresh = make()
    h.add("reactive", fresh)
    h.run(6.0 - w.time)
    return w, fresh


@pytest.mark.parametrize("kill", KILL_TIMES)
def test_a_restarted_balance_controller_picks_up_at_once(kill: float) -> None:
    w, _ = _restart_run(lambda: BalanceController({"expiry": 0.1}, label="balance"), kill)
    assert w.measurements()["falls"] == 0 and w.root_height() > 0.9 * w.standing_height


@pytest.mark.parametrize("kill", KILL_TIMES)
def test_a_restarted_chain_takes_balance_at_once_mid_recovery(kill: float) -> None:
    """The chain used to wait, idle, for the character to come to rest (or saw the hip strategy's 25-30 degree
    trunk throw as a fall): restarted at 2.3-2.9 s it fell in 5 of these 10."""
    w, chain = _restart_run(lambda: ReactiveChain({"stages": ["balance", "fall", "getup"]}, label="reactive"),
                            kill)
    assert chain.history[0]["selected"] == "balance" and chain.history[0]["t"] == pytest.approx(kill + 0.1, abs=0.011)
    assert w.measurements()["falls"] == 0 and w.root_height() > 0.9 * w.standing_height


# -- in the graph ---------------------------------------------------------------------------------------------
def test_the_standby_changes_nothing_without_kills(launch, tmp_path: Path) -> None:
    """Lockstep: balance.yaml (with its standby) gives the same state hash as the file without it, and the
    standby never drove a joint."""
    a = launch(str(BALANCE), "--headless", "--lockstep", "--quiet", "--duration", "4")
    assert a.wait(180) == 0, a.output(tail=True)
    b = launch(str(without_recovery(BALANCE, tmp_path)), "--headless", "--lockstep", "--quiet", "--duration", "4")
    assert b.wait(180) == 0, b.output(tail=True)
    ra, rb = a.report(), b.report()
    assert ra["measurements"]["state_hash"] == rb["measurements"]["state_hash"]
    assert "balance_standby" in ra["nodes"] and "balance_standby" not in rb["nodes"]
    assert not [e for e in ra["events"] if e["kind"] == "layer" and e.get("state") == "failover"]
    assert ra["node_reports"]["balance_standby"]["updates"] >= ra["measurements"]["ticks"] - 1, "it ran alongside"


@pytest.mark.parametrize("kill_t", KILL_TIMES)
def test_balance_killed_mid_recovery_the_character_stands(launch, kill_t: float) -> None:
    """SIGKILL the balance replica that leads at ``kill_t`` (balance, unless a loaded machine made the standby
    take over already on a moment of silence: then the standby, the harder case, as the other has respawned)."""
    run = launch(str(BALANCE), "--headless", "--quiet")     # realtime, the file's 150 N push at 2 s, 6 s
    graph = run.wait_graph(120, lambda g: all(g["nodes"].get(n, {}).get("pid")
                                              for n in ("sim", "balance", "balance_standby")))
    killed_at = None
    leader = "balance"
    with run.sim_messages(graph, "state", "events") as messages:
        for topic, payload in messages:
            if topic == b"events":
                ev = codec.decode("events", payload)
                if ev["event"] == "layer" and ev["data"].get("state") == "failover":
                    leader = ev["data"]["to"]
                continue
            if topic != b"state":
                continue
            s = codec.decode("state", payload)
            if s["time"] >= kill_t:
                # kill while a replica drives: a loaded machine can let both lapse for a moment (the hold then
                # drives, layer `interactive`); the kill then waits for the next tick a replica drives
                knee = s["owner"][s["joint_names"].index("right_knee")]
                if s["layers"][knee] != "reactive":
                    assert s["time"] < kill_t + 0.5, f"no replica drove the knee in {kill_t}..{s['time']} s"
                    continue
                pid = json.loads((run.run_dir / "graph.json").read_text())["nodes"][leader]["pid"]
                os.kill(pid, signal.SIGKILL)
                killed_at = s["time"]
                break
    run.wait(180)
    r = run.report()
    m = r["measurements"]
    ev = r["events"]
    summary = json.dumps([(round(e["t"], 2), e["kind"], e.get("what") or e.get("state"), e.get("node"))
                          for e in ev if e["kind"] in ("node", "layer", "fall")])
    assert r["sim_time"] == pytest.approx(6.0), summary
    other = "balance_standby" if leader == "balance" else "balance"
    assert [e for e in ev if e["kind"] == "node" and e.get("node") == leader and e.get("what") == "exited"]
    fo = [e for e in ev if e["kind"] == "layer" and e.get("state") == "failover" and e["t"] >= killed_at - 0.011]
    assert fo and fo[0]["to"] == other and fo[0]["from"] == leader, summary
    assert fo[0]["t"] <= killed_at + 0.2, summary      # the other replica took over (0.03 s of silence + ticks)
    assert [e for e in ev if e["kind"] == "node" and e.get("node") == leader and e.get("what") == "respawned"]
    assert m["falls"] == 0 and not [e for e in ev if e["kind"] == "fall"], summary
    assert r["bodies"]["Pelvis"][2] > 0.9 * m["standing_height"], summary
    assert m["pushes"] == 1 and np.isclose(m["max_push_N"], 150.0)
