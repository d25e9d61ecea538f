"""launch/walk3d.yaml: the SIMBICON walk in 3D (no planar mode), balancing sideways and holding its heading;
the stick's turn turns it; the roll and yaw upright terms and sideways balance are checked at load; the quicker
step (a swing cut short when the COM moves fast toward the swing side) and the counterweight (the free leg swung
out when the COM heads out over the stance foot, a banded term) take sideways pushes it fell to before."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from gambol.sequence import Catalog, SequenceError, Sequencer, load_book
from gambol.sequence.model import Balance, Upright
from gambol.sim.harness import Harness
from gambol.sim.world import World
from tests.test_sequence_loader import line_of
from tests.test_sequence_steer import write_walker

PUSHES = ("[{t: 10, body: Torso, force: [100, 0, 0], duration: 0.2},"
          " {t: 20, body: Torso, force: [-100, 0, 0], duration: 0.2}]")


def test_walk3d_launch_walks_ten_metres_straight_in_3d_through_pushes(launch) -> None:
    run = launch("walk3d", "--headless", "--lockstep", "--set", f"sim.pushes={PUSHES}")
    assert run.wait(180) == 0, run.output()
    report = run.report()
    m = report["measurements"]
    seq = report["node_reports"]["sequencer"]
    pelvis = report["bodies"]["Pelvis"]
    print(f"\nwalk3d: pelvis at ({pelvis[0]:.2f}, {pelvis[1]:.2f}) after 30 s with 100 N pushes forward at 10 s and "
          f"back at 20 s; lowest root {m['min_root_height'] / m['standing_height']:.1%}; heading trim "
          f"{seq['steer']['heading_trim_deg']} deg")
    assert report["sim_time"] >= 30.0 - 1e-6 and m["pushes"] == 2
    assert m["falls"] == 0 and m["instabilities"] == 0
    assert pelvis[0] >= 10.0 and abs(pelvis[1]) <= 1.0  # forward, and straight
    assert m["min_root_height"] >= 0.7 * m["standing_height"]
    kinds = seq["transitions_by_kind"]
    assert kinds["contact"] >= 40 and abs(kinds["contact"] - kinds["timer"]) <= 2  # a real walk: steps land
    assert not [e for e in report["events"] if e["kind"] == "physics" and e.get("op") == "planar"]


def _steer(turn: float) -> dict:
    return {"kind": "ControllerCommand", "op": "command", "name": "steer", "target": "sequencer",
            "args": {"speed": 0.0, "turn": turn}, "source": "director"}


@pytest.mark.parametrize("turn, seconds, goal_deg", [(1.0, 3.0, 60.0), (-1.0, 6.0, -120.0)])
def test_the_turn_request_turns_the_walk(turn: float, seconds: float, goal_deg: float) -> None:
    world = World("flat")
    catalog = Catalog.from_world(world)
    seq = Sequencer(load_book(["walk3d"], catalog), catalog, sequence="walk3d")
    harness = Harness(world, [("sequencer", seq)])
    out = harness.controllers[0][2]
    root = world.body_id("Pelvis")
    track = []
    t_start, t_stop, t_end = 8.0, 8.0 + seconds, 8.0 + seconds + 10.0
    while world.time < t_end - 1e-9:
        k = int(round(world.time * 100))
        if k == int(t_start * 100):
            seq.on_command(_steer(turn), out)
        if k == int(t_stop * 100):
            seq.on_command(_steer(0.0), out)
        harness.tick()
        track.append(world.data.xpos[root, :2].copy())
    assert world.measurements()["falls"] == 0
    steer = seq.summary()["steer"]
    assert steer["heading_goal_deg"] == pytest.approx(goal_deg, abs=1.0)  # 20 deg/s at full stick
    # where it travels over the last 5 s, measured from the pelvis track
    a, b = np.asarray(track[-500]), np.asarray(track[-1])
    travel = math.degrees(math.atan2(b[1] - a[1], b[0] - a[0]))
    print(f"\nturn {turn:+.0f} for {seconds} s: heading goal {steer['heading_goal_deg']} deg, travels at "
          f"{travel:.1f} deg, {np.linalg.norm(b - a) / 5:.2f} m/s")
    assert abs((travel - goal_deg + 180) % 360 - 180) <= 15.0
    assert np.linalg.norm(b - a) / 5.0 >= 0.3  # still walking after the turn


def test_mirrored_states_flip_sideways_balance_and_keep_the_other_terms() -> None:
    catalog = Catalog.from_world(World("flat"))
    states = load_book(["walk3d"], catalog).sequences["walk3d"].states
    right = {t.joint: t for t in states["RightSwing"].feedback}
    left = {t.joint: t for t in states["LeftSwing"].feedback}
    assert isinstance(right["right_hip_x"], Balance) and isinstance(left["left_hip_x"], Balance)
    # sideways distances change sign in the mirror (hip_x is abduction on both sides)
    assert (left["left_hip_x"].cd, left["left_hip_x"].cv) == (-right["right_hip_x"].cd, -right["right_hip_x"].cv)
    assert left["left_hip_x"].ref == ("RightFoot",)
    assert (left["left_hip_y"].cd, left["left_hip_y"].cv) == (right["right_hip_y"].cd, right["right_hip_y"].cv)
    for joint, axis in (("hip_y", "pitch"), ("hip_x", "roll"), ("hip_z", "yaw")):
        r, lt = right[f"left_{joint}"], left[f"right_{joint}"]
        assert isinstance(r, Upright) and isinstance(lt, Upright) and r.axis == lt.axis == axis
        assert (r.kp, r.kd, r.track) == (lt.kp, lt.kd, lt.track)


@pytest.mark.parametrize("term, steer, needle, message", [
    ("upright: {joint: left_hip_x, axis: sideways}", "", "axis: sideways", "upright axis must be pitch, roll or yaw"),
    ("upright: {joint: left_knee, axis: roll}", "", "left_knee", "does not turn about the forward axis"),
    ("upright: {joint: left_hip_x, axis: roll, pitch: 3}", "", "left_hip_x", "`pitch` is for axis pitch"),
    ("upright: {joint: left_hip_z, axis: yaw, roll: 3}", "", "left_hip_z", "`roll` is for axis roll"),
    ("upright: {joint: left_hip_x, axis: roll, track: 1}", "", "left_hip_x", "`track` is for axis yaw"),
    ("upright: {joint: left_hip_z, axis: yaw, track: -1}", "", "left_hip_z", "track must be"),
    ("upright: {joint: left_hip_x, axis: roll}", "    steer: {lean_per_speed: 5, lean_range: [-4, 8], turn_rate: 20}",
     "steer:", "steer.turn_rate turns the heading"),
])
def test_bad_roll_and_yaw_terms_name_file_and_line(tmp_path: Path, term: str, steer: str, needle: str,
                                                   message: str) -> None:
    p = write_walker(tmp_path, steer=steer, term=term)
    catalog = Catalog.from_world(World("flat"))
    with pytest.raises(SequenceError) as info:
        load_book([p], catalog)
    assert str(info.value).startswith(f"{p}:{line_of(p, needle)}:"), str(info.value)
    assert message in str(info.value), str(info.value)


def _pushed_walk(t: float, force_y: float, seconds: float, counterweight: bool = True) -> tuple[World, Sequencer]:
    """`gambol bench walk`'s trial: walk3d in process, lockstep, seed 0, a 0.2 s torso push at t; stops at a fall.
    ``counterweight=False``: the same walk with its banded (push-only) terms taken out."""
    world = World("flat", seed=0, pushes=[{"t": t, "body": "Torso", "force": [0.0, force_y, 0.0], "duration": 0.2}])
    catalog = Catalog.from_world(world)
    book = load_book(["walk3d"], catalog)
    if not counterweight:
        for st in book.sequences["walk3d"].states.values():
            st.feedback = [f for f in st.feedback if not (isinstance(f, Balance) and f.band is not None)]
    seq = Sequencer(book, catalog, sequence="walk3d")
    harness = Harness(world, [("sequencer", seq)])
    while world.time < seconds - 1e-9 and not world.measurements()["falls"]:
        harness.tick()
    return world, seq


# the sideways 100 N cells of `gambol bench walk` that the walk fell to before the quicker step (issue 18 item 4;
# docs/sequences.md has the whole table, before and after): survived = no fall within the bench's 6 s
@pytest.mark.parametrize("direction, t", [("left", 11.0), ("left", 11.5), ("right", 9.5), ("right", 10.0),
                                          ("right", 11.5), ("right", 12.0)])
def test_walk3d_steps_out_of_100n_sideways_pushes_it_fell_to_before(direction: str, t: float) -> None:
    world, seq = _pushed_walk(t, 100.0 if direction == "left" else -100.0, t + 6.0)
    m = world.measurements()
    kinds = seq.summary()["transitions_by_kind"]
    low = m["min_root_height"] / world.standing_height
    banded = seq.summary()["banded_ticks"]
    print(f"\n100 N {direction} at {t} s: falls {m['falls']}, lowest root {low:.1%}, "
          f"quick steps {kinds.get('sensor', 0)}, counterweight ticks {banded}")
    assert m["pushes"] == 1 and m["instabilities"] == 0
    assert m["falls"] == 0 and world.time >= t + 6.0 - 1e-6
    # a push response did act: the quicker step (the COM moving toward a swing side) or the counterweight
    assert kinds.get("sensor", 0) + banded >= 1


# the two sideways 100 N cells the quicker step left falling (left, 0.02-0.06 s into a right swing: toward the
# stance foot, where no crossover step can catch it): the counterweight holds them, and without it they fall
@pytest.mark.parametrize("t", [9.5, 12.0])
def test_the_counterweight_catches_100n_pushes_toward_the_stance_foot(t: float) -> None:
    world, seq = _pushed_walk(t, 100.0, t + 6.0)
    m = world.measurements()
    print(f"\n100 N left at {t} s: falls {m['falls']}, lowest root {m['min_root_height'] / world.standing_height:.1%}")
    assert m["pushes"] == 1 and m["instabilities"] == 0
    assert m["falls"] == 0 and world.time >= t + 6.0 - 1e-6
    assert seq.summary()["banded_ticks"] > 0
    bare, _ = _pushed_walk(t, 100.0, t + 6.0, counterweight=False)
    assert bare.measurements()["falls"] == 1  # the banded terms are what holds it


def test_the_counterweight_is_mirrored_and_swings_the_free_leg_out() -> None:
    catalog = Catalog.from_world(World("flat"))
    states = load_book(["walk3d"], catalog).sequences["walk3d"].states
    for name, hip in (("RightSwing", "right_hip_x"), ("RightStrike", "right_hip_x"), ("LeftSwing", "left_hip_x"),
                      ("LeftStrike", "left_hip_x")):
        terms = [f for f in states[name].feedback if isinstance(f, Balance) and f.joint == hip]
        place, weight = [f for f in terms if f.band is None], [f for f in terms if f.band is not None]
        assert len(place) == 1 and len(weight) == 1
        # the placement term moves the foot toward the COM, the counterweight the other way (outward)
        assert place[0].cd * weight[0].cd < 0 and place[0].cv * weight[0].cv < 0
        assert weight[0].band == states["RightSwing"].feedback[2].band  # hip_x: the same band on both sides


def test_the_quicker_step_is_mirrored_and_idle_in_an_unpushed_walk() -> None:
    catalog = Catalog.from_world(World("flat"))
    walk = load_book(["walk3d"], catalog).sequences["walk3d"]
    states = walk.states
    quick = {name: [t for t in states[name].transitions if t.trigger is not None]
             for name in ("RightSwing", "LeftSwing")}
    assert [t.trigger.name for t in quick["RightSwing"]] == ["right_quick_out"]
    assert [t.trigger.name for t in quick["LeftSwing"]] == ["left_quick_out"]
    assert quick["LeftSwing"][0].to == "LeftStrike" and quick["RightSwing"][0].after == quick["LeftSwing"][0].after
    # the right swing ends early when the COM moves right (toward the swing side), the left one when it moves left
    right, left = walk.sensors["right_quick_out"], walk.sensors["left_quick_out"]
    assert right.params["below"] == -left.params["above"] < 0
    world, seq = _pushed_walk(100.0, 0.0, 12.0)  # no push before 12 s
    assert world.measurements()["falls"] == 0
    assert "sensor" not in seq.summary()["transitions_by_kind"]  # an undisturbed walk never takes it
    assert seq.summary()["banded_ticks"] == 0  # nor the counterweight: its band holds the undisturbed walk


@pytest.mark.parametrize("band, message", [
    ("[5]", "band must be [low, high] in degrees"),
    ("[5, -5]", "band: low is above high"),
    ("[low, 5]", "must be a number"),
])
def test_a_bad_band_names_file_and_line(tmp_path: Path, band: str, message: str) -> None:
    term = f"balance: {{joint: waist_x, ref: LeftFoot, cd: -1, cv: -0.3, axis: left, frame: joint, band: {band}}}"
    p = write_walker(tmp_path, term=term)
    catalog = Catalog.from_world(World("flat"))
    with pytest.raises(SequenceError) as info:
        load_book([p], catalog)
    assert str(info.value).startswith(f"{p}:{line_of(p, 'band:')}:"), str(info.value)
    assert message in str(info.value), str(info.value)


def test_a_banded_term_adds_only_what_lies_outside_its_band() -> None:
    """theta = pose + (s - clamp(s, lo, hi)), s = cd*d + cv*v: nothing inside the band, the excess outside it."""
    from gambol.sequence.simbicon import apply_feedback
    from gambol.sequence.view import Names, StateView

    world = World("flat")
    catalog = Catalog.from_world(world)
    state = world.state()
    names = Names()
    names.update(state, catalog.character_bodies)
    view = StateView(state, names, catalog.root)
    d = view.along(view.com - view.pos("LeftFoot"), "left")
    i = catalog.joint_index("right_hip_x")
    for lo, hi in ((-1.0, 1.0), (-1.0, 0.0), (0.0, 1.0)):   # rad: s = d (cd 1, cv 0) < 0: inside the first two
        term = Balance("right_hip_x", ("LeftFoot",), 1.0, 0.0, "left", "joint", band=(lo, hi))
        q = np.full(len(catalog.joint_names), 0.1)
        apply_feedback([term], q, np.zeros_like(q), np.zeros_like(q), view, catalog, 1.0)
        want = 0.1 + (d - min(max(d, lo), hi))
        assert q[i] == pytest.approx(want, abs=1e-12)
    assert d < 0  # standing: the COM is to the right of the left foot, so only the (0, 1) band lets it through
