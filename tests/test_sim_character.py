"""The shipped humanoid and scenes: model facts read from the compiled model, and standing on PD alone."""

from __future__ import annotations

import math

import mujoco
import numpy as np
import pytest

from gambol.sim.character import ASSETS, resolve_character
from gambol.sim.world import World

REQUIRED_BODIES = ["Pelvis", "Torso", "Head", "RightArm", "RightForearm", "RightHand", "LeftArm", "LeftForearm",
                   "LeftHand", "RightThigh", "RightShin", "RightFoot", "LeftThigh", "LeftShin", "LeftFoot"]


@pytest.fixture(scope="module")
def world() -> World:
    return World("flat")


def test_model_facts(world: World) -> None:
    m = world.model
    mass = float(m.body_subtreemass[world.root_id])
    assert 60.0 <= mass <= 75.0
    for name in REQUIRED_BODIES:
        assert name in world.character_bodies
    assert world.character_root == "Pelvis"
    assert len(world.joint_names) >= 25
    expected = {"waist_x", "waist_y", "waist_z", "neck_x", "neck_y"}
    for side in ("right", "left"):
        expected |= {f"{side}_shoulder_x", f"{side}_shoulder_y", f"{side}_shoulder_z", f"{side}_elbow",
                     f"{side}_hip_x", f"{side}_hip_y", f"{side}_hip_z", f"{side}_knee", f"{side}_ankle_y",
                     f"{side}_ankle_x"}
    assert expected <= set(world.joint_names)
    for site in ("right_hand_site", "left_hand_site", "right_foot_site", "left_foot_site", "head_site"):
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site) >= 0
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    assert m.opt.timestep == pytest.approx(0.002)
    # root unactuated, one PD actuator per hinge with the torque limit of character.yaml
    assert m.jnt_type[m.body_jntadr[world.root_id]] == mujoco.mjtJoint.mjJNT_FREE
    cfg = world.character_cfg["joints"]
    for i, name in enumerate(world.joint_names):
        a = world.joints.act_ids[i]
        assert m.actuator_trnid[a, 0] == world.joints.jnt_ids[i]
        assert m.actuator_forcerange[a, 1] == pytest.approx(cfg[name]["torque"])


def test_height_and_standing_height(world: World) -> None:
    mujoco.mj_kinematics(world.model, world.data)
    head = world.data.site_xpos[mujoco.mj_name2id(world.model, mujoco.mjtObj.mjOBJ_SITE, "head_site")]
    top = head[2] + 0.10                      # head sphere radius
    assert 1.6 <= top <= 1.8
    # the yaml's standing height is what the settled Stand pose measures
    assert world.standing_height == pytest.approx(world.measured_standing_height, abs=0.005)


def test_ankle_stiffness_exceeds_toppling_stiffness(world: World) -> None:
    m, d = world.model, world.data
    mujoco.mj_forward(m, d)
    mass = float(m.body_subtreemass[world.root_id])
    com_height = float(d.subtree_com[world.root_id][2])
    ankles = world.joints.ks[[world.joint_index("right_ankle_y"), world.joint_index("left_ankle_y")]].sum()
    assert ankles > mass * 9.81 * com_height


def test_skis_are_dormant_and_massless() -> None:
    # read the character's own MJCF (the modifiers may add their own geoms when composing)
    m = mujoco.MjModel.from_xml_path(str(resolve_character("humanoid").mjcf))
    for name in ("right_ski", "left_ski"):
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, name)
        assert g >= 0
        assert m.geom_conaffinity[g] == 0 and m.geom_contype[g] != 0     # in the tree, colliding with nothing
        size = m.geom_size[g]
        assert 2 * size[0] >= 0.9
    total_with = float(m.body_subtreemass[1])
    assert total_with == pytest.approx(70.6, abs=1e-6)            # the geoms' masses only: skis add none


def test_no_self_collision_between_adjacent_parts(world: World) -> None:
    m = world.model
    char_geoms = [g for g in range(m.ngeom) if world._char_mask[m.geom_bodyid[g]] and m.geom_conaffinity[g]]

    def collide(a: int, b: int) -> bool:
        return bool((m.geom_contype[a] & m.geom_conaffinity[b]) or (m.geom_contype[b] & m.geom_conaffinity[a]))

    by_name = {m.geom(g).name: g for g in char_geoms}
    assert not collide(by_name["right_thigh"], by_name["right_shin"])
    assert not collide(by_name["chest"], by_name["right_upper_arm"])
    assert collide(by_name["right_shin"], by_name["left_shin"])        # the legs do not pass through each other
    floor = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "floor")
    for g in char_geoms:
        assert collide(g, floor), m.geom(g).name


