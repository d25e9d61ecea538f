"""Bring your own MJCF: what a careless user or an attacker gives as a character (docs/character.md "Other
characters") is either loaded, with what gambol does with it said in `load_warnings`, or refused with one
line naming the file (and line) and what is wrong; never a numpy warning, a raw MuJoCo message without the
file, or an obscure error from deep inside the engine."""

from __future__ import annotations

import os
import subprocess
import sys
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pytest

from gambol import launchfile
from gambol.hold import HoldPose, check_hold_params
from gambol.sim.character import CharacterError, resolve_character
from gambol.sim.model import CharacterModel
from gambol.sim.poses import PoseError
from gambol.sim.world import World
from gambol.yamlio import YamlError

ROOT = Path(__file__).resolve().parents[1]

ROOT_BODY = '<body name="a" pos="0 0 1"><freejoint/><geom size="0.1"/>'
LIMB = '<body name="{b}"><joint name="{j}" type="{t}" axis="0 1 0"{extra}/><geom size="0.05" pos="0 0 -0.2"/></body>'


def _limb(b: str, j: str, t: str = "hinge", extra: str = "") -> str:
    return LIMB.format(b=b, j=j, t=t, extra=extra)


def _mjcf(tmp_path: Path, name: str, body: str, head: str = "", tail: str = "") -> Path:
    path = tmp_path / name
    path.write_text(f"<mujoco>{head}<worldbody>{body}</worldbody>{tail}</mujoco>")
    return path


def _good(tmp_path: Path) -> Path:
    return _mjcf(tmp_path, "good.xml", ROOT_BODY + _limb("b", "h1", extra=' range="-90 90"') + _limb("c", "h2")
                 + "</body>")


# -- joints gambol cannot drive --------------------------------------------------------------------------------
@pytest.mark.parametrize("kind", ["ball", "slide"])
def test_a_character_without_hinges_is_refused_saying_so(tmp_path: Path, kind: str) -> None:
    path = _mjcf(tmp_path, f"{kind}.xml", ROOT_BODY + _limb("b", "j", kind) + "</body>")
    for load in (lambda: CharacterModel.load(path), lambda: World("flat", path)):
        with pytest.raises(CharacterError) as err:
            load()
        text = str(err.value)
        assert str(path) in text and "no named hinge joints" in text and f"1 {kind}" in text, text


def test_ball_joints_beside_hinges_are_passive_and_unlimited_hinges_warn_nothing(tmp_path: Path) -> None:
    path = _mjcf(tmp_path, "ballhinge.xml", ROOT_BODY + '<body name="b"><joint name="j" type="ball"/>'
                 '<geom size="0.1" pos="0 0 -0.2"/>' + _limb("c", "h") + "</body></body>")
    with warnings.catch_warnings():
        warnings.simplefilter("error")          # numpy's "invalid value encountered in add" was printed twice
        w = World("flat", path)
        for _ in range(5):
            w.tick()
    assert w.joint_names == ["h"]
    assert any("ball joints are left passive" in m and ": j" in m for m in w.load_warnings), w.load_warnings


# -- files that are no character -------------------------------------------------------------------------------
def test_things_that_are_no_character_file_are_refused_by_what_they_are(tmp_path: Path) -> None:
    fifo = tmp_path / "pipe.xml"
    os.mkfifo(fifo)
    (tmp_path / "folder").mkdir()
    (tmp_path / "robot.urdf").write_text('<robot name="r"><link name="base"/></robot>')
    (tmp_path / "notes.txt").write_text("hello")
    cases = {fifo: "not a regular file", tmp_path / "folder": "a folder without character.yaml",
             tmp_path / "robot.urdf": "a URDF file", tmp_path / "notes.txt": "not a character file (.txt)",
             tmp_path / "nothere" / "x": "character not found"}
    if Path("/dev/zero").exists():
        cases[Path("/dev/zero")] = "not a regular file"
    for path, words in cases.items():
        with pytest.raises(CharacterError) as err:
            resolve_character(path)     # never opened: a FIFO would block, /dev/zero never ends
        assert words in str(err.value) and str(path) in str(err.value), err.value


def test_an_unknown_character_name_gets_a_did_you_mean() -> None:
    with pytest.raises(CharacterError) as err:
        resolve_character("humanoidd")
    assert "did you mean 'humanoid'" in str(err.value), err.value


@pytest.mark.parametrize("content, words", [
    ("", "empty file"),
    ("\x89PNG\r\n\x1a\n\x00\x00garbage", "XML parse error"),
    ('<mujoco><include file="nothere.xml"/></mujoco>', "nothere.xml"),
])
def test_an_mjcf_mujoco_cannot_read_is_refused_naming_the_file(tmp_path: Path, content: str, words: str) -> None:
    path = tmp_path / "bad.xml"
    path.write_text(content)
    with pytest.raises(CharacterError) as err:
        CharacterModel.load(path)
    text = str(err.value)
    assert text.startswith(f"{path}: MuJoCo cannot read this MJCF file") and words in text and "\n" not in text


