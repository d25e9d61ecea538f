"""Pose files: the shipped library, and errors that name file and line."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gambol.sim.poses import PoseError, PoseLibrary, UnknownPoseError
from gambol.sim.world import UnknownJointError, World
from gambol.yamlio import YamlError

SHIPPED = ["Stand", "Crouch", "ArmsUp", "PrepareDunk", "Landing", "Punch", "Kick", "LeanBack", "Reach"]


@pytest.fixture(scope="module")
def world() -> World:
    return World("flat", settle=0.0)


def _library(world: World, strict: bool = False) -> PoseLibrary:
    return PoseLibrary(world.joint_names, world.joints.lo, world.joints.hi, world.mirror, strict=strict)


def test_shipped_library_loads_clean(world: World) -> None:
    for name in SHIPPED + ["WalkA", "WalkB", "WalkC", "WalkD", "LeftPunch", "LeftKick"]:
        pose = world.poses.get(name)
        assert len(pose.joints) > 0
        i = [world.joint_index(j) for j in pose.joints]
        assert np.all(pose.q_rad >= world.joints.lo[i]) and np.all(pose.q_rad <= world.joints.hi[i])
    assert world.poses.warnings == []
    assert len(world.poses.get("Stand").joints) == len(world.joint_names)    # Stand is a full pose


def test_degrees_and_base_and_mirror(world: World) -> None:
    stand = world.poses.get("Stand").as_dict()
    punch = world.poses.get("Punch").as_dict()
    assert punch["right_shoulder_y"] == pytest.approx(math.radians(88))
    assert punch["right_hip_x"] == pytest.approx(stand["right_hip_x"])     # from base: Stand
    left = world.poses.get("LeftPunch").as_dict()
    assert left["left_shoulder_y"] == pytest.approx(punch["right_shoulder_y"])
    assert left["right_elbow"] == pytest.approx(punch["left_elbow"])
    assert left["waist_z"] == pytest.approx(-punch["waist_z"])
    assert world.poses.get("Punch").pose_gain == 2.0


def test_unknown_joint_names_file_and_line(world: World, tmp_path: Path) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text("Good:\n  joints:\n    right_knee: 10\nBad:\n  joints:\n    right_knee: 5\n    right_kneee: 10\n")
    with pytest.raises(PoseError) as info:
        _library(world).load_files([f])
    msg = str(info.value)
    assert f"{f}:7:" in msg and "right_kneee" in msg


def test_malformed_yaml_names_file_and_line(world: World, tmp_path: Path) -> None:
    f = tmp_path / "broken.yaml"
    f.write_text("Stand2:\n  joints:\n    right_knee: 10\n    left_knee: [1, 2\n")
    with pytest.raises(YamlError) as info:
        _library(world).load_files([f])
    assert str(info.value).startswith(f"{f}:")
    assert ":4:" in str(info.value) or ":5:" in str(info.value)


@pytest.mark.parametrize("text,line,needle", [
    ("P:\n  joints:\n    right_knee: ten\n", 3, "must be a number"),
    ("P:\n  jionts:\n    right_knee: 1\n", 2, "unknown key 'jionts'"),
    ("P:\n  base: Nope\n  joints:\n    right_knee: 1\n", 2, "unknown pose 'Nope'"),
    ("P:\n  joints:\n    right_knee: {angel: 3}\n", 3, "unknown key 'angel'"),
    ("P:\n  pose_gain: -1\n  joints:\n    right_knee: 1\n", 2, "pose_gain must be >= 0"),
    ("A:\n  base: B\n  joints: {right_knee: 1}\nB:\n  base: A\n  joints: {right_knee: 2}\n", 5, "pose cycle"),
])
def test_bad_content_names_line(world: World, tmp_path: Path, text: str, line: int, needle: str) -> None:
    f = tmp_path / "p.yaml"
    f.write_text(text)
    with pytest.raises(PoseError) as info:
        _library(world).load_files([f])
    assert f"{f}:{line}:" in str(info.value)
    assert needle in str(info.value)


def test_out_of_range_is_clamped_with_a_warning_or_an_error_when_strict(world: World, tmp_path: Path) -> None:
    f = tmp_path / "range.yaml"
    f.write_text("Over:\n  joints:\n    right_knee: 170\n    right_elbow: -10\n")
    lib = _library(world).load_files([f])
    pose = lib.get("Over").as_dict()
    assert pose["right_knee"] == pytest.approx(world.joints.hi[world.joint_index("right_knee")])
    assert pose["right_elbow"] == pytest.approx(0.0)
    assert len(lib.warnings) == 2 and f"{f}:3:" in lib.warnings[0] and "clamped" in lib.warnings[0]
    with pytest.raises(PoseError) as info:
        _library(world, strict=True).load_files([f])
    assert f"{f}:3:" in str(info.value)


def test_single_pose_file_and_per_joint_gains(world: World, tmp_path: Path) -> None:
    f = tmp_path / "Wave.yaml"
    f.write_text("doc: wave\npose_gain: 1.5\njoints:\n  right_shoulder_x: 120\n"
                 "  right_elbow: {angle: 45, ks: 50, kd: 4}\n")
    lib = _library(world).load_files([f])
    pose = lib.get("Wave")
    assert pose.pose_gain == 1.5
    k = pose.joints.index("right_elbow")
    assert pose.ks[k] == 50 and pose.kd[k] == 4
    assert math.isnan(pose.ks[pose.joints.index("right_shoulder_x")])


def test_unknown_pose_and_joint_errors(world: World) -> None:
    with pytest.raises(UnknownPoseError, match="Strand"):
        world.poses.get("Strand")
    with pytest.raises(UnknownJointError, match="right_kneee"):
        world.set_targets("keyframe", ["right_kneee"], [0.1])
