"""Get up from prone, supine and the side to standing within 15 s simulated, twice, identically, and after real
falls in every direction, by the body's own torques (no help, no push in the sim's physics events) and with the
head off the ground; help, when an animator switches it on, is reported."""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from gambol.reactive.chain import ReactiveChain
from gambol.reactive.getup import GetUpController
from gambol.reactive.metrics import standing
from gambol.reactive.scenarios import DIRECTIONS, lay_down, push_spec
from gambol.reactive.stateview import StateView
from gambol.sim.harness import Harness
from gambol.sim.world import World

FEET = ("RightFoot", "LeftFoot")


def _get_up(how: str, seconds: float = 15.0) -> dict:
    world = World("flat", seed=0)
    lay_down(world, how)
    chain = ReactiveChain({})
    harness = Harness(world, [("reactive", chain)])
    character = frozenset(world.character_bodies)
    t0 = world.time
    limit = np.asarray(world.joints.torque, dtype=float)
    worst = 0.0
    digest = hashlib.sha256()
    first = None
    still_standing = False
    head_ticks = 0
    while world.time < t0 + seconds - 1e-9:
        state = harness.tick()
        head_ticks += "Head" in StateView(state).bodies_touching_ground(character)
        worst = max(worst, float(np.max(np.abs(world.data.actuator_force[world.joints.act_ids]) / limit)))
        digest.update(state["q"].tobytes())
        digest.update(state["body_pos"].tobytes())
        up = standing(StateView(state), FEET, character, 0.9)
        if up and first is None:
            first = world.time - t0
        still_standing = up
    getup = chain.stages["getup"]
    return {"first_standing_s": first, "standing_at_end": still_standing, "hash": digest.hexdigest(),
            "help": dict(getup.help_s), "events": [e for e in harness.events if e["kind"] in ("controller", "getup")],
            "physics": [e for e in harness.events if e["kind"] == "physics"], "stage": chain.stage,
            "torque_ratio_max": worst, "head_ticks": head_ticks}


@pytest.mark.parametrize("how", ["prone", "supine", "side", "side_left"])
def test_get_up_within_15_s_twice_identically(how: str) -> None:
    a = _get_up(how)
    b = _get_up(how)
    assert a["first_standing_s"] is not None and a["first_standing_s"] < 15.0, a
    assert a["standing_at_end"] and a["stage"] == "balance", (a["first_standing_s"], a["stage"])
    assert a["hash"] == b["hash"] and a["events"] == b["events"], "two runs of the same get-up differ"
    assert any(e.get("what") == "getup_done" for e in a["events"])
    assert a["torque_ratio_max"] <= 1.0 + 1e-9, a["torque_ratio_max"]   # the sim clamps at forcerange
    # by the body's own torques, from the back too: nothing in the controller's report, no push in the sim's
    # physics events
    assert a["help"] == {}, a["help"]
    assert a["physics"] == [], a["physics"][:3]
    # the face stays off the floor (issue 18: it touched for 21-23 ticks while the knees came under)
    assert a["head_ticks"] == 0, a["head_ticks"]


def test_the_assisted_supine_get_up_is_still_there_and_measured() -> None:
    """Param assist (the animator's hand, as spar uses it): the supine get-up with the helper forces, whose
    impulse is measured and reported, an event per help and its size in the controller's report."""
    world = World("flat", seed=0)
    lay_down(world, "supine")
    chain = ReactiveChain({"getup": {"assist": True}})
    harness = Harness(world, [("reactive", chain)])
    t0 = world.time
    while world.time < t0 + 12.0 - 1e-9:     # it stood at 9.3 s
        harness.tick()
    getup = chain.stages["getup"]
    assert chain.stage == "balance" and getup.which == "supine", (chain.stage, getup.which)
    assert getup.help_s.get("assist_Pelvis_Ns", 0.0) > 0.0, getup.help_s
    assert [e for e in harness.events if e["kind"] == "physics" and e.get("op") == "push"]


