"""Balance: 150 N x 0.2 s torso pushes in 8 directions, stepping for bigger pushes (measured in lockstep)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from gambol.benches.push import load_params, survives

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


def _first_steps(force: float, direction: str, params: dict, seconds: float = 3.0) -> list[dict]:
    """Every step the controller begins in a run: its side and the COM speed at lift-off."""
    world = World("flat", pushes=[push_spec(direction, force)])
    ctl = BalanceController(params)
    harness = Harness(world, [("balance", ctl)])
    steps: list[dict] = []
    mode = ctl.mode
    while world.time < 2.0 + seconds:
        view = StateView(harness.tick())
        if ctl.mode == "swing" and mode != "swing":
            steps.append({"side": ctl.swing_side, "speed": float(np.linalg.norm(view.com_vel[:2]))})
        mode = ctl.mode
    return steps


def test_a_fast_sideways_push_gets_an_early_side_step_by_the_foot_on_its_side() -> None:
    # 300 N toward +y with an early first step: the body is still between the feet when the step starts (the
    # capture point not yet off centre), so the side comes from the COM velocity: the left foot steps out.
    # (The old choice, the less loaded foot, swung the right foot inward first: a wasted step.)
    fast = {"early_speed": 0.3, "early_margin": -0.05, "max_width": 0.8}
    steps = _first_steps(300.0, "+y", {**fast, "side_step": True})
    assert steps and steps[0]["side"] == "left", steps
    steps = _first_steps(300.0, "-y", {**fast, "side_step": True})
    assert steps and steps[0]["side"] == "right", steps
    # side_step off (the default): the old choice, the right foot first
    assert _first_steps(300.0, "+y", fast)[0]["side"] == "right"


def test_early_first_step_only_for_a_fast_push() -> None:
    # early_speed gates the early first step: a 150 N push (the COM stays under ~0.45 m/s) is taken by the
    # ankles and hips without a step, while the same early margin without the gate steps at once
    gated = {"early_speed": 0.5, "early_margin": -0.05}
    assert _first_steps(150.0, "+y", gated) == []
    assert _first_steps(150.0, "+y", {"first_step_margin": -0.05}) != []
    assert survives(150.0, "+y", "python", params=gated)


def test_step_gain_lands_farther_beyond_the_capture_point() -> None:
    # the landing plan: rel lengthened by step_bias + step_gain |com_vel|; the same State, two gains
    world = World("flat", pushes=[push_spec("+x", 300.0)])
    ctl = BalanceController({})
    harness = Harness(world, [("balance", ctl)])
    while ctl.mode != "swing" and world.time < 4.0:
        state = harness.tick()
    assert ctl.mode == "swing"
    view = StateView(state)
    speed = float(np.linalg.norm(view.com_vel[:2]))
    H2 = np.array([[1.0, 0.0], [0.0, 1.0]])
    targets = []
    for gain in (0.0, 0.2):
        ctl.params["step_gain"] = gain
        targets.append(ctl._plan_landing(view, ctl.last["cp"], H2, 0.0, 0.0, ctl.last["omega"]))
    moved = float(np.linalg.norm(targets[1][:2] - targets[0][:2]))
    assert speed > 0.3
    # the extra length is along the step direction; a clamp may shorten it, never lengthen it
    assert 0.0 < moved <= 0.2 * speed + 1e-9, (moved, speed)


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


# the opt-in stepping set shipped as a params file (launch/params/stepping.yaml, docs/reactive.md section 8)
STEPPING_FILE = Path(__file__).resolve().parents[1] / "launch" / "params" / "stepping.yaml"


def _stepping_set() -> dict:
    return load_params(STEPPING_FILE)


# what the tenth session added to the set: the pelvis leans forward while a foot reaches back
_REACH_LEAN = ("reach_lean_deg", "reach_lean_from", "max_step_back")


def _without_reach_lean() -> dict:
    """The ninth session's stepping set: `land_outside` in, no reach lean (the default max_step_back)."""
    return {k: v for k, v in _stepping_set().items() if k not in _REACH_LEAN}


def _the_350n_set() -> dict:
    """The stepping set of the round before `land_outside` went in: it survives exactly 350 N in all 8
    directions, but not 250 N toward the backward diagonals (docs/reactive.md section 8)."""
    return {k: v for k, v in _without_reach_lean().items() if k != "land_outside"}


@pytest.mark.parametrize("direction", list(DIRECTIONS))
def test_the_350n_set_takes_350n_in_every_direction(direction: str) -> None:
    # issue 18 item 2: 350 N x 0.2 s on the torso survived with steps in all 8 directions (before: 6 of 8, the
    # forward diagonals fell; the shipped defaults: 0 of 8)
    assert survives(350.0, direction, "python", params=_the_350n_set())