def test_a_missing_texture_names_the_character_file(tmp_path: Path) -> None:
    path = _mjcf(tmp_path, "tex.xml", ROOT_BODY.replace('<geom size="0.1"/>', '<geom size="0.1" material="skin"/>')
                 + _limb("b", "h") + "</body>",
                 head='<asset><texture name="skin" type="2d" file="skin.png"/><material name="skin" '
                      'texture="skin"/></asset>')
    with pytest.raises(CharacterError) as err:
        CharacterModel.load(path)
    text = str(err.value)
    assert f"character {path}" in text and "skin.png" in text and "\n" not in text, text


# -- MJCF features that load ------------------------------------------------------------------------------------
def test_position_and_velocity_actuators_are_taken_as_pd_actuators(tmp_path: Path) -> None:
    path = _mjcf(tmp_path, "acts.xml", ROOT_BODY + '<body name="b"><joint name="h" axis="0 1 0"/>'
                 '<geom size="0.05" pos="0 0 -0.2"/>' + _limb("c", "h2") + "</body></body>",
                 tail='<actuator><position name="p" joint="h" kp="50"/><velocity name="v" joint="h2" kv="5"/>'
                      '<motor name="m" joint="h2" gear="10" ctrlrange="-1 1"/></actuator>')
    w = World("flat", path)     # MuJoCo refused the force limit (0, 0) it had made of <position>'s forcerange
    names = [mujoco.mj_id2name(w.model, mujoco.mjtObj.mjOBJ_ACTUATOR, int(a)) for a in w.joints.act_ids]
    assert names == ["p", "v"]
    assert np.all(w.model.actuator_forcerange[w.joints.act_ids, 1] == w.joints.torque)


@pytest.mark.parametrize("scene", ["flat", "dunk"])
def test_a_character_fixed_to_the_world_loads_with_its_top_body_as_root(tmp_path: Path, scene: str) -> None:
    path = _mjcf(tmp_path, "arm.xml", '<body name="base" pos="0 0 0.5"><geom size="0.1"/>' + _limb("b", "h")
                 + "</body>")
    w = World(scene, path)      # was: "prepare_spec: no character root body found"
    assert w.character_root == "base"
    eq = mujoco.mj_name2id(w.model, mujoco.mjtObj.mjOBJ_EQUALITY, "gambol_planar")
    assert w.model.eq_obj2id[eq] == w.root_id          # the rail would weld the dunk scene's Ball otherwise
    for _ in range(5):
        w.tick()
    assert float(w.data.xpos[w.root_id, 2]) == pytest.approx(0.5)


def test_two_free_bodies_say_which_is_the_root(tmp_path: Path) -> None:
    other = '<body name="z" pos="1 0 1"><freejoint/><geom size="0.1"/>' + _limb("y", "g") + "</body>"
    path = _mjcf(tmp_path, "two.xml", ROOT_BODY + _limb("b", "h") + "</body>" + other)
    cm = CharacterModel.load(path)
    assert cm.character_root == "a"
    assert any("2 bodies have a free joint (a, z)" in m for m in cm.load_warnings), cm.load_warnings


# -- character.yaml next to it ------------------------------------------------------------------------------------
YAML_CASES = [
    ("joints: {h1: {ks: .nan}}", "joint 'h1': ks must be a finite number >= 0, got nan"),
    ("joints: {h1: {torque: .inf}}", "joint 'h1': torque must be a finite number >= 0, got inf"),
    ("defaults: {ks: -5}", "defaults: ks must be a finite number >= 0, got -5"),
    ("defaults: {kd: .nan}", "defaults: kd must be a finite number >= 0"),
    ("defaults: {kx: 1}", "defaults: unknown key 'kx'"),
    ("settle: .nan", "settle must be a finite number >= 0"),
    ("settle: -1", "settle must be a finite number >= 0"),
    ("standing_height: abc", "standing_height must be a finite number > 0"),
    ("limit_springs: {kse: .nan}", "limit_springs: kse must be a finite number >= 0"),
    ("limit_springs: {bogus: 1}", "limit_springs: unknown key 'bogus'"),
    ("hold: {gain: -3}", "hold: gain must be a finite number >= 0"),
    ("root: nope", "root: 'nope' is not a body of good.xml"),
    ("poses: nothere", "poses: folder not found"),
    ("mirror: {map: {h1: 5}}", "mirror: map: 'h1' must be [joint, 1] or [joint, -1]"),
    ("mirror: {negate: [zz]}", "mirror: negate: 'zz' is not an actuated joint of good.xml"),
    ("mirror: {map: {h1: [h9, 1]}}", "mirror: map: 'h9' is not an actuated joint"),
    ("roles: {bodies: {pelvis: nope}}", "roles: bodies.pelvis: 'nope' is not a body"),
]