def test_the_assist_is_an_option_off_by_default() -> None:
    from gambol.reactive.getup import PRONE, PRONE_ASSISTED

    off = GetUpController({})
    assert off.params["prone"] == PRONE and not any("assist" in ph for ph in off.params["prone"])
    on = GetUpController({"assist": True})
    assert on.params["prone"] == PRONE_ASSISTED and any("assist" in ph for ph in on.params["prone"])
    assert not any("assist" in ph or "help_push" in ph for ph in off.params["supine"])
    assert any("assist" in ph for ph in on.params["supine"])
    own = [{"name": "x", "pose": {}}]
    assert GetUpController({"assist": True, "prone": own}).params["prone"] == own    # given: used as given


def test_phase_validation_names_the_phase() -> None:
    with pytest.raises(ValueError, match=r"prone\[0\] \(x\): unknown key 'hodl'"):
        GetUpController({"prone": [{"name": "x", "pose": {}, "hodl": 1}]})
    with pytest.raises(ValueError, match="unknown condition 'pelvis_abve'"):
        GetUpController({"supine": [{"name": "x", "pose": {}, "until": {"pelvis_abve": 0.5}}]})
    with pytest.raises(ValueError, match=r"side\[0\] \(x\): unknown key 'hodl'"):
        GetUpController({"side": [{"name": "x", "pose": {}, "hodl": 1}]})


@pytest.mark.parametrize("direction", sorted(DIRECTIONS))
def test_after_a_real_500_n_fall_it_gets_up_and_balances_again(direction: str) -> None:
    """The whole chain after a push the balance controller cannot hold (500 N x 0.2 s at 2 s), in every
    direction: protective fall, get up (a backward fall leaves it on its back: the wind-up and the roll turn it
    onto its chest first), standing with only the feet on the ground, and balance again, within 15 s of the
    push; no help in any direction, and the head never touches the ground (fall and get-up alike)."""
    world = World("flat", seed=0, pushes=[push_spec(direction, 500.0, t=2.0)])
    chain = ReactiveChain({})
    harness = Harness(world, [("reactive", chain)])
    character = frozenset(world.character_bodies)
    fell = False
    up_again = None
    head_ticks = 0
    while world.time < 17.0 - 1e-9:
        state = harness.tick()
        head_ticks += "Head" in StateView(state).bodies_touching_ground(character)
        fell = fell or world.measurements()["falls"] > 0
        if fell and up_again is None and standing(StateView(state), FEET, character, 0.9):
            up_again = world.time
    getup = chain.stages["getup"]
    print(f"\n{direction}: fell, standing again at {up_again} s with the {getup.which!r} sequence, help {getup.help_s}")
    assert fell, "500 N should be more than balance holds"
    assert up_again is not None and up_again < 17.0
    assert chain.stage == "balance" and standing(StateView(state), FEET, character, 0.9)
    # from the chest, the side or the back: the body's own torques, no help, no push in the sim's physics events
    assert getup.help_s == {}, getup.help_s
    pushes = [e for e in harness.events if e["kind"] == "physics" and e.get("op") == "push"]
    assert len(pushes) == 1 and pushes[0]["start"] < 2.01, pushes[:3]   # the scenario's own push only
    assert head_ticks == 0, f"the head touched the ground for {head_ticks} ticks"
    if direction in ("-x", "-x+y", "-x-y"):
        assert getup.which == "supine"      # the backward falls land on the back: the unaided supine get-up ran