def test_mirror_map(world: World) -> None:
    assert world.mirror["right_knee"] == ("left_knee", 1.0)
    assert world.mirror["left_shoulder_x"] == ("right_shoulder_x", 1.0)
    assert world.mirror["waist_z"] == ("waist_z", -1.0)
    # the axes really are mirror images: the same angle on both sides gives mirrored hand positions
    m = world.model
    d = mujoco.MjData(m)
    d.qpos[:] = m.qpos0
    for j, deg in (("right_shoulder_x", 40), ("left_shoulder_x", 40), ("right_shoulder_y", 30),
                   ("left_shoulder_y", 30), ("right_shoulder_z", 20), ("left_shoulder_z", 20),
                   ("right_elbow", 60), ("left_elbow", 60)):
        d.qpos[world.joints.qadr[world.joint_index(j)]] = math.radians(deg)
    mujoco.mj_kinematics(m, d)
    r = d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "right_hand_site")]
    left = d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "left_hand_site")]
    assert r[1] < -0.2                     # abduction moves the right hand out to the right (-y)
    assert np.allclose(r * [1, -1, 1], left, atol=1e-9)


def test_sign_conventions(world: World) -> None:
    m = world.model
    d = mujoco.MjData(m)

    def site_after(joint: str, deg: float, site: str) -> np.ndarray:
        d.qpos[:] = m.qpos0
        d.qpos[world.joints.qadr[world.joint_index(joint)]] = math.radians(deg)
        mujoco.mj_kinematics(m, d)
        return d.site_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, site)].copy()

    rest = site_after("right_knee", 0, "right_foot_site")
    assert site_after("right_knee", 60, "right_foot_site")[0] < rest[0] - 0.1      # knee flexion: foot back
    hand = site_after("right_shoulder_y", 0, "right_hand_site")
    assert site_after("right_shoulder_y", 90, "right_hand_site")[0] > hand[0] + 0.4   # arm forward
    head = site_after("waist_y", 0, "head_site")
    assert site_after("waist_y", 30, "head_site")[0] > head[0] + 0.1                  # bend forward
    assert site_after("waist_x", 20, "head_site")[1] > head[1] + 0.05                 # lean left (+y)
    toe = site_after("right_ankle_y", 0, "right_toe_site")
    assert site_after("right_ankle_y", 20, "right_toe_site")[2] > toe[2] + 0.02       # toes up


@pytest.mark.parametrize("scene,props", [("dunk", ["Ball", "Rim", "Backboard", "Pole"]), ("block", ["Ball"]),
                                         ("props", ["Box", "Ball"]), ("flat", [])])
def test_scenes_compose_with_names_unchanged(scene: str, props: list[str]) -> None:
    w = World(scene, settle=0.0)
    for name in props:
        assert name in w.prop_bodies
    for name in REQUIRED_BODIES:
        assert name in w.body_names
    assert set(w.final_bodies()) == set(w.body_names)
    assert (ASSETS / "scenes" / f"{scene}.xml").is_file()


def test_rim_height_and_score_region() -> None:
    w = World("dunk", settle=0.0)
    rim = w.final_bodies()["Rim"]
    assert 2.0 <= rim[2] <= 2.4
    assert any(s.name == "score" and s.event == "score" for s in w._sensors)


def test_stand_holds_ten_seconds_on_pd_alone() -> None:
    w = World("flat")
    h0 = w.standing_height
    lowest = math.inf
    for _ in range(1000):
        w.tick()
        lowest = min(lowest, w.root_height())
    assert lowest > 0.9 * h0, f"pelvis dropped to {lowest:.3f} m of {h0:.3f} m"
    assert not [e for e in w.drain_events() if e["event"] in ("fall", "error")]
    st = w.state()
    support = st["support"].reshape(-1, 2)
    assert len(support) >= 4                               # both feet flat: a real polygon
    com = st["com"][:2]
    assert support[:, 0].min() < com[0] < support[:, 0].max()


def test_bad_character_yaml_names_file_and_line(tmp_path) -> None:
    import shutil

    from gambol.yamlio import YamlError

    src = ASSETS / "characters" / "humanoid"
    dst = tmp_path / "hum"
    shutil.copytree(src, dst)
    text = (dst / "character.yaml").read_text()
    lines = text.splitlines()
    k = next(i for i, line in enumerate(lines) if line.startswith("  right_knee:"))
    lines[k] = lines[k].replace("ks: 800", "ks: -5")
    (dst / "character.yaml").write_text("\n".join(lines) + "\n")
    with pytest.raises(YamlError) as info:
        World("flat", dst)
    assert f"character.yaml:{k + 1}:" in str(info.value) and "right_knee" in str(info.value)
    lines[k] = lines[k].replace("ks: -5", "ks: 800").replace("right_knee", "right_kneee")
    (dst / "character.yaml").write_text("\n".join(lines) + "\n")
    with pytest.raises(YamlError) as info:
        World("flat", dst)
    assert f"character.yaml:{k + 1}:" in str(info.value) and "right_kneee" in str(info.value)
