"""SIMBICON feedback terms: theta_d = theta_d0 + cd*d + cv*v (world-frame swing hip) and the stance hip holding the
pelvis upright, checked against hand-computed numbers on a synthetic State; and a standing ankle strategy that
measurably helps against a push in the simulation."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from gambol.sequence import Catalog, Sequencer, load_book
from gambol.sequence.model import Balance, Upright
from gambol.sequence.simbicon import apply_feedback
from gambol.sequence.view import Names, StateView
from gambol.sim.harness import Harness
from gambol.sim.world import World


@pytest.fixture(scope="module")
def catalog() -> Catalog:
    return Catalog.build("flat")


def synthetic_state(catalog: Catalog, pitch: float, pitch_rate: float, com_ahead: float, com_speed: float) -> dict:
    q = np.zeros(len(catalog.joint_names))
    q[catalog.joint_index("left_hip_y")] = 0.05
    half = pitch / 2
    return {"time": 1.0, "joint_names": catalog.joint_names, "q": q,
            "body_names": ["Pelvis", "LeftFoot", "RightFoot"],
            "body_pos": np.array([0.0, 0, 0.95, 0.1, 0.09, 0.08, -0.2, -0.09, 0.1]),
            "body_quat": np.array([math.cos(half), 0, math.sin(half), 0, 1, 0, 0, 0, 1, 0, 0, 0]),
            "com": np.array([0.1 + com_ahead, 0.0, 0.98]), "com_vel": np.array([com_speed, 0.0, 0.0]),
            "root_vel": np.array([com_speed, 0, 0, 0, pitch_rate, 0])}


def test_feedback_terms_match_the_formulas(catalog):
    state = synthetic_state(catalog, pitch=math.radians(10), pitch_rate=0.2, com_ahead=0.1, com_speed=0.5)
    names = Names()
    names.update(state, catalog.character_bodies)
    view = StateView(state, names, "Pelvis")
    assert view.frame()[2] == pytest.approx(math.radians(10)) and view.frame()[3] == pytest.approx(0.2)
    n = len(catalog.joint_names)
    q, ks, kd = np.full(n, 0.3), np.full(n, np.nan), np.full(n, np.nan)
    terms = [Balance("right_hip_y", ("LeftFoot",), cd=0.5, cv=0.2),
             Upright("left_hip_y", pitch=math.radians(4), kp=800, kd=100, joint_kd=10, max_torque=300)]
    apply_feedback(terms, q, ks, kd, view, catalog, pose_gain=1.0)
    assert catalog.pitch_sign["right_hip_y"] == -1 and catalog.pitch_sign["left_hip_y"] == -1
    hip, stance = catalog.joint_index("right_hip_y"), catalog.joint_index("left_hip_y")
    # swing hip: the world-frame thigh angle 0.3 + 0.5*0.1 + 0.2*0.5, plus the pelvis pitch taken out
    assert q[hip] == pytest.approx(0.3 + 0.05 + 0.1 + math.radians(10))
    # stance hip: measured angle minus the pitch error and the damped pitch rate; its gains become (kp, joint_kd)
    err = math.radians(10) - math.radians(4) + 100 / 800 * 0.2
    assert q[stance] == pytest.approx(0.05 - err) and ks[stance] == 800 and kd[stance] == 10
    # clamps: the swing range and the stance torque limit
    q2 = np.full(n, 0.3)
    far = synthetic_state(catalog, pitch=math.radians(60), pitch_rate=0.0, com_ahead=2.0, com_speed=0.0)
    view2 = StateView(far, names, "Pelvis")
    apply_feedback([Balance("right_hip_y", ("LeftFoot",), 0.5, 0.2, frame="joint", hi=math.radians(50)),
                    Upright("left_hip_y", kp=800, max_torque=300)], q2, ks, kd, view2, catalog, pose_gain=2.0)
    assert q2[hip] == pytest.approx(math.radians(50))
    assert q2[stance] == pytest.approx(0.05 - 300 / (800 * 2.0))


def test_an_ankle_strategy_takes_a_push_that_the_bare_pose_falls_to():
    text = textwrap.dedent("""
        sequences:
          stand:
            states:
              Bare: {pose: Stand, transitions: [{command: never, to: Ankles}]}
              Ankles:
                pose: Stand
                feedback:
                  - balance: {joint: left_ankle_y, ref: [LeftFoot, RightFoot], cd: -1.5, cv: -0.5, frame: joint}
                  - balance: {joint: right_ankle_y, ref: [LeftFoot, RightFoot], cd: -1.5, cv: -0.5, frame: joint}
                stop: true
    """)
    results = {}
    for start in ("Bare", "Ankles"):
        world = World("flat", pushes=[{"t": 1.0, "body": "Torso", "force": [120.0, 0, 0], "duration": 0.2}])
        catalog = Catalog.from_world(world)
        seq = Sequencer(load_book([], catalog, texts={"s.yaml": text}), catalog)
        harness = Harness(world, [("sequencer", seq)])
        if start == "Ankles":
            seq.pending.append(("select", "stand", {"state": "Ankles"}))
        harness.run(4.0)
        results[start] = world.measurements()["falls"]
    print(f"\n120 N x 0.2 s push on the torso: falls with the bare Stand pose {results['Bare']}, "
          f"with the ankle feedback {results['Ankles']}")
    assert results == {"Bare": 1, "Ankles": 0}


def _rolled_state(catalog: Catalog, roll: float, yaw: float, roll_rate: float, yaw_rate: float) -> dict:
    """The Pelvis turned by yaw about z, then rolled by roll about its forward axis."""
    cz, sz, cx, sx = math.cos(yaw / 2), math.sin(yaw / 2), math.cos(roll / 2), math.sin(roll / 2)
    quat = [cz * cx, cz * sx, sz * sx, sz * cx]  # q_yaw * q_roll (w, x, y, z)
    fwd = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    st = synthetic_state(catalog, 0.0, 0.0, 0.0, 0.0)
    st["body_quat"] = np.array([*quat, 1, 0, 0, 0, 1, 0, 0, 0])
    st["root_vel"] = np.array([0, 0, 0, *(roll_rate * fwd + np.array([0, 0, yaw_rate]))])
    return st


def test_roll_and_yaw_uprights_match_the_formulas(catalog):
    from gambol.sequence.simbicon import Heading

    state = _rolled_state(catalog, roll=math.radians(5), yaw=math.radians(30), roll_rate=0.1, yaw_rate=-0.2)
    names = Names()
    names.update(state, catalog.character_bodies)
    view = StateView(state, names, "Pelvis")
    roll, roll_rate, yaw, yaw_rate = view.attitude()
    assert (roll, roll_rate) == (pytest.approx(math.radians(5)), pytest.approx(0.1))
    assert (yaw, yaw_rate) == (pytest.approx(math.radians(30)), pytest.approx(-0.2))
    n = len(catalog.joint_names)
    q, ks, kd = np.full(n, 0.3), np.full(n, np.nan), np.full(n, np.nan)
    heading = Heading(goal=math.radians(20))
    terms = [Upright("left_hip_x", pitch=math.radians(1), kp=600, kd=60, joint_kd=10, max_torque=300, axis="roll"),
             Upright("right_hip_z", kp=300, kd=30, joint_kd=5, max_torque=120, axis="yaw")]
    apply_feedback(terms, q, ks, kd, view, catalog, pose_gain=1.0, heading=heading)
    # left_hip_x turns its child about +x: s = +1; right_hip_z about -z: s = -1; q of both is 0 in the state
    want_roll = (math.radians(5) - math.radians(1)) + 60 / 600 * 0.1
    want_yaw = -((math.radians(30) - math.radians(20)) + 30 / 300 * -0.2)
    assert q[catalog.joint_index("left_hip_x")] == pytest.approx(want_roll)
    assert q[catalog.joint_index("right_hip_z")] == pytest.approx(want_yaw)
    assert (ks[catalog.joint_index("left_hip_x")], kd[catalog.joint_index("right_hip_z")]) == (600, 5)


def test_heading_trim_follows_drift_but_not_turns_or_big_gaps():
    from gambol.sequence.simbicon import Heading

    class View:  # what Heading.track reads
        def __init__(self, t, vx, vy):
            self.time, self.com_vel = t, np.array([vx, vy, 0.0])

    drift = math.radians(10)  # travelling 10 deg right of the goal (0)
    h = Heading(goal=0.0)
    for k in range(300):
        h.track(View(k * 0.01, 0.5 * math.cos(-drift), 0.5 * math.sin(-drift)), gain=0.5)
    assert h.trim > 0.0  # trims left, toward the goal
    turning = Heading(goal=0.0)
    turning.turning = True
    far = Heading(goal=0.0)
    for k in range(300):
        v = View(k * 0.01, 0.5 * math.cos(-drift), 0.5 * math.sin(-drift))
        turning.track(v, gain=0.5)
        far.track(View(k * 0.01, 0.0, -0.5), gain=0.5)  # 90 deg off: a turn under way, not drift
    assert turning.trim == 0.0 and far.trim == 0.0
