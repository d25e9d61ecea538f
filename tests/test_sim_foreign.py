"""Any MJCF character: the dm_control humanoid (motors only, its own floor and textures) loads, holds a pose."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from gambol.sim.world import World

dm_control = pytest.importorskip("dm_control")
DM_HUMANOID = os.path.join(os.path.dirname(dm_control.__file__), "suite", "humanoid.xml")
POSE = {"right_elbow": -60.0, "left_elbow": -45.0, "right_knee": -40.0, "abdomen_y": -20.0,
        "right_shoulder1": 30.0, "left_hip_y": -30.0}


def _hold(world: World, seconds: float) -> np.ndarray:
    names = list(POSE)
    world.set_targets("keyframe", names, [math.radians(v) for v in POSE.values()], expiry=0)
    for _ in range(int(seconds / world.control_dt)):
        world.tick()
    q = world.state()["q"][[world.joint_index(n) for n in names]]
    return np.degrees(q) - np.array(list(POSE.values()))


def test_dm_control_humanoid_loads_with_pd_actuators_added() -> None:
    w = World("flat", DM_HUMANOID)
    assert w.character_root == "torso"
    assert len(w.joint_names) == 21 and "right_knee" in w.joint_names
    assert any("added 21 PD actuators" in m for m in w.load_warnings)
    # torque limits read from the file's motors: gear * ctrlrange
    assert w.joints.torque[w.joint_index("right_hip_y")] == pytest.approx(120.0)
    assert w.joints.torque[w.joint_index("right_ankle_x")] == pytest.approx(20.0)
    lo, hi = w.joints.lo[w.joint_index("right_knee")], w.joints.hi[w.joint_index("right_knee")]
    assert (math.degrees(lo), math.degrees(hi)) == pytest.approx((-160.0, 2.0))
    st = w.state()
    assert {"torso", "head", "right_foot", "left_hand"} <= set(st["body_names"])
    assert w.standing_height > 1.0                       # placed with its feet on the floor


def test_dm_control_humanoid_holds_a_pose_without_gravity() -> None:
    w = World("flat", DM_HUMANOID, gravity=[0, 0, 0])
    err = _hold(w, 2.0)
    # the file's own passive joint springs (stiffness toward 0) pull against the PD: the static error is
    # stiffness * target / (ks + stiffness), nothing else
    m = w.model
    for k, (name, target) in enumerate(POSE.items()):
        i = w.joint_index(name)
        spring = float(m.jnt_stiffness[w.joints.jnt_ids[i]])
        predicted = -spring * target / (w.joints.ks[i] + spring)
        assert err[k] == pytest.approx(predicted, abs=0.5), (name, err[k], predicted)
    assert np.isfinite(w.state()["q"]).all()


def test_dm_control_humanoid_holds_a_pose_under_gravity() -> None:
    # its motors are weak (20 N m ankles), so it does not stay standing: it falls, the fall is
    # reported, and the joints the file's motors can hold still track the pose on the floor
    w = World("flat", DM_HUMANOID)
    err = _hold(w, 3.0)
    kinds = [e["event"] for e in w.drain_events()]
    assert "fall" in kinds and "error" not in kinds
    for name in ("right_elbow", "left_elbow", "right_knee"):
        assert abs(err[list(POSE).index(name)]) < 5.0, (name, err)