@pytest.mark.parametrize("pushed", [False, True])
def test_a_walk_keeps_the_legs_and_the_chain_still_catches_its_fall(pushed: bool) -> None:
    """The director hands the legs to a selected sequence (the chain goes idle); idle, the chain does not take
    them back while the walk drives them, and a push that fells the walker still gets the protective fall, the
    get-up and balance."""
    from gambol.sequence import Catalog, Sequencer, load_book

    push = [{"t": 8.0, "body": "Torso", "force": [0.0, 400.0, 0.0], "duration": 0.2}] if pushed else []
    world = World("flat", seed=0, pushes=push)
    catalog = Catalog.from_world(world)
    walk = Sequencer(load_book(["walk3d"], catalog), catalog, sequence="walk3d")
    chain = ReactiveChain({"activation": "interactive"})
    harness = Harness(world, [("sequencer", walk), ("reactive", chain)])
    for k in range(2000):
        if k == 50:  # what the director sends when pad x selects the walk
            chain.on_command({"op": "select", "name": "idle", "source": "director"}, harness.controllers[1][2])
        harness.tick()
    stages = [e["selected"] for e in harness.events if e["kind"] == "controller" and e.get("what") == "selected"
              and e["source"] == "reactive"]        # the chain's stages, not the sequencer's selections
    x = float(world.data.xpos[world.body_id("Pelvis"), 0])
    if not pushed:
        assert stages == ["balance", "idle"] and world.measurements()["falls"] == 0
        assert x >= 8.0, x  # it walked: the balance stage did not hold the legs
    else:
        assert world.measurements()["falls"] == 1
        assert stages == ["balance", "idle", "fall", "getup", "balance"], stages


def test_after_the_get_up_the_director_resumes_the_walk() -> None:
    """A walk the user selected, felled by a push: the chain falls, gets up and balances; after
    resume_after_getup s of balance the director selects the walk again (as pad x would) and it walks on, in
    whatever direction the character faces now."""
    from gambol.nodes.director import Director

    from gambol.sequence import Catalog, Sequencer, load_book

    world = World("flat", seed=0, pushes=[{"t": 8.0, "body": "Torso", "force": [0.0, 400.0, 0.0], "duration": 0.2}])
    catalog = Catalog.from_world(world)
    walk = Sequencer(load_book(["walk3d"], catalog), catalog)
    chain = ReactiveChain({"activation": "interactive"})
    director = Director(reactive=("reactive",), reactive_selected="reactive", resume_after_getup=1.0)
    harness = Harness(world, [("director", director), ("sequencer", walk), ("reactive", chain)], route=True)
    pelvis = world.body_id("Pelvis")
    resumed_at: np.ndarray | None = None
    for k in range(4000):
        if k == 50:  # pad x
            director.on_command({"name": "select_sequence", "value": 1.0, "args": {"sequence": "walk3d"}},
                                harness.controllers[0][2])
        harness.tick()
        if resumed_at is None and any(e.get("what") == "resume_sequence" for e in harness.events):
            resumed_at = world.data.xpos[pelvis, :2].copy()
    stages = [e["selected"] for e in harness.events if e["kind"] == "controller" and e.get("what") == "selected"
              and e["source"] == "reactive"]        # the chain's stages, not the sequencer's selections
    assert stages == ["balance", "idle", "fall", "getup", "balance", "idle"], stages  # idle: the walk has the legs
    assert resumed_at is not None
    travelled = float(np.linalg.norm(world.data.xpos[pelvis, :2] - resumed_at))
    assert world.measurements()["falls"] == 1      # it walked on without falling again
    assert travelled > 2.0, travelled


@pytest.mark.parametrize("how", ["side", "side_left"])
def test_from_the_side_it_rolls_onto_its_chest_by_its_own_torques(how: str) -> None:
    """The side sequence's roll (issue 18: roll to prone if needed) is the body's own work: no push, no help
    of any kind while it rolls, and the torso ends chest down; mirrored when the other side is up."""
    world = World("flat", seed=0)
    lay_down(world, how)
    chain = ReactiveChain({})
    harness = Harness(world, [("reactive", chain)])
    getup = chain.stages["getup"]
    chest_down_at = None
    for _ in range(600):
        state = harness.tick()
        if getup.which == "side" and getup.sequence[getup.phase]["name"] != "roll":
            chest_down_at = world.time
            break
        assert not getup.help_s, getup.help_s
    assert chest_down_at is not None, "the roll did not end"
    assert float(StateView(state).rot("Torso")[2, 0]) < -0.6     # forward axis down: on its chest
    assert not [e for e in harness.events if e["kind"] == "physics"], "a push during the roll"


