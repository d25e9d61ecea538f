"""The script host in-process (Harness: the lockstep graph without sockets): IK accuracy in the live
simulation, controller selection by command and action, composition of several controllers, step rate,
expiry, and load errors."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gambol.scripting import ControllerSpec, ModelMirror, ScriptError, ScriptHost, resolve_script
from gambol.sim.harness import Harness
from gambol.sim.world import World

MIRRORS: dict[str, ModelMirror] = {}


def mirror(scene: str = "flat") -> ModelMirror:
    if scene not in MIRRORS:
        MIRRORS[scene] = ModelMirror(scene, "humanoid")
    return MIRRORS[scene]


def script(tmp_path: Path, name: str, source: str) -> Path:
    f = tmp_path / f"{name}.py"
    f.write_text(textwrap.dedent(source))
    return f


def run(specs, seconds: float, scene: str = "flat", library=(), **options) -> tuple[Harness, ScriptHost, World]:
    options.setdefault("reload_check_s", 0)
    host = ScriptHost(mirror(scene), specs, library=list(library), **options)
    world = World(scene, "humanoid")
    h = Harness(world, [("scripts", host)])
    h.run(seconds)
    return h, host, world


def kinds(h: Harness, kind: str) -> list[dict]:
    """Events of a kind; for `error`, overruns are left out (they depend on the machine's load)."""
    return [e for e in h.events if e["kind"] == kind and not (kind == "error" and e.get("what") == "overrun")]


IK = '''
import numpy as np

class Reach:
    target = [0.35, -0.25, 1.25]
    effector = "RightHand"
    gravity = True

    def step(self):
        if getTime() >= 0.2:
            self.solved = skeleton.setIKTarget(self.target, effector=self.effector, gravity=self.gravity)
        if getTime() >= 1.45 and not getattr(self, "told", False):
            self.told = True
            emitEvent("ik", solved=float(self.solved), live=skeleton.getIKError(self.effector),
                      elbow=skeleton.getJointAngle("right_elbow", degrees=True))
'''


@pytest.mark.parametrize("target", [[0.35, -0.25, 1.25], [0.25, -0.45, 0.95], [0.10, -0.30, 1.80]])
def test_ik_reaches_a_reachable_target_within_2_cm_in_the_live_sim(tmp_path, target):
    f = script(tmp_path, "reach", IK)
    h, _host, world = run([ControllerSpec(f, "Reach", params={"target": target})], 1.5)
    ev = kinds(h, "ik")[0]
    hand = world.site_position("right_hand_site")
    measured = float(np.linalg.norm(hand - np.array(target)))     # straight from the simulation's MjData
    assert measured < 0.02, (target, measured)
    assert abs(measured - ev["live"]) < 0.005                   # getIKError reports what the sim shows
    assert not kinds(h, "fall") and not kinds(h, "error")


def test_gravity_feed_forward_takes_out_the_sag(tmp_path):
    f = script(tmp_path, "reach", IK)
    errors = {}
    for gravity in (True, False):
        _h, _host, world = run([ControllerSpec(f, "Reach", params={"gravity": gravity})], 1.5)
        errors[gravity] = float(np.linalg.norm(world.site_position("right_hand_site") - np.array([0.35, -0.25, 1.25])))
    # measured: ~1 mm with the feed-forward, ~16 mm without (the arm sags under PD alone)
    assert errors[True] < 0.005 and errors[False] > 5 * errors[True], errors


def test_ik_for_an_unreachable_target_ends_stretched_toward_it_without_blowing_up(tmp_path):
    f = script(tmp_path, "reach", IK)
    far = [1.5, -0.3, 1.4]
    h, _host, world = run([ControllerSpec(f, "Reach", params={"target": far})], 1.5)
    ev = kinds(h, "ik")[0]
    assert ev["solved"] > 0.5                                  # it says the target is out of reach
    assert ev["elbow"] < 15.0                                  # the arm is (nearly) straight
    shoulder = world.body_position("RightArm")
    hand = world.site_position("right_hand_site")
    to_target = (np.array(far) - shoulder) / np.linalg.norm(np.array(far) - shoulder)
    along = (hand - shoulder) / np.linalg.norm(hand - shoulder)
    assert float(to_target @ along) > 0.95                     # pointing at it
    assert not world.halted and world.measurements()["instabilities"] == 0
    assert np.all(np.isfinite(world.data.qvel)) and float(np.abs(world.data.qvel).max()) < 5.0


SELECTABLE = '''
class Waver:
    def start(self):
        emitEvent("waver_start")
        skeleton.setJointAngle("left_shoulder_x", 1.2)

    def step(self):
        emitEvent("waver_step")


class Nodder:
    def start(self):
        emitEvent("nodder_start")
        skeleton.setJointAngle("neck_y", 0.3)

    def step(self):
        emitEvent("nodder_step")
'''


def test_select_by_command_and_by_action_and_deactivate(tmp_path):
    f = script(tmp_path, "sel", SELECTABLE)
    host = ScriptHost(mirror(), [ControllerSpec(f, "Waver")], library=[ControllerSpec(f, "Nodder")], reload_check_s=0)
    world = World("flat", "humanoid")
    h = Harness(world, [("scripts", host)])
    h.run(0.2)
    out = h.controllers[0][2]
    # the director's ControllerCommand: Nodder replaces Waver on the character
    host.on_command({"target": "scripts", "op": "select", "name": "Nodder", "args": {}, "source": "director"}, out)
    h.run(0.2)
    running = {s.name: s.status for s in host.slots}
    assert running == {"Waver": "stopped", "Nodder": "running"}
    # the pad's action select_script {controller: Waver}
    host.on_command({"name": "select_script", "value": 1.0, "args": {"controller": "Waver"}}, out)
    h.run(0.2)
    assert {s.name: s.status for s in host.slots} == {"Waver": "running", "Nodder": "stopped"}
    host.on_command({"target": "scripts", "op": "toggle", "name": "Waver", "args": {}}, out)
    h.run(0.4)
    assert {s.name: s.status for s in host.slots}["Waver"] == "stopped"
    host.on_command({"target": "scripts", "op": "select", "name": "NoSuchController", "args": {}}, out)
    h.run(0.05)
    starts = [e["kind"] for e in h.events if e["kind"] in ("waver_start", "nodder_start")]
    assert starts == ["waver_start", "nodder_start", "waver_start"]     # start() once per application
    assert any("NoSuchController" in e.get("message", "") for e in kinds(h, "error"))
    # nothing drives the joints any more: the script layer was released in the simulation
    assert world.layer_stack.live[world.layers.index("script")].sum() == 0


def test_two_controllers_share_a_character_and_the_newer_wins_shared_joints(tmp_path):
    src = '''
    class A:
        def step(self):
            skeleton.setJointAngles({"neck_y": 0.4, "left_elbow": 0.5})

    class B:
        def step(self):
            skeleton.setJointAngles({"neck_y": -0.3})
    '''
    f = script(tmp_path, "ab", src)
    _h, _host, world = run([ControllerSpec(f, "A"), ControllerSpec(f, "B")], 1.0)
    q = world.joint_angles(["neck_y", "left_elbow"])
    assert abs(q["neck_y"] - (-0.3)) < 0.05 and abs(q["left_elbow"] - 0.5) < 0.05


def test_step_rate_and_expiry(tmp_path):
    src = '''
    class Counter:
        def step(self):
            skeleton.setJointAngle("neck_y", 0.4)
            emitEvent("counted")
    '''
    f = script(tmp_path, "count", src)
    h, host, world = run([ControllerSpec(f, "Counter")], 1.0, rate=20.0)
    assert 19 <= len(kinds(h, "counted")) <= 21                       # 20 Hz of simulated time
    assert abs(world.joint_angles(["neck_y"])["neck_y"] - 0.4) < 0.05
    # the host stops (no more renewals): its targets lapse after `expiry` and the joint goes back
    h.controllers.clear()
    h.run(0.2)
    assert world.layer_stack.live[world.layers.index("script")].sum() > 0    # still within expiry (0.3 s)
    h.run(0.3)
    assert world.layer_stack.live[world.layers.index("script")].sum() == 0
    assert any(e["kind"] == "layer" and e.get("state") == "lapsed" for e in h.events)


def test_a_broken_script_at_start_is_reported_and_loaded_once_fixed(tmp_path):
    f = script(tmp_path, "late", "class Late:\n    def step(self)\n        pass\n")
    clock = [0.0]
    host = ScriptHost(mirror(), [ControllerSpec(f, "Late")], reload_check_s=0.1, clock=lambda: clock[0])
    world = World("flat", "humanoid")
    h = Harness(world, [("scripts", host)])
    h.run(0.05)
    err = kinds(h, "error")[0]
    assert err["where"] == f"{f.resolve()}:2" and "SyntaxError" in err["message"]
    f.write_text("class Late:\n    def step(self):\n        emitEvent('late_step')\n")
    clock[0] = 1.0
    h.run(0.05)
    assert kinds(h, "late_step") and host.slots[0].status == "running"


def test_script_errors_name_file_and_line(tmp_path):
    with pytest.raises(ScriptError, match="not found"):
        resolve_script("no_such_controller.py", [tmp_path])
    f = script(tmp_path, "two", "class A:\n    def step(self): pass\nclass B:\n    def step(self): pass\n")
    h, host, _world = run([ControllerSpec(f, None)], 0.02)
    err = kinds(h, "error")[0]
    assert err["where"] == f"{f.resolve()}:1" and "A, B" in err["message"]
    bad_call = script(tmp_path, "badcall", "class C:\n    def step(self):\n        skeleton.setTargetPose('Nope')\n")
    h, host, _world = run([ControllerSpec(bad_call, "C")], 0.02)
    err = kinds(h, "error")[0]
    assert err["where"] == f"{bad_call.resolve()}:3" and "unknown pose 'Nope'" in err["message"]
    assert host.slots[0].status == "error"


def test_the_node_refuses_a_missing_controller_file_naming_the_param(tmp_path):
    from nodes.scripts import ScriptsNode

    node = ScriptsNode({"id": "scripts", "run_dir": str(tmp_path),
                        "params": {"controllers": [{"file": "nope.py"}], "scene": "flat"}})
    with pytest.raises(ValueError, match=r"param 'controllers'\[0\].*nope.py.*not found"):
        node.configure()
    node = ScriptsNode({"id": "scripts", "run_dir": str(tmp_path),
                        "params": {"controllers": [{"file": "dunk.py", "clas": "X"}], "scene": "flat"}})
    with pytest.raises(ValueError, match="unknown key 'clas'"):
        node.configure()


def test_actions_reach_scripts(tmp_path):
    src = '''
    class Pad:
        def step(self):
            if wasActionPressed("jump"):
                emitEvent("jumped", value=getAction("jump"), n=len(getActions()))
    '''
    f = script(tmp_path, "pad", src)
    host = ScriptHost(mirror(), [ControllerSpec(f, "Pad")], reload_check_s=0)
    h = Harness(World("flat", "humanoid"), [("scripts", host)])
    h.run(0.05)
    host.on_command({"name": "jump", "value": 1.0, "args": {}}, h.controllers[0][2])
    h.run(0.05)
    jumped = kinds(h, "jumped")
    assert len(jumped) == 1 and jumped[0]["value"] == 1.0 and jumped[0]["n"] == 1
    assert math.isclose(jumped[0]["t"], 0.05, abs_tol=0.011)


def test_a_script_raising_in_start_is_stopped_and_the_others_go_on(tmp_path):
    src = """
class Bad:
    def start(self):
        skeleton.setJointAngle("neck_y", 0.5)
        raise KeyError("no start for you")

    def step(self):
        emitEvent("bad_step")


class Good:
    def step(self):
        emitEvent("good_step")
"""
    f = tmp_path / "bad.py"
    f.write_text(src)
    h, host, world = run([ControllerSpec(f, "Bad"), ControllerSpec(f, "Good")], 0.5)
    err = kinds(h, "error")[0]
    assert err["phase"] == "start" and err["where"] == f"{f.resolve()}:5" and "KeyError" in err["message"]
    assert not kinds(h, "bad_step") and len(kinds(h, "good_step")) == 50
    assert {s.name: s.status for s in host.slots} == {"Bad": "error", "Good": "running"}
    assert world.layer_stack.live[world.layers.index("script")].sum() == 0     # its neck target released


STALL = '''
import threading

class Stall:
    slow = threading.Event()   # never set: waiting on it for 0.4 s is a step four times its 100 ms budget
    gate = threading.Event()   # set by the test: the hang at 0.3 s lasts until then

    def step(self):
        t = getTime()
        if 0.095 < t < 0.105:
            self.slow.wait(0.4)
        if t >= 0.3 and not getattr(self, "hung", False):
            self.hung = True
            self.gate.wait()
'''


def test_off_lockstep_a_hang_is_reported_even_right_after_a_slow_step(tmp_path):
    """Overrun reports are limited to one a simulated second per kind, so a script a little over its budget every
    tick does not flood the report; but a call still running whose report fell inside that second (here a hang
    0.2 s after a slow step) is reported on the first tick after it, while it still runs, not lost."""
    f = script(tmp_path, "stall", STALL)
    host = ScriptHost(mirror(), [ControllerSpec(f, "Stall")], reload_check_s=0, synchronous=False,
                      step_budget_ms=100.0)  # ordinary steps stay far under it, even on a loaded machine
    h = Harness(World("flat", "humanoid"), [("scripts", host)])
    slot = host.slots[0]
    try:
        h.run(0.115)                 # the slow step at 0.1 s overran its budget: reported at once
        assert slot.future is not None
        slot.future.result()         # its 0.4 s are over
        h.run(0.25)                  # the hang began at 0.3 s, inside the slow step's second
        assert slot.busy
        stuck = [e for e in h.events if e.get("what") == "overrun" and e.get("still_running")]
        assert [e["t"] for e in stuck] == [pytest.approx(0.1)], stuck
        h.run(0.9)                   # up to 1.265 s: a second after the slow step's report, the hang's
        assert slot.busy
        stuck = [e for e in h.events if e.get("what") == "overrun" and e.get("still_running")]
        assert [round(e["t"], 2) for e in stuck] == [0.1, 1.1], stuck
        assert stuck[1]["kind"] == "error" and stuck[1]["controller"] == "Stall"
        assert stuck[1]["ms"] >= stuck[0]["ms"]   # how long it had been running when it was reported
        assert slot.stats.skipped > 50            # the ticks it was busy for, the character going on
    finally:
        slot.instance.gate.set()
    slot.future.result()
    h.run(0.1)
    stuck = [e for e in h.events if e.get("what") == "overrun"]
    assert len(stuck) == 2, stuck    # the hang's end is not reported again
