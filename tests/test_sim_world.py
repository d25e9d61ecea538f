"""World: PD tracking, gains, limit springs, layers, pushes, events, determinism, instability - measured."""

from __future__ import annotations

import hashlib
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from gambol.sim.world import LAYERS, InstabilityError, World
from gambol.yamlio import load as load_yaml

SCHEMA = Path(__file__).resolve().parent.parent / "messages" / "schema.yaml"


def _ticks(w: World, seconds: float) -> None:
    for _ in range(int(round(seconds / w.control_dt))):
        w.tick()


def test_tracks_a_reachable_pose_within_a_few_degrees_after_two_seconds() -> None:
    w = World("flat")
    for name in ("ArmsUp", "Punch"):
        pose = w.set_pose("keyframe", name, blend=0.2)
        _ticks(w, 2.0)
        q = w.state()["q"][[w.joint_index(j) for j in pose.joints]]
        err = np.degrees(np.abs(q - pose.q_rad))
        assert err.max() < 4.0, f"{name}: {pose.joints[int(err.argmax())]} off by {err.max():.2f} deg"
        assert w.root_height() > 0.9 * w.standing_height


def _rise_time(gain: float, joint: str, step_deg: float = 20.0) -> float:
    w = World("flat", control_dt=0.002)
    i = w.joint_index(joint)
    q0 = float(w.data.qpos[w.joints.qadr[i]])
    goal = q0 + math.radians(step_deg)
    w.set_targets("keyframe", [joint], [goal], pose_gain=gain, expiry=0)
    times, frac = [], []
    for _ in range(400):
        w.tick()
        times.append(w.time)
        frac.append((w.data.qpos[w.joints.qadr[i]] - q0) / (goal - q0))
    frac = np.array(frac)
    assert frac.max() > 0.9, f"{joint} never reached 90 % of the step"
    return times[int(np.argmax(frac >= 0.9))] - times[int(np.argmax(frac >= 0.1))]


@pytest.mark.parametrize("joint", ["right_shoulder_y", "waist_z"])
def test_doubling_pose_gain_roughly_halves_the_rise_time(joint: str) -> None:
    slow, fast = _rise_time(1.0, joint), _rise_time(2.0, joint)
    ratio = fast / slow
    assert 0.35 < ratio < 0.65, f"{joint}: rise {slow * 1e3:.0f} ms -> {fast * 1e3:.0f} ms (ratio {ratio:.2f})"


def _elbow_excess(limit_springs: bool) -> tuple[float, float]:
    """Drive the right elbow to -30 deg (its range starts at 0); return (deepest excess deg, spring torque)."""
    w = World("flat", limit_springs=limit_springs)
    if not limit_springs:   # same widened hard limit as with springs, so only the spring differs
        jid = w.joints.jnt_ids[w.joint_index("right_elbow")]
        w.model.jnt_range[jid, 0] = -math.radians(w.spring["margin_deg"])
    i = w.joint_index("right_elbow")
    w.set_targets("script", ["right_elbow"], [math.radians(-30)], expiry=0)
    deepest, torque = 0.0, 0.0
    for _ in range(150):
        w.tick()
        q = float(w.data.qpos[w.joints.qadr[i]])
        if -q > deepest:
            deepest = -q
        torque = float(w.data.qfrc_applied[w.joints.dadr[i]])
    return math.degrees(deepest), torque


def test_exponential_limit_spring_pushes_a_joint_back() -> None:
    with_spring, torque = _elbow_excess(True)
    without, torque_off = _elbow_excess(False)
    assert without > 20.0                       # only MuJoCo's widened hard limit stops it
    assert 0.5 < with_spring < 0.5 * without    # it passes the limit, and the spring pushes back
    assert torque > 5.0 and torque_off == 0.0   # the spring torque points back into the range
    # inside the range no spring acts
    w = World("flat")
    _ticks(w, 0.5)
    assert not w.data.qfrc_applied.any()


