"""The paper's dunk (launch/dunk.yaml): the appendix A script, pasted as is, scores.

One test runs the real launch file (lockstep graph); the success rate over 10 seeded variations of the
start runs in-process with the Harness (the same controllers and host settings as the launch file)."""

from __future__ import annotations

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from gambol import yamlio
from gambol.scripting import ControllerSpec, ModelMirror, ScriptHost, controllers_dir
from gambol.sim.harness import Harness
from gambol.sim.world import World

ROOT = Path(__file__).resolve().parents[1]
SPEC = Path("/work/shared/SPEC.md")


def test_the_dunk_controller_is_appendix_a_as_is():
    if not SPEC.exists():
        pytest.skip("SPEC.md is not on this machine")
    paper = re.search(r"```python\n(class DunkController:.*?)```", SPEC.read_text(), re.S).group(1)
    ours = (controllers_dir() / "dunk.py").read_text()
    assert ours.endswith(paper), "controllers/dunk.py must end with the appendix A class, byte for byte"
    header = ours[: -len(paper)]
    assert all(line.startswith("#") or not line.strip() for line in header.splitlines())   # only comments above


def ordered(events: list[dict]) -> dict[str, tuple[float, int]]:
    """First (t, index) of each milestone of the dunk in the report's event list."""
    marks: dict[str, tuple[float, int]] = {}

    def mark(name: str, i: int, e: dict) -> None:
        marks.setdefault(name, (e["t"], i))

    for i, e in enumerate(events):
        k = e["kind"]
        if k == "attach" and e.get("obj") == "Ball":
            mark("attach", i, e)
        elif k == "contact_begin" and "Rim" in (e.get("a"), e.get("b")) and "attach" in marks:
            mark("rim", i, e)
        elif k == "detach" and e.get("obj") == "Ball":
            mark("detach", i, e)
        elif k == "pose" and e.get("pose") == "Landing":
            mark("landing_pose", i, e)
        elif k == "score":
            mark("score", i, e)
        elif k == "jump_phase" and e.get("phase") == "landed":
            mark("touchdown", i, e)
    return marks


def assert_dunk(marks: dict, falls: list) -> None:
    for m in ("attach", "rim", "detach", "landing_pose", "score", "touchdown"):
        assert m in marks, f"no {m}: {marks}"
    seq = [marks[m] for m in ("attach", "rim", "detach", "landing_pose", "score")]
    assert seq == sorted(seq), marks
    assert not falls, falls


def test_the_dunk_launch_file_scores_and_the_character_lands_on_its_feet(launch):
    run = launch("launch/dunk.yaml", "--headless", "--lockstep")
    assert run.wait(180) == 0, run.output()
    report = run.report()
    ev = report["events"]
    marks = ordered(ev)
    assert_dunk(marks, [e for e in ev if e["kind"] == "fall"])
    # the paper's controller did the dunk: it was running between the jump and the release
    started = [e["t"] for e in ev if e["kind"] == "controller" and e.get("controller") == "DunkController"
               and e.get("what") == "activated"]
    assert started and started[0] < marks["rim"][0]
    # on its feet 2 s after the landing (the run ends later than that): pelvis up, both feet on the floor
    touchdown = marks["touchdown"][0]
    assert report["sim_time"] >= touchdown + 2.0
    bodies = report["bodies"]
    assert bodies["Pelvis"][2] > 0.85 and bodies["Head"][2] > 1.45
    assert bodies["RightFoot"][2] < 0.12 and bodies["LeftFoot"][2] < 0.12
    assert not [e for e in ev if e["kind"] == "error" and e.get("what") != "overrun"]
    # the ball went down through the ring: the score sensor is below the rim
    assert report["bodies"]["Ball"][2] < 0.3


def launch_settings() -> tuple[dict, dict]:
    doc = yamlio.plain(yamlio.load(ROOT / "launch" / "dunk.yaml"))
    nodes = {n["id"]: n.get("params", {}) for n in doc["nodes"]}
    return nodes["sim"], nodes["scripts"]


def jittered_world(seed: int, sim: dict) -> World:
    """The dunk scene with the start varied by the seed: the character shifted (x +-3 cm, y +-1 cm: the
    ball's stand is 1-2 cm from the right hand), turned (+-2 degrees), and pushed once during the reach
    (20-60 N for 0.2 s, in a random direction, at a random time in the first 0.8 s)."""
    rng = np.random.default_rng(seed)
    ang, mag = rng.uniform(0, 2 * np.pi), rng.uniform(20, 60)
    push = {"t": float(rng.uniform(0.1, 0.8)), "body": "Pelvis", "force": [float(mag * np.cos(ang)),
                                                                        float(mag * np.sin(ang)), 0.0],
            "duration": 0.2}
    w = World(sim["scene"], "humanoid", seed=seed, initial_pose=sim.get("initial_pose"), pushes=[push])
    qa = w._root_free_qadr
    w.data.qpos[qa:qa + 2] += rng.uniform(-0.03, 0.03, 2) * [1.0, 0.33]
    yaw = np.radians(rng.uniform(-2.0, 2.0))
    w.data.qpos[qa + 3:qa + 7] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
    mujoco.mj_forward(w.model, w.data)
    return w


def dunk_once(seed: int, mirror: ModelMirror, sim: dict, scripts: dict) -> dict:
    base = controllers_dir().parent
    specs = [ControllerSpec((base / c["file"]).resolve(), c.get("class")) for c in scripts["controllers"]]
    library = [ControllerSpec((base / c["file"]).resolve(), c.get("class")) for c in scripts["library"]]
    from nodes.scripts import ScriptsNode

    ik_rate = scripts.get("ik_rate", ScriptsNode.PARAMS["ik_rate"].default)
    host = ScriptHost(mirror, specs, library=library, reload_check_s=0, ik_rate=ik_rate)
    w = jittered_world(seed, sim)
    h = Harness(w, [("scripts", host)])
    pelvis_2s = None
    touchdown = None
    while w.time < 8.0 - 1e-9 and not w.halted:
        h.tick()
        if touchdown is None:
            touchdown = next((e["t"] for e in h.events if e["kind"] == "jump_phase" and e.get("phase") == "landed"),
                             None)
        elif w.time >= touchdown + 2.0:
            pelvis_2s = float(w.data.xpos[w.root_id][2])
            break
    h.run(0.0)
    return {"marks": ordered(h.events), "falls": [e for e in h.events if e["kind"] == "fall"],
            "pelvis_2s": pelvis_2s, "halted": w.halted}


def test_the_dunk_scores_in_at_least_9_of_10_varied_starts():
    sim, scripts = launch_settings()
    mirror = ModelMirror(sim["scene"], "humanoid")
    results, score_times = {}, []
    for seed in range(1, 11):
        r = dunk_once(seed, mirror, sim, scripts)
        if "score" in r["marks"]:
            score_times.append(round(r["marks"]["score"][0], 2))
        try:
            assert_dunk(r["marks"], r["falls"])
            assert r["pelvis_2s"] is not None and r["pelvis_2s"] > 0.85 and not r["halted"]
            results[seed] = "ok"
        except AssertionError as exc:
            results[seed] = str(exc)[:200]
    ok = [s for s, v in results.items() if v == "ok"]
    # measured: 10/10 for seeds 1-10 (and 20/20 for seeds 1-20) when this test was written
    assert len(ok) >= 9, results
    # the starts really differ: the ball goes in at different times
    assert len(set(score_times)) >= 5, score_times
