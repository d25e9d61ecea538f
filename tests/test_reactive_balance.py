"""Balance: 150 N x 0.2 s torso pushes in 8 directions, stepping for bigger pushes (measured in lockstep)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from gambol.benches.push import survives

from gambol.reactive.balance import BalanceController
from gambol.reactive.geometry import polygon_signed_distance, quat_to_mat, rot_y, rot_z
from gambol.reactive.legs import LegModel, LegNames
from gambol.reactive.scenarios import DIRECTIONS, push_spec
from gambol.reactive.stateview import StateView
from gambol.sim.harness import Harness
from gambol.sim.world import World


@pytest.mark.parametrize("direction", list(DIRECTIONS))
def test_balance_survives_150N_in_every_direction(direction: str) -> None:
    assert survives(150.0, direction, "python"), f"fell after a 150 N x 0.2 s push toward {direction}"


def test_pd_alone_falls_where_balance_stands() -> None:
    # the same push without the controller: the stance on PD alone does not survive it
    assert not survives(150.0, "+x", "off")
    assert not survives(150.0, "-x", "off")


def _steps(force: float, direction: str, params: dict) -> tuple[bool, int]:
    world = World("flat", pushes=[push_spec(direction, force)])
    ctl = BalanceController(params)
    harness = Harness(world, [("balance", ctl)])
    low = 0.6 * world.standing_height
    character = frozenset(world.character_bodies)
    steps = 0
    ok = True
    mode = ctl.mode
    while world.time < 5.0:
        view = StateView(harness.tick())
        if ctl.mode != mode and ctl.mode == "swing":
            steps += 1
        mode = ctl.mode
        if view.pos("Pelvis")[2] < low or view.bodies_touching_ground(character) - {"RightFoot", "LeftFoot"}:
            ok = False
            break
    return ok, steps


@pytest.mark.parametrize("direction,force", [("+x", 200.0), ("-x", 200.0)])
def test_stepping_saves_a_push_the_ankles_cannot(direction: str, force: float) -> None:
    # Measured reach (docs/reactive.md): forward and backward 200 N x 0.2 s are survived with steps; the brief's
    # 250-350 N aim is not reached in every direction (see `gambol bench push`).
    ok, steps = _steps(force, direction, {})
    assert ok and steps >= 1, f"{force} N toward {direction}: survived={ok}, steps={steps}"
    ok_no_step, _ = _steps(force, direction, {"stepping": False})
    assert not ok_no_step, "the ankle and hip strategies alone should not take this push"


def test_leg_kinematics_match_mujoco() -> None:
    # the controller's analytic legs (no MuJoCo) against MuJoCo's own forward kinematics
    import mujoco

    world = World("flat")
    rng = np.random.default_rng(3)
    for side in ("right", "left"):
        n = LegNames.humanoid(side)
        for j, lo, hi in ((n.hip_y, -0.3, 1.2), (n.hip_x, -0.3, 0.6), (n.hip_z, -0.3, 0.3), (n.knee, 0.1, 1.5),
                          (n.ankle_y, -0.5, 0.3), (n.ankle_x, -0.3, 0.3)):
            world.data.qpos[world.joints.qadr[world.joint_index(j)]] = rng.uniform(lo, hi)
    q = np.array([0.9, 0.1, -0.2, 0.3])
    world.data.qpos[3:7] = q / np.linalg.norm(q)
    mujoco.mj_forward(world.model, world.data)
    view = StateView(world.state())
    Rp = view.rot("Pelvis")
    for side in ("right", "left"):
        n = LegNames.humanoid(side)
        leg = LegModel.from_state(view, n, "Pelvis")
        a = [view.joint(j) for j in n.joints]
        np.testing.assert_allclose(leg.ankle_in_pelvis(*a[:4]), Rp.T @ (view.pos(n.foot) - view.pos("Pelvis")),
                                   atol=1e-9)
        np.testing.assert_allclose(leg.foot_rot(*a), Rp.T @ view.rot(n.foot), atol=1e-9)
        hy, hx, kn = leg.solve(leg.ankle_in_pelvis(a[0], a[1], 0.0, a[3]))
        np.testing.assert_allclose([hy, hx, kn], [a[0], a[1], a[3]], atol=1e-9)
        ay, ax = leg.flat_ankle(Rp, a[0], a[1], a[2], a[3], normal_world=view.rot(n.foot)[:, 2])
        np.testing.assert_allclose([ay, ax], [a[4], a[5]], atol=1e-9)


def test_geometry_helpers() -> None:
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert polygon_signed_distance(square, np.array([0.5, 0.5])) == pytest.approx(-0.5)
    assert polygon_signed_distance(square, np.array([2.0, 0.5])) == pytest.approx(1.0)
    assert polygon_signed_distance(square, np.array([2.0, 2.0])) == pytest.approx(math.sqrt(2.0))
    R = rot_z(0.3) @ rot_y(-0.2)
    w = math.cos(0.15)
    qz = np.array([w, 0.0, 0.0, math.sin(0.15)])
    np.testing.assert_allclose(quat_to_mat(qz), rot_z(0.3), atol=1e-12)
    assert R.shape == (3, 3)


def test_bad_params_name_the_field() -> None:
    from gambol.params import ParamError

    with pytest.raises(ParamError, match="unknown param 'kp_comm'"):
        BalanceController({"kp_comm": 1.0})
    with pytest.raises(ParamError, match="param 'swing_time'"):
        BalanceController({"swing_time": 0.0})
    with pytest.raises(ValueError, match="sole_center"):
        BalanceController({"sole_center": [0.1, 0.2]})


# the opt-in multi-step set of docs/reactive.md (not the default: it is unstable after some moderate pushes)
EARLY_STEPS = {"first_step_margin": -0.05, "step_margin": 0.0, "max_steps": 8, "settle_time": 0.05,
               "swing_time": 0.3, "max_step": 0.65, "max_width": 0.6}


@pytest.mark.parametrize("direction", ["+y", "-y"])
def test_an_early_first_step_takes_200n_sideways(direction: str) -> None:
    # the first step starts while the push is on, with both feet still down: the loaded foot steps out sideways
    ok, steps = _steps(200.0, direction, EARLY_STEPS)
    assert ok and steps >= 1, f"200 N toward {direction}: survived={ok}, steps={steps}"
    ok_default, _ = _steps(200.0, direction, {})
    assert not ok_default, "the default stepping (first step 0.08 m outside the support) falls here (measured)"