def _scenario_hash(call_state_every_tick: bool) -> str:
    w = World("dunk", seed=3, pushes=[{"t": 0.3, "body": "Torso", "force": [60, 20, 0], "duration": 0.2}])
    h = hashlib.sha256()
    for k in range(120):
        if k == 20:
            w.set_pose("keyframe", "ArmsUp", blend=0.3)
        if k == 60:
            w.set_targets("script", ["right_elbow"], [1.0], expiry=0.2, blend=0.1)
        w.tick()
        if call_state_every_tick or k % 40 == 0:
            st = w.state()
            for key in ("q", "dq", "body_pos", "target"):
                h.update(st[key].tobytes())
        else:
            h.update(w.data.qpos[w.joints.qadr].tobytes())
            h.update(w.data.qvel[w.joints.dadr].tobytes())
    h.update(w.data.qpos.tobytes())
    return h.hexdigest()


def test_same_inputs_give_bit_identical_trajectories() -> None:
    assert _scenario_hash(True) == _scenario_hash(True)


def test_reading_state_does_not_change_the_trajectory() -> None:
    def run(read: bool) -> bytes:
        w = World("flat", pushes=[{"t": 0.1, "body": "Torso", "force": [80, 0, 0], "duration": 0.1}])
        for _ in range(60):
            w.tick()
            if read:
                w.state()
        return w.data.qpos.tobytes() + w.data.qvel.tobytes()
    assert run(True) == run(False)


def test_blow_up_is_an_error_event_not_hidden() -> None:
    w = World("flat")
    w.push("RightHand", [1e9, 0, 0], 0.02)
    w.tick()
    errors = [e for e in w.drain_events() if e["event"] == "error"]
    assert errors and errors[0]["data"]["what"] == "instability"
    assert w.halted and "BADQACC" in w.halt_reason
    with pytest.raises(InstabilityError):
        w.tick()


def test_absurd_gains_blow_up_reported_and_reset_policy_continues() -> None:
    w = World("flat", ks_global=1e6, nan_policy="reset")
    w.model.actuator_forcerange[:] *= 1e6          # no torque limit to save it
    w.set_pose("keyframe", "Crouch")
    for _ in range(20):
        w.tick()
    events = w.drain_events()
    kinds = [e["event"] for e in events]
    assert "error" in kinds
    assert any(e["event"] == "physics" and e["data"].get("op") == "reset" for e in events)
    assert not w.halted and np.isfinite(w.data.qpos).all()


def test_layers_priority_expiry_and_smooth_handback() -> None:
    w = World("flat")
    assert set(w.state()["owner"]) == {-1}                          # nothing drives: hold
    w.set_pose("keyframe", "Stand")
    elbow = w.joint_index("right_elbow")
    w.set_targets("script", ["right_elbow"], [1.2], expiry=0.3)
    w.tick()
    st = w.state()
    assert st["owner"][elbow] == LAYERS.index("script")
    assert st["owner"][w.joint_index("left_elbow")] == LAYERS.index("keyframe")
    assert st["target"][elbow] == pytest.approx(1.2)
    w.set_targets("keyframe", ["right_elbow"], [0.5], expiry=0)     # lower layer: does not show through
    w.tick()
    assert w.state()["target"][elbow] == pytest.approx(1.2)
    _ticks(w, 0.3)                                                   # the script target lapses
    events = w.drain_events()
    lapse = [e for e in events if e["event"] == "layer" and e["data"]["state"] == "lapsed"]
    assert lapse and lapse[0]["data"]["layer"] == "script"
    assert 0.29 <= lapse[0]["t"] <= 0.32
    after = w.state()["target"][elbow]
    assert 0.5 < after < 1.2                                         # blending back, not jumping
    _ticks(w, 0.3)
    st = w.state()
    assert st["target"][elbow] == pytest.approx(0.5)
    assert st["owner"][elbow] == LAYERS.index("keyframe")


def test_release_and_blend_in() -> None:
    w = World("flat")
    w.set_pose("keyframe", "Stand")
    i = w.joint_index("right_shoulder_y")
    start = float(w.state()["target"][i])
    w.set_targets("interactive", ["right_shoulder_y"], [1.5], blend=0.2, expiry=0, pose="Wave")
    w.tick()
    w.tick()
    mid = float(w.state()["target"][i])
    assert start < mid < 1.5
    _ticks(w, 0.25)
    assert w.state()["target"][i] == pytest.approx(1.5)
    w.set_targets("interactive", ["right_shoulder_y"], [], release=True, blend=0.2)
    _ticks(w, 0.1)
    assert start < w.state()["target"][i] < 1.5
    _ticks(w, 0.2)
    assert w.state()["target"][i] == pytest.approx(start)            # back to the keyframe layer's Stand
    w.release("keyframe")                                            # nothing drives it: hold where it is
    _ticks(w, 0.3)
    assert w.state()["target"][i] == pytest.approx(start)
    assert w.state()["owner"][i] == -1
    kinds = [(e["event"], e["data"].get("state"), e["data"].get("pose")) for e in w.drain_events()]
    assert ("pose", None, "Wave") in kinds
    assert ("layer", "active", None) in kinds and ("layer", "released", None) in kinds