def test_mirrored_pose_swaps_sides_and_negates_the_sideways_joints() -> None:
    from gambol.reactive.getup import ROLL, mirrored

    m = mirrored(ROLL["pose"])
    assert m["right_shoulder_y"] == ROLL["pose"]["left_shoulder_y"] and "left_shoulder_y" not in m
    assert m["waist_z"] == -ROLL["pose"]["waist_z"] and m["waist_y"] == ROLL["pose"]["waist_y"]
    assert mirrored(m) == ROLL["pose"]


@pytest.mark.parametrize("how", ["supine"])
def test_from_the_back_it_rolls_onto_its_chest_by_its_own_torques(how: str) -> None:
    """The supine sequence's wind-up and roll (issue 18: get up from the back without help): no push, no help of
    any kind; the roll brings the torso three quarters over (propped on the left hand) and `arms_up`, the first
    prone phase, lets it onto its chest (the old roll_over stopped a third of the way and rolled back)."""
    world = World("flat", seed=0)
    lay_down(world, how)
    chain = ReactiveChain({})
    harness = Harness(world, [("reactive", chain)])
    getup = chain.stages["getup"]
    rolled, chest = 1.0, 1.0
    for _ in range(1000):
        state = harness.tick()
        assert not getup.help_s, getup.help_s
        if getup.which != "supine":
            continue
        name = getup.sequence[getup.phase]["name"]
        fwd_z = float(StateView(state).rot("Torso")[2, 0])     # the torso's forward axis: -1 = on its chest
        if name == "roll_over":
            rolled = min(rolled, fwd_z)
        elif name == "arms_up":
            chest = min(chest, fwd_z)
        elif name not in ("wind",):
            break
    assert getup.attempts == 1 and getup.sequence[getup.phase]["name"] == "knees_under", getup.log
    assert rolled < -0.4, rolled                # past the side (the old roll_over: +0.59 at best)
    assert chest < -0.9, chest                  # on its chest when the prone phases go on
    assert not [e for e in harness.events if e["kind"] == "physics"], "a push during the roll"


def test_a_walking_fall_onto_the_back_gets_up_unaided_on_the_first_attempt() -> None:
    """walk3d felled by a 400 N push to the right at 8.25 s lands on its back (before: the assisted lift,
    1294 N s): the supine get-up by its own torques stands on the first attempt within 15 s of the push."""
    from gambol.sequence import Catalog, Sequencer, load_book

    world = World("flat", seed=0, pushes=[{"t": 8.25, "body": "Torso", "force": [0.0, -400.0, 0.0], "duration": 0.2}])
    catalog = Catalog.from_world(world)
    walk = Sequencer(load_book(["walk3d"], catalog), catalog, sequence="walk3d")
    chain = ReactiveChain({"activation": "interactive"})
    harness = Harness(world, [("sequencer", walk), ("reactive", chain)])
    character = frozenset(world.character_bodies)
    up_at = None
    for k in range(int((8.25 + 15.0) * 100)):
        if k == 50:  # what the director sends when pad x selects the walk
            chain.on_command({"op": "select", "name": "idle", "source": "director"}, harness.controllers[1][2])
        state = harness.tick()
        if up_at is None and world.time > 8.25 and chain.stage in ("getup", "balance") \
                and chain.stages["getup"].attempts and standing(StateView(state), FEET, character, 0.9):
            up_at = world.time
    getup = chain.stages["getup"]
    assert getup.which == "supine" and getup.attempts == 1, (getup.which, getup.attempts)
    assert up_at is not None and up_at - 8.25 < 15.0, up_at
    assert chain.stage == "balance" and getup.help_s == {}, (chain.stage, getup.help_s)
    pushes = [e for e in harness.events if e["kind"] == "physics" and e.get("op") == "push"]
    assert len(pushes) == 1, pushes[:3]     # the scenario's own push only
