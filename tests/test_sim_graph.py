"""The simulation node in real graphs: lockstep determinism, lapse of a dead controller, blow-ups."""

from __future__ import annotations

import os
import signal
import textwrap
from pathlib import Path


def test_two_lockstep_runs_give_identical_state_streams(launch) -> None:
    hashes = []
    for _ in range(2):
        run = launch("hold", "--headless", "--lockstep", "--duration", "2")
        assert run.wait(120) == 0, run.output()
        rep = run.report()
        hashes.append(rep["measurements"]["state_hash"])
        assert rep["ticks"] == 200
        assert rep["topics"]["targets"]["dropped"] == 0
    assert hashes[0] == hashes[1]


def test_killed_controller_lapses_within_expiry_and_character_keeps_standing(launch, tmp_path: Path) -> None:
    f = tmp_path / "lapse.yaml"
    f.write_text(textwrap.dedent("""\
        name: lapse
        nodes:
          - id: sim
            node: sim
            params: {scene: flat, initial_pose: Stand}
          - id: base
            node: hold
            params: {pose: Stand, layer: keyframe, expiry: 0.3}
          - id: hold
            node: hold
            params: {pose: ArmsUp, layer: script, expiry: 0.3}
        """))
    run = launch(str(f), "--headless", "--duration", "6")
    g = run.wait_graph(predicate=lambda g: g["nodes"]["hold"]["pid"] and g["nodes"]["sim"]["pid"])
    from gambol.bus import Bus

    # Wait until the script layer drives joints and the run is half a second in, then kill its node. Watched in
    # the State (`owner`, `time`), not in the events: the layer's `active` event comes at the first tick,
    # possibly before this probe has subscribed, while a State comes every tick. The kill's simulated time is
    # the last State seen before it (the supervisor's own stamp can be a heartbeat period stale).
    probe = Bus("probe", None, {"state": [g["nodes"]["sim"]["publishes"]["state"]]})
    try:
        killed_at = None
        for _ in range(600):
            for _t, m in probe.poll(50):
                if m["layers"].index("script") in m["owner"] and m["time"] >= 0.5:
                    killed_at = float(m["time"])
            if killed_at is not None:
                break
        assert killed_at is not None, run.output()
        os.kill(g["nodes"]["hold"]["pid"], signal.SIGKILL)
    finally:
        probe.close()
    assert run.wait(120) == 1, run.output()  # a node died: the launch says so in its exit code
    rep = run.report()
    lay = [e for e in rep["events"] if e["kind"] == "layer" and e.get("layer") == "script"]
    assert rep["nodes"]["base"]["status"] == "stopped"
    act = next(e for e in lay if e["state"] == "active")
    lapse = next(e for e in lay if e["state"] == "lapsed")
    assert any(e["kind"] == "node" and e.get("node") == "hold" and e.get("what") == "exited" for e in rep["events"])
    assert lapse["t"] > killed_at > act["t"]
    # lapses within its expiry (0.3 s) of the last targets, plus a few control ticks, after the kill
    assert lapse["t"] - killed_at <= 0.3 + 0.05, (lapse, killed_at)
    assert rep["nodes"]["hold"]["status"] == "failed"
    pelvis_z = rep["bodies"]["Pelvis"][2]
    # the keyframe layer below shows through and keeps it standing
    assert pelvis_z > 0.9 * rep["measurements"]["standing_height"]


def test_blow_up_is_reported_not_hidden(launch) -> None:
    # A 1e12 N push used to be the trigger; it is now refused by the command bounds (tests/test_sim_bounds.py)
    # and none we tried in range blows the physics up, so an in-range push against a tight max_speed (the same
    # instability check a NaN goes through) makes the run diverge.
    run = launch("stand", "--headless", "--lockstep", "--duration", "2", "--set",
                 "sim.pushes=[{t: 0.5, body: Torso, force: [150, 0, 0], duration: 0.2}]",
                 "--set", "sim.world={max_speed: 1.0}")
    rc = run.wait(120)
    rep = run.report()
    errors = [e for e in rep["events"] if e["kind"] == "error"]
    assert errors, rep["events"]
    assert rep["sim_time"] < 2.0 and rc != 0, "a blown-up run must stop (nan_policy stop) and fail"
    assert rep["measurements"]["halted"] and rep["measurements"]["instabilities"] == 1
