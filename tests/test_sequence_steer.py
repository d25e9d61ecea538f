"""`steer` (the left stick, through the director) sets the walk's speed through its lean: measured from the
simulation, faster and slower than the walk's own speed; bad requests and bad `steer` blocks are clear errors."""

from __future__ import annotations

import math
import textwrap
from pathlib import Path

import pytest

from gambol.control import Outbox
from gambol.sequence import Catalog, SequenceError, Sequencer, load_book
from gambol.sim.harness import Harness
from gambol.sim.world import World
from tests.test_sequence_loader import line_of


def _steer(speed: object) -> dict:
    return {"kind": "ControllerCommand", "op": "command", "name": "steer", "target": "sequencer",
            "args": {"speed": speed, "turn": 0.0}, "source": "director"}


def _walk(speeds: dict[float, float], seconds: float) -> tuple[list[float], World, Sequencer]:
    """Walk for `seconds`; at each time in `speeds` send that steer request. Pelvis x every second."""
    world = World("flat")
    catalog = Catalog.from_world(world)
    seq = Sequencer(load_book(["walk2d"], catalog), catalog, sequence="walk")
    harness = Harness(world, [("sequencer", seq)])
    out = harness.controllers[0][2]
    xs = []
    for k in range(int(round(seconds * 100))):
        for t, speed in speeds.items():
            if k == int(round(t * 100)):
                seq.on_command(_steer(speed), out)
        if k % 100 == 0:
            xs.append(float(world.data.qpos[0]))
        harness.tick()
    xs.append(float(world.data.qpos[0]))
    return xs, world, seq


def test_steering_forward_walks_faster_and_back_walks_slower() -> None:
    speed = {}
    for request in (-0.8, 0.0, 0.8):
        xs, world, seq = _walk({0.0: request} if request else {}, 12.0)
        assert world.measurements()["falls"] == 0, request
        speed[request] = (xs[12] - xs[6]) / 6.0  # m/s once the gait has settled
        if request:
            steer = seq.summary()["steer"]
            assert (steer["commands"], steer["speed"], steer["turn"]) == (1, request, 0.0)
            assert steer["lean_offset_deg"] == pytest.approx(5.0 * request)
            assert steer["heading_goal_deg"] is None  # walk2d holds no heading (planar)
    print(f"\nwalk2d speed (m/s, 6-12 s): steer -0.8: {speed[-0.8]:.3f}, none: {speed[0.0]:.3f}, "
          f"+0.8: {speed[0.8]:.3f}")
    assert speed[0.8] >= 1.15 * speed[0.0]
    assert speed[-0.8] <= 0.85 * speed[0.0]
    assert speed[-0.8] > 0.1  # slower, still walking


def test_a_steer_request_mid_walk_changes_the_speed_and_neutral_gives_it_back() -> None:
    xs, world, _seq = _walk({6.0: 0.8, 14.0: 0.0}, 20.0)
    assert world.measurements()["falls"] == 0
    before, during, after = (xs[6] - xs[2]) / 4, (xs[14] - xs[10]) / 4, (xs[20] - xs[16]) / 4
    assert during >= 1.15 * before
    assert after <= 0.9 * during


def test_the_stick_action_itself_steers_when_there_is_no_director() -> None:
    world = World("flat")
    catalog = Catalog.from_world(world)
    seq = Sequencer(load_book(["walk2d"], catalog), catalog, sequence="walk")
    seq.on_command({"kind": "Action", "name": "steer", "value": 1.0,
                    "args": {"x": 0.0, "y": 0.5, "max_speed": 0.8}}, Outbox("sequencer"))
    assert seq.steer_speed == pytest.approx(0.4)


@pytest.mark.parametrize("bad", ["fast", math.nan, None, True])
def test_a_bad_steer_request_is_an_error_event_and_changes_nothing(bad: object) -> None:
    world = World("flat")
    catalog = Catalog.from_world(world)
    seq = Sequencer(load_book(["walk2d"], catalog), catalog, sequence="walk")
    out = Outbox("sequencer")
    seq.on_command(_steer(0.4), out)
    seq.on_command(_steer(bad), out)
    errors = [f for topic, _k, f in out.take() if topic == "events" and f["event"] == "error"]
    assert len(errors) == 1 and "steer: speed must be a finite number" in errors[0]["data"]["message"]
    assert seq.steer_speed == pytest.approx(0.4)


WALKER = """
sequences:
  walk:
{steer}
    states:
      Lean:
        pose: Stand
        feedback:
          - upright: {{joint: left_hip_y, pitch: 4}}
{term}
  still:
{steer_still}
    states:
      Hold:
        pose: Stand
"""


