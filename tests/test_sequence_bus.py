"""The sequencer node on the real bus (gambol launch --lockstep --headless): input actions and script commands as
real messages, selection, a bad modifier refused by the sim at run time (sent by another node: a sequence's own
bad physics action is refused at launch, tests/test_sequence_authoring.py), and a bad sequence file that fails the
node at configure with file:line."""

from __future__ import annotations

import textwrap
from typing import Any, ClassVar

from gambol.node import QUEUED, Node, Param


class Poker(Node):
    """Test helper: publishes scheduled messages ({t, topic, kind, fields}) when the simulation reaches t."""

    PARAMS: ClassVar[dict[str, Param]] = {"schedule": Param("list", [], "[{t, topic, kind, fields}]")}
    INPUTS = {"state": True}
    OUTPUTS = {"actions": QUEUED, "commands": QUEUED, "physics": QUEUED}

    def configure(self) -> None:
        self.todo = sorted(self.params["schedule"], key=lambda m: m["t"])

    def on_state(self, msg: dict[str, Any]) -> None:
        while self.todo and msg["time"] >= self.todo[0]["t"] - 1e-9:
            m = self.todo.pop(0)
            self.publish(m["topic"], m["kind"], **m["fields"])


SEQUENCES = """
sequences:
  one:
    states:
      Wait:
        pose: Stand
        transitions: [{action: wave, to: Wave}]
      Wave:
        pose: Punch
        enter: [{physics: gravity, args: {scale: 1.0}}]
        transitions: [{command: back, to: Wait2}]
      Wait2:
        pose: Stand
        transitions: [{command: never, to: Wave}]
  two:
    states:
      Crouch: {pose: Crouch, blend: 0.5, stop: true}
"""


def launch_file(tmp_path, seq_path, schedule: str) -> str:
    p = tmp_path / "bus.yaml"
    p.write_text(textwrap.dedent(f"""
        name: seqbus
        duration: 2.0
        nodes:
          - id: sim
            node: sim
            params: {{scene: flat}}
          - id: sequencer
            node: sequencer
            ends_graph: true
            params: {{sequences: ["{seq_path}"], start: one}}
          - id: poker
            node: tests.test_sequence_bus:Poker
            params:
              schedule: {schedule}
    """))
    return str(p)


def test_actions_commands_and_select_over_the_bus(launch, tmp_path):
    seq = tmp_path / "bus_seq.yaml"
    seq.write_text(SEQUENCES)
    schedule = ("[{t: 0.3, topic: actions, kind: Action, fields: {name: wave}},"
                " {t: 0.6, topic: commands, kind: ControllerCommand, fields: {target: somebody_else, op: command,"
                " name: back}},"
                " {t: 0.8, topic: commands, kind: ControllerCommand, fields: {target: sequencer, op: command,"
                " name: back}},"
                " {t: 1.0, topic: commands, kind: ControllerCommand, fields: {target: '*', op: select, name: nope}},"
                " {t: 1.1, topic: physics, kind: PhysicsCommand, fields: {op: gravity, body: '',"
                " args: {scale: 1000}}},"   # out of range: the sim refuses it at run time
                " {t: 1.2, topic: actions, kind: Action, fields: {name: select_sequence, args: {sequence: two}}}]")
    run = launch(launch_file(tmp_path, seq, schedule), "--headless", "--lockstep")
    assert run.wait(90) == 0, run.output()
    report = run.report()
    tr = [e for e in report["events"] if e["kind"] == "transition"]
    got = [(e["from"], e["to"], e["why"]) for e in tr]
    assert got[:3] == [("", "Wait", "start"), ("Wait", "Wave", "action wave"), ("Wave", "Wait2", "command back")]
    assert got[3][1] == "Crouch" and got[3][2] == "select two"
    # the action arrived at 0.3 s and acted on the next tick; the command for somebody else was ignored
    assert 0.3 <= tr[1]["t"] <= 0.33 and 0.8 <= tr[2]["t"] <= 0.83
    errors = [e for e in report["events"] if e["kind"] == "error"]
    assert any("gravity" in e.get("message", "") and "1000" in e.get("message", "") and e.get("source") == "sim"
               for e in errors), errors
    assert any("unknown sequence 'nope'" in e.get("message", "") for e in errors), errors
    node = report["node_reports"]["sequencer"]
    assert node["transitions_by_kind"] == {"action": 1, "command": 1}
    assert node["sequence"] == "two" and node["state"] == "Crouch"
    assert report["bodies"]["Pelvis"][2] < 0.85 * report["measurements"]["standing_height"]   # it crouched
    assert report["sim_time"] >= 2.0 - 1e-6


def test_a_bad_sequence_file_fails_the_launch_with_file_and_line(launch, tmp_path):
    seq = tmp_path / "bad_seq.yaml"
    seq.write_text(SEQUENCES.replace("pose: Punch", "pose: Punchh"))
    run = launch(launch_file(tmp_path, seq, "[]"), "--headless", "--lockstep")
    rc = run.wait(60)
    out = run.output()
    assert rc == 2  # refused by the launch validation (SequencerNode.check), before anything starts
    line = next(i for i, text in enumerate(seq.read_text().splitlines(), 1) if "Punchh" in text)
    assert f"{seq}:{line}: state 'Wave': unknown pose 'Punchh'" in out, out
    assert "Traceback" not in out
    assert not (run.run_dir / "graph.json").exists()