@pytest.mark.parametrize("line, words", YAML_CASES, ids=[c[0].split(":")[0] + str(i) for i, c in enumerate(YAML_CASES)])
def test_a_bad_character_yaml_value_is_refused_with_file_and_line(tmp_path: Path, line: str, words: str) -> None:
    path = _good(tmp_path)
    (tmp_path / "character.yaml").write_text(f"mjcf: good.xml\n{line}\n")
    with pytest.raises(YamlError) as err:
        CharacterModel.load(path)
    text = str(err.value)
    assert f"character.yaml:2: {words}" in text, text


def test_a_good_character_yaml_still_loads(tmp_path: Path) -> None:
    path = _good(tmp_path)
    (tmp_path / "character.yaml").write_text("mjcf: good.xml\nsettle: 0.1\nstanding_height: 0.4\n"
                                             "defaults: {ks: 20}\nlimit_springs: {kse: 5}\nhold: {gain: 1}\n"
                                             "mirror: {map: {h1: [h2, -1]}, negate: [h1], swap: [[h, g]]}\n")
    cm = CharacterModel.load(path)
    assert list(cm.joints.ks) == [20.0, 20.0] and cm.standing_height == 0.4


# -- the hold controller with a character that is not its own --------------------------------------------------
def test_hold_with_a_character_without_poses_says_it_has_none(tmp_path: Path) -> None:
    path = _good(tmp_path)
    with pytest.raises(ValueError) as err:
        check_hold_params({"character": str(path), "pose": "Stand"})
    assert f"character '{path}' has no poses" in str(err.value), err.value


def test_hold_on_a_sim_running_another_character_says_what_to_set() -> None:
    hold = HoldPose("humanoid", "Stand", "script", 0.3, 1)
    hold.joints = ["h1", "h2"]          # what the sim reports for a custom MJCF (--set sim.character=...)
    hold.prepare()
    with pytest.raises(PoseError) as err:
        hold.activate("configure")
    text = str(err.value)
    assert "unknown joint 'waist_y'" in text
    assert "its `character:` param" in text and "--set NODE.character=" in text, text


# -- from the command line ------------------------------------------------------------------------------------------
def _gambol(*args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "MUJOCO_GL": "egl", "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    env.pop("GAMBOL_DEBUG", None)
    return subprocess.run([sys.executable, "-m", "gambol.cli", *args], capture_output=True, text=True, timeout=120,
                          cwd=ROOT, env=env)


def test_launch_with_a_ball_jointed_character_is_refused_in_one_line(tmp_path: Path) -> None:
    path = _mjcf(tmp_path, "ball.xml", ROOT_BODY + _limb("b", "j", "ball") + "</body>")
    with pytest.raises(launchfile.LaunchError) as err:
        launchfile.load(launchfile.find_launch_file("hold"), launchfile.parse_set([f"sim.character={path}"]))
    assert "no named hinge joints" in str(err.value) and "Rows" not in str(err.value), err.value
    r = _gambol("pose", "--character", str(path), "joints")
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "no named hinge joints" in lines[0], r.stderr


def test_a_body_named_like_a_scene_body_is_refused_naming_the_file(tmp_path: Path) -> None:
    path = _mjcf(tmp_path, "clash.xml", ROOT_BODY.replace('name="a"', 'name="Ball"') + _limb("b", "h") + "</body>")
    with pytest.raises(CharacterError) as err:
        CharacterModel.load(path, "dunk")
    assert str(err.value).startswith(f"{path}: body names used by both scene dunk.xml and the character: Ball")


def test_pose_tools_on_a_character_without_poses_say_what_gives_it_some(tmp_path: Path) -> None:
    """`gambol pose check/snapshot Stand --character bare.xml` said `unknown pose 'Stand'; known poses: (none)`."""
    path = _good(tmp_path)
    for sub in (["check", "Stand"], ["snapshot", "Stand", "--out", str(tmp_path / "s.png")]):
        out = _gambol("pose", *sub, "--character", str(path))
        err = out.stderr.strip()
        assert out.returncode == 2 and len(err.splitlines()) == 1 and "Traceback" not in err, err
        assert "this character has no poses" in err and "character.yaml" in err and "(none)" not in err, err


def test_pose_ik_onto_an_existing_file_names_the_command_and_the_option(tmp_path: Path) -> None:
    out_file = tmp_path / "ik.yaml"
    out_file.write_text("kept: true\n")
    out = _gambol("pose", "ik", "Reach", "--effector", "right_hand", "--target", "0.3", "0", "1",
                  "--out", str(out_file))
    assert out.returncode == 2 and out.stderr.strip() == (f"gambol pose ik: error: --out {out_file}: the file "
                                                          "exists (--force overwrites it)"), out.stderr
    assert out_file.read_text() == "kept: true\n"
