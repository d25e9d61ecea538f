"""The expert helpers (gambol.scripting.helpers), measured in the live simulation (in-process Harness)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
import pytest

from gambol.scripting import ControllerSpec, ModelMirror, ScriptHost
from gambol.sim.harness import Harness
from gambol.sim.world import World

HELPED = textwrap.dedent('''
    import math
    import numpy as np
    from gambol.scripting.helpers import (crouch, keep_com_over_feet, look_at, orient_for_fall,
                                          place_feet_under_com, reach_toward)

    class Balance:
        use = True
        def start(self):
            skeleton.setTargetPose("Stand")
        def step(self):
            if self.use:
                keep_com_over_feet(skeleton)

    class Crouch:
        factor = 0.5
        def start(self):
            skeleton.setTargetPose("Stand")
        def step(self):
            crouch(skeleton, self.factor, blend=0.5)
            keep_com_over_feet(skeleton)

    class Fall:
        use = True
        toward = False
        def start(self):
            skeleton.setTargetPose("Stand")
        def step(self):
            falling = getTime() > 0.3 and skeleton.getRootHeight() < 0.85 * skeleton.getStandingHeight()
            if self.use and falling:
                orient_for_fall(skeleton, toward_ground=self.toward, arms=False)
            if falling:
                emitEvent("fall_pose", waist=skeleton.getJointAngle("waist_y", True),
                          neck=skeleton.getJointAngle("neck_y", True))

    class Look:
        target = [2.0, 1.0, 2.5]
        def start(self):
            skeleton.setTargetPose("Stand")
        def step(self):
            look_at(skeleton, self.target)

    class ReachOut:
        target = [1.5, -0.3, 1.4]
        def step(self):
            self.left = reach_toward(skeleton, self.target)
            emitEvent("reach", left=self.left, elbow=skeleton.getJointAngle("right_elbow", True))
''')

MIRROR: dict[str, ModelMirror] = {}


def run(tmp_path: Path, cls: str, params: dict, seconds: float, pushes=()) -> tuple[Harness, World]:
    f = tmp_path / "helped.py"
    f.write_text(HELPED)
    if "flat" not in MIRROR:
        MIRROR["flat"] = ModelMirror("flat", "humanoid")
    host = ScriptHost(MIRROR["flat"], [ControllerSpec(f, cls, params=params)], reload_check_s=0)
    world = World("flat", "humanoid", pushes=list(pushes))
    h = Harness(world, [("scripts", host)])
    h.run(seconds)
    return h, world


def fell(h: Harness) -> bool:
    return any(e["kind"] == "fall" for e in h.events)


@pytest.mark.parametrize("force", [[110, 0, 0], [0, 130, 0], [-100, 0, 0]])
def test_keep_com_over_feet_takes_pushes(tmp_path, force):
    push = [{"t": 0.5, "body": "Torso", "force": force, "duration": 0.2}]
    h, _ = run(tmp_path, "Balance", {"use": True}, 2.5, push)
    assert not fell(h)
    if force[0] == 110:        # the same push topples the character on PD alone (measured)
        h, _ = run(tmp_path, "Balance", {"use": False}, 2.5, push)
        assert fell(h)


def test_crouch_lowers_the_pelvis_by_the_factor(tmp_path):
    heights = []
    for factor in (0.0, 0.5, 1.0):
        h, world = run(tmp_path, "Crouch", {"factor": factor}, 1.5)
        assert not fell(h)
        heights.append(world.root_height())
    assert heights[0] > heights[1] + 0.04 > heights[2] + 0.08, heights


def test_orient_for_fall_turns_the_upper_body_away_from_or_toward_the_ground(tmp_path):
    backward = [{"t": 0.3, "body": "Torso", "force": [-400, 0, 0], "duration": 0.25}]
    poses = {}
    for use, toward in ((False, False), (True, False), (True, True)):
        h, _ = run(tmp_path, "Fall", {"use": use, "toward": toward}, 1.5, backward)
        late = [e for e in h.events if e["kind"] == "fall_pose"][5:]
        poses[(use, toward)] = (np.mean([e["waist"] for e in late]), np.mean([e["neck"] for e in late]))
    plain, away, toward = poses[(False, False)], poses[(True, False)], poses[(True, True)]
    # falling backward, away from the ground = chest forward against the fall, chin tucked (both + flexion);
    # measured: waist +12 vs +1 deg, neck +8 vs -5 deg (the impact pulls the neck back)
    assert away[0] > plain[0] + 8 and away[1] > plain[1] + 8, poses
    # toward the ground = the other way
    assert toward[0] < plain[0] - 5 and toward[1] < plain[1] - 15, poses


def test_look_at_turns_the_head_toward_a_point(tmp_path):
    target = np.array([2.0, 1.0, 2.5])
    _, world = run(tmp_path, "Look", {"target": target.tolist()}, 1.0)
    head = world.body_position("Head")
    fwd = world.data.xmat[world.body_id("Head")].reshape(3, 3)[:, 0]
    to_target = (target - head) / np.linalg.norm(target - head)
    # Stand looks straight ahead (~35 degrees off this target); the helper halves that at least
    assert float(np.degrees(np.arccos(np.clip(fwd @ to_target, -1, 1)))) < 17.0


def test_reach_toward_an_unreachable_point_stretches_the_arm_at_it(tmp_path):
    h, world = run(tmp_path, "ReachOut", {}, 1.5)
    last = [e for e in h.events if e["kind"] == "reach"][-1]
    assert last["left"] > 0.5 and last["elbow"] < 10.0
    shoulder, hand = world.body_position("RightArm"), world.site_position("right_hand_site")
    aim = (np.array([1.5, -0.3, 1.4]) - shoulder)
    assert float((hand - shoulder) @ aim / np.linalg.norm(hand - shoulder) / np.linalg.norm(aim)) > 0.97
    assert not world.halted


def test_the_reach_example_gets_the_hand_over_the_ball():
    from gambol.scripting import controllers_dir

    if "dunk" not in MIRROR:
        MIRROR["dunk"] = ModelMirror("dunk", "humanoid")
    host = ScriptHost(MIRROR["dunk"], [ControllerSpec(controllers_dir() / "reach_ball.py", None)], reload_check_s=0)
    world = World("dunk", "humanoid")
    h = Harness(world, [("scripts", host)])
    h.run(1.5)
    palm, ball = world.site_position("right_hand_site"), world.body_position("Ball")
    assert np.linalg.norm(palm - (ball + [0, 0, 0.2])) < 0.02 and not fell(h)
