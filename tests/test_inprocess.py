"""In-process composition (gambol/inprocess.py): the same launch file with every Python node in one process gives
the same lockstep trajectory (state_hash) as the multi-process graph, for every shipped demo that runs headless."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gambol import codec, inprocess, launchfile, supervisor
from gambol.inprocess_bus import Hub, LocalBus

# every shipped launch file that runs headless with Python nodes only (play needs a pad and a window; chatter has
# no sim; nod_cpp/balance_cpp are covered below)
DEMOS = ["hold", "stand", "nod", "walk2d", "walk3d", "block", "skis", "moves", "dunk", "balance", "fall",
         "dm_humanoid",
         # two characters: each character's controllers bound to its namespace (LocalBus as Bus)
         "spar"]
DURATION = 5.0


def _graph_run(name: str, run_dir: Path, sets: list[str] | None = None, duration: float = DURATION) -> dict:
    graph = launchfile.load(launchfile.find_launch_file(name), launchfile.parse_set(sets or []), lockstep=True)
    rc, report = supervisor.run_graph(graph, run_dir, headless=True, duration=duration, quiet=True,
                                      echo_logs=False)
    report["exit_code"] = rc
    return report


def _sim_events(report: dict) -> list[tuple]:
    return [(e["t"], e["kind"], e.get("what", "")) for e in report["events"] if e["source"] == "sim"]


@pytest.fixture(autouse=True)
def _env(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")


@pytest.mark.parametrize("name", DEMOS)
def test_in_process_gives_the_graphs_state_hash(name: str, tmp_path: Path) -> None:
    graph = _graph_run(name, tmp_path / "graph")
    local = inprocess.run(name, [], DURATION, report_path=tmp_path / "ip.json", run_dir=tmp_path / "ip")
    assert graph["exit_code"] == 0 and local["exit_code"] == 0, (graph["nodes"], local["nodes"])
    assert local["in_process"] is True and set(local["in_process_nodes"]) == set(local["nodes"])
    h = local["measurements"]["state_hash"]
    assert h == graph["measurements"]["state_hash"]
    assert local["ticks"] == graph["ticks"] == round(DURATION * 100)
    assert local["steps"] == graph["steps"]
    assert _sim_events(local) == _sim_events(graph)
    # the report is the multi-process one, field for field (batch runs read either)
    assert set(graph) <= set(local)
    assert json.loads((tmp_path / "ip.json").read_text())["measurements"]["state_hash"] == h
    # the controllers' traffic went through the local bus, counted as over ZeroMQ: nothing dropped
    states = [t for t in graph["topics"] if t == "state" or t.endswith("/state")]  # spar: red/state, blue/state
    assert states
    for topic in states:
        assert local["topics"][topic]["dropped"] == 0
        assert local["topics"][topic]["published"] == graph["topics"][topic]["published"]


def test_two_runs_in_one_process_are_the_same(tmp_path: Path) -> None:
    a = inprocess.run("walk2d", ["sim.seed=3"], 2.0, run_dir=tmp_path / "a")
    b = inprocess.run("walk2d", ["sim.seed=3"], 2.0, run_dir=tmp_path / "b")
    assert a["measurements"]["state_hash"] == b["measurements"]["state_hash"]
    assert a["run_dir"] != b["run_dir"]


def test_overrides_reach_the_nodes(tmp_path: Path) -> None:
    """--set overrides are the launch file's: a push the default run does not have changes the trajectory."""
    base = inprocess.run("stand", [], 2.0, run_dir=tmp_path / "a")
    pushed = inprocess.run("stand", ["sim.pushes=[{t: 0.5, body: Torso, force: [150, 0, 0], duration: 0.2}]"], 2.0,
                           run_dir=tmp_path / "b")
    assert base["measurements"]["state_hash"] != pushed["measurements"]["state_hash"]


CRASHY = """
from gambol.node import Node


class Crashy(Node):
    INPUTS = {"state": True}
    OUTPUTS = {}

    def on_state(self, msg):
        if msg["time"] >= 0.2:
            raise RuntimeError("a bug in a callback")  # reported, the node goes on

    def deactivate(self):
        raise RuntimeError("crashed on the way out")


NODE = Crashy
"""


def test_a_crashing_node_is_reported_and_the_rest_goes_on(tmp_path: Path, monkeypatch) -> None:
    """A node whose callbacks raise keeps running (error events); one that then crashes is `failed` with its error
    line, in process as out of process, and the sim and the report are whole."""
    (tmp_path / "crashy_pkg").mkdir()
    (tmp_path / "crashy_pkg" / "__init__.py").write_text("")
    (tmp_path / "crashy_pkg" / "crashy.py").write_text(CRASHY)
    monkeypatch.syspath_prepend(str(tmp_path))
    lf = tmp_path / "crash.yaml"
    lf.write_text("name: crash\nnodes:\n  - id: sim\n    node: sim\n  - id: crashy\n    node: crashy_pkg.crashy\n")
    graph = _graph_run(str(lf), tmp_path / "graph", duration=1.0)
    local = inprocess.run(str(lf), [], 1.0, run_dir=tmp_path / "ip")
    for r in (graph, local):
        assert r["nodes"]["crashy"]["status"] == "failed", r["nodes"]
        assert r["nodes"]["sim"]["status"] == "exited"
        assert r["ticks"] == 100 and r["missing"] == []
        assert any(e["kind"] == "error" and "a bug in a callback" in e.get("message", "") for e in r["events"])
    assert local["exit_code"] == graph["exit_code"] == 1
    assert "crashed on the way out" in local["nodes"]["crashy"]["error"]


