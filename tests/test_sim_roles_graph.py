"""dm_control's humanoids with their shipped character files in real lockstep graphs: standing, a two-pose
sequence, role-mapped balance, and a missing role failing the run at configure (exit status and report)."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

pytest.importorskip("dm_control")


def _fell(rep: dict) -> bool:
    return rep["measurements"]["falls"] > 0 or any(e["kind"] == "fall" for e in rep["events"])


def test_dm_humanoid_stands_10_s_on_its_character_file(launch, tmp_path: Path) -> None:
    f = tmp_path / "dm_stand.yaml"
    f.write_text(textwrap.dedent("""\
        name: dm_stand
        duration: 10
        nodes:
          - id: sim
            node: sim
            params: {scene: flat, character: dm_humanoid, initial_pose: Stand, seed: 0}
        """))
    run = launch(str(f), "--headless", "--lockstep")
    assert run.wait(300) == 0, run.output()
    rep = run.report()
    assert rep["sim_time"] == pytest.approx(10.0) and not _fell(rep)
    from gambol.sim.model import CharacterModel

    standing = CharacterModel.load("dm_humanoid").standing_height      # the stand pose's kinematics
    # the root (torso) never sags more than 2 % below it in 10 s
    assert rep["measurements"]["min_root_height"] > 0.98 * standing, (rep["measurements"], standing)


def test_dm_humanoid_runs_a_two_pose_sequence(launch, tmp_path: Path) -> None:
    seq = tmp_path / "dm_seq.yaml"
    seq.write_text(textwrap.dedent("""\
        doc: Stand, Crouch (poses of the dm_humanoid library, written by role), Stand again
        sequences:
          dip:
            start: Up
            states:
              Up:
                pose: Stand
                transitions: [{after: 1.0, to: Down}]
              Down:
                pose: Crouch
                blend: 0.6
                key: [right_knee, left_knee]
                transitions: [{after: 2.0, to: Back}]
              Back:
                pose: Stand
                blend: 0.6
                transitions: [{after: 1.5, to: Done}]
              Done:
                pose: Stand
                stop: true
        """))
    f = tmp_path / "dm_seq_launch.yaml"
    f.write_text(textwrap.dedent(f"""\
        name: dm_seq
        duration: 6
        nodes:
          - id: sim
            node: sim
            params: {{scene: flat, character: dm_humanoid, initial_pose: Stand, seed: 0}}
          - id: sequencer
            node: sequencer
            params: {{sequences: ["{seq}"], start: dip, scene: flat, character: dm_humanoid}}
        """))
    run = launch(str(f), "--headless", "--lockstep")
    assert run.wait(300) == 0, run.output()
    rep = run.report()
    poses = [e.get("pose") for e in rep["events"] if e["kind"] == "pose" and e.get("layer") == "keyframe"]
    assert "Crouch" in poses and poses.index("Crouch") < len(poses) - 1 and poses[-1] == "Stand", poses
    assert not _fell(rep)
    # the crouch really happened in the physics: the root went down and came back up
    m = rep["measurements"]
    assert m["min_root_height"] < 1.22 and rep["bodies"]["torso"][2] > 1.24, (m, rep["bodies"]["torso"])


def test_dm_humanoid_balance_by_roles_takes_the_shipped_push(launch) -> None:
    run = launch("dm_humanoid", "--headless", "--lockstep")
    assert run.wait(300) == 0, run.output()
    rep = run.report()
    assert not _fell(rep) and rep["measurements"]["pushes"] == 1
    assert rep["node_reports"]["balance"]["active"] and rep["node_reports"]["balance"]["updates"] > 500


def test_dm_cmu_stands_5_s_on_pd_alone(launch, tmp_path: Path) -> None:
    f = tmp_path / "cmu_stand.yaml"
    f.write_text(textwrap.dedent("""\
        name: cmu_stand
        duration: 5
        nodes:
          - id: sim
            node: sim
            params: {scene: flat, character: dm_cmu, initial_pose: Stand, seed: 0}
        """))
    run = launch(str(f), "--headless", "--lockstep")
    assert run.wait(300) == 0, run.output()
    rep = run.report()
    assert not _fell(rep)
    assert rep["bodies"]["head"][2] - rep["bodies"]["root"][2] > 0.4       # still upright at the end


def test_a_missing_role_fails_the_run_at_configure_naming_file_and_role(launch, tmp_path: Path) -> None:
    f = tmp_path / "cmu_full.yaml"
    f.write_text(textwrap.dedent("""\
        name: cmu_full
        duration: 1
        nodes:
          - id: sim
            node: sim
            params: {scene: flat, character: dm_cmu, initial_pose: Stand, seed: 0}
          - id: balance
            node: balance
            params: {character: dm_cmu, strategy: full}
        """))
    run = launch(str(f), "--headless", "--lockstep")
    assert run.wait(300) != 0                                             # the run's exit status says so
    rep = run.report()
    node = rep["nodes"]["balance"]
    assert node["status"] == "failed" and node["exit_code"] == 2
    assert "dm_cmu/character.yaml" in node["error"] and "chains.right_leg.hip_rotation" in node["error"]
    assert "Traceback" not in run.output()
