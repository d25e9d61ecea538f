"""The studio's editing model without a browser: project layering, saves that keep comments, undo/redo,
mirror, IK, the autosave journal, and bad input with file:line (docs/studio.md)."""

from __future__ import annotations

import math
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gambol.project import ENV

COMMENTED = textwrap.dedent("""\
    # my poses: keep this comment
    Salute:            # right hand to the brow
      doc: a salute
      base: Stand
      joints:
        right_shoulder_y: -60   # forward
        right_elbow: {angle: 110, ks: 150}
    Other:
      base: Stand
      joints: {neck_y: 10}
    """)


@pytest.fixture
def project(tmp_path, monkeypatch) -> Path:
    p = tmp_path / "project"
    (p / "poses" / "humanoid").mkdir(parents=True)
    monkeypatch.setenv(ENV, str(p))
    return p


def _session(project: Path):
    from gambol.studio.session import Session

    return Session(project)


def test_project_poses_override_shipped_and_are_found_by_every_tool(project, tmp_path):
    from gambol.hold import load_pose_library, read_pose_library
    from gambol.sequence.loader import find_sequence_file
    from gambol.sim.model import CharacterModel

    (project / "poses" / "humanoid" / "mine.yaml").write_text("Crouch:\n  base: Stand\n  joints: {neck_y: 7}\n"
                                                               "Mine:\n  base: Stand\n  joints: {neck_x: 5}\n")
    (project / "sequences").mkdir()
    (project / "sequences" / "walk2d.yaml").write_text("sequences: {s: {states: {A: {pose: Mine, stop: true}}}}\n")
    (project / "launch").mkdir()
    (project / "launch" / "mine.yaml").write_text("name: mine\nnodes: [{id: sim, node: sim}]\n")
    cm = CharacterModel("flat", "humanoid")
    assert "Mine" in cm.poses and math.isclose(cm.poses.get("Crouch").degrees()["neck_y"], 7.0)
    assert "project" in cm.poses.get("Crouch").source
    lib = load_pose_library("humanoid", cm.joint_names, read_pose_library("humanoid"))
    assert "Mine" in lib
    assert find_sequence_file("walk2d") == project / "sequences" / "walk2d.yaml"
    from gambol.launchfile import find_launch_file

    assert find_launch_file("mine") == project / "launch" / "mine.yaml"
    out = subprocess.run([sys.executable, "-m", "gambol.cli", "--project", str(project), "pose", "show", "Mine"],
                         capture_output=True, text=True, timeout=120, env={**__import__("os").environ, ENV: ""})
    assert out.returncode == 0 and "Mine:" in out.stdout and "neck_x" in out.stdout, out.stderr


def test_a_duplicate_name_within_the_project_is_an_error_with_its_line(project):
    from gambol.sim.model import CharacterModel
    from gambol.yamlio import YamlError

    (project / "poses" / "humanoid" / "a.yaml").write_text("Mine:\n  joints: {neck_x: 5}\n")
    (project / "poses" / "humanoid" / "b.yaml").write_text("# x\nMine:\n  joints: {neck_x: 6}\n")
    with pytest.raises(YamlError, match=r"b\.yaml:2: pose 'Mine' is defined twice"):
        CharacterModel("flat", "humanoid")


def test_save_keeps_comments_and_order_and_never_writes_the_package(project):
    f = project / "poses" / "humanoid" / "mine.yaml"
    f.write_text(COMMENTED)
    shipped = Path(__import__("gambol").__file__).parent / "assets" / "characters" / "humanoid" / "poses"
    before = {p.name: p.read_text() for p in shipped.glob("*.yaml")}
    s = _session(project)
    s.open("Salute")
    s.set_joint("right_elbow", 95)
    s.save()
    text = f.read_text()
    assert "# my poses: keep this comment" in text and "# right hand to the brow" in text and "# forward" in text
    assert text.index("Salute") < text.index("Other")
    assert "right_elbow: {angle: 95, ks: 150}" in text
    s.open("Stand")                     # a shipped pose edited: saved into the project, overriding it
    s.set_joint("neck_y", 3)
    out = s.save()
    assert out["saved"] == str(project / "poses" / "humanoid" / "studio.yaml")
    assert {p.name: p.read_text() for p in shipped.glob("*.yaml")} == before
    assert s.origin("Stand") == "project"


