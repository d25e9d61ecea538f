"""Sequence files: the shipped ones load; every kind of mistake is a clear error naming file and line."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

from gambol.sequence import Catalog, SequenceError, load_book
from gambol.sequence.loader import SEQUENCES_DIR


@pytest.fixture(scope="module")
def catalog() -> Catalog:
    return Catalog.build("props")


def write(tmp_path: Path, text: str, name: str = "seq.yaml") -> Path:
    p = tmp_path / name
    p.write_text(textwrap.dedent(text).lstrip("\n"))
    return p


def line_of(path: Path, needle: str) -> int:
    for i, line in enumerate(path.read_text().splitlines(), 1):
        if needle in line:
            return i
    raise AssertionError(needle)


def expect_error(catalog: Catalog, path: Path, needle: str, line_needle: str, *words: str) -> str:
    with pytest.raises(SequenceError) as info:
        load_book([path], catalog)
    msg = str(info.value)
    assert msg.startswith(f"{path}:{line_of(path, line_needle)}:"), msg
    assert needle in msg, msg
    for w in words:
        assert w in msg, msg
    return msg


def test_shipped_sequence_files_load(catalog):
    mine = ["walk2d", "block", "skis", "moves"]
    assert {f.stem for f in SEQUENCES_DIR.glob("*.yaml")} >= set(mine)
    book = load_book(mine, catalog)
    assert {"walk", "stand", "block", "skis", "punch", "kick", "hop", "lean_back", "pick_up"} <= set(book.sequences)
    walk = book.sequences["walk"]
    # the left swing is the mirror of the right one: mirrored joints, mirrored feedback, mirrored contact
    right, left = walk.states["RightSwing"], walk.states["LeftSwing"]
    r = dict(zip(right.joints, right.q, strict=True))
    lq = dict(zip(left.joints, left.q, strict=True))
    assert lq["left_hip_y"] == pytest.approx(r["right_hip_y"]) and lq["right_knee"] == pytest.approx(r["left_knee"])
    assert [t.joint for t in left.feedback] == ["left_hip_y", "right_hip_y"]
    assert left.feedback[0].ref == ("RightFoot",)
    strike = walk.states["LeftStrike"]
    assert strike.transitions[0].trigger.contact.a == "LeftFoot" and strike.transitions[0].to == "RightSwing"
    assert left.pose_label == "Walk2dSwingLeft"        # the library's mirror twin names the pose


def test_unknown_pose(catalog, tmp_path):
    p = write(tmp_path, """
        sequences:
          s:
            states:
              A: {pose: Stand, transitions: [{after: 1, to: B}]}
              B: {pose: Standd, stop: true}
    """)
    expect_error(catalog, p, "unknown pose 'Standd'", "Standd", "Stand")


def test_unknown_sensor(catalog, tmp_path):
    p = write(tmp_path, """
        sensors:
          low: {kind: height_below, body: Pelvis, fraction: 0.8}
        sequences:
          s:
            states:
              A: {pose: Stand, transitions: [{sensor: lowish, to: B}]}
              B: {pose: Crouch, stop: true}
    """)
    expect_error(catalog, p, "unknown sensor 'lowish'", "lowish", "low")


def test_unknown_sensor_kind_and_body(catalog, tmp_path):
    p = write(tmp_path, """
        sensors:
          low: {kind: height_under, body: Pelvis, height: 0.5}
        sequences:
          s:
            states:
              A: {pose: Stand, stop: true}
    """)
    expect_error(catalog, p, "unknown kind 'height_under'", "height_under")
    p = write(tmp_path, """
        sensors:
          low: {kind: height_below, body: Tail, height: 0.5}
        sequences:
          s:
            states:
              A: {pose: Stand, stop: true}
    """, "b.yaml")
    expect_error(catalog, p, "unknown body 'Tail'", "Tail")


def test_unreachable_state(catalog, tmp_path):
    p = write(tmp_path, """
        sequences:
          s:
            start: A
            states:
              A: {pose: Stand, transitions: [{after: 1, to: B}]}
              B: {pose: Crouch, transitions: [{after: 1, to: A}]}
              Orphan: {pose: Punch, transitions: [{after: 1, to: A}]}
    """)
    expect_error(catalog, p, "'Orphan'", "Orphan:", "unreachable", "'A'")


def test_zero_duration_cycle(catalog, tmp_path):
    p = write(tmp_path, """
        sensors:
          up: {kind: height_above, body: Pelvis, height: 0.5}
        sequences:
          s:
            states:
              A: {pose: Stand, transitions: [{after: 1, to: B}]}
              B: {pose: Stand, transitions: [{contact: {a: RightFoot, b: ground, phase: touching}, to: C}]}
              C: {pose: Stand, transitions: [{sensor: up, level: true, to: B}]}
    """)
    expect_error(catalog, p, "zero-duration cycle B -> C -> B", "phase: touching")
    # the same cycle with a wait on one edge, or an edge trigger, is fine
    ok = write(tmp_path, p.read_text().replace("{sensor: up, level: true, to: B}", "{sensor: up, level: true, "
                                                                                     "after: 0.2, to: B}"), "ok.yaml")
    load_book([ok], catalog)
    ok2 = write(tmp_path, p.read_text().replace("phase: touching", "phase: begin"), "ok2.yaml")
    load_book([ok2], catalog)


def test_other_mistakes_name_their_line(catalog, tmp_path):
    cases = [
        ("A: {pose: Stand, transitions: [{after: 1, to: Nowhere}]}", "unknown state 'Nowhere'", "Nowhere"),
        ("A: {pose: Stand, colour: red, stop: true}", "unknown key 'colour'", "colour"),
        ("A: {pose: Stand, joints: {right_elbow: 200}, stop: true}", "outside its range", "right_elbow"),
        ("A: {pose: Stand, joints: {tail: 3}, stop: true}", "unknown joint 'tail'", "tail"),
        ("A: {pose: Stand, transitions: [{after: -1, to: A}]}", "after must be >= 0", "after: -1"),
        ("A: {pose: Stand, transitions: [{to: A}]}", "needs a trigger", "to: A"),
        ("A: {pose: Stand, transitions: [{after: 1, command: x, action: y, to: A}]}", "one trigger", "command: x"),
        ("A: {pose: Stand, transitions: [{contact: {a: Foot, b: ground}, to: A}]}", "unknown body 'Foot'", "Foot"),
        ("A: {pose: Stand, transitions: [{event: falls, to: A}]}", "unknown event kind 'falls'", "falls"),
        ("A: {pose: Stand, transitions: [{after: 1, sequence: nope}]}", "unknown sequence 'nope'", "nope"),
        ("A: {pose: Stand, transitions: [{after: 1, to: A, if: fast}]}", "unknown flag 'fast'", "fast"),
        ("A: {pose: Stand, enter: [{physics: teleport}], stop: true}", "unknown physics op 'teleport'", "teleport"),
        ("A: {pose: Stand, enter: [{attach: {link: RightHand, obj: Torso}}], stop: true}", "part of the character",
         "Torso"),
        ("A: {pose: Stand}", "has no transitions", "A: {pose"),
        ("A: {pose: Stand, feedback: [{balance: {joint: right_hip_y, ref: LeftFoot, cd: 0.5}}], stop: true}",
         "balance needs `cv:`", "cd: 0.5"),
        ("A: {pose: Stand, feedback: [{upright: {joint: waist_z}}], stop: true}", "sideways axis", "waist_z"),
    ]
    for i, (state, needle, line_needle) in enumerate(cases):
        p = write(tmp_path, f"""
            sequences:
              s:
                states:
                  {state}
        """, f"case{i}.yaml")
        expect_error(catalog, p, needle, line_needle)
    p = write(tmp_path, """
        sequences:
          s:
            states:
              A: {pose: Stand, transitions: [{after: 1, to: B}]}
              B: {mirror_of: A, pose: Punch}
    """, "mirror.yaml")
    expect_error(catalog, p, "cannot be changed in a mirrored state", "pose: Punch")


def test_bad_yaml_and_flags(catalog, tmp_path):
    p = write(tmp_path, "sequences:\n  s: {states: {A: {pose: Stand, stop: true}}\n")
    with pytest.raises(Exception, match=rf"{p}:\d+"):
        load_book([p], catalog)
    p = write(tmp_path, """
        flags: {fast: true}
        sequences:
          s:
            states:
              A: {pose: Stand, stop: true}
    """, "f.yaml")
    assert load_book([p], catalog, {"fast": False}).flags == {"fast": False}
    with pytest.raises(SequenceError, match="unknown flag 'slow'"):
        load_book([p], catalog, {"slow": True})
    with pytest.raises(SequenceError, match="no such sequence file"):
        load_book(["no_such_sequences"], catalog)
