"""launch/play.yaml, the README's main job: it validates, runs without a display and without a pad
(says so, keeps running until Ctrl-C), and a recorded pad session drives the whole graph in realtime."""

from __future__ import annotations

import time

from gambol import launchfile

NO_DISPLAY = {"SDL_VIDEODRIVER": "dummy", "DISPLAY": "", "WAYLAND_DISPLAY": ""}


def test_play_launch_file_is_valid_and_complete():
    graph = launchfile.load(launchfile.find_launch_file("play"))
    ids = {n.id for n in graph.nodes}
    assert {"sim", "input", "director", "scripts", "viewer"} <= ids
    assert graph.node("viewer").gui and graph.node("input").ends_graph
    # every node the director sends commands to that exists here is a node id of the graph
    d = graph.node("director").params
    assert d["scripts"] in ids
    assert graph.node("sim").params["scene"] == graph.node("director").params["scene"]


def _wait_sim_time(run, t: float, timeout_s: float = 60.0) -> None:
    """Until a State of the running graph's sim is at simulated time ``t`` or later (a probe on its socket)."""
    from gambol.bus import Bus

    g = run.wait_graph(predicate=lambda g: g["nodes"]["sim"]["pid"])
    probe = Bus("probe", None, {"state": [g["nodes"]["sim"]["publishes"]["state"]]})
    try:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if any(m["time"] >= t for _topic, m in probe.poll(50)):
                return
        raise AssertionError(f"the sim did not reach {t} s in {timeout_s} s: {run.output(tail=True)}")
    finally:
        probe.close()


def _wait_line(run, text: str, timeout: float = 60.0) -> str:
    """Read the launch's output until a line containing ``text`` (the supervisor prints node logs)."""
    deadline = time.monotonic() + timeout
    seen = []
    while time.monotonic() < deadline:
        line = run.proc.stdout.readline()
        if not line:
            break
        seen.append(line)
        if text in line:
            run._out = "".join(seen)
            return line
    raise AssertionError(f"no line with {text!r}:\n{''.join(seen)[-3000:]}")


def test_play_without_display_or_pad_says_so_and_runs_until_ctrl_c(launch):
    env = {**NO_DISPLAY}
    run = launch("play", "--headless", env=env)
    line = _wait_line(run, "no gamepad found")
    assert "plug a pad in" in line
    _wait_sim_time(run, 0.5)   # it runs: the sim is past 0.5 s (a State says so) before the Ctrl-C
    run.proc.send_signal(2)  # Ctrl-C
    assert run.wait(60) == 0, run.output(tail=True)
    rep = run.report()
    assert rep["sim_time"] >= 0.5
    graph = launchfile.load(launchfile.find_launch_file("play"))
    headless_ids = {n.id for n in graph.nodes if not n.gui}
    assert {n: s["status"] for n, s in rep["nodes"].items()} == {n: "stopped" for n in headless_ids}
    assert [e for e in rep["events"] if e["kind"] == "input" and e.get("what") == "no_pad"]
    # nothing went wrong in the pad path (the sim may report lateness on a loaded machine: not this test's)
    mine = [e for e in rep["events"] if e["kind"] == "error" and e["source"] in ("input", "director")]
    assert not mine, mine
    assert not run.leftover()


def test_play_with_the_recorded_demo_session_in_realtime(launch):
    run = launch("play", "--headless", "--duration", "3", "--set", "input.replay=demo", env=NO_DISPLAY)
    assert run.wait(120) == 0, run.output(tail=True)
    rep = run.report()
    assert rep["sim_time"] == 3.0

    def ev(kind, **m):
        return [e for e in rep["events"] if e["kind"] == kind and all(e.get(k) == v for k, v in m.items())]

    # demo.yaml: a (Punch) at 0.2 s, start (autonomous) at 0.5 s, ..., unplug 1.7 s, replug 2.1 s, b at 2.3 s
    punch = ev("controller", what="select_pose", name="Punch")
    auto = ev("controller", what="mode", name="autonomous")
    assert punch and auto and punch[0]["t"] < auto[0]["t"]
    assert ev("pose", pose="Punch", layer="interactive")
    # autonomous mode runs the configured script in the script host (another process)
    assert ev("controller", source="scripts", what="selected", controller="JumpToDunk")
    assert ev("controller", what="ignored", name="select_pose")           # b at 2.3 s, while autonomous
    assert ev("input", what="disconnected") and ev("input", what="connected", reconnect=True)
    assert rep["node_reports"]["input"]["clock"].startswith("realtime")
    assert not run.leftover()