def test_undo_redo_mirror_and_ik(project):
    s = _session(project)
    s.new("Test")
    s.set_joint("left_elbow", 70)
    s.mirror("left_to_right")
    assert s.get().angles["right_elbow"] == 70
    s.undo()
    assert s.get().angles["right_elbow"] != 70 and s.get().angles["left_elbow"] == 70
    s.redo()
    assert s.get().angles["right_elbow"] == 70
    s.set_joint("right_elbow", 500)      # clamped to the joint's range
    assert s.get().angles["right_elbow"] == pytest.approx(s.hi_deg["right_elbow"])
    p = s.effector_position("right_hand")
    target = [p[0] + 0.1, p[1] - 0.15, p[2] + 0.3]
    r = s.ik("right_hand", target)
    assert r["ik"]["reached"]
    assert max(abs(a - b) for a, b in zip(s.effector_position("right_hand"), target, strict=True)) < 0.01
    from gambol.studio.session import StudioError

    with pytest.raises(StudioError, match="unknown effector"):
        s.ik("tail", target)
    with pytest.raises(StudioError, match="shipped pose"):
        s.delete("Crouch")


def test_journal_restores_unsaved_edits_after_a_crash(project):
    s = _session(project)
    s.new("Unsaved")
    s.set_joint("neck_y", 12)
    del s                                # the window closed, nothing saved
    s2 = _session(project)
    assert s2.restored == 1 and s2.get("Unsaved").angles["neck_y"] == 12 and s2.get("Unsaved").dirty
    s2.open("Unsaved")
    s2.save()
    s3 = _session(project)
    assert s3.restored == 0 and s3.origin("Unsaved") == "project"


def test_bad_pose_file_keeps_the_rest_usable(project):
    (project / "poses" / "humanoid" / "bad.yaml").write_text("Bad:\n  joints:\n    right_kneee: 10\n")
    s = _session(project)
    assert s.load_errors and "bad.yaml:3" in s.load_errors[0] and "right_kneee" in s.load_errors[0]
    assert "Stand" in s.docs
    s.new("StillWorks")
    assert s.get().name == "StillWorks"


def test_sequence_check_names_file_and_line(project):
    from gambol.studio import sequences as seqs
    from gambol.studio.node import StudioNode  # noqa: F401  (the module imports cleanly)

    s = _session(project)
    from gambol.sequence import Catalog

    cat = Catalog.from_world(s.model)
    doc = {"sequences": {"x": {"states": {"A": {"pose": "Stand", "transitions": [{"after": 1, "to": "B"}]},
                                          "B": {"pose": "NoSuchPose", "stop": True}}}}}
    errors, book = seqs.check(doc, cat, "x.yaml")
    assert book is None and errors[0].startswith("x.yaml:") and "NoSuchPose" in errors[0]
    doc["sequences"]["x"]["states"]["B"]["pose"] = "Crouch"
    errors, book = seqs.check(doc, cat, "x.yaml")
    assert errors == [] and set(book.sequences["x"].states) == {"A", "B"}
    g = seqs.graph(doc, book)["x"]
    assert g["edges"] == [{"from": "A", "to": "B", "label": "timer 1 s", "kind": "timer", "index": 0,
                           "mirrored": False}]


def test_walk2d_round_trips_through_the_editor_form(project):
    """The editor's form of a file (JSON) loads back to the same sequences, `on:` keys included."""
    import json

    from gambol.sequence import Catalog
    from gambol.sequence.loader import find_sequence_file, load_book
    from gambol.studio import sequences as seqs

    s = _session(project)
    cat = Catalog.from_world(s.model)
    opened = seqs.open_file("walk2d", cat, project)
    assert opened["errors"] == []
    doc = json.loads(json.dumps(opened["doc"]))          # what the page sends back
    assert doc["sequences"]["walk"]["enter"][0]["args"] == {"on": True}
    errors, book = seqs.check(doc, cat, "walk2d.yaml")
    assert errors == []
    ref = load_book([find_sequence_file("walk2d")], cat)
    for name, spec in ref.sequences.items():
        got = book.sequences[name]
        assert list(got.states) == list(spec.states)
        assert [a.fields for a in got.enter] == [a.fields for a in spec.enter]
        assert [[(t.to, t.after) for t in st.transitions] for st in got.states.values()] == \
               [[(t.to, t.after) for t in st.transitions] for st in spec.states.values()]
