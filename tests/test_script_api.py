"""The script API through the real graph: one lockstep run of a probe controller that calls every API
function (camelCase; a few through their snake_case twins) and reports what it got as `probe` events.
The test checks those values against the simulation's own report."""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gambol.scripting.api import Skeleton, _Functions, twin_pairs

PROBE = textwrap.dedent('''
    import math
    import numpy as np

    def plain(v):
        if isinstance(v, np.ndarray):
            return [float(x) for x in v.reshape(-1)]
        if isinstance(v, dict):
            return {str(k): plain(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        if isinstance(v, (np.floating, np.integer, np.bool_)):
            return v.item()
        return v

    def rec(call, value=None, **extra):
        emitEvent("probe", call=call, value=plain(value), **plain(extra))

    class Probe:
        def start(self):
            skeleton.setTargetPose("Stand")
            rec("getTargetPose", skeleton.getTargetPose())
            rec("getPoseNames", skeleton.getPoseNames())
            rec("getPoseAngles", skeleton.getPoseAngles("Stand", degrees=True))
            self.done = set()
            self.impact_max = 0.0
            self.impacted = False
            self.kinds = set()

        def once(self, tag, t, when):
            if t >= when and tag not in self.done:
                self.done.add(tag)
                return True
            return False

        def step(self):
            t = getTime()
            for e in getEvents():
                self.kinds.add(e["kind"])
            if self.once("t0", t, 0.0):
                rec("getTime", t)
                rec("getPosition", getPosition("Rim"), name="Rim")
                rec("getPosition", get_position("rim_center"), name="rim_center")
                rec("getLinkPosition", skeleton.getLinkPosition("Pelvis"))
                rec("getLinkOrientation", skeleton.getLinkOrientation("Pelvis"))
                rec("getLimbPositions", sorted(skeleton.getLimbPositions()))
                rec("getJointAngles", len(skeleton.getJointAngles()))
                rec("getJointAngle", skeleton.getJointAngle("right_knee", degrees=True))
                rec("getJointVelocity", skeleton.getJointVelocity("right_knee"))
                rec("getJointTarget", skeleton.getJointTarget("right_knee", degrees=True))
                rec("getStandingHeight", skeleton.getStandingHeight())
                rec("getRootHeight", skeleton.getRootHeight())
                rec("hasFallen", skeleton.hasFallen())
                rec("getCOM", skeleton.getCOM())
                rec("getCOMVelocity", skeleton.getCOMVelocity())
                rec("getFacing", skeleton.getFacing())
                rec("isPresent", [isPresent("Ball"), isPresent("NoSuchThing"), isPresent("Ball", within=1.0)])
                rec("getNearbyObjects", getNearbyObjects(0.6))
                rec("getDistance", getDistance("Rim", "Ball"))
                rec("getAction", getAction("jump"))
                rec("wasActionPressed", wasActionPressed("jump"))
                rec("getActions", getActions())
                rec("log", log("probe says hello"))
                setGravity(0.9)
                setPlanar(True)
                scaleAxis("Pelvis", "y", 0.5)
                physics("axis_scale", "Pelvis", axes="y", scale=1.0)
                skeleton.setGain("left_elbow", ks=120.0, kd=9.0)
                rec("getGain", skeleton.getGain("left_elbow"))
                skeleton.setJointAngle("neck_y", 20.0, degrees=True)
                skeleton.setJointAngles({"left_shoulder_y": 0.6, "left_shoulder_x": 0.3})
                skeleton.setJointOffsets({"right_knee": 0.05})
                skeleton.setPoseGain(1.0)
                skeleton.resetGains()
                # this graph has no sequencer and no node 'nobody': each is refused at the call
                for refused in (lambda: playSequence("NoSuchSequence"), lambda: stopSequence(),
                                lambda: sendCommand("nobody", "command", "ping")):
                    try:
                        refused()
                    except Exception as exc:
                        rec("refused_command", str(exc))
                sendCommand("director2", "command", "ping")
                sendCommand("director2", "command", "reload")
                sendCommand("*", "command", "ping")
            if self.once("t1", t, 0.05):
                rec("getTimeStep", getTimeStep())
                rec("isOnGround", skeleton.isOnGround())
                rec("getSupportPolygon", skeleton.getSupportPolygon())
                rec("isColliding", [isColliding("Ball", "Pedestal"), isColliding("ball", "pedestal"),
                                    isColliding(skeleton, "floor"), isColliding(skeleton, "Rim"),
                                    is_colliding("Ball", "Rim")])
                rec("getContacts", len(getContacts(skeleton)))
                rec("isTouching", skeleton.isTouching("RightFoot", "*"))
                rec("getVelocity", getVelocity("Ball"))
                skeleton.clearJointOffsets()
                rec("setIKTarget", skeleton.setIKTarget([0.30, 0.25, 1.20], effector="LeftHand"))
                skeleton.attachLink("RightArm", "Ball")
            if self.once("t2", t, 0.3):
                rec("isLinkAttached", skeleton.isLinkAttached("RightArm", "Ball"))
                rec("getAttachments", skeleton.getAttachments())
                skeleton.detachLink("RightArm", "Ball")
            if t > 0.05 and t < 1.05:
                skeleton.setIKTarget([0.30, 0.25, 1.20], effector="LeftHand")
            if self.once("t3", t, 0.5):
                rec("isLinkAttached:after_detach", skeleton.isLinkAttached("RightArm", "Ball"))
                swapGeometry("ski")
                cutForces("Pelvis", duration=0.1)
                scaleMass("Ball", 1.0)
            if self.once("t4", t, 1.0):
                rec("getIKError", skeleton.getIKError("LeftHand"))
                rec("getJointAngle:neck_y", skeleton.getJointAngle("neck_y", degrees=True))
                swapGeometry("normal")
                skeleton.releaseJoints(["left_*"])
                push("Ball", [0.0, 15.0, 0.0], 0.1)
            if t >= 1.0:
                f = skeleton.getImpactForce(by="Ball")
                self.impact_max = max(self.impact_max, f)
                self.impacted = self.impacted or skeleton.isImpacted(by="Ball", min_force=0.5)
                if skeleton.getImpacts():
                    self.impact_seen = skeleton.getImpacts()[0]
                self.impacted_by = self.impacted_by + skeleton.impactedBy(min_force=0.0) \
                    if hasattr(self, "impacted_by") else skeleton.impactedBy(min_force=0.0)
            if self.once("t5", t, 1.35):
                rec("getImpactForce", self.impact_max)
                rec("isImpacted", self.impacted)
                rec("getImpacts", getattr(self, "impact_seen", None))
                rec("impactedBy", getattr(self, "impacted_by", []))
                rec("getEvents", sorted(self.kinds))
                resetPhysics()
                selectController("Helper", keep=True)
            if self.once("t6", t, 1.45):
                stopController("Helper")
                rec("selectController", True)
                rec("stopController", True)

    class Helper:
        def start(self):
            emitEvent("helper_started")

        def step(self):
            emitEvent("helper_step")

    class FromAfar:
        def start(self):
            emitEvent("from_afar_started")

        def step(self):
            pass

    class Director:
        def step(self):
            if getTime() >= 0.2 and not getattr(self, "sent", False):
                self.sent = True
                sendCommand("scripts", "activate", "FromAfar")
''')