def test_gains_are_written_only_when_they_change() -> None:
    w = World("flat")
    names = w.joint_names
    q = w.state()["q"]
    w.set_targets("reactive", names, q, expiry=0.1)
    w.tick()
    writes = w.gain_writes
    for k in range(50):
        w.set_targets("reactive", names, q + 0.001 * k, expiry=0.1)
        w.tick()
    assert w.gain_writes == writes                                   # targets moved, gains did not
    w.set_targets("reactive", names, q, pose_gain=2.0, expiry=0.1)
    w.tick()
    assert w.gain_writes == writes + 1
    a = w.joints.act_ids[0]
    assert w.model.actuator_gainprm[a, 0] == pytest.approx(2.0 * w.joints.ks[0])
    assert w.model.actuator_biasprm[a, 1] == pytest.approx(-2.0 * w.joints.ks[0])


def test_push_is_scheduled_reported_and_felt() -> None:
    w = World("flat", pushes=[{"t": 0.5, "body": "Torso", "force": [120, 0, 0], "duration": 0.2}])
    _ticks(w, 0.5)
    x0 = w.state()["com"][0]
    assert not [e for e in w.drain_events() if e["event"] == "physics"]
    _ticks(w, 0.2)
    ev = [e for e in w.drain_events() if e["event"] == "physics"]
    assert len(ev) == 1 and ev[0]["data"]["op"] == "push" and ev[0]["t"] == pytest.approx(0.5, abs=0.011)
    assert ev[0]["data"]["force"] == [120.0, 0.0, 0.0]
    assert w.state()["com"][0] > x0 + 0.005
    assert not w.data.xfrc_applied.any()                             # and it ended


def test_fall_event_once_and_height_sensor() -> None:
    w = World("flat", pushes=[{"t": 0.1, "body": "Torso", "force": [600, 0, 0], "duration": 0.3}])
    w.add_sensor("low", "height_below", body="Head", height=0.8)
    _ticks(w, 3.0)
    events = w.drain_events()
    falls = [e for e in events if e["event"] == "fall"]
    assert len(falls) == 1 and falls[0]["data"]["body"] == "Pelvis"
    assert falls[0]["data"]["height"] < 0.6 * w.standing_height
    assert [e["data"]["name"] for e in events if e["event"] == "sensor"] == ["low"]


def test_state_has_exactly_the_schema_fields() -> None:
    schema = load_yaml(SCHEMA)
    fields = set(schema["kinds"]["State"]["fields"]) - {"barrier"}
    w = World("dunk")
    w.tick()
    st = w.state()
    assert set(st) == fields
    n, nb = len(st["joint_names"]), len(st["body_names"])
    for key, spec in schema["kinds"]["State"]["fields"].items():
        if spec["type"] == "f64s" and key in st:
            assert isinstance(st[key], np.ndarray) and st[key].dtype == np.float64, key
    assert st["q"].shape == st["dq"].shape == st["target"].shape == (n,)
    assert st["body_pos"].shape == (3 * nb,) and st["body_quat"].shape == (4 * nb,)
    assert st["com"].shape == st["com_vel"].shape == (3,) and st["root_vel"].shape == (6,)
    assert len(st["owner"]) == n and st["layers"] == list(LAYERS)
    assert st["support"].size % 2 == 0 and st["support"].size >= 8
    pairs = {(c["a"], c["b"]) for c in st["contacts"]}
    assert ("world", "RightFoot") in pairs or ("RightFoot", "world") in pairs
    assert not any(name.startswith("gambol_") for name in st["body_names"])


