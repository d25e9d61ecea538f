"""Several characters, as a careless user and as an attacker (docs/multi.md): launch files the loader must refuse
before anything starts, with the file:line of the mistake."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gambol.launchfile import LaunchError, find_launch_file
from gambol.launchfile import load as load_launch
from gambol.sim.multi import parse_characters

SIM = """\
name: t
nodes:
  - id: sim
    node: sim
    params:
      scene: flat
      initial_pose: Stand
"""
PAIR = """\
      characters:
        - {id: red}
        - {id: blue, pos: [1.0, 0.0], heading_deg: 180}
"""


def _write(tmp_path: Path, text: str, name: str = "multi.yaml") -> Path:
    f = tmp_path / name
    f.write_text(textwrap.dedent(text))
    return f


def _line(f: Path, needle: str) -> int:
    return next(i for i, line in enumerate(f.read_text().splitlines(), 1) if needle in line)


def test_the_shipped_multi_character_graphs_load() -> None:
    for name in ("spar", "spar_play"):
        graph = load_launch(find_launch_file(name))
        assert {"red", "blue"} <= {n.character for n in graph.nodes}


def test_the_sim_itself_cannot_be_bound_to_a_character(tmp_path: Path) -> None:
    f = _write(tmp_path, SIM + PAIR + "    character: red\n")
    with pytest.raises(LaunchError, match=rf"multi.yaml:{_line(f, 'character: red')}: the sim holds every "
                                          r"character"):
        load_launch(f)


def test_an_empty_characters_list_is_refused_not_taken_for_one_character(tmp_path: Path) -> None:
    f = _write(tmp_path, SIM + "      characters: []\n")
    with pytest.raises(LaunchError, match=rf"multi.yaml:{_line(f, 'characters: []')}: node 'sim': 'characters' is "
                                          r"an empty list"):
        load_launch(f)


def test_a_node_bound_to_an_unknown_character_names_the_line_of_its_key_and_a_close_id(tmp_path: Path) -> None:
    f = _write(tmp_path, SIM + PAIR + "  - id: bal\n    node: balance\n    doc: a balance\n    character: Red\n")
    with pytest.raises(LaunchError, match=rf"multi.yaml:{_line(f, 'character: Red')}: node 'bal' is bound to "
                                          r"character 'Red' \(did you mean 'red'\?\) \(the sim's characters: "
                                          r"red, blue\)"):
        load_launch(f)
    f = _write(tmp_path, SIM + PAIR + "  - id: bal\n    node: balance\n    character: red/x\n")
    with pytest.raises(LaunchError, match=r"like red, got 'red/x'"):
        load_launch(f)


FORGER = '''
from gambol.node import Node, QUEUED, LATEST


class RedDrivesBlue(Node):
    INPUTS = {"state": False}
    OUTPUTS = {"targets": QUEUED, "blue/targets": QUEUED}


class StateForger(Node):
    INPUTS = {"blue/state": False}
    OUTPUTS = {"red/state": LATEST}


class OwnState(Node):
    INPUTS = {}
    OUTPUTS = {"state": LATEST}
'''


@pytest.fixture
def forgers(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    name = f"gambol_forgers_{os.getpid()}"
    (tmp_path / f"{name}.py").write_text(FORGER)
    monkeypatch.syspath_prepend(str(tmp_path))
    yield name
    sys.modules.pop(name, None)


def test_a_node_bound_to_red_declaring_blues_targets_is_refused(tmp_path: Path, forgers: str) -> None:
    f = _write(tmp_path, SIM + PAIR + f"  - id: forger\n    node: {forgers}:RedDrivesBlue\n    character: red\n")
    with pytest.raises(LaunchError, match=rf"multi.yaml:{_line(f, 'character: red')}: node 'forger' is bound to "
                                          r"character 'red' but publishes 'blue/targets', character blue's topic"):
        load_launch(f)
    # not bound, the same node may drive blue (a probe, a tool's node)
    load_launch(_write(tmp_path, SIM + PAIR + f"  - id: forger\n    node: {forgers}:RedDrivesBlue\n"
                       "    inputs: [red/state]\n"))


def test_no_node_but_the_sim_publishes_a_characters_state(tmp_path: Path, forgers: str) -> None:
    f = _write(tmp_path, SIM + PAIR + f"  - id: sf\n    node: {forgers}:StateForger\n")
    with pytest.raises(LaunchError, match=rf"multi.yaml:{_line(f, 'id: sf')}: node 'sf' publishes 'red/state': "
                                          r"only the sim publishes State in a graph with a sim"):
        load_launch(f)
    f = _write(tmp_path, SIM + PAIR + f"  - id: own\n    node: {forgers}:OwnState\n    character: blue\n")
    with pytest.raises(LaunchError, match=r"node 'own' publishes 'blue/state': only the sim"):
        load_launch(f)


def test_an_unbound_node_needing_a_characters_topic_is_told_to_bind_it(tmp_path: Path) -> None:
    f = _write(tmp_path, SIM + PAIR + "  - id: bal\n    node: balance\n")
    with pytest.raises(LaunchError, match=rf"multi.yaml:{_line(f, 'id: bal')}: node 'bal' needs topic 'state', "
                                          r"which exists once per character here \(red/state, blue/state\): bind "
                                          r"the node to one with `character: red`"):
        load_launch(f)


def test_an_unknown_entry_key_gets_a_did_you_mean() -> None:
    with pytest.raises(ValueError, match=r"unknown key 'heading' \(did you mean 'heading_deg'\?\)"):
        parse_characters([{"id": "red", "heading": 90}])
    with pytest.raises(ValueError, match=r"sim.characters: 26 characters; at most 25 share a scene"):
        parse_characters([{"id": f"c{i}"} for i in range(26)])


@pytest.mark.parametrize(("entry", "needle", "message"), [
    ("{id: red, initial_pose: Nope}", "Nope", r"character red: unknown pose 'Nope'"),
    ("{id: red, pushes: [{t: 0.1, body: Nose, force: [1, 0, 0]}]}", "Nose", r"character red: unknown body 'Nose'"),
    ("{id: red, claims: {bal: ['*_sholder_*']}}", "sholder", r"character red: claims: 'bal': '\*_sholder_\*' "
                                                             r"matches no joint"),
    ("{id: red, watch: [[Head, blue/Nose]]}", "Nose", r"character red: watch 1: unknown body 'blue/Nose'"),
    ("{id: red, sensors: [{name: s, kind: contact, body: Head}]}", "sensors", r"character red: sensor 1: "),
    ("{id: red, modifiers: [{op: mass_scale, body: blue/Torso, args: {scale: 2}}]}", "modifiers",
     r"character red: modifier 1: .*a body of character 'blue'"),
])
def test_a_characters_entry_is_checked_before_anything_starts(tmp_path: Path, entry: str, needle: str,
                                                              message: str) -> None:
    f = _write(tmp_path, SIM + f"      characters:\n        - {entry}\n        - {{id: blue, pos: [1.0, 0.0]}}\n")
    with pytest.raises(LaunchError, match=rf"multi.yaml:{_line(f, needle)}: node 'sim': {message}"):
        load_launch(f)


def test_a_top_level_push_names_a_body_of_a_character(tmp_path: Path) -> None:
    f = _write(tmp_path, SIM + "      pushes: [{t: 0.1, body: red/Nose, force: [1, 0, 0]}]\n" + PAIR)
    with pytest.raises(LaunchError, match=rf"multi.yaml:{_line(f, 'red/Nose')}: node 'sim': push 1: character red: "
                                          r"unknown body 'Nose'"):
        load_launch(f)
    f = _write(tmp_path, SIM + "      pushes: [{t: 0.1, body: green/Torso, force: [1, 0, 0]}]\n" + PAIR)
    with pytest.raises(LaunchError, match=r"push 1: body 'green/Torso': with several characters name it "
                                          r"CHARACTER/BODY \(red, blue\)"):
        load_launch(f)


def test_characters_placed_inside_each_other_are_refused(tmp_path: Path) -> None:
    f = _write(tmp_path, SIM + "      characters:\n        - {id: red}\n        - {id: blue, pos: [0.1, 0.0]}\n")
    with pytest.raises(LaunchError, match=rf"multi.yaml:{_line(f, 'id: blue')}: node 'sim': characters red and "
                                          r"blue start inside each other \(\d+ cm deep; pos \[0.0, 0.0\] and "
                                          r"\[0.1, 0.0\]\)"):
        load_launch(f)
    load_launch(_write(tmp_path, SIM + PAIR))      # a metre apart: fine


def test_a_refused_multi_character_file_exits_2_without_a_traceback(tmp_path: Path) -> None:
    f = _write(tmp_path, SIM + PAIR + "    character: red\n")
    env = {**os.environ, "MUJOCO_GL": "egl"}
    env.pop("GAMBOL_DEBUG", None)
    proc = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", str(f), "--headless", "--lockstep"],
                          capture_output=True, text=True, timeout=120, env=env)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert f"multi.yaml:{_line(f, 'character: red')}: the sim holds every character" in proc.stderr


def test_a_world_settle_time_is_taken_by_the_check(tmp_path: Path) -> None:
    load_launch(_write(tmp_path, SIM + "      world: {settle: 0.5, gravity: [0, 0, -9.81]}\n" + PAIR))


@pytest.mark.parametrize("entry,needle,words", [
    ("        - id: blue\n          pos: [1, 2, 3]\n", "pos: [1, 2, 3]", r"sim.characters\[1\].pos: \[x, y\]"),
    ("        - id: blue\n          heading_deg: north\n", "heading_deg: north", r"sim.characters\[1\].heading_deg"),
    ("        - id: blue\n          colour: blue\n", "colour: blue", r"sim.characters\[1\]: unknown key 'colour'"),
    ("        - id: red\n", "- id: red", r"sim.characters\[1\].id: 'red' is used twice"),
])
def test_a_bad_entry_names_the_line_of_its_key_not_of_the_list(tmp_path: Path, entry: str, needle: str,
                                                               words: str) -> None:
    f = _write(tmp_path, SIM + "      characters:\n        - {id: red}\n" + entry)
    lines = [i for i, line in enumerate(f.read_text().splitlines(), 1) if needle in line]
    with pytest.raises(LaunchError, match=rf"multi.yaml:{lines[-1]}: node 'sim': {words}"):
        load_launch(f)


def test_topic_list_knows_the_kind_of_a_characters_quiet_topics() -> None:
    """`gambol topic list -t` showed [?] for a character's topic nobody had published on yet (`red/attach`)."""
    from gambol.introspect import topic_kinds

    g = {"topics": {t: {"endpoints": []} for t in ("red/attach", "blue/state", "red/nonsense", "events")}}
    kinds = topic_kinds(g, list(g["topics"]), wait_s=0.0)
    assert kinds == {"red/attach": "Attach", "blue/state": "State", "events": "Event"}, kinds


def test_in_a_one_character_graph_too_no_node_but_the_sim_publishes_state(tmp_path: Path, forgers: str) -> None:
    f = _write(tmp_path, SIM + "  - id: own\n    node: " + forgers + ":OwnState\n")
    with pytest.raises(LaunchError, match=rf"multi.yaml:{_line(f, 'id: own')}: node 'own' publishes 'state': only "
                                          r"the sim publishes State in a graph with a sim"):
        load_launch(f)