LAUNCH = """
name: probe
duration: 1.6
nodes:
  - id: sim
    node: sim
    params: {{scene: dunk, initial_pose: Stand, seed: 0}}
  - id: scripts
    node: scripts
    params:
      controllers: [{{file: {probe}, class: Probe}}]
      library: [{{file: {probe}, class: Helper}}, {{file: {probe}, class: FromAfar}}]
      step_budget_ms: 200
      reload_check_s: 0
  - id: director2
    node: scripts
    params:
      controllers: [{{file: {probe}, class: Director}}]
      reload_check_s: 0
"""


@pytest.fixture(scope="module")
def probe_report(tmp_path_factory) -> dict:
    from tests.conftest import Launched, tempfile_short

    d = tmp_path_factory.mktemp("probe")
    probe = d / "probe.py"
    probe.write_text(PROBE)
    launch_file = d / "probe.yaml"
    launch_file.write_text(LAUNCH.format(probe=probe))
    run = Launched([str(launch_file), "--headless", "--lockstep"], Path(tempfile_short()) / "r")
    try:
        assert run.wait(120) == 0, run.output()
        return run.report()
    finally:
        run.stop()


def probes(report: dict) -> dict[str, list]:
    out: dict[str, list] = {}
    for e in report["events"]:
        if e["kind"] == "probe":
            out.setdefault(e["call"], []).append(e)
    return out


def test_every_api_function_was_called_through_the_graph(probe_report):
    calls = set(probes(probe_report))
    kinds = {e["kind"] for e in probe_report["events"]}
    errors = [e for e in probe_report["events"] if e["kind"] == "error"]
    assert not errors, errors
    # physics commands, attachments and commands are checked through what the sim and the bus report
    sent = {"setGravity", "setPlanar", "scaleAxis", "physics", "setGain", "setJointAngle", "setJointAngles",
            "setJointOffsets", "clearJointOffsets", "setPoseGain", "resetGains", "playSequence", "stopSequence",
            "sendCommand", "attachLink", "detachLink", "swapGeometry", "cutForces", "scaleMass", "releaseJoints",
            "push", "resetPhysics", "emitEvent", "setTargetPose", "getIKError"}
    api = {c for c, _ in twin_pairs(Skeleton)} | {c for c, _ in twin_pairs(_Functions)}
    missing = api - calls - sent
    assert not missing, f"API functions the probe did not exercise: {sorted(missing)}"
    assert {"attach", "detach", "physics", "pose"} <= kinds