def test_bad_input_is_one_clear_error(tmp_path: Path) -> None:
    with pytest.raises(launchfile.LaunchError, match="no_such_node"):
        inprocess.run("stand", ["no_such_node.x=1"], 1.0, run_dir=tmp_path / "a")


def test_cli_in_process(tmp_path: Path) -> None:
    rep = tmp_path / "r.json"
    env = {**os.environ, "MUJOCO_GL": "egl"}
    p = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", "hold", "--in-process", "--headless",
                        "--lockstep", "--duration", "1", "--quiet", "--report", str(rep),
                        "--run-dir", str(tmp_path / "rd")],
                       env=env, capture_output=True, text=True, timeout=120)
    assert p.returncode == 0, p.stderr[-2000:]
    r = json.loads(rep.read_text())
    assert r["in_process"] is True and r["ticks"] == 100 and r["nodes"]["hold"]["status"] in ("stopped", "exited")
    assert "Traceback" not in p.stderr


def test_local_bus_checks_what_it_carries() -> None:
    """The local transport runs the same checks as the sockets: a forged source, garbage and a seq gap are
    counted and dropped, a good message is delivered once."""
    hub = Hub()
    hub.local_endpoints |= {"ep:a", "ep:b"}
    a = LocalBus(hub, "a", "ep:a", policies={"targets": "queued"})
    b = LocalBus(hub, "b", None, {"targets": ["ep:a"]}, peers={"a": "ep:a"}, strict_kinds=True)
    fields = {"layer": "script", "joints": ["neck_x"], "q": [0.1]}
    a.publish("targets", "PoseTarget", 0.0, fields)
    a.send_raw("targets", codec.encode("PoseTarget", 7, 0.0, "intruder", fields))   # forged source
    a.pub.send_multipart((b"targets", b"\xc1 not msgpack"))                          # garbage
    a._seq["targets"] = 4
    a.publish("targets", "PoseTarget", 0.0, fields)                                  # seq 5: 3 lost
    got = b.poll(0)
    assert [m["seq"] for _t, m in got] == [1, 5]
    st = b.stats["targets"]
    assert (st.forged, st.malformed, st.gaps, st.received) == (1, 1, 1, 2)
    assert b.poll(0) == []
    a.close()
    b.close()


def test_local_bus_binds_a_character_namespace() -> None:
    """A node bound to a character uses plain names; the wire carries `red/state` (as Bus does, docs/multi.md),
    and a node of another character does not hear it."""
    hub = Hub()
    hub.local_endpoints |= {"ep:sim", "ep:ctl"}
    sim = LocalBus(hub, "sim", "ep:sim")
    # the launch file resolves a bound node's subscriptions to wire names; the node reads plain ones
    red = LocalBus(hub, "red_ctl", "ep:ctl", {"red/state": ["ep:sim"]}, peers={"sim": "ep:sim"}, namespace="red")
    blue = LocalBus(hub, "blue_ctl", None, {"blue/state": ["ep:sim"]}, peers={"sim": "ep:sim"}, namespace="blue")
    sim.publish("red/state", "Event", 0.0, {"event": "note", "t": 0.0})
    got = red.poll(0)
    assert [t for t, _m in got] == ["state"]
    assert blue.poll(0) == []
    red.publish("targets", "PoseTarget", 0.0, {"layer": "script", "joints": ["neck_x"], "q": [0.1]})
    assert "red/targets" in red.stats and "targets" not in red.stats
    for bus in (sim, red, blue):
        bus.close()