@pytest.mark.parametrize("direction", ["-x+y", "-x-y"])
def test_the_stepping_set_takes_every_backward_diagonal_push_up_to_300n(direction: str) -> None:
    # the bench's figure needs every smaller push survived too: toward the backward diagonals the set without
    # land_outside fell at 250 N (the second foot landed inside the capture point and the COM rolled out past
    # it); landing 0.05 m outside it, every push of 200-300 N (25 N apart) is survived
    params = _without_reach_lean()
    assert params["land_outside"] > 0.0
    for force in (200.0, 225.0, 250.0, 275.0, 300.0):
        assert survives(force, direction, "python", params=params), f"fell at {force} N toward {direction}"
    assert not survives(250.0, direction, "python", params=_the_350n_set())


@pytest.mark.parametrize("direction", ["-x+y", "-x-y"])
def test_the_reach_lean_takes_every_backward_diagonal_push_up_to_375n(direction: str) -> None:
    # issue 18: the bench's 350 N needs every push of 25-350 N survived (25 N apart) and the bisection above it;
    # toward the backward diagonals the set without the reach lean fell from 325 N on (the swing hip at its
    # -30 deg extension limit, the steps landed short behind a body still moving back). Pitched forward while a
    # foot reaches back, the pelvis carries that limit round: every push of 200-375 N is survived
    params = _stepping_set()
    assert params["reach_lean_deg"] > 0.0
    for force in (200.0, 225.0, 250.0, 275.0, 300.0, 325.0, 350.0, 375.0):
        assert survives(force, direction, "python", params=params), f"fell at {force} N toward {direction}"
    assert not survives(325.0, direction, "python", params=_without_reach_lean())


@pytest.mark.parametrize("direction", list(DIRECTIONS))
def test_the_stepping_set_takes_350n_in_every_direction(direction: str) -> None:
    # issue 18 item 2 with the shipped set (reach lean in): 350 N x 0.2 s survived in all 8 directions
    assert survives(350.0, direction, "python", params=_stepping_set())


def test_rear_step_brings_the_rear_foot_up_out_of_a_split_stance() -> None:
    # 300 N toward +x+y: the long first step leaves the feet ~1 m apart; the rear foot must step up before the
    # pelvis sinks to reach both (without rear_step the front foot stepped on and the pelvis dropped: a fall)
    params = _stepping_set()
    world = World("flat", pushes=[push_spec("+x+y", 300.0)])
    ctl = BalanceController(params)
    harness = Harness(world, [("balance", ctl)])
    while world.time < 5.0:
        harness.tick()
    assert ctl.rear_steps >= 1 and world.measurements()["falls"] == 0
    assert survives(300.0, "+x+y", "python", params=params)
    assert not survives(300.0, "+x+y", "python", params={**params, "rear_step": False})


def test_bench_params_file_is_checked_and_names_the_file(tmp_path: Path) -> None:
    bad = tmp_path / "bad.params.yaml"
    bad.write_text("balance:\n  nosuch: 1\n")
    with pytest.raises(ValueError, match="bad.params.yaml.*nosuch"):
        load_params(bad)
    bad.write_text("balance: [1, 2]\n")
    with pytest.raises(ValueError, match="bad.params.yaml"):
        load_params(bad)
    bad.write_bytes(b"\x00\x01\xff balance")  # binary: the file named, not a UnicodeDecodeError
    with pytest.raises(ValueError, match="bad.params.yaml: cannot read"):
        load_params(bad)
    assert _stepping_set()["rear_step"] is True


def test_the_shipped_params_file_is_found_by_its_documented_name_from_any_folder(tmp_path, monkeypatch) -> None:
    """`gambol bench push --params launch/params/stepping.yaml` (the option's help) from a folder without a
    launch/ of its own, as an installed gambol's user runs it: the shipped file (gambol.launch); a path that is
    there wins, and a missing one is still an error naming it."""
    from gambol.benches.push import load_params

    monkeypatch.chdir(tmp_path)
    assert load_params("launch/params/stepping.yaml")["side_step"] is True
    (tmp_path / "launch" / "params").mkdir(parents=True)
    (tmp_path / "launch" / "params" / "stepping.yaml").write_text("balance: {side_step: false}\n")
    assert load_params("launch/params/stepping.yaml") == {"side_step": False}
    with pytest.raises(ValueError, match="launch/params/nope.yaml: cannot read the params file"):
        load_params("launch/params/nope.yaml")
