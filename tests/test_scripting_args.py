"""The script API's arguments as a careless animator (or an attacker) gets them wrong: names that are no strings
(getPosition(None) used to crash the scripts host: mujoco's name lookup segfaults on None), misspelt names (a
did-you-mean), numbers that are strings, NaN, inf, 1e300 or negative blends, event data a message cannot carry,
API calls while the script loads, controller classes the host cannot call, script files that are no scripts.
Each is a ScriptAPIError (or a load error) at the script's file:line, the script faults alone, nothing bad
reaches the sim; a target outside a joint's range is still held at the limit, now with a warning."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from gambol.scripting import ControllerSpec, ModelMirror, ScriptHost
from gambol.sim.harness import Harness
from gambol.sim.world import World

MIRRORS: dict[str, ModelMirror] = {}

TICKER = '''
class Ticker:
    def step(self):
        emitEvent("tick")
'''


def mirror() -> ModelMirror:
    if "dunk" not in MIRRORS:
        MIRRORS["dunk"] = ModelMirror("dunk", "humanoid")
    return MIRRORS["dunk"]


def one_call(d: Path, code: str) -> Path:
    """A script whose step() makes the call once (at its line 5), then says it is alive."""
    body = textwrap.indent(textwrap.dedent(code).strip(), " " * 12)
    f = d / "p.py"
    f.write_text("class P:\n    def step(self):\n        if not getattr(self, 'done', False):\n"
                 f"            self.done = True\n{body}\n        emitEvent('alive')\n")
    return f


def run(d: Path, f: Path, seconds: float = 0.05, graph_nodes: set[str] | None = None) -> tuple[Harness, ScriptHost]:
    t = d / "ticker.py"
    t.write_text(TICKER)
    host = ScriptHost(mirror(), [ControllerSpec(f, "P"), ControllerSpec(t, "Ticker")], reload_check_s=0,
                      step_budget_ms=0, graph_nodes=graph_nodes)
    h = Harness(World("dunk", "humanoid"), [("scripts", host)])
    h.run(seconds)
    return h, host


def faults(h: Harness) -> list[dict]:
    return [e for e in h.events if e["kind"] == "error" and e.get("controller") == "P"]


def assert_faulted_alone(h: Harness, host: ScriptHost, f: Path, line: int, text: str) -> dict:
    [err] = faults(h)
    assert err["file"] == str(f.resolve()) and err["line"] == line, err
    assert text in err["message"], err["message"]
    assert "\n" not in err["message"], err["message"]
    assert {s.name: s.status for s in host.slots} == {"P": "error", "Ticker": "running"}
    assert sum(e["kind"] == "tick" for e in h.events) >= 5      # the other script went on
    assert h.rejected == [], h.rejected[:3]                      # nothing bad reached the sim
    return err


NOT_STRINGS = [
    ("getPosition(None)", "getPosition: expected a body or site name (a string), got None"),
    ("getVelocity(None)", "getVelocity: expected a body or site name"),
    ('getDistance("Ball", None)', "getDistance: expected a body or site name"),
    ("skeleton.getLinkPosition(None)", "getLinkPosition: expected a body or site name"),
    ("getPosition(skeleton)", "getPosition: expected a body or site name (a string), got <skeleton humanoid>"),
    ('getPosition(["Rim"])', "got ['Rim'] (list)"),
    ("skeleton.setTargetPose(3)", "setTargetPose: expected a pose name (a string), got 3 (int)"),
    ('skeleton.setTargetPose(["Stand"])', "setTargetPose: expected a pose name"),
    ('skeleton.setJointAngle(["left_elbow"], 0.3)', "setJointAngle: expected a joint name"),
    ("skeleton.getJointAngle(None)", "getJointAngle: expected a joint name"),
    ('skeleton.setIKTarget([0.3, 0, 1], effector=3)', "setIKTarget effector: expected an effector name"),
    ("isPresent(['Ball'])", "isPresent: expected a body name"),
    ("getAction(3)", "getAction: expected an action name"),
    ("emitEvent(None)", "emitEvent: expected an event kind"),
    ("selectController(3)", "selectController: expected a controller name"),
    ("skeleton.releaseJoints(3)", "releaseJoints: expected a joint name, a glob pattern"),
    ("skeleton.setGain(5, ks=10)", "setGain: expected a joint name, a glob pattern"),
]


@pytest.mark.parametrize("code,text", NOT_STRINGS, ids=[c for c, _ in NOT_STRINGS])
def test_a_name_that_is_no_string_is_an_error_at_the_call(tmp_path, code, text):
    f = one_call(tmp_path, code)
    h, host = run(tmp_path, f)
    assert_faulted_alone(h, host, f, 5, text)


MISSPELT = [
    ('skeleton.setTargetPose("Crouhc")', "unknown pose 'Crouhc' (did you mean 'Crouch'"),
    ('skeleton.setTargetPose("stand")', "(did you mean 'Stand'?)"),
    ('skeleton.getPoseAngles("Crouhc")', "(did you mean 'Crouch'"),
    ('skeleton.setJointAngle("left_elbw", 0.3)',
     "setJointAngle: unknown joint 'left_elbw' (did you mean 'left_elbow'"),
    ('skeleton.setGain("left_elbw", ks=10)', "(did you mean 'left_elbow'"),
    ('getPosition("Rimm")', "getPosition: unknown body or site 'Rimm' (did you mean 'Rim'?)"),
    ('getDistance("Rim", "Bal")', "getDistance: unknown body or site 'Bal' (did you mean 'Ball'?)"),
    ('isColliding("Bal", "Rim")', "isColliding: unknown body or geom 'Bal' (did you mean 'Ball'?)"),
    ('skeleton.attachLink("RightAmr", "Ball")', "(did you mean 'RightArm'"),
    ('skeleton.attachLink("RightArm", "Bal")', "'Bal' cannot be attached to 'RightArm' (did you mean 'Ball'?)"),
    ('skeleton.isLinkAttached("RightArm", "Bal")', "isLinkAttached: 'Bal' cannot be attached"),
    ('skeleton.setIKTarget([0.3, 0, 1], effector="RightHnad")',
     "unknown effector 'RightHnad' (did you mean 'RightHand'"),
    ('skeleton.getIKError("RightHnad")', "getIKError: unknown effector 'RightHnad'"),
    ('skeleton.isImpacted(by="Bal")', "isImpacted by: unknown body or geom 'Bal' (did you mean 'Ball'?)"),
    ('push("Pelvsi", [10, 0, 0])', "push: unknown body 'Pelvsi' (did you mean 'Pelvis'?)"),
    ('cutForces("Pelvsi", 0.3)', "cutForces: unknown body 'Pelvsi'"),
    ('skeleton.setTargetPose("Crouch", blnd=0.2)', "setTargetPose(name, blend=None, gain=None): got an unexpected "
                                                   "keyword argument 'blnd'"),
    ("getTime(3)", "getTime(): too many positional arguments"),
]


@pytest.mark.parametrize("code,text", MISSPELT, ids=[c for c, _ in MISSPELT])
def test_a_misspelt_name_is_an_error_with_the_closest_names(tmp_path, code, text):
    f = one_call(tmp_path, code)
    h, host = run(tmp_path, f)
    assert_faulted_alone(h, host, f, 5, text)


BAD_VALUES = [
    ('skeleton.setTargetPose("Crouch", blend=-1)', "setTargetPose blend: expected a finite number in [0, 60] s"),
    ('skeleton.setTargetPose("Crouch", blend=float("nan"))', "got nan"),
    ('skeleton.setTargetPose("Crouch", blend=float("inf"))', "got inf"),
    ('skeleton.setTargetPose("Crouch", blend="fast")', "setTargetPose blend: expected a number, got 'fast' (str)"),
    ('skeleton.setTargetPose("Crouch", gain=1e300)', "setTargetPose gain: expected a finite number in [0, 100]"),
    ('skeleton.setJointAngle("left_elbow", "90")', "the angle for 'left_elbow' must be a number, got '90' (str)"),
    ('skeleton.setJointAngle("left_elbow", 0.3, blend=-2)', "setJointAngle blend"),
    ('skeleton.setJointAngles({"left_elbow": True})', "must be a number, got True (bool)"),
    ('skeleton.setJointOffsets({"left_elbow": "x"})', "the offset for 'left_elbow' must be a number"),
    ('skeleton.setGain("left_*", ks=1e300)', "setGain ks: expected a finite number in [0, 100000] N m/rad"),
    ("skeleton.setPoseGain(None)", "setPoseGain: expected a number, got None"),
    ("skeleton.setIKTarget([1e300, 0, 1])", "setIKTarget position: [1e+300, 0, 1] is beyond 1e+06"),
    ("skeleton.setIKTarget([0.3, 0, 1], chain=[])", "setIKTarget: chain must be a non-empty list"),
    ('skeleton.setIKTarget([0.3, 0, 1], blend=float("nan"))', "setIKTarget blend"),
    ('skeleton.impactedBy("x")', "impactedBy min_force: expected a number"),
    ('getNearbyObjects(float("nan"))', "getNearbyObjects radius: expected a finite number >= 0 m, got nan"),
    ('setGravity("half")', "setGravity: expected a number, got 'half'"),
    ('setPlanar("no")', "setPlanar: on must be True or False, got 'no'"),
    ('push("Pelvis", [10, 0, 0], duration=-1)', "push duration: expected a number in (0, 60] s, got -1.0"),
    ('push("Pelvis", [1e5, 0, 0])', "more than 10000 N"),
    ('scaleMass("Ball", float("nan"))', "scaleMass scale: expected a finite number, got nan"),
]


@pytest.mark.parametrize("code,text", BAD_VALUES, ids=[c for c, _ in BAD_VALUES])
def test_a_bad_number_is_an_error_at_the_call(tmp_path, code, text):
    f = one_call(tmp_path, code)
    h, host = run(tmp_path, f)
    assert_faulted_alone(h, host, f, 5, text)


EVENT_DATA = [
    ('emitEvent("k", o=object())', "emitEvent: o is a object", 5),
    ('emitEvent("k", s={1, 2})', "emitEvent: s is a set", 5),
    ('emitEvent("k", n=10**30)', "does not fit in 64 bits", 5),
    ('emitEvent("k", who=skeleton)', "who is a Skeleton", 5),
    ('d = {}\nd["me"] = d\nemitEvent("k", d=d)', "nested more than 32 levels deep", 7),
    ('emitEvent("k", s="x" * 10_000_000)', "more than topic 'events' carries", 5),
    ('for i in range(5000):\n    emitEvent("k", i=i)',
     "more than 1000 messages on topic 'events' in one step() call", 6),
    ('emitEvent("k", controller="Ticker")', "'controller' is set by the host (to 'P')", 5),
    ('emitEvent("controller", what="failed")', "kind 'controller' is the host's own", 5),
    ('physics("gravity", scale=0.5, o=object())', "physics: o is a object", 5),
]


@pytest.mark.parametrize("code,text,line", EVENT_DATA, ids=[c for c, _, _ in EVENT_DATA])
def test_event_data_a_message_cannot_carry_is_an_error_at_the_call(tmp_path, code, text, line):
    """(In the graph such an event used to fail the scripts node's whole tick: `can not serialize 'object'`, the
    node failed at the end, no script named; a 10 MB event or 5000 of them were dropped by the bus unsaid; a
    script could forge another controller's failure.)"""
    f = one_call(tmp_path, code)
    h, host = run(tmp_path, f)
    assert_faulted_alone(h, host, f, line, text)
    assert not [e for e in h.events if e["kind"] in ("k", "controller") and e.get("source") == "scripts"
                and e.get("what") == "failed" and e.get("controller") == "Ticker"]


def test_numpy_and_plain_event_data_is_still_carried(tmp_path):
    import numpy as np  # noqa: F401 - used by the script

    f = one_call(tmp_path, 'import numpy as np\nemitEvent("k", arr=np.arange(3), f=np.float32(1.5), b=True, '
                           'n=None, nested={"a": [1, (2, 3)]}, v=float("nan"))')
    h, host = run(tmp_path, f)
    assert faults(h) == []
    [ev] = [e for e in h.events if e["kind"] == "k"]
    assert ev["arr"] == [0, 1, 2] and ev["f"] == 1.5 and ev["b"] is True and ev["n"] is None
    assert ev["nested"] == {"a": [1, [2, 3]]} and ev["controller"] == "P"


def test_an_out_of_range_angle_is_held_at_the_limit_and_said_once(tmp_path):
    """Degrees given as radians: 90 'rad' for the elbow is held at its limit, as before (the sim takes it), with
    one warning (naming the line and the degrees=True hint), not one a tick."""
    f = one_call(tmp_path, 'skeleton.setJointAngle("left_elbow", 90)\nskeleton.setJointAngle("left_elbow", 91)')
    h, host = run(tmp_path, f)
    assert faults(h) == []
    [warn] = [e for e in h.events if e["kind"] == "warning"]
    assert "90 rad for 'left_elbow' is outside its range [0, 2.618] rad: held at the limit" in warn["message"]
    assert "degrees=True" in warn["message"] and warn["where"] == f"{f.resolve()}:5", warn
    slot = host.slots[0]
    i = mirror().joint_index["left_elbow"]
    assert slot.ctx.book.goal[i] == mirror().hi[i]


def test_gains_that_multiply_past_the_sims_bound_are_held_at_it(tmp_path):
    f = one_call(tmp_path, 'skeleton.setTargetPose("Crouch")\nskeleton.setGain("left_*", ks=1e5)\n'
                           "skeleton.setPoseGain(50)")
    h, host = run(tmp_path, f)
    assert faults(h) == [] and h.rejected == [], h.rejected[:2]
    [rep] = [e for e in h.events if e["kind"] == "error" and e.get("what") == "target_bounds"]
    assert "left_elbow" in rep["joints"] and rep["controllers"] == ["P"] and "gains of" in rep["message"]


def load_error(tmp_path: Path, name: str, source: str | bytes) -> tuple[dict, Path]:
    f = tmp_path / f"{name}.py"
    f.write_bytes(source if isinstance(source, bytes) else textwrap.dedent(source).encode())
    host = ScriptHost(mirror(), [ControllerSpec(f)], reload_check_s=0)
    h = Harness(World("dunk", "humanoid"), [("scripts", host)])
    h.run(0.02)
    [err] = [e for e in h.events if e["kind"] == "error"]
    assert err["phase"] == "load" and host.slots[0].status == "error", err
    assert any(e["kind"] == "controller" and e.get("what") == "failed" for e in h.events)
    return err, f


@pytest.mark.parametrize("source,line,text", [
    ("p = getPosition('Ball')\nclass P:\n    def step(self):\n        pass\n", 1,
     "getPosition: called while the script loads (at module level or in __init__)"),
    ("skeleton.setTargetPose('Crouch')\nclass P:\n    def step(self):\n        pass\n", 1, "setTargetPose: called"),
    ("class P:\n    def __init__(self):\n        self.t = getTime()\n    def step(self):\n        pass\n", 3,
     "getTime: called while the script loads"),
])
def test_api_calls_while_the_script_loads_are_refused(tmp_path, source, line, text):
    err, f = load_error(tmp_path, "early", source)
    assert err["line"] == line and text in err["message"], err


def test_static_facts_may_be_read_at_module_level(tmp_path):
    f = tmp_path / "facts.py"
    f.write_text("POSES = skeleton.getPoseNames()\nJOINTS = skeleton.joints\n"
                 "CROUCH = skeleton.getPoseAngles('Crouch')\nclass P:\n    def step(self):\n"
                 "        emitEvent('facts', n=len(POSES), j=len(JOINTS))\n")
    host = ScriptHost(mirror(), [ControllerSpec(f)], reload_check_s=0)
    h = Harness(World("dunk", "humanoid"), [("scripts", host)])
    h.run(0.02)
    assert [e for e in h.events if e["kind"] == "error"] == []
    assert any(e["kind"] == "facts" and e["j"] == len(mirror().joint_names) for e in h.events)


@pytest.mark.parametrize("source,line,text", [
    ("class P:\n    def step(self, extra):\n        pass\n", 2,
     "P.step() takes arguments (self, extra), but the host calls it with none"),
    ("class P:\n    def __init__(self, x):\n        pass\n    def step(self):\n        pass\n", 2,
     "P.__init__ takes arguments (self, x)"),
    ("class P:\n    def start(self, x):\n        pass\n    def step(self):\n        pass\n", 2, "P.start() takes"),
    ("class P:\n    start = 5\n    def step(self):\n        pass\n", 1, "P.start is a int, not a method"),
    ("class P:\n    def step(self):\n        yield 1\n", 2, "P.step() is a generator"),
    ("class P:\n    async def step(self):\n        pass\n", 2, "P.step() is async"),
    ("class P:\n    def start(self):\n        pass\n", 1,
     "no controller class in the script (a class with a step() method); classes without step(): P"),
    ("", 1, "no controller class in the script"),
])
def test_a_controller_class_the_host_cannot_call_is_a_load_error_at_its_line(tmp_path, source, line, text):
    err, f = load_error(tmp_path, "shape", source)
    assert err["line"] == line and err["file"] == str(f.resolve()) and text in err["message"], err


def test_a_static_step_still_runs(tmp_path):
    f = tmp_path / "static.py"
    f.write_text("class P:\n    @staticmethod\n    def step():\n        emitEvent('alive')\n")
    host = ScriptHost(mirror(), [ControllerSpec(f)], reload_check_s=0)
    h = Harness(World("dunk", "humanoid"), [("scripts", host)])
    h.run(0.02)
    assert any(e["kind"] == "alive" for e in h.events) and not [e for e in h.events if e["kind"] == "error"]


@pytest.mark.parametrize("source,text", [
    (b"class P:\n    def step(self):\n        pass\n# \xff\n", "not a Python text file (byte 0xff is not UTF-8)"),
    (b"\x00" * 64, "SyntaxError: source code string cannot contain null bytes"),
    (b"#" * (5 * 1024 * 1024), "5242880 bytes, more than a controller script may hold (4 MiB)"),
], ids=["binary", "null_bytes", "five_mb"])
def test_a_file_that_is_no_script_is_a_load_error(tmp_path, source, text):
    err, f = load_error(tmp_path, "bad", source)
    assert text in err["message"], err


def test_a_folder_is_a_load_error(tmp_path):
    d = tmp_path / "folder.py"
    d.mkdir()
    host = ScriptHost(mirror(), [ControllerSpec(d)], reload_check_s=0)
    assert "a folder, not a controller script file" in host.load_errors[0]


LAUNCH = """
name: args
duration: 1
nodes:
  - id: sim
    node: sim
    params: {{scene: dunk, initial_pose: Stand}}
  - id: scripts
    node: scripts
    params:
      controllers:
{controllers}
      reload_check_s: 0
"""


def test_in_the_graph_bad_arguments_fault_their_script_and_the_host_lives(launch, tmp_path):
    """getPosition(None) used to end the scripts node with a segfault (every controller with it); an event with an
    object in it failed the node's tick and the node, naming no script."""
    scripts = {"nonename": ("NoneName", "getPosition(None)"), "objevent": ("ObjEvent", 'emitEvent("k", o=object())')}
    lines = []
    for stem, (cls, call) in scripts.items():
        f = tmp_path / f"{stem}.py"
        f.write_text(f"class {cls}:\n    def step(self):\n        if getTime() >= 0.1:\n            {call}\n")
        lines.append(f"        - {{file: {f}, class: {cls}}}")
    t = tmp_path / "ticker.py"
    t.write_text(TICKER)
    lines.append(f"        - {{file: {t}, class: Ticker}}")
    graph = tmp_path / "args.yaml"
    graph.write_text(LAUNCH.format(controllers="\n".join(lines)))
    run = launch(str(graph), "--headless", "--lockstep", "--duration", "1", env={"GAMBOL_DEBUG": ""})
    assert run.wait(120) == 1, run.output()
    report, out = run.report(), run.output()
    assert report["nodes"]["scripts"]["exit_code"] == 0, (report["nodes"], out[-3000:])
    assert sorted(c["controller"] for c in report["failed_controllers"]) == ["NoneName", "ObjEvent"]
    assert "Traceback" not in out, out[-3000:]
    assert f"{(tmp_path / 'nonename.py').resolve()}:4" in out and f"{(tmp_path / 'objevent.py').resolve()}:4" in out
    ticks = [e["t"] for e in report["events"] if e["kind"] == "tick"]
    assert len(ticks) >= 99 and max(ticks) > 0.9        # the other script lost no tick


# -- commands to a node the graph does not have (playSequence with no sequencer was published to no one) -------
@pytest.mark.parametrize("call,text", [
    ('playSequence("Walk")', "playSequence target: unknown node 'sequencer'; the graph's nodes: scripts, sim"),
    ('stopSequence()', "stopSequence target: unknown node 'sequencer'"),
    ('sendCommand("balanse", "activate")', "sendCommand target: unknown node 'balanse' (did you mean 'balance'?)"),
])
def test_a_command_to_a_node_the_graph_lacks_is_refused_at_the_call(tmp_path: Path, call: str, text: str) -> None:
    nodes = {"sim", "scripts"} | ({"balance"} if "balanse" in call else set())
    h, host = run(tmp_path, one_call(tmp_path, call), graph_nodes=nodes)
    assert_faulted_alone(h, host, tmp_path / "p.py", 5, text)


def test_commands_to_the_graphs_nodes_and_to_every_node_pass(tmp_path: Path) -> None:
    f = one_call(tmp_path, 'playSequence("Walk")\nsendCommand("*", "ping")\nstopSequence("Walk", target="seq2")')
    h, host = run(tmp_path, f, graph_nodes={"sim", "scripts", "sequencer", "seq2"})
    assert not faults(h) and {s.name: s.status for s in host.slots} == {"P": "running", "Ticker": "running"}
    assert sum(e["kind"] == "alive" for e in h.events) >= 1