@pytest.mark.parametrize("name", ["balance_cpp", "nod_cpp"])
def test_cpp_nodes_load_in_process_and_the_hash_holds(name: str, tmp_path: Path) -> None:
    """A graph with C++ controllers: loaded as shared objects into the hub's thread (gambol.inprocess_cpp), the
    lockstep trajectory is the multi-process graph's."""
    from cpp_support import built_bin_dir

    built_bin_dir()
    graph = _graph_run(name, tmp_path / "graph", duration=3.0)
    local = inprocess.run(name, [], 3.0, run_dir=tmp_path / "ip")
    assert graph["exit_code"] == 0 and local["exit_code"] == 0, (graph["nodes"], local["nodes"])
    cpp = ["balance", "balance_standby"] if name == "balance_cpp" else ["nod"]
    assert local["in_process_linked"] == cpp
    assert local["in_process_nodes"] == sorted(["sim", *cpp])
    assert local["measurements"]["state_hash"] == graph["measurements"]["state_hash"]
    assert local["ticks"] == graph["ticks"] == 300
    assert local["measurements"]["lockstep_stalls"] == 0
    assert "in_process_spin" not in local  # nothing is a process: the hub has no socket to spin on
    for node in cpp:  # each wrote its stats file at its shutdown as its process does, and answered as many ticks
        linked, alone = (json.loads((tmp_path / run / "stats" / f"{node}.json").read_text())["topics"]
                         for run in ("ip", "graph"))
        assert linked["_ack"]["published"] == alone["_ack"]["published"] >= 300, (linked, alone)
        assert linked["state"]["received"] == alone["state"]["received"]
        assert local["nodes"][node]["exit_code"] == 0


@pytest.mark.parametrize("name", ["balance_cpp", "nod_cpp"])
def test_cpp_nodes_stay_processes_and_the_hash_holds(name: str, tmp_path: Path,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """GAMBOL_CPP_IN_PROCESS=0: the C++ controllers stay processes over ipc, the Python nodes run in process, and
    the lockstep trajectory is the multi-process graph's."""
    from cpp_support import built_bin_dir

    built_bin_dir()
    monkeypatch.setenv("GAMBOL_CPP_IN_PROCESS", "0")
    graph = _graph_run(name, tmp_path / "graph", duration=3.0)
    local = inprocess.run(name, [], 3.0, run_dir=tmp_path / "ip")
    assert graph["exit_code"] == 0 and local["exit_code"] == 0, (graph["nodes"], local["nodes"])
    assert local["in_process_nodes"] == ["sim"] and local["in_process_linked"] == []
    assert local["measurements"]["state_hash"] == graph["measurements"]["state_hash"]
    assert local["ticks"] == graph["ticks"] == 300
    assert local["measurements"]["lockstep_stalls"] == 0
    # the hub spun on the C++ node's socket while every in-process node waited on it (not its count: the
    # spin pauses itself on a machine whose cores are taken)
    assert local["in_process_spin"]["budget_us"] == 500.0


def test_the_hub_spin_counts_its_waits_and_what_paid() -> None:
    import zmq

    from gambol.inprocess_bus import Hub

    hub = Hub()
    ctx = zmq.Context.instance()
    a, b = ctx.socket(zmq.PAIR), ctx.socket(zmq.PAIR)
    try:
        a.bind("inproc://hub-spin-test")
        b.connect("inproc://hub-spin-test")
        items = [(b, zmq.POLLIN)]
        assert hub.spin is None and not hub._spin_idle(items, 0.0)
        hub.set_spin(200.0)
        assert not hub._spin_idle(items, 0.0002)      # nothing came: a spin that did not pay
        a.send(b"x")
        assert hub._spin_idle(items, 1.0)             # returns as soon as the message is there
        assert (hub.spins, hub.spin_hits) == (2, 1)
        hub.set_spin(0.0)
        assert hub.spin is None
    finally:
        a.close(linger=0)
        b.close(linger=0)


def test_realtime_in_process(tmp_path: Path) -> None:
    """Off lockstep the sim paces itself to the wall clock; the controllers' waits give the thread back."""
    r = inprocess.run("walk2d", [], 1.0, lockstep=False, run_dir=tmp_path / "rt")
    assert r["exit_code"] == 0 and r["lockstep"] is False
    assert r["ticks"] == 100
    assert r["topic_stats_by_node"]["sequencer"]["state"]["received"] >= 90
    assert "late_fraction" in r["measurements"]


def test_ctrl_c_stops_an_in_process_graph(tmp_path: Path) -> None:
    """SIGINT reaches the supervisor (the nodes install no handlers of their own in process): the graph stops in
    order, the sim writes its final state, the exit code is 0."""
    import signal

    env = {**os.environ, "MUJOCO_GL": "egl"}
    p = subprocess.Popen([sys.executable, "-m", "gambol.cli", "launch", "walk2d", "--in-process", "--headless",
                          "--report", str(tmp_path / "r.json"), "--run-dir", str(tmp_path / "rd")],
                         env=env, stderr=subprocess.PIPE, text=True)
    try:
        assert p.stderr is not None
        for line in p.stderr:  # the sequencer selects its sequence on the first State: the graph is ticking
            if line.startswith("[sequencer]") and '"what": "selected"' in line:
                break
        p.send_signal(signal.SIGINT)
        rest = p.communicate(timeout=60)[1]
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()
    assert p.returncode == 0, rest[-2000:]
    r = json.loads((tmp_path / "r.json").read_text())
    assert r["missing"] == [] and r["nodes"]["sim"]["status"] in ("exited", "stopped")
    assert "Traceback" not in rest