def test_queries_match_the_simulation(probe_report):
    p = probes(probe_report)
    rim = np.array(p["getPosition"][0]["value"])
    assert np.allclose(rim, probe_report["bodies"]["Rim"], atol=1e-6)          # a static body, from State
    assert np.allclose(p["getPosition"][1]["value"], rim, atol=1e-6)          # site rim_center sits at the Rim origin
    assert abs(p["getStandingHeight"][0]["value"] - probe_report["measurements"]["standing_height"]) < 1e-9
    assert p["getRootHeight"][0]["value"] > 0.9 and p["hasFallen"][0]["value"] is False
    assert p["getTargetPose"][0]["value"] == "Stand" and "Landing" in p["getPoseNames"][0]["value"]
    assert abs(p["getPoseAngles"][0]["value"]["right_knee"] - 8.0) < 1e-9
    assert abs(p["getJointAngle"][0]["value"] - 8.0) < 2.0                    # standing in Stand: knee ~8 deg
    assert p["getJointAngles"][0]["value"] == 25
    assert np.allclose(p["getFacing"][0]["value"], [1, 0, 0], atol=0.05)
    assert p["isPresent"][0]["value"] == [True, False, True]
    assert "Ball" in p["getNearbyObjects"][0]["value"] and "Pedestal" in p["getNearbyObjects"][0]["value"]
    assert abs(p["getTimeStep"][0]["value"] - 0.01) < 1e-9
    assert p["isOnGround"][0]["value"] is True and len(p["getSupportPolygon"][0]["value"]) >= 6
    # body names, geom names and skeleton, from State.contacts and the mirror's collision test
    assert p["isColliding"][0]["value"] == [True, True, True, False, False]
    assert p["isTouching"][0]["value"] is True and p["getContacts"][0]["value"] >= 2
    assert p["getAction"][0]["value"] == 0.0 and p["getActions"][0]["value"] == []
    assert p["getGain"][0]["value"] == [120.0, 9.0]


def test_commands_took_effect_in_the_simulation(probe_report):
    p = probes(probe_report)
    ev = probe_report["events"]
    assert p["isLinkAttached"][0]["value"] is True
    assert p["getAttachments"][0]["value"] == [["RightHand", "Ball"]]
    assert p["isLinkAttached:after_detach"][0]["value"] is False
    assert [e["kind"] for e in ev if e["kind"] in ("attach", "detach")] == ["attach", "detach"]
    ops = [e.get("op") or e.get("kind") for e in ev if e["kind"] == "physics" and e.get("source") == "sim"]
    for op in ("gravity", "planar", "axis_scale", "geometry", "cut_forces", "mass_scale", "push", "reset"):
        assert op in ops, (op, ops)
    # the neck and the left hand went where the script put them (measured in the live simulation)
    assert abs(p["getJointAngle:neck_y"][0]["value"] - 20.0) < 3.0
    assert p["setIKTarget"][0]["value"] < 0.01
    assert p["getIKError"][0]["value"] < 0.02
    # the pushed ball hit the character: an impact, with a force
    assert p["isImpacted"][0]["value"] is True and p["getImpactForce"][0]["value"] > 0.5
    assert p["getImpacts"][0]["value"]["by"] == "Ball"
    assert any(e["by"] == "Ball" for e in p["impactedBy"][0]["value"])    # the same hit, from contact_begin
    assert "contact_begin" in p["getEvents"][0]["value"]
    # the controllers it selected and stopped
    states = [(e.get("controller"), e.get("what")) for e in ev if e["kind"] == "controller"]
    assert ("Helper", "activated") in states and ("Helper", "deactivated") in states
    assert any(e["kind"] == "helper_step" for e in ev)
    refused = [e["value"] for e in probes(probe_report)["refused_command"]]
    assert [r.split(";")[0] for r in refused] == ["playSequence target: unknown node 'sequencer'",
                                                  "stopSequence target: unknown node 'sequencer'",
                                                  "sendCommand target: unknown node 'nobody'"], refused
    # commands for other nodes went out on the bus, and another node's command reached this host
    assert probe_report["topics"]["commands"]["published"] >= 4
    afar = [e for e in ev if e["kind"] == "from_afar_started"]
    assert afar and afar[0]["source"] == "scripts" and 0.2 <= afar[0]["t"] <= 0.25
    assert ("FromAfar", "activated") in states


def test_snake_case_twins_exist_with_docstrings():
    from gambol.scripting.api import ScriptContext, build_namespace
    from gambol.scripting.mirror import ModelMirror

    pairs = twin_pairs(Skeleton) + twin_pairs(_Functions)
    assert len(pairs) > 60
    for camel, snake in pairs:
        cls = Skeleton if hasattr(Skeleton, camel) else _Functions
        assert getattr(cls, camel) is getattr(cls, snake)
        assert (getattr(cls, snake).__doc__ or "").strip(), f"{snake} has no docstring"
        assert snake == snake.lower()
    ns = build_namespace(ScriptContext("x", "humanoid", ModelMirror("flat", "humanoid")))
    for name in ("skeleton", "getPosition", "get_position", "isColliding", "is_colliding", "setGravity"):
        assert name in ns
    assert math.isnan(ns["skeleton"].getIKError())


def test_report_is_json_serialisable(probe_report):
    json.dumps(probe_report)
