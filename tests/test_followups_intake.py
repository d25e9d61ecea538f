"""Follow-ups of "bring your own MJCF" (tests/test_character_intake.py): a node that refused its input is not
respawned; the sim says its World's load warnings; a controller's claim of a joint the character lacks fails the
controller; several characters in one world get the single-character fixes (no free joint, file-named errors)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gambol import inprocess
from gambol.control import resolve_claims
from gambol.sim.character import CharacterError
from gambol.sim.multi import MultiWorld

ROOT = Path(__file__).resolve().parents[1]

BALL_HINGE = ('<mujoco><worldbody><body name="a" pos="0 0 1"><freejoint/><geom size="0.1"/><body name="b">'
              '<joint name="j" type="ball"/><geom size="0.1" pos="0 0 -0.2"/><body name="c" pos="0 0 -0.3">'
              '<joint name="{hinge}" type="hinge" axis="0 1 0"/><geom size="0.05" pos="0 0 -0.1"/></body></body>'
              '</body></worldbody></mujoco>')


def _char(tmp_path: Path, name: str = "ballhinge.xml", hinge: str = "h") -> Path:
    path = tmp_path / name
    path.write_text(BALL_HINGE.format(hinge=hinge))
    return path


def _launch(tmp_path: Path, text: str, *extra: str) -> tuple[subprocess.CompletedProcess, dict]:
    lf = tmp_path / "graph.yaml"
    lf.write_text(text)
    report = tmp_path / "report.json"
    env = {**os.environ, "MUJOCO_GL": "egl", "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}
    env.pop("GAMBOL_DEBUG", None)
    r = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", str(lf), "--headless", "--lockstep",
                        "--run-dir", str(tmp_path / "run"), "--report", str(report), *extra],
                       capture_output=True, text=True, timeout=240, cwd=ROOT, env=env)
    return r, json.loads(report.read_text()) if report.exists() else {}


# -- 1. a node whose configure refused its input is not respawned ----------------------------------------------
def _refusing_graph(char: Path) -> str:
    # balance needs the roles (bodies.pelvis, ...) this character has none of: its configure exits 2
    return f"""name: refused
duration: 0.2
handshake_timeout_s: 1
lockstep_timeout_s: 0.5
nodes:
  - id: sim
    node: sim
    params: {{scene: flat, character: {char}}}
  - id: balance
    node: balance
    params: {{character: {char}}}
    respawn: {{policy: on-failure, max_retries: 3, backoff_s: 0.05}}
