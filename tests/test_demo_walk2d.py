"""launch/walk2d.yaml: a SIMBICON-style 2D walk from keyframed poses, planar mode from the sequence, foot-contact
transitions. Target: >= 10 m in 30 s without falling (root above 70 % of standing height), surviving 300 N x 0.2 s
pushes to the torso forward and backward while walking."""

from __future__ import annotations

from gambol.sequence import Catalog, Sequencer, load_book
from gambol.sim.harness import Harness
from gambol.sim.world import World

PUSHES = ("[{t: 10, body: Torso, force: [300, 0, 0], duration: 0.2},"
          " {t: 20, body: Torso, force: [-300, 0, 0], duration: 0.2}]")


def test_walk2d_launch_walks_ten_metres_through_pushes(launch):
    run = launch("walk2d", "--headless", "--lockstep", "--set", f"sim.pushes={PUSHES}")
    assert run.wait(150) == 0, run.output()
    report = run.report()
    m = report["measurements"]
    seq = report["node_reports"]["sequencer"]
    standing = m["standing_height"]
    assert report["sim_time"] >= 30.0 - 1e-6
    assert m["pushes"] == 2 and m["instabilities"] == 0
    assert not [e for e in report["events"] if e["kind"] == "fall"]
    print(f"\nwalk2d: {seq['root_moved'][0]:.2f} m in 30 s with 300 N pushes at 10 s (forward) and 20 s (back); "
          f"lowest root {m['min_root_height'] / standing:.1%} of standing; {seq['transitions']} transitions")
    assert seq["root_moved"][0] >= 10.0
    assert report["bodies"]["Pelvis"][0] >= 10.0
    assert m["min_root_height"] >= 0.7 * standing
    # a real walk: about as many foot-contact transitions as timed swings, planar mode switched on by the sequence
    kinds = seq["transitions_by_kind"]
    assert kinds["contact"] >= 40 and abs(kinds["contact"] - kinds["timer"]) <= 2
    assert any(e["kind"] == "physics" and e.get("op") == "planar" and e.get("on") for e in report["events"])


def test_walk2d_in_process_with_pushes_at_other_phases():
    pushes = [{"t": 12.15, "body": "Torso", "force": [300.0, 0.0, 0.0], "duration": 0.2},
              {"t": 22.15, "body": "Torso", "force": [-300.0, 0.0, 0.0], "duration": 0.2}]
    world = World("flat", pushes=pushes)
    catalog = Catalog.from_world(world)
    seq = Sequencer(load_book(["walk2d"], catalog), catalog, sequence="walk")
    harness = Harness(world, [("sequencer", seq)])
    lowest = world.root_height()
    planar_seen = False
    for _ in range(3000):
        state = harness.tick()
        lowest = min(lowest, world.root_height())
        planar_seen = planar_seen or "planar" in state["modifiers"]
    s = seq.summary()
    assert world.measurements()["pushes"] == 2 and world.measurements()["falls"] == 0
    assert planar_seen
    assert s["root_moved"][0] >= 10.0, s["root_moved"]
    assert lowest >= 0.7 * world.standing_height
