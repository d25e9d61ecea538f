"""The playground's attract mode (issue 19 items 4, 5, 7): with no pad and no key, `gambol launch play`
plays the tour by itself, reproducibly in lockstep, scores, falls and gets up, ends standing, and a healthy
run prints no line with "error"; any user action ends it at once; the chain is on by default."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gambol import launchfile
from gambol.control import Outbox
from gambol.interactive import Director
from gambol.interactive.attract import STEPS, AttractPlan

NO_DISPLAY = {"SDL_VIDEODRIVER": "dummy", "DISPLAY": "", "WAYLAND_DISPLAY": ""}


@pytest.fixture(scope="module")
def two_lockstep_runs(tmp_path_factory) -> list[tuple[dict, str]]:
    """`gambol launch play --headless --lockstep --duration 30`, twice (the newcomer's 30 s, no pad)."""
    from conftest import Launched, tempfile_short

    out = []
    for i in range(2):
        run = Launched(["play", "--headless", "--lockstep", "--duration", "30"], Path(tempfile_short()) / f"a{i}",
                       NO_DISPLAY)
        try:
            assert run.wait(600) == 0, run.output(tail=True)
            out.append((run.report(), run.output()))
        finally:
            run.stop()
    return out


def _attract_steps(rep: dict) -> list[tuple[float, str]]:
    return [(e["t"], e["step"]) for e in rep["events"] if e["kind"] == "controller" and e.get("what") == "attract"]


def test_the_tour_plays_by_itself_scores_falls_gets_up_and_ends_standing(two_lockstep_runs) -> None:
    rep, _ = two_lockstep_runs[0]
    steps = [s for _t, s in _attract_steps(rep)]
    assert steps == ["punch", "kick", "walk", "dunk", "push", "fall", "getup", "stand"], steps
    ev = rep["events"]
    kinds = [e["kind"] for e in ev]
    assert "score" in kinds                               # the dunk went in (the sensor under the ring)
    falls = [e["t"] for e in ev if e["kind"] == "fall"]
    push_t = next(t for t, s in _attract_steps(rep) if s == "push")
    assert len(falls) == 1 and falls[0] > push_t, falls   # only the push felled it
    stages = [(e.get("selected"), e.get("from")) for e in ev
              if e["kind"] == "controller" and e.get("what") == "selected"]
    assert ("getup", "fall") in stages and ("balance", "getup") in stages    # the chain's get-up, done
    assert [e for e in ev if e["kind"] == "getup" and e.get("what") == "getup_done"]
    # standing at the end (measured from the simulation)
    assert rep["bodies"]["Pelvis"][2] > 0.9 * rep["measurements"]["standing_height"]
    assert rep["node_reports"]["director"]["attract"]["steps"]["dunk"] == 1
    # the walk went somewhere and did not run into the hoop's pole (it stands aside now)
    walk_t = next(t for t, s in _attract_steps(rep) if s == "walk")
    assert walk_t < push_t


def test_the_tour_is_reproducible_in_lockstep(two_lockstep_runs) -> None:
    (a, _), (b, _) = two_lockstep_runs
    assert a["measurements"]["state_hash"] == b["measurements"]["state_hash"]
    assert _attract_steps(a) == _attract_steps(b)


def test_a_healthy_30_s_run_prints_no_error(two_lockstep_runs) -> None:
    for rep, output in two_lockstep_runs:
        bad = [line for line in output.splitlines() if "error" in line.lower()]
        assert not bad, bad
        assert not [e for e in rep["events"] if e["kind"] == "error"]


def test_play_yaml_defaults_attract_on_and_the_chain_on() -> None:
    graph = launchfile.load(launchfile.find_launch_file("play"))
    d, fall = graph.node("director").params, graph.node("fall").params
    assert d["attract"] is True and d["reactive_on"] is True and fall["active"] is True
    assert "strikes" in graph.node("sequencer").params["sequences"]


def test_the_walk_from_the_start_passes_the_hoop() -> None:
    """The hoop's pole stood 1.35 m straight ahead of the start: the walk ran into it and fell (at ~5 s).
    Now it stands aside, and 8 s of walk3d from the start in the dunk scene stays up."""
    from gambol.sequence import Catalog, Sequencer, load_book
    from gambol.sim.harness import Harness
    from gambol.sim.world import World

    world = World("dunk", seed=0, physics_dt=0.001, control_dt=0.005, initial_pose="Stand")
    catalog = Catalog.from_world(world)
    walk = Sequencer(load_book(["walk3d"], catalog), catalog, active=False)
    h = Harness(world, [("sequencer", walk)])
    pelvis = world.body_id("Pelvis")
    for k in range(int(8.0 / 0.005)):
        if k == 100:
            walk.on_command({"op": "select", "name": "walk3d", "source": "director"}, h.controllers[0][2])
        h.tick()
    assert world.measurements()["falls"] == 0
    assert float(world.data.xpos[pelvis, 0]) > 2.0          # past the hoop's line (x 1.30)


# -- the director's attract logic, in process ------------------------------------------------------------

def _director(**kw) -> tuple[Director, Outbox]:
    from gambol.sim.world import World

    w = World("dunk", "humanoid", initial_pose="Stand", settle=0.0)
    d = Director(scene="dunk", reactive=("fall",), reactive_selected="fall", attract=True, **kw)
    d.prepare()
    out = Outbox("director")
    st = w.state()
    d.start(st, out)
    return d, out


def _state_at(d: Director, t: float) -> dict:
    st = dict(d.state)
    st["time"], st["tick"] = t, int(round(t / 0.005))
    return st


def test_any_user_action_ends_attract_mode_at_once_and_it_resumes_after_idle() -> None:
    d, out = _director(attract_idle=5.0)
    t = 0.0
    while t < 8.0:  # through the punch and the kick into the walk
        t += 0.005
        d.step(_state_at(d, t), out)
    assert d.attract.step == "walk" and d.attract.on
    out.take()
    d.on_action({"name": "select_pose", "value": 1.0, "args": {"pose": "Punch"}, "source": "input"}, out)
    sent = out.take()
    commands = [(f["target"], f["op"], f.get("name")) for topic, _k, f in sent if topic == "commands"]
    events = [f["data"] for topic, _k, f in sent if topic == "events"]
    # the walk stops, the pose the user asked for is sent, in the same tick
    assert ("sequencer", "deactivate", "walk3d") in commands
    assert any(f.get("pose") == "Punch" for topic, _k, f in sent if topic == "targets")
    assert events[0]["what"] == "attract_off" and events[0]["by"] == "input" and events[0]["step"] == "walk"
    assert not d.attract.on
    # the user does nothing for attract_idle s: the tour starts again (from a reset)
    t0 = t
    while t < t0 + 4.9:
        t += 0.005
        d.step(_state_at(d, t), out)
    assert not d.attract.on
    while t < t0 + 5.1:
        t += 0.005
        d.step(_state_at(d, t), out)
    assert d.attract.on and d.attract.loops == 1


def test_attract_plan_rejects_unknown_keys_and_steps() -> None:
    with pytest.raises(ValueError, match="unknown key"):
        AttractPlan.from_params({"wlak": 3})
    with pytest.raises(ValueError, match="unknown step"):
        AttractPlan.from_params({"order": ["walk", "moonwalk"]})
    plan = AttractPlan.from_params({"order": ["walk", "dunk"], "walk": 2})
    assert plan.order == ("walk", "dunk") and plan.walk == 2
    assert set(STEPS) >= set(plan.order)


def test_attract_is_off_in_autonomous_mode_and_when_not_asked() -> None:
    d, _ = _director(mode="autonomous", autonomous={"script": "JumpToDunk"})
    assert not d.attract.on
    from gambol.sim.world import World

    w = World("dunk", "humanoid", initial_pose="Stand", settle=0.0)
    plain = Director(scene="dunk")
    plain.prepare()
    o = Outbox("director")
    plain.start(w.state(), o)
    for k in range(400):
        plain.step(_state_at(plain, 0.005 * (k + 1)), o)
    assert not [f for topic, _k, f in o.take() if topic == "events" and f["data"].get("what") == "attract"]
    assert np.isfinite(plain.time)


def test_the_tour_runs_in_realtime_too(launch) -> None:
    run = launch("play", "--headless", "--duration", "9", env=NO_DISPLAY)
    assert run.wait(180) == 0, run.output(tail=True)
    rep = run.report()
    steps = _attract_steps(rep)
    # the lockstep schedule in simulated time (punch 0.5 s, kick 3.0 s, walk 7.7 s), counted from the first
    # state the director saw (realtime: a tick or two after the sim's first; a state it missed delays a step
    # to the next one it sees, 5 ms each)
    assert [s for _t, s in steps] == ["punch", "kick", "walk"], steps
    t = [t for t, _s in steps]
    assert 0.5 <= t[0] < 0.6 and t[1] - t[0] == pytest.approx(2.5, abs=0.03), t
    assert t[2] - t[1] == pytest.approx(4.7, abs=0.03), t
    assert not [e for e in rep["events"] if e["kind"] == "error" and e["source"] in ("director", "sequencer")]
    assert rep["node_reports"]["director"]["attract"]["on"] is True
