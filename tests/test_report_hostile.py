"""Hostile input to the supervisor, the run report and `gambol topic echo` (attacker sweep 2, defects 3, 14-16).

An `error` event holding a msgpack bin value ended the supervisor (`Object of type bytes is not JSON
serializable`: graph torn down, no report); an event nested 1000 deep ended it at the end of the run
(RecursionError, no report); NaN/inf in a message made the report invalid JSON (`"t": NaN`); echo ended with
"maximum recursion depth exceeded" on a 1000-deep event; a graph.json naming a pid that exists but is not the
graph's supervisor made `topic echo` listen forever; a corrupt graph.json gave a Python error text.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from gambol import introspect, rundirs, supervisor
from gambol.introspect import CliError, echo_text, load_graph
from gambol.rundirs import bounded_copy
from tests.conftest import ROOT, Launched, tempfile_short


def _strict(text: str):
    """json.loads as jq / JavaScript: NaN, Infinity and -Infinity refused."""
    def refuse(name: str):
        raise ValueError(f"not strict JSON: {name}")

    return json.loads(text, parse_constant=refuse)


def _deep(n: int, leaf=None, kind=list):
    x = leaf if leaf is not None else kind()
    for _ in range(n):
        x = [x] if kind is list else {"a": x}
    return x


# -- the bounded, JSON-safe copy ------------------------------------------------------------------------------
def test_bounded_copy_is_strict_json_for_hostile_values() -> None:
    hostile = {"blob": b"\x00\xff", "v_nan": float("nan"), "v_inf": float("inf"), "v_ninf": -math.inf,
               "deep": _deep(1000), "deepmap": _deep(1000, kind=dict), "big": "y" * 200000,
               "many": list(range(20000)), b"k": 1, (1, 2): 2, float("nan"): 3,
               "arr": np.array([1.0, np.nan]), "f32": np.float32(np.inf), "obj": Path("/x")}
    out = bounded_copy(hostile, max_depth=32, max_items=10000, max_str=65536)
    text = json.dumps(out, allow_nan=False, default=str)
    back = _strict(text)
    assert back["blob"] == "<2 bytes: 00ff>"
    assert back["v_nan"] is None and back["v_inf"] is None and back["v_ninf"] is None
    assert back["arr"] == [1.0, None] and back["f32"] is None
    assert len(back["big"]) < 70000 and back["big"].endswith("<truncated: 134464 more characters>")
    assert len(back["many"]) == 10001 and back["many"][-1] == "<truncated: 10000 more items>"
    assert "<truncated: a list nested deeper than 32 levels>" in text
    assert "<truncated: a map nested deeper than 32 levels>" in text
    assert back["<1 bytes: 6b>"] == 1 and back["(1, 2)"] == 2 and back["nan"] == 3  # keys JSON cannot hold


def test_bounded_copy_keeps_valid_values_as_they_are() -> None:
    valid = {"t": 1.25, "n": 3, "ok": True, "none": None, "s": "Torso", "l": [0.1, -2e-17, [1, 2]],
             "tu": (1, 2), "arr": np.array([0.5, 1.5]), "i64": np.int64(7), "f64": np.float64(0.1), 4: "int key"}
    out = bounded_copy(valid, max_depth=32, max_items=10000, max_str=65536)
    before = json.dumps(valid, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    assert json.dumps(out, allow_nan=False) == before  # the same text: a valid report does not change


# -- the supervisor: events and the report -----------------------------------------------------------------------
def _supervisor(run_dir: Path) -> supervisor.Supervisor:
    graph = SimpleNamespace(file="x.yaml", name="x", lockstep=False, duration=1.0, settings={})
    sup = supervisor.Supervisor(graph, run_dir, echo_logs=False)  # type: ignore[arg-type]
    sup.started_wall = time.monotonic()
    sup.wall_time = 1.0
    return sup


def _event(seq: int, event: str, t: float, data: dict) -> dict:
    return {"kind": "Event", "seq": seq, "stamp": 0.5, "source": "rogue", "event": event, "t": t, "data": data}


def test_hostile_events_are_kept_bounded_and_the_report_is_strict_json(tmp_path: Path) -> None:
    sup = _supervisor(tmp_path)
    sup._take_event(_event(1, "error", 0.5, {"message": "x", "blob": b"\x00\xff"}))  # before: TypeError
    sup._take_event(_event(2, "note", 0.5, {"deep": _deep(1000)}))                  # before: RecursionError
    sup._take_event(_event(3, "node", float("nan"), {"nan": float("nan"), "inf": float("inf")}))
    sup._take_event(_event(4, "node", 0.25, {"t": "not a time"}))                  # data overrides t
    sup._take_event(_event(5, "node", 0.75, {"what": "fine"}))
    said = "\n".join(sup.log_lines)
    assert '"blob": "<2 bytes: 00ff>"' in said and "t=nan" not in said, said
    # a node's stats file nested too deep to read: ignored, not a crash
    (tmp_path / "stats").mkdir(exist_ok=True)
    deep_file = json.dumps({"run_id": sup.run_id, "topics": None}).replace("null", "[" * 100000)
    (tmp_path / "stats" / "rogue.json").write_text(deep_file)
    sup.children["rogue"] = supervisor.Child(SimpleNamespace(id="rogue"), tmp_path / "c.json")  # type: ignore[arg-type]
    # what nodes write may hold NaN too (Python's json writes it): the sim's final measurements
    final = {"run_id": sup.run_id, "sim_time": 1.0, "measurements": {"drift": math.nan, "peak": math.inf}}
    (tmp_path / "sim_final.json").write_text(json.dumps(final))
    rep = sup.report()
    back = _strict(supervisor.report_text(rep))
    assert back["measurements"] == {"drift": None, "peak": None}
    assert next(e for e in back["events"] if e.get("message") == "x")["blob"] == "<2 bytes: 00ff>"
    assert "<truncated: a list nested deeper than 32 levels>" in json.dumps(back["events"])
    nan_ev = next(e for e in back["events"] if "nan" in e)
    assert nan_ev["t"] is None and nan_ev["nan"] is None and nan_ev["inf"] is None
    assert [e.get("what") for e in back["events"]][-1] == "fine"  # the order: times that are no number sort as 0


def test_report_text_refuses_a_non_finite_number() -> None:
    """The guard: a NaN that reaches the writer is an error, never a file jq refuses."""
    with pytest.raises(ValueError):
        supervisor.report_text({"t": float("nan")})
    assert supervisor.report_text({"t": 1.5}) == '{\n "t": 1.5\n}'


# -- graph.json and the liveness test of introspection --------------------------------------------------------------
def _graph(d: Path, pid: int | None) -> dict:
    return {"name": "hostile", "run_dir": str(d), "supervisor_pid": pid, "launch": "x.yaml",
            "nodes": {"sim": {"pid": pid, "executable": "gambol.nodes.sim", "status": "running", "restarts": 0}},
            "topics": {"state": {"publishers": ["sim"], "subscribers": [], "endpoints": [f"ipc://{d}/sim.pub"]}}}


@pytest.mark.parametrize("content, words", [
    (bytes(range(256)) * 4, "not UTF-8 text"),
    (b"[1, 2]", "a list instead of an object"),
    (b'{"supervisor_pid": 1, "nodes": {"sim": {}}, "topics": {}}', "node 'sim' has no 'pid'"),
    (b'{"supervisor_pid": "1", "nodes": {}, "topics": {}}', "supervisor_pid is a string"),
    (b'{"supervisor_pid": 1, "nodes": {}, "topics": {"state": {"publishers": [], "subscribers": [],'
     b' "endpoints": [5]}}}', "topic 'state': 'endpoints' is not a list of strings"),
    (b"{not json", "not JSON"),
])
def test_a_corrupt_graph_json_is_one_line_naming_the_file(tmp_path: Path, content: bytes, words: str) -> None:
    (tmp_path / "graph.json").write_bytes(content)
    with pytest.raises(CliError) as err:
        load_graph(str(tmp_path))
    msg = str(err.value)
    assert msg.startswith(f"{tmp_path / 'graph.json'}: ") and words in msg and "\n" not in msg, msg


def test_a_live_pid_that_holds_no_lock_is_not_a_running_graph(tmp_path: Path) -> None:
    """pid 1 (or a reused pid) exists, but no supervisor holds RUN/.lock: not running (before: echo hung)."""
    (tmp_path / "graph.json").write_text(json.dumps(_graph(tmp_path, os.getpid())))
    with pytest.raises(CliError, match=r"no graph is running: .* has ended \(pid \d+ is running but is not its "
                                       r"supervisor: nothing holds .*\.lock\)"):
        load_graph(str(tmp_path))
    fd = supervisor.lock_run_dir(tmp_path)  # as the run's supervisor does
    try:
        g = load_graph(str(tmp_path))
        alive = introspect._Liveness(g)
        assert rundirs.run_dir_locked(tmp_path) is True and alive.check()
    finally:
        os.close(fd)
    alive.next = 0.0
    assert not alive.check()  # the lock let go: echo and hz end within their next check
    assert rundirs.run_dir_locked(tmp_path) is False
    os.close(supervisor.lock_run_dir(tmp_path))  # the probe left the dir free for the next graph


def test_topic_echo_on_a_fake_run_ends_at_once(tmp_path: Path) -> None:
    d = Path(tempfile_short())
    try:
        (d / "graph.json").write_text(json.dumps(_graph(d, 1)))  # pid 1: alive, never a graph's supervisor
        out = subprocess.run([sys.executable, "-m", "gambol.cli", "topic", "echo", "state", "--run-dir", str(d),
                              "--count", "1"], capture_output=True, text=True, timeout=60, cwd=ROOT)
    finally:
        shutil.rmtree(d, ignore_errors=True)
    assert out.returncode == 1 and "no graph is running" in out.stderr and "Traceback" not in out.stderr, out.stderr


# -- topic echo of a hostile message ---------------------------------------------------------------------------
def test_echo_prints_a_1000_deep_event_truncated() -> None:
    msg = _event(1, "note", float("nan"), {"deep": _deep(1000), "deepmap": _deep(1000, kind=dict),
                                           "blob": b"\x00", "big": "y" * 10000, "esc": "\x1b2J"})
    yaml_text = echo_text(msg)  # before: RecursionError
    assert "<truncated: a list nested deeper than 32 levels>" in yaml_text and yaml_text.endswith("---")
    assert "<truncated: 5904 more characters>" in yaml_text and "\x1b" not in yaml_text
    assert "blob: <1 bytes>" in yaml_text
    line = echo_text(msg, as_json=True)
    back = _strict(line)
    assert back["t"] is None and back["data"]["blob"] == "<1 bytes: 00>" and len(back["data"]["big"]) == 10000
    assert "<truncated: a map nested deeper than 32 levels>" in line
    full = echo_text({"big": "y" * 10000}, full=True)
    assert "truncated" not in full


# -- end to end: a node that sends such events, in a real graph --------------------------------------------------
HOSTILE_NODE = '''
import msgpack
from gambol.node import Node


class Hostile(Node):
    """Sends, once, the events that ended the supervisor: bytes, 1000 deep, NaN."""
    INPUTS = {"state": False}
    OUTPUTS = {}
    LOCKSTEP = False

    def configure(self):
        self.sent = False

    def on_state(self, msg):
        if self.sent or msg["time"] < 0.1:
            return
        self.sent = True
        deep = []
        for _ in range(1000):
            deep = [deep]
        for event, t, data in (("error", msg["time"], {"message": "x", "blob": b"\\x00\\xff"}),
                               ("note", msg["time"], {"deep": deep}),
                               ("node", float("nan"), {"nan": float("nan"), "inf": float("inf")})):
            payload = msgpack.packb({"kind": "Event", "seq": self.bus.claim_seq("events"), "stamp": msg["time"],
                                     "source": self.id, "event": event, "t": t, "data": data}, use_bin_type=True)
            self.bus.pub.send_multipart((b"events", payload))
        self.log.warning("HOSTILE SENT")
'''


def test_a_graph_with_a_hostile_event_sender_runs_to_its_end_and_writes_a_strict_report() -> None:
    tmp = Path(tempfile_short())
    (tmp / "hostile_pkg").mkdir()
    (tmp / "hostile_pkg" / "__init__.py").write_text("")
    (tmp / "hostile_pkg" / "node.py").write_text(textwrap.dedent(HOSTILE_NODE))
    launch = tmp / "hostile.yaml"
    launch.write_text("name: hostile\nduration: 1.5\nnodes:\n  - id: sim\n    node: sim\n"
                      "    params: {scene: flat, initial_pose: Stand}\n"
                      "  - id: hostile\n    node: hostile_pkg.node:Hostile\n    lockstep: false\n")
    run = Launched([str(launch), "--headless"], tmp / "run",
                   env={"PYTHONPATH": os.pathsep.join(p for p in (str(tmp), os.environ.get("PYTHONPATH")) if p)})
    try:
        rc = run.wait(240)
        out = run.output()
        assert rc == 0, out
        assert "HOSTILE SENT" in out and "Traceback" not in out, out
        back = _strict(run.report_path.read_text())
    finally:
        run.stop()
        shutil.rmtree(tmp, ignore_errors=True)
    assert back["sim_time"] == pytest.approx(1.5)
    text = json.dumps(back["events"])
    assert '"blob": "<2 bytes: 00ff>"' in text and "<truncated: a list nested deeper than 32 levels>" in text
    assert any(e.get("kind") == "node" and e.get("source") == "hostile" and e["t"] is None and e["nan"] is None
               for e in back["events"])
