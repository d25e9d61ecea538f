"""Characters by role (gambol.sim.roles), the model-only object (gambol.sim.model) and the dm_control humanoids
with their shipped character files: roles and signs, missing roles at configure, pose files by role, previews
that match the sim, IK on bodies, script errors at once, crouch by roles, a fall while settling, reaches,
pushes (in-process lockstep: gambol.sim.harness)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import textwrap
from pathlib import Path

import mujoco
import numpy as np
import pytest

from gambol.reactive.balance import BalanceController
from gambol.reactive.fall import ProtectiveFallController
from gambol.reactive.getup import GetUpController
from gambol.scripting import ControllerSpec, ModelMirror, ScriptHost
from gambol.scripting.api import ScriptAPIError, ScriptContext, build_namespace
from gambol.sim import posetool
from gambol.sim.character import resolve_character
from gambol.sim.harness import Harness
from gambol.sim.model import CharacterModel
from gambol.sim.roles import RoleError, roles_of
from gambol.sim.world import World
from gambol.yamlio import YamlError

pytest.importorskip("dm_control")
ROOT = Path(__file__).resolve().parents[1]
CHARACTERS = ("humanoid", "dm_humanoid", "dm_cmu")
MODELS: dict[str, CharacterModel] = {}


def model(character: str, scene: str = "flat") -> CharacterModel:
    if (character, scene) not in MODELS:
        MODELS[(character, scene)] = CharacterModel.load(character, scene)
    return MODELS[(character, scene)]


# ---- roles ----------------------------------------------------------------------------------------------
def test_dm_character_files_read_the_mjcf_from_the_installed_package() -> None:
    import dm_control

    for name, rel in (("dm_humanoid", "suite/humanoid.xml"), ("dm_cmu", "suite/humanoid_CMU.xml")):
        src = resolve_character(name)
        assert src.mjcf == (Path(dm_control.__file__).parent / rel).resolve()
        assert not (ROOT / "gambol" / "assets" / "characters" / name / Path(rel).name).exists()   # not copied


@pytest.mark.parametrize("character", CHARACTERS)
def test_leg_roles_have_anatomical_signs(character: str) -> None:
    """+ hip flexion moves the foot forward (the forward role), + knee flexion moves it back, + ankle flexion
    lifts the toes, + hip abduction moves the foot outward: measured by kinematics on the model."""
    cm = model(character)
    roles = cm.roles
    d = mujoco.MjData(cm.model)
    cm.stand_qpos(d)
    fwd = cm.forward_world(d)
    left = np.cross([0.0, 0.0, 1.0], fwd)
    for side in ("right", "left"):
        foot = cm.body_id(roles.body(f"{side}_foot"))
        cm.stand_qpos(d)
        p0, R0 = d.xpos[foot].copy(), d.xmat[foot].reshape(3, 3).copy()
        toe_local = R0.T @ fwd
        out = (1.0 if side == "left" else -1.0) * left
        for role in ("hip_flexion", "knee_flexion", "ankle_flexion", "hip_abduction"):
            joint, sign = roles.joint(f"{side}_leg", role)
            cm.stand_qpos(d, {joint: sign * math.radians(20.0)})
            p, R = d.xpos[foot].copy(), d.xmat[foot].reshape(3, 3)
            value = {"hip_flexion": (p - p0) @ fwd, "knee_flexion": -(p - p0) @ fwd,
                     "ankle_flexion": (R @ toe_local)[2], "hip_abduction": (p - p0) @ out}[role]
            assert value > 0.02, (character, side, role, joint, sign, value)


@pytest.mark.parametrize("character", ["humanoid", "dm_humanoid"])
def test_spine_roles_have_anatomical_signs(character: str) -> None:
    """+ flexion moves the head forward of the pelvis, + lateral to its left, + rotation turns the chest left."""
    cm = model(character)
    roles = cm.roles
    d = mujoco.MjData(cm.model)
    head, pelvis, torso = (cm.body_id(roles.body(b)) for b in ("head", "pelvis", "torso"))

    def pose(role: str) -> tuple[np.ndarray, np.ndarray]:
        joint, sign = roles.joint("spine", role)
        cm.stand_qpos(d, {joint: sign * math.radians(20.0)} if role else {})
        Rp = d.xmat[pelvis].reshape(3, 3)
        return Rp.T @ (d.xpos[head] - d.xpos[pelvis]), Rp.T @ d.xmat[torso].reshape(3, 3)[:, 0]

    cm.stand_qpos(d)
    Rp = d.xmat[pelvis].reshape(3, 3)
    h0 = Rp.T @ (d.xpos[head] - d.xpos[pelvis])
    assert (pose("flexion")[0] - h0)[0] > 0.03
    assert (pose("lateral")[0] - h0)[1] > 0.03
    assert pose("rotation")[1][1] > 0.3


def test_dm_humanoid_mirror_map_mirrors_hands_and_feet() -> None:
    cm = model("dm_humanoid")
    d = mujoco.MjData(cm.model)
    rng = np.random.default_rng(3)
    angles = {j: float(rng.uniform(-0.4, 0.4)) for j in cm.joint_names if j.startswith("right_")}
    mirrored = {cm.mirror[j][0]: cm.mirror[j][1] * v for j, v in angles.items()}

    def local(q: dict[str, float], body: str) -> np.ndarray:
        cm.stand_qpos(d, q)
        R = d.xmat[cm.root_id].reshape(3, 3)
        return R.T @ (d.xpos[cm.body_id(body)] - d.xpos[cm.root_id])

    for right, left in (("right_hand", "left_hand"), ("right_foot", "left_foot")):
        a, b = local(angles, right), local(mirrored, left)
        assert np.allclose(a * [1, -1, 1], b, atol=1e-3), (right, a, b)


def test_a_pose_file_may_name_roles_with_their_signs() -> None:
    cm = model("dm_humanoid")
    stand = cm.poses.get("Stand").as_dict()
    # the file says right_knee_flexion: 16; the model's knee flexes negative (roles: knee_flexion: -right_knee)
    assert math.degrees(stand["right_knee"]) == pytest.approx(-16.0)
    assert math.degrees(stand["left_hip_y"]) == pytest.approx(-8.0)


def test_a_missing_role_is_a_clear_error_at_configure_naming_file_and_role() -> None:
    with pytest.raises(RoleError) as exc:
        BalanceController({"character": "dm_cmu", "strategy": "full"})
    msg = str(exc.value)
    assert "dm_cmu/character.yaml" in msg and "chains.right_leg.hip_rotation" in msg and "balance" in msg
    # the roles it does map are enough for the ankle strategy (auto), fall and get-up
    assert BalanceController({"character": "dm_cmu"}).strategy == "ankle"
    ProtectiveFallController({"character": "dm_cmu"})
    GetUpController({"character": "dm_cmu"})
    # a character without roles at all: configure fails naming the role, never a KeyError mid-run
    raw = str(resolve_character("dm_humanoid").mjcf)
    with pytest.raises(RoleError, match=r"bodies\.pelvis"):
        BalanceController({"character": raw})


def test_a_role_naming_an_unknown_body_is_an_error_with_file_and_line(tmp_path: Path) -> None:
    src = (ROOT / "gambol/assets/characters/dm_humanoid/character.yaml").read_text()
    bad = src.replace("bodies: {pelvis: pelvis,", "bodies: {pelvis: Pelvis_nope,")
    assert bad != src
    (tmp_path / "poses").mkdir()
    (tmp_path / "character.yaml").write_text(bad)
    with pytest.raises(YamlError) as exc:
        CharacterModel("flat", tmp_path / "character.yaml")
    line = next(i for i, t in enumerate(bad.splitlines(), 1) if "Pelvis_nope" in t)
    assert f"character.yaml:{line}:" in str(exc.value) and "bodies.pelvis" in str(exc.value)


def test_the_humanoid_roles_are_its_old_names() -> None:
    r = roles_of("humanoid")
    assert r.body("pelvis") == "Pelvis" and r.body("right_upper_arm") == "RightArm"
    assert r.joint("right_leg", "knee_flexion") == ("right_knee", 1.0)
    assert r.joint("spine", "flexion") == ("waist_y", 1.0)


# ---- the model-only object ----------------------------------------------------------------------------------
@pytest.mark.parametrize("character", CHARACTERS)
def test_character_model_matches_the_world_without_simulating(character: str) -> None:
    cm = CharacterModel.load(character)
    w = World("flat", character, settle=0.0)
    assert cm.joint_names == w.joint_names and cm.body_names == w.body_names
    assert np.array_equal(cm.joints.lo, w.joints.lo) and np.array_equal(cm.joints.ks, w.joints.ks)
    assert cm.mirror == w.mirror and cm.poses.names() == w.poses.names()
    # World with settle 0 starts exactly where the model's stand placement is
    d = mujoco.MjData(cm.model)
    cm.stand_qpos(d, cm.pose_angles(cm.initial_pose_name()))
    assert np.allclose(d.qpos, w.data.qpos, atol=1e-12)


def test_ik_accepts_body_names_and_roles() -> None:
    cm = model("dm_humanoid")
    d = mujoco.MjData(cm.model)
    cm.stand_qpos(d, cm.pose_angles("Stand"))
    foot = cm.body_id("right_foot")
    target = d.xpos[foot] + np.array([0.08, 0.0, 0.05])
    assert cm.effector("right_foot")[0] == "right_foot"           # a body: no site of that name
    result = cm.solve_ik("right_foot", target, d.qpos.copy())
    assert result.error < 0.005, result
    site, chain = cm.effector("right_hand")                       # a role with a site
    assert site == "right_hand" and "right_elbow" in chain


# ---- pose tool ------------------------------------------------------------------------------------------
def _pose_cli(argv: list[str], capsys) -> tuple[int, str]:
    parser = argparse.ArgumentParser()
    posetool.add_arguments(parser)
    code = posetool.run(parser.parse_args(argv))
    return code, capsys.readouterr().out


def test_pose_joints_takes_the_character_after_the_subcommand(capsys) -> None:
    code, out = _pose_cli(["joints", "--character", "dm_humanoid", "--json"], capsys)
    rows = json.loads(out)
    assert code == 0 and len(rows) == 21 and any(r["name"] == "right_knee" for r in rows)


def test_pose_check_never_prints_infinite_margins(capsys) -> None:
    for character in CHARACTERS:
        code, out = _pose_cli(["check", "--character", character], capsys)
        assert code == 0 and "inf" not in out and "nan" not in out, out
    hull = np.array([[0.0, 0.0], [0.2, 0.0]])                     # a line support (a foot on its edge)
    assert posetool.polygon_margin(np.array([0.1, 0.05]), hull) == pytest.approx(-0.05)


def test_cmu_preview_is_upright_as_the_sim_starts_it_and_the_camera_faces_it() -> None:
    prev = posetool.Preview("dm_cmu")
    cm = prev.character_model
    posetool.place_static(prev, cm.pose_angles("Stand"))
    w = World("flat", "dm_cmu", settle=0.0)
    q = slice(cm._root_free_qadr + 3, cm._root_free_qadr + 7)
    # the sim keeps the file's root orientation; so does the preview (within the sole levelling, < 3 deg)
    dot = abs(float(np.dot(prev.data.qpos[q], w.data.qpos[q])))
    assert 2 * math.degrees(math.acos(min(1.0, dot))) < 3.0
    head, pelvis = (prev.data.xpos[cm.body_id(cm.roles.body(b))] for b in ("head", "pelvis"))
    assert head[2] - pelvis[2] > 0.4                              # upright, not lying down
    fwd = cm.forward_world(prev.data)
    assert fwd @ np.array([0.0, -1.0, 0.0]) > 0.95                # faces -y (forward: +z of its root)
    # the front camera looks at its face: azimuth 180 + heading (-90) = 90, i.e. the camera stands at -y
    assert posetool.CAMERAS["front"][0] + math.degrees(math.atan2(fwd[1], fwd[0])) == pytest.approx(90.0, abs=3)


def test_snapshot_of_the_cmu_stand_pose_renders(tmp_path: Path) -> None:
    out = posetool.render_pose("Stand", tmp_path / "cmu.png", character="dm_cmu", width=160, height=120,
                               camera="front")
    import imageio.v3 as iio

    img = iio.imread(out)
    assert img.shape == (120, 160, 3) and img.std() > 5


# ---- falls while settling ---------------------------------------------------------------------------------
def test_a_fall_while_settling_is_reported_as_a_fall(tmp_path: Path) -> None:
    """The dm_control humanoid with its own weak motors' torque limits (no joints: block) falls during a 3 s
    settle (root 0.33 m of 1.29): the old code measured the standing height after settling, lying down, and
    reported falls: 0."""
    (tmp_path / "character.yaml").write_text(textwrap.dedent("""\
        name: weak_dm
        mjcf: {package: dm_control, path: suite/humanoid.xml}
        settle: 3.0
        """))
    w = World("flat", tmp_path / "character.yaml")
    m = w.measurements()
    assert m["falls"] == 1 and m.get("fell_while_settling") is True
    ev = [e for e in w.drain_events() if e["event"] == "fall"]
    assert ev and ev[0]["data"]["during"] == "settle"
    assert w.standing_height > 1.2                                # from the stand pose's kinematics


@pytest.mark.parametrize("character", ["dm_humanoid", "dm_cmu"])
def test_shipped_dm_characters_do_not_fall_while_settling(character: str) -> None:
    w = World("flat", character)
    assert w.measurements()["falls"] == 0
    assert w.root_height() > 0.95 * w.standing_height


# ---- scripts: attachments, crouch, reach ----------------------------------------------------------------------
def _namespace(character: str, scene: str):
    ctx = ScriptContext("x", character, ModelMirror(scene, character))
    return ctx, build_namespace(ctx)


def test_attach_link_with_an_unknown_link_or_object_fails_in_the_script_at_once() -> None:
    _ctx, ns = _namespace("dm_humanoid", "flat")
    with pytest.raises(ScriptAPIError, match="not a link of character 'dm_humanoid'"):
        ns["skeleton"].attachLink("RightForearm", "Ball")
    with pytest.raises(ScriptAPIError, match="cannot be attached"):
        ns["skeleton"].attachLink("RightArm", "Ball")             # a link alias, but the flat scene has no Ball


def test_attach_link_by_alias_reaches_the_sim_on_the_dm_humanoid() -> None:
    host = ScriptHost(ModelMirror("props", "dm_humanoid"), [], reload_check_s=0)
    world = World("props", "dm_humanoid")
    h = Harness(world, [("scripts", host)])
    ctx, ns = _namespace("dm_humanoid", "props")
    ns["skeleton"].attachLink("RightArm", "Ball")                 # resolves to right_hand, a weld exists
    h.run(0.1)
    world.attachments.attach("RightArm", "Ball")                  # the sim resolves the same alias
    assert ("right_hand", "Ball") in [(a["link"], a["obj"]) for a in world.attachments.state()]


CROUCH = '''
from gambol.scripting.helpers import crouch

class Duck:
    def step(self):
        if getTime() >= 0.1 and not getattr(self, "done", False):
            self.done = True
            self.angles = crouch(skeleton, 0.5, blend=0.0)
            emitEvent("crouch", **{k: float(v) for k, v in self.angles.items()})
'''


def test_crouch_works_by_roles_where_the_library_has_no_crouch_pose(tmp_path: Path) -> None:
    f = tmp_path / "duck.py"
    f.write_text(textwrap.dedent(CROUCH))
    host = ScriptHost(ModelMirror("flat", "dm_cmu"), [ControllerSpec(f, "Duck")], reload_check_s=0)
    world = World("flat", "dm_cmu")
    h = Harness(world, [("scripts", host)])
    h.run(0.5)
    ev = next(e for e in h.events if e["kind"] == "crouch")
    stand = world.poses.get("Stand").as_dict()
    # knee_flexion: +rtibiarx, 0.5 x 90 deg more than Stand; hip_flexion: -rfemurrx, 0.5 x 50 deg more
    assert math.degrees(ev["rtibiarx"] - stand["rtibiarx"]) == pytest.approx(45.0)
    assert math.degrees(ev["rfemurrx"] - stand["rfemurrx"]) == pytest.approx(-25.0)
    i = world.joint_index("rtibiarx")
    assert math.degrees(world.layer_stack.applied.q[i] - stand["rtibiarx"]) == pytest.approx(45.0, abs=0.5)


def test_crouch_on_a_character_without_leg_roles_is_an_error_not_a_no_op() -> None:
    raw = str(resolve_character("dm_humanoid").mjcf)
    from gambol.scripting.helpers import crouch

    _ctx, ns = _namespace(raw, "flat")
    with pytest.raises(ScriptAPIError, match=r"chains\.right_leg\.hip_flexion"):
        crouch(ns["skeleton"], 0.5)


REACH = '''
class Reach:
    target = [0.0, 0.0, 0.0]

    def step(self):
        if getTime() >= 0.2:
            skeleton.setIKTarget(self.target, effector="right_hand", gravity=True)
'''


def test_dm_humanoid_reaches_by_set_ik_target_within_2_cm(tmp_path: Path) -> None:
    f = tmp_path / "reach.py"
    f.write_text(textwrap.dedent(REACH))
    world = World("flat", "dm_humanoid")
    start = world.site_position("right_hand")
    target = (start + np.array([0.15, 0.05, 0.12])).tolist()
    host = ScriptHost(ModelMirror("flat", "dm_humanoid"), [ControllerSpec(f, "Reach", params={"target": target})],
                      reload_check_s=0)
    h = Harness(world, [("scripts", host)])
    h.run(2.0)
    err = float(np.linalg.norm(world.site_position("right_hand") - np.array(target)))   # from the sim's MjData
    assert err < 0.02, err
    assert world.measurements()["falls"] == 0
    assert not [e for e in h.events if e["kind"] == "error" and e.get("what") != "overrun"]


# ---- balance -------------------------------------------------------------------------------------------------
def test_balance_survives_a_push_that_topples_pd_alone_on_the_dm_humanoid() -> None:
    """One direction of bench/push_roles.py (+x): measured PD alone 50 N, balance 65 N (docs/character.md)."""
    sys.path.insert(0, str(ROOT / "bench"))
    try:
        from push_roles import survives
    finally:
        sys.path.remove(str(ROOT / "bench"))
    assert not survives("dm_humanoid", 60.0, "+x", "off")
    assert survives("dm_humanoid", 60.0, "+x", "balance")
