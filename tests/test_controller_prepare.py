"""Controller.prepare: the expensive set-up at configure time, so the first control tick is cheap.

HoldPose (and the director) read and parse the pose files in prepare and only resolve them against the State's
joint names in start; an error in a pose file is still raised by start, with the same file:line message,
whether prepare ran or not.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from gambol.nodes.director import DirectorNode
from gambol.nodes.hold import HoldNode, HoldPose, load_pose_library, read_pose_library

from gambol.control import Controller, ControllerNode, ControllerRuntime, Outbox
from gambol.sim.character import CHARACTERS_DIR
from gambol.sim.harness import Harness
from gambol.sim.poses import PoseLibrary, read_pose_files

HUMANOID_XML = CHARACTERS_DIR / "humanoid" / "humanoid.xml"
STAND_JOINTS = ["waist_y", "right_knee", "left_knee"]


class Recorder(Controller):
    def __init__(self) -> None:
        self.calls: list[str] = []

    def prepare(self) -> None:
        self.calls.append("prepare")

    def start(self, state: dict[str, Any], out: Outbox) -> None:
        self.calls.append("start")


class RecorderNode(ControllerNode):
    def make_controller(self) -> Controller:
        return Recorder()


def test_configure_prepares_before_any_state() -> None:
    node = RecorderNode({"id": "rec", "params": {}})
    node.configure()
    assert node.controller.calls == ["prepare"] and not node.started


def test_the_harness_prepares_too() -> None:
    ctl = Recorder()
    Harness(world=None, controllers=[("rec", ctl)])
    assert ctl.calls == ["prepare"]


def _state(names: list[str]) -> dict[str, Any]:
    return {"joint_names": names, "time": 0.0, "tick": 0}


def _humanoid_joints() -> list[str]:
    """Every joint a shipped pose names (what the sim reports, without building a World)."""
    names: list[str] = []
    for f in read_pose_library("humanoid"):
        for entry in f.data.values():
            names += [j for j in (entry.get("joints") or {}) if j not in names]
    assert len(names) > 20
    return names


def test_hold_reads_its_poses_at_configure_and_only_resolves_them_on_the_first_state(monkeypatch) -> None:
    names = _humanoid_joints()
    want = load_pose_library("humanoid", names).get("Crouch")
    node = HoldNode({"id": "hold", "params": {"pose": "Crouch"}})
    node.configure()
    ctl = node.controller
    assert isinstance(ctl, HoldPose) and ctl.pose_files and all(f.error is None for f in ctl.pose_files)

    def no_reading(*args: Any, **kwargs: Any) -> Any:
        raise AssertionError("start() read a file")

    monkeypatch.setattr("gambol.sim.poses.load_yaml_file", no_reading)
    monkeypatch.setattr("gambol.sim.charconfig.resolve_character", no_reading)
    out = Outbox("hold")
    ControllerRuntime(ctl, "hold").on_state(_state(names), out)   # activates it (first state), then steps it
    (topic, kind, fields), = out.take()
    assert (topic, kind, fields["pose"]) == ("targets", "PoseTarget", "Crouch")
    assert list(fields["joints"]) == list(want.joints) and np.allclose(fields["q"], want.q_rad)


def test_director_prepares_its_pose_library() -> None:
    node = DirectorNode({"id": "director", "params": {}})
    node.configure()
    assert node.controller.pose_files and node.controller.poses is None


def _character(tmp_path: Path, poses: dict[str, str]) -> Path:
    (tmp_path / "poses").mkdir()
    (tmp_path / "character.yaml").write_text(f"name: probe\nmjcf: {HUMANOID_XML}\nposes: poses\n")
    for name, text in poses.items():
        (tmp_path / "poses" / name).write_text(text)
    return tmp_path / "character.yaml"


GOOD = "Stand:\n  joints: {waist_y: 0, right_knee: 5, left_knee: 5}\n"
BAD_CASES = {
    "yaml": {"a.yaml": GOOD, "b.yaml": "Crouch:\n  joints: {right_knee: 40\n  base: Stand\n"},
    "duplicate key": {"a.yaml": "Stand:\n  joints: {waist_y: 0}\n  joints: {waist_y: 1}\n"},
    "unknown joint": {"a.yaml": GOOD, "b.yaml": "Crouch:\n  base: Stand\n  joints:\n    right_kne: 40\n"},
    "unknown key before a later yaml error": {"a.yaml": "Stand:\n  joints: {waist_y: 0}\n  blnd: 1\n",
                                              "b.yaml": "Crouch: [\n"},
    "twice": {"a.yaml": GOOD, "b.yaml": GOOD},
    "not a mapping": {"a.yaml": "- Stand\n"},
}


def _start_error(ctl: HoldPose) -> str:
    """The error the runtime reports when the controller cannot activate on its first state (it stays off)."""
    out = Outbox("hold")
    rt = ControllerRuntime(ctl, "hold")
    rt.on_state(_state(STAND_JOINTS), out)
    errors = [f["data"]["message"] for topic, _k, f in out.take() if topic == "events" and f["event"] == "error"]
    assert len(errors) == 1 and rt.faulted and not rt.active
    return errors[0]


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_pose_file_errors_come_on_the_first_state_with_the_same_message(tmp_path: Path, case: str) -> None:
    character = str(_character(tmp_path, BAD_CASES[case]))
    lazy = HoldPose(character, "Stand", "script", 0.3, 1)
    prepared = HoldPose(character, "Stand", "script", 0.3, 1)
    prepared.prepare()  # does not raise: the error belongs to the first state, as it did before prepare
    message = _start_error(lazy)
    assert message == _start_error(prepared)
    assert f"{tmp_path}/poses/" in message and ".yaml:" in message, message


def test_an_unknown_character_is_reported_on_the_first_state_too() -> None:
    lazy, prepared = HoldPose("nobody", "Stand", "script", 0.3, 1), HoldPose("nobody", "Stand", "script", 0.3, 1)
    prepared.prepare()
    message = _start_error(lazy)
    assert message == _start_error(prepared) and "unknown character 'nobody'" in message


def test_read_then_load_is_load_files(tmp_path: Path) -> None:
    _character(tmp_path, {"a.yaml": GOOD, "b.yaml": "Crouch:\n  base: Stand\n  joints: {right_knee: 40}\n"})
    files = sorted((tmp_path / "poses").glob("*.yaml"))
    a = PoseLibrary(STAND_JOINTS, np.full(3, -1.0), np.full(3, 1.0)).load_files(files)
    b = PoseLibrary(STAND_JOINTS, np.full(3, -1.0), np.full(3, 1.0)).load_parsed(read_pose_files(files))
    assert a.names() == b.names() == ["Crouch", "Stand"] and a.files == b.files and a.warnings == b.warnings
    for name in a.names():
        assert a.get(name).joints == b.get(name).joints and np.array_equal(a.get(name).q_rad, b.get(name).q_rad)
        assert a.get(name).source == b.get(name).source


def test_preparing_a_hold_node_needs_no_mujoco() -> None:
    # the hold node never simulates: finding its character goes through gambol.sim.charconfig, so configure
    # stays short (~20 ms, not ~200) and the node is on the bus well before the sim has built its World
    code = ("import sys; from gambol.nodes.hold import HoldNode; n = HoldNode({'id': 'hold', 'params': {}}); "
            "n.configure(); assert n.controller.pose_files; print('mujoco' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_controller_pose_libraries_mirror_as_the_world_does() -> None:
    """Poses defined as the mirror of another (LeftPunch: mirror_of Punch) come out mirrored in a controller's
    library too, the same as in the sim's own (before, the library had no mirror map and copied them)."""
    import yaml

    from gambol.sim.world import World

    w = World("flat", "humanoid")
    lib = load_pose_library("humanoid", w.joint_names)
    mirrored = {}
    for f in sorted((CHARACTERS_DIR / "humanoid" / "poses").glob("*.yaml")):
        for name, entry in (yaml.safe_load(f.read_text()) or {}).items():
            if isinstance(entry, dict) and "mirror_of" in entry:
                mirrored[name] = entry["mirror_of"]
    assert len(mirrored) >= 3
    for name, source in mirrored.items():
        a, b = lib.get(name), w.poses.get(name)
        assert a.joints == b.joints and np.array_equal(a.q_rad, b.q_rad), name
        src = lib.get(source)
        assert not (a.joints == src.joints and np.array_equal(a.q_rad, src.q_rad)), f"{name} is a copy of {source}"