"""


def _check_refused(report: dict) -> None:
    node = report["nodes"]["balance"]
    assert node["status"] == "failed" and node["exit_code"] == 2 and node["restarts"] == 0, node
    assert "maps no role" in node["error"], node
    what = [e.get("what") for e in report["events"] if e.get("kind") == "node" and e.get("node") == "balance"]
    assert "respawned" not in what and what.count("gave_up") == 1, what
    gave_up = next(e for e in report["events"] if e.get("what") == "gave_up")
    assert "refused its input" in gave_up["reason"], gave_up


def test_a_node_that_refused_its_input_is_not_respawned(tmp_path: Path) -> None:
    r, report = _launch(tmp_path, _refusing_graph(_char(tmp_path)))
    assert r.returncode == 1, r.stderr
    _check_refused(report)
    assert r.stderr.count("refused its input (exit code 2") == 1 and "respawned" not in r.stderr, r.stderr
    assert "Traceback" not in r.stderr, r.stderr


def test_in_process_a_node_that_refused_its_input_is_not_respawned(tmp_path: Path) -> None:
    lf = tmp_path / "graph.yaml"
    lf.write_text(_refusing_graph(_char(tmp_path)))
    report = inprocess.run(lf, run_dir=tmp_path / "run")
    assert report["exit_code"] == 1
    _check_refused(report)


# -- 2. the sim says its World's load warnings ---------------------------------------------------------------
def test_the_sim_logs_and_reports_its_load_warnings(tmp_path: Path) -> None:
    char = _char(tmp_path)
    r, report = _launch(tmp_path, f"name: warn\nduration: 0.1\nnodes:\n  - id: sim\n    node: sim\n"
                                  f"    params: {{scene: flat, character: {char}}}\n")
    assert r.returncode == 0, r.stderr
    said = report["node_reports"]["sim"]["load_warnings"]
    assert any("ball joints are left passive" in w and ": j" in w for w in said), said
    assert any("initial pose 'Stand' skipped" in w for w in said), said
    for w in said:                                     # each said once, as a WARNING of the sim
        assert r.stderr.count(f"WARNING sim: {w}") == 1, r.stderr


def test_pd_actuators_a_character_yaml_set_gains_for_are_a_note_and_several_characters_say_whose(
        tmp_path: Path) -> None:
    char = _char(tmp_path)
    (tmp_path / "character.yaml").write_text("mjcf: ballhinge.xml\ndefaults: {ks: 20, kd: 2, torque: 10}\n")
    lf = tmp_path / "graph.yaml"
    lf.write_text(f"name: notes\nduration: 0.05\nnodes:\n  - id: sim\n    node: sim\n    params:\n"
                  f"      scene: flat\n      characters:\n        - {{id: red, character: {char}}}\n"
                  f"        - {{id: blue, character: {char}, pos: [2, 0]}}\n")
    sim = inprocess.run(lf, run_dir=tmp_path / "run")["node_reports"]["sim"]
    assert any(w.startswith("blue: 1 ball joints are left passive") for w in sim["load_warnings"]), sim
    assert not any("PD actuators" in w for w in sim["load_warnings"]), sim
    assert sorted(sim["load_notes"]) == [f"{c}: added 1 PD actuators (the file had none of the right kind for those "
                                         "joints)" for c in ("blue", "red")], sim


def test_a_shipped_demo_has_no_load_warnings(tmp_path: Path) -> None:
    report = inprocess.run("hold", duration=0.05, run_dir=tmp_path / "run")
    assert report["exit_code"] == 0
    assert report["node_reports"]["sim"]["load_warnings"] == []


# -- 3. a controller's literal claim of a joint the character lacks --------------------------------------------
def test_a_literal_claim_naming_no_joint_is_refused_with_a_did_you_mean() -> None:
    with pytest.raises(ValueError) as err:
        resolve_claims(["neck_y"], ["neck_x", "h"], None, "nod")
    text = str(err.value)
    assert text.startswith("nod: ") and "'neck_y'" in text and "did you mean 'neck_x'" in text, text
    assert "joints: neck_x, h" in text, text


def test_globs_matching_nothing_pass_beside_others_but_not_alone() -> None:
    assert resolve_claims(["*_knee", "h"], ["h", "g"]) == {"h"}       # CLAIMS written for several characters
    with pytest.raises(ValueError) as err:
        resolve_claims(["*_knee", "waist_*"], ["h", "g"], None, "balance")
    assert "balance: its claims" in str(err.value) and "match no joint" in str(err.value), err.value
    assert resolve_claims([], ["h"]) == frozenset()                    # claiming nothing is a choice
    assert resolve_claims(["neck_y"], []) == {"neck_y"}               # no joint names known: the sim decides


def test_nod_on_a_character_without_neck_y_fails_the_controller(tmp_path: Path) -> None:
    char = _char(tmp_path, "neck.xml", hinge="neck_x")
    r, report = _launch(tmp_path, f"name: nodx\nduration: 0.2\nnodes:\n  - id: sim\n    node: sim\n"
                                  f"    params: {{scene: flat, character: {char}}}\n"
                                  f"  - id: nod\n    node: gambol.examples.nod\n")
    assert r.returncode == 1, r.stderr
    assert [f["controller"] for f in report["failed_controllers"]] == ["nod"], report["failed_controllers"]
    err = next(e for e in report["events"] if e.get("kind") == "error" and e.get("controller") == "nod")
    assert "'neck_y'" in err["message"] and "did you mean 'neck_x'" in err["message"], err
    assert "Traceback" not in r.stderr, r.stderr


# -- 4. several characters in one world -----------------------------------------------------------------------
NO_FREE = ('<mujoco><worldbody><body name="base" pos="0 0 0.5"><geom size="0.1"/><body name="b">'
           '<joint name="h" type="hinge" axis="0 1 0"/><geom size="0.05" pos="0 0 -0.2"/></body></body>'
           '</worldbody></mujoco>')
MISSING_MESH = ('<mujoco><asset><mesh name="m" file="nope.stl"/></asset><worldbody><body name="a" pos="0 0 1">'
                '<freejoint/><geom size="0.1"/><body name="b"><joint name="h" type="hinge" axis="0 1 0"/>'
                '<geom type="mesh" mesh="m"/></body></body></worldbody></mujoco>')


def test_a_two_character_world_names_the_file_with_a_missing_mesh(tmp_path: Path) -> None:
    path = tmp_path / "meshy.xml"
    path.write_text(MISSING_MESH)
    with pytest.raises(CharacterError) as err:
        MultiWorld("flat", [{"id": "red"}, {"id": "blue", "character": str(path), "pos": [2.0, 0.0]}])
    text = str(err.value)
    assert text.startswith(f"{path}: ") and "character blue" in text and "nope.stl" in text, text
    assert "humanoid.xml" not in text and "\n" not in text, text


def test_a_character_without_a_free_joint_loads_beside_another(tmp_path: Path) -> None:
    path = tmp_path / "arm.xml"
    path.write_text(NO_FREE)
    mw = MultiWorld("flat", [{"id": "red"}, {"id": "arm", "character": str(path), "pos": [2.0, 0.0]}],
                    initial_pose="Stand")     # was: "prepare_spec: no character root body found"
    arm = mw["arm"]
    assert arm.joint_names == ["h"]
    for _ in range(5):
        mw.tick()
    assert float(arm.data.xpos[arm.root_id, 2]) == pytest.approx(0.5)
    # each warning said once, with whose it is ("arm: arm: ..." before)
    assert mw.load_warnings and not any(w.startswith("arm: arm:") for w in mw.load_warnings), mw.load_warnings


def test_the_cpp_runtime_fails_a_controller_whose_claim_names_no_joint(tmp_path: Path) -> None:
    """As resolve_claims in Python: nod_cpp on a character without `neck_y` used to log a warning and run on,
    driving nothing, exit 0. Now it fails (an `error` event naming the joint), and so does the run."""
    binary = ROOT / "cpp" / "build" / "bin" / "gambol_nod"
    if not binary.exists():
        pytest.fail("the C++ nodes are not built (cmake -S cpp -B cpp/build && cmake --build cpp/build)")
    graph = ("name: nodc\nduration: 0.5\nnodes:\n  - id: sim\n    node: sim\n"
             f"    params: {{scene: flat, character: {_char(tmp_path)}}}\n"
             f"  - id: nod\n    exec: {binary}\n    params: {{engage_blend: 0.0}}\n")
    r, report = _launch(tmp_path, graph)
    assert r.returncode == 1, r.stderr[-2000:]
    assert [c["controller"] for c in report["failed_controllers"]] == ["nod"], report["failed_controllers"]
    errors = [e["message"] for e in report["events"] if e["kind"] == "error" and e.get("controller") == "nod"]
    assert len(errors) == 1 and "claims joint 'neck_y', which the sim's character does not have (joints: h)" \
        in errors[0], errors
