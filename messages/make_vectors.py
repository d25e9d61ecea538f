"""Write the shared codec test vectors in messages/vectors/ (run from the repo root).

Each vector is NAME.msgpack (the exact bytes) and NAME.json:
  {"topic": str, "valid": true, "canonical": bool, "decoded": {...}}   f64s written as lists of numbers
  {"topic": str, "valid": false, "error_field": str}                   '' = the payload as a whole
A canonical vector re-encodes to identical bytes; a non-canonical one omits optional fields on the wire.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import msgpack
import numpy as np

from gambol import codec

OUT = Path(__file__).with_name("vectors")


def f64(values: list[float]) -> bytes:
    return np.asarray(values, dtype="<f8").tobytes()


def jsonable(decoded: dict) -> dict:
    out = {}
    for k, v in decoded.items():
        out[k] = v.tolist() if isinstance(v, np.ndarray) else v
    return out


def write_valid(name: str, topic: str, kind: str, fields: dict, seq: int = 1, stamp: float = 0.25,
                source: str = "sim") -> None:
    payload = codec.encode(kind, seq, stamp, source, fields)
    (OUT / f"{name}.msgpack").write_bytes(payload)
    dec = codec.decode(topic, payload)
    (OUT / f"{name}.json").write_text(json.dumps(
        {"topic": topic, "valid": True, "canonical": True, "decoded": jsonable(dec)}, indent=1) + "\n")


def write_raw(name: str, topic: str, obj_or_bytes, error_field: str | None) -> None:
    payload = obj_or_bytes if isinstance(obj_or_bytes, bytes) else msgpack.packb(obj_or_bytes, use_bin_type=True)
    (OUT / f"{name}.msgpack").write_bytes(payload)
    if error_field is None:
        dec = codec.decode(topic, payload)
        meta = {"topic": topic, "valid": True, "canonical": False, "decoded": jsonable(dec)}
    else:
        try:
            codec.decode(topic, payload)
        except codec.DecodeError as exc:
            assert exc.field == error_field, (name, exc)
        else:
            raise AssertionError(f"{name} decoded but should not")
        meta = {"topic": topic, "valid": False, "error_field": error_field}
    (OUT / f"{name}.json").write_text(json.dumps(meta, indent=1) + "\n")


def main() -> None:
    OUT.mkdir(exist_ok=True)
    for old in OUT.glob("*"):
        old.unlink()
    joints = [f"j{i:02d}" for i in range(28)]
    bodies = ["Pelvis", "Torso", "Head"]
    write_valid("state_full", "state", "State", {
        "tick": 42, "time": 0.42, "joint_names": joints,
        "q": f64([0.01 * i for i in range(28)]), "dq": f64([-0.5 + i / 28 for i in range(28)]),
        "target": f64([0.0] * 28), "owner": [0] * 14 + [2] * 14, "layers": ["keyframe", "script", "reactive"],
        "body_names": bodies, "body_pos": f64([0, 0, 1.0, 0, 0, 1.3, 0, 0, 1.6]),
        "body_quat": f64([1, 0, 0, 0] * 3), "root_vel": f64([0.1, 0, 0, 0, 0, 0.2]),
        "com": f64([0.01, -0.02, 0.95]), "com_vel": f64([0.0, 0.0, -0.1]),
        "support": f64([0.1, 0.1, -0.1, 0.1, -0.1, -0.1, 0.1, -0.1]),
        "contacts": [{"a": "RightFoot", "b": "floor", "force": 350.5, "pos": [0.0, -0.1, 0.0]}],
        "attachments": [{"link": "RightHand", "obj": "Ball"}],
        "modifiers": {"planar": {"normal": [0.0, 1.0, 0.0]}}, "standing_height": 0.95,
        "barrier": {"balance": {"targets": 41}},
    }, seq=43, stamp=0.42)
    write_valid("target_keyframe", "targets", "PoseTarget", {
        "layer": "keyframe", "joints": ["right_knee", "left_knee"], "q": f64([-0.5, math.pi / 4]),
        "ks": f64([1.0, 1.5]), "kd": f64([], ), "pose_gain": 2.0, "blend": 0.15, "expiry": 0.5, "pose": "Crouch",
    }, source="sequencer", seq=7, stamp=1.5)
    write_valid("physics_planar", "physics", "PhysicsCommand", {"op": "planar", "args": {"on": True}},
                source="scripts")
    write_valid("attach_ball", "attach", "Attach", {"op": "attach", "link": "RightArm", "obj": "Ball"},
                source="scripts", seq=3)
    write_valid("command_select", "commands", "ControllerCommand",
                {"target": "sequencer", "op": "select", "name": "walk", "args": {"speed": 0.5}}, source="director")
    write_valid("input_raw", "input/raw", "InputRaw", {
        "device": "Virtual Controller", "device_id": 0, "backend": "sdl", "connected": True,
        "axes": f64([0.0, -0.25, 1.0, 0.0, -1.0, 0.5]), "buttons": [0, 1] + [0] * 13, "hats": [0, 1],
        "names": ["leftx", "lefty"]}, source="input", seq=1000000, stamp=12.0)
    write_valid("action_pose", "actions", "Action", {"name": "select_pose", "value": 1.0,
                                                      "args": {"pose": "Punch"}, "device_id": 0}, source="input")
    write_valid("event_contact", "events", "Event", {"event": "contact_begin", "t": 3.25,
                                                     "data": {"a": "Ball", "b": "Rim", "force": 12.5}})
    write_valid("heartbeat", "_hb", "Heartbeat", {"node": "sim", "pid": 1234, "status": "active",
                                                  "topics": {"state": {"published": 10, "received": 0,
                                                                       "dropped": 0}}})
    write_valid("ack", "_ack", "Ack", {"tick": 9, "published": {"targets": 9}}, source="balance")
    write_valid("ping_empty", "ping", "Ping", {"n": -1}, source="bench", stamp=0.0)
    # Non-canonical but valid: optional fields omitted on the wire, an int where a float is expected.
    write_raw("target_minimal", "targets", {"kind": "PoseTarget", "seq": 1, "stamp": 0, "source": "x",
                                            "layer": "script", "joints": ["a"], "q": f64([0.5])}, None)
    # Invalid ones.
    base = {"kind": "Attach", "seq": 1, "stamp": 0.0, "source": "x", "op": "attach", "link": "L", "obj": "O"}
    write_raw("bad_not_msgpack", "attach", b"\xc1\xc1\xc1", "")
    write_raw("bad_not_map", "attach", [1, 2, 3], "")
    write_raw("bad_unknown_kind", "attach", {**base, "kind": "Teleport"}, "kind")
    write_raw("bad_missing_field", "attach", {k: v for k, v in base.items() if k != "obj"}, "obj")
    write_raw("bad_wrong_type", "attach", {**base, "link": 5}, "link")
    write_raw("bad_extra_field", "attach", {**base, "force": 1.0}, "force")
    write_raw("bad_missing_seq", "attach", {k: v for k, v in base.items() if k != "seq"}, "seq")
    write_raw("bad_f64s_length", "targets", {"kind": "PoseTarget", "seq": 1, "stamp": 0.0, "source": "x",
                                             "layer": "script", "joints": ["a"], "q": b"\x00" * 7}, "q")
    write_raw("bad_f64s_type", "targets", {"kind": "PoseTarget", "seq": 1, "stamp": 0.0, "source": "x",
                                           "layer": "script", "joints": ["a"], "q": [0.5]}, "q")
    write_raw("bad_bool_as_int", "ack", {"kind": "Ack", "seq": 1, "stamp": 0.0, "source": "x", "tick": True}, "tick")
    # A stamp that is not finite (schema header `finite: true`): a lockstep receiver would never apply a NaN one
    # and keep a +inf one queued for ever.
    write_raw("bad_stamp_nan", "attach", {**base, "stamp": math.nan}, "stamp")
    write_raw("bad_stamp_inf", "attach", {**base, "stamp": math.inf}, "stamp")
    write_raw("bad_stamp_neg_inf", "targets", {"kind": "PoseTarget", "seq": 1, "stamp": -math.inf, "source": "x",
                                               "layer": "script", "joints": ["a"], "q": f64([0.5])}, "stamp")
    # State: its physical values finite, its arrays the sizes its names give (schema `finite`, `size`).
    one = {"tick": 1, "time": 0.01, "joint_names": ["a", "b"], "q": f64([0.1, 0.2]), "dq": f64([0.0, 0.0]),
           "body_names": ["Pelvis"], "body_pos": f64([0.0, 0.0, 1.0]), "body_quat": f64([1.0, 0.0, 0.0, 0.0]),
           "com": f64([0.0, 0.0, 0.9]), "com_vel": f64([0.0, 0.0, 0.0])}
    write_valid("state_optionals_empty", "state", "State", one)  # target, owner, root_vel, support: empty
    st = {"kind": "State", "seq": 2, "stamp": 0.01, "source": "sim", **one}
    nan, inf = math.nan, math.inf
    for name, change, field in [
        ("bad_state_time_nan", {"time": nan}, "time"),
        ("bad_state_time_inf", {"time": inf}, "time"),
        ("bad_state_q_nan", {"q": f64([0.1, nan])}, "q"),
        ("bad_state_dq_inf", {"dq": f64([-inf, 0.0])}, "dq"),
        ("bad_state_com_nan", {"com": f64([nan, inf, -inf])}, "com"),
        ("bad_state_com_vel_inf", {"com_vel": f64([0.0, inf, 0.0])}, "com_vel"),
        ("bad_state_body_pos_nan", {"body_pos": f64([0.0, nan, 1.0])}, "body_pos"),
        ("bad_state_body_quat_nan", {"body_quat": f64([nan, 0.0, 0.0, 0.0])}, "body_quat"),
        ("bad_state_target_nan", {"target": f64([nan, 0.0])}, "target"),
        ("bad_state_root_vel_inf", {"root_vel": f64([0.0] * 5 + [inf])}, "root_vel"),
        ("bad_state_support_nan", {"support": f64([0.0, nan])}, "support"),
        ("bad_state_standing_height_nan", {"standing_height": nan}, "standing_height"),
        ("bad_state_q_short", {"q": f64([0.1])}, "q"),
        ("bad_state_dq_long", {"dq": f64([0.0] * 3)}, "dq"),
        ("bad_state_body_pos_len1", {"body_pos": f64([1.0])}, "body_pos"),
        ("bad_state_body_quat_len3", {"body_quat": f64([1.0, 0.0, 0.0])}, "body_quat"),
        ("bad_state_com_empty", {"com": f64([])}, "com"),
        ("bad_state_com_vel_len4", {"com_vel": f64([0.0] * 4)}, "com_vel"),
        ("bad_state_target_len1", {"target": f64([0.0])}, "target"),
        ("bad_state_owner_len3", {"owner": [0, 0, 0]}, "owner"),
        ("bad_state_root_vel_len3", {"root_vel": f64([0.0] * 3)}, "root_vel"),
        ("bad_state_support_odd", {"support": f64([0.1, 0.1, -0.1])}, "support"),
        ("bad_state_joint_names_long", {"joint_names": ["a", "b", "c"]}, "q"),  # the first array it sizes
        # several faults: a value that is not finite is named before a size (every field's type first)
        ("bad_state_short_then_nan", {"q": f64([0.1]), "com_vel": f64([nan, 0.0, 0.0])}, "com_vel"),
        ("bad_state_nan_stamp_first", {"stamp": nan, "time": nan}, "stamp"),
    ]:
        write_raw(name, "state", {**st, **change}, field)
    print(f"wrote {len(list(OUT.glob('*.msgpack')))} vectors to {OUT}")


if __name__ == "__main__":
    main()