def test_ball_through_the_hoop_scores_and_contacts_are_events() -> None:
    w = World("dunk")
    ball = w.body_id("Ball")
    adr = w.model.jnt_qposadr[w.model.body_jntadr[ball]]
    rim = w.final_bodies()["Rim"]
    w.data.qpos[adr:adr + 3] = [rim[0], rim[1], rim[2] + 0.4]       # drop it through the middle
    w.data.qvel[w.model.jnt_dofadr[w.model.body_jntadr[ball]]:][:6] = 0
    _ticks(w, 0.6)
    events = w.drain_events()
    assert [e["data"]["name"] for e in events if e["event"] == "score"] == ["score"]
    # now drop it on the front of the ring: a Ball-Rim contact, begin and end
    w.data.qpos[adr:adr + 3] = [rim[0] - 0.23, rim[1], rim[2] + 0.3]
    _ticks(w, 1.0)
    events = w.drain_events()
    begins = [e["data"] for e in events if e["event"] == "contact_begin" and {"Ball", "Rim"} ==
              {e["data"]["a"], e["data"]["b"]}]
    ends = [e["data"] for e in events if e["event"] == "contact_end" and {"Ball", "Rim"} ==
            {e["data"]["a"], e["data"]["b"]}]
    assert begins and ends and begins[0]["force"] > 0


def test_watch_contact_and_foot_loaded_sensor() -> None:
    w = World("flat")
    w.watch_contact("RightFoot", "*", name="right_foot_down")
    w.add_sensor("rf", "foot_loaded", body="RightFoot", force=200.0)
    w.tick()
    events = w.drain_events()
    begin = [e for e in events if e["event"] == "contact_begin"]
    assert begin and begin[0]["data"]["name"] == "right_foot_down"
    assert [e["data"]["name"] for e in events if e["event"] == "sensor"] == ["rf"]
    assert w.body_contact_force("RightFoot") == pytest.approx(0.5 * 70.6 * 9.81, rel=0.3)


def test_bad_inputs_are_clear_errors() -> None:
    w = World("flat", settle=0.0)
    with pytest.raises(ValueError, match="unknown layer"):
        w.set_targets("keyframes", ["right_knee"], [0.1])
    with pytest.raises(ValueError, match="q: 2 values for 1 joints"):
        w.set_targets("keyframe", ["right_knee"], [0.1, 0.2])
    with pytest.raises(KeyError, match="Torsoo"):
        w.push("Torsoo", [1, 0, 0], 0.1)
    with pytest.raises(ValueError, match="sensor 'x': unknown kind"):
        w.add_sensor("x", "smell", body="Head")
    with pytest.raises(ValueError, match="control_dt"):
        World("flat", physics_dt=0.002, control_dt=0.003)


def test_com_and_support_polygon() -> None:
    w = World("flat")
    w.tick()
    st = w.state()
    m = w.model
    mass = m.body_subtreemass[w.root_id]
    ids = [w.body_id(n) for n in w.character_bodies]
    mujoco.mj_kinematics(m, w.data)
    com = (m.body_mass[ids, None] * w.data.xipos[ids]).sum(axis=0) / mass
    assert np.allclose(st["com"], com, atol=1e-9)
    poly = st["support"].reshape(-1, 2)
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
    assert area > 0                                                  # counter-clockwise
    assert area == pytest.approx(0.24 * 0.28, rel=0.15)              # two 0.24 m feet, 0.28 m outer width


def test_event_data_never_uses_the_key_kind() -> None:
    """Reports merge event data into {t, kind, ...}: a data field named `kind` would overwrite the kind."""
    w = World("dunk", pushes=[{"t": 0.05, "body": "Torso", "force": [600, 0, 0], "duration": 0.3}])
    w.add_sensor("low", "height_below", body="Head", height=0.8)
    w.watch_contact("RightHand", "*")
    w.set_pose("keyframe", "Crouch", blend=0.2)
    w.set_targets("script", ["right_elbow"], [1.0], expiry=0.1)
    for _ in range(250):
        w.tick()
    w.reset()
    w.push("RightHand", [1e9, 0, 0], 0.02)
    w.tick()
    events = w.drain_events()
    kinds = {e["event"] for e in events}
    assert {"physics", "sensor", "fall", "layer", "pose", "contact_begin", "error"} <= kinds
    assert all("kind" not in e["data"] for e in events)