def write_walker(tmp_path: Path, steer: str = "", steer_still: str = "", term: str = "") -> Path:
    """A small sequence file: `walk` (one state with an upright term, and `term` as a second feedback term)
    and `still`, each with the given `steer:` line (shared with tests/test_demo_walk3d.py)."""
    p = tmp_path / "steer.yaml"
    p.write_text(textwrap.dedent(WALKER).lstrip("\n").format(steer=steer, steer_still=steer_still,
                                                              term=f"          - {term}" if term else ""))
    return p


@pytest.mark.parametrize("steer, message", [
    ("    steer: {lean_per_speed: 5, lean_range: [8, -4]}", "lowest (8) must be below highest (-4)"),
    ("    steer: {lean_per_speed: 5, lean_range: [-4]}", "[lowest, highest]"),
    ("    steer: {lean_per_speed: fast, lean_range: [-4, 8]}", "must be a number"),
    ("    steer: {lean_per_speed: 5}", "needs `lean_range`"),
    ("    steer: {lean_per_speed: 5, lean_range: [-4, 8], turn: 1}", "unknown key 'turn'"),
    ("    steer: {lean_per_speed: 5, lean_range: [5, 8]}", "state 'Lean' leans 4 deg, outside steer.lean_range"),
])
def test_bad_steer_blocks_name_file_and_line(tmp_path: Path, steer: str, message: str) -> None:
    p = write_walker(tmp_path, steer=steer)
    catalog = Catalog.from_world(World("flat"))
    with pytest.raises(SequenceError) as info:
        load_book([p], catalog)
    assert str(info.value).startswith(f"{p}:{line_of(p, 'steer:')}:"), str(info.value)
    assert message in str(info.value)


def test_steer_on_a_sequence_without_an_upright_term_is_refused(tmp_path: Path) -> None:
    p = write_walker(tmp_path, steer_still="    steer: {lean_per_speed: 5, lean_range: [-4, 8]}")
    catalog = Catalog.from_world(World("flat"))
    with pytest.raises(SequenceError, match="no state of this sequence has one") as info:
        load_book([p], catalog)
    assert str(info.value).startswith(f"{p}:{line_of(p, 'steer:')}:")


STEER_GRAPH = """\
name: steer_test
nodes:
  - id: sim
    node: sim
    params: {{scene: flat, initial_pose: Stand, seed: 0}}
  - id: input
    node: input
    params: {{backends: [sdl], replay: {session}}}
  - id: director
    node: director
  - id: sequencer
    node: sequencer
    params: {{sequences: [walk2d], start: walk, select_from_actions: false}}
"""


@pytest.mark.skipif(__import__("os").environ.get("SDL_VIDEODRIVER") not in (None, "dummy"),
                    reason="needs SDL's dummy video driver")
def test_the_left_stick_steers_the_walk_through_the_director_in_a_real_graph(tmp_path: Path) -> None:
    from tests.conftest import Launched, tempfile_short
    from tests.test_input_node_replay import write_session

    base = Path(tempfile_short())
    reports = {}
    for name, y in (("forward", -1.0), ("back", 1.0)):  # SDL: stick up is -1, which the mapping makes y = +1
        session = write_session(tmp_path / f"{name}.yaml", [(0.0, "plug", None, None), (1.0, "axis", "lefty", y)])
        launch_file = tmp_path / f"{name}_graph.yaml"
        launch_file.write_text(STEER_GRAPH.format(session=session))
        run = Launched([str(launch_file), "--headless", "--lockstep", "--duration", "12"], base / name,
                       env={"SDL_VIDEODRIVER": "dummy"})
        try:
            assert run.wait(180) == 0, run.output(tail=True)
            reports[name] = run.report()
            assert not run.leftover()
        finally:
            run.stop()
    fwd, back = reports["forward"], reports["back"]
    for rep, speed in ((fwd, 0.8), (back, -0.8)):
        steer = rep["node_reports"]["sequencer"]["steer"]
        assert steer["commands"] >= 1 and steer["speed"] == pytest.approx(speed, abs=0.02), steer
        assert rep["measurements"]["falls"] == 0
    x_fwd, x_back = fwd["bodies"]["Pelvis"][0], back["bodies"]["Pelvis"][0]
    print(f"\nsteered walk in the graph, 12 s: stick forward {x_fwd:.2f} m, stick back {x_back:.2f} m")
    assert x_fwd >= 1.3 * x_back
