"""Hostile controller scripts (an attacker's sweep): a script that raises shows one line, not the toolkit's
traceback; sys.exit() or KeyboardInterrupt in a script stops that script, not the host; a script hung in a busy
loop is the one blamed (not the scripts it starves) and named when the host ends; a joint offset far outside the
joint's range is refused at the call, so it cannot take the script layer down."""

from __future__ import annotations

import logging
import math
import signal
import textwrap
from pathlib import Path

import numpy as np
import pytest

from gambol.scripting import ControllerSpec, ModelMirror, ScriptHost
from gambol.sim.harness import Harness
from gambol.sim.world import World

MIRRORS: dict[str, ModelMirror] = {}


def mirror() -> ModelMirror:
    if "flat" not in MIRRORS:
        MIRRORS["flat"] = ModelMirror("flat", "humanoid")
    return MIRRORS["flat"]


def script(d: Path, name: str, source: str) -> Path:
    f = d / f"{name}.py"
    f.write_text(textwrap.dedent(source))
    return f


def line_of(f: Path, text: str) -> int:
    return next(i for i, s in enumerate(f.read_text().splitlines(), 1) if text in s)


def harness(specs, **options) -> tuple[Harness, ScriptHost]:
    options.setdefault("reload_check_s", 0)
    host = ScriptHost(mirror(), specs, **options)
    return Harness(World("flat", "humanoid"), [("scripts", host)]), host


def errors(h: Harness, controller: str) -> list[dict]:
    return [e for e in h.events if e["kind"] == "error" and e.get("controller") == controller
            and e.get("what") != "overrun"]


RAISER = '''
class Raiser:
    def step(self):
        if getTime() >= 0.05:
            self.deeper()

    def deeper(self):
        skeleton.setJointAngle("no_such_joint", 0.1)
'''

TICKER = '''
class Ticker:
    def step(self):
        emitEvent("tick")
'''


@pytest.mark.parametrize("synchronous", [True, False])
def test_a_raising_script_is_one_line_and_its_event_holds_only_the_scripts_frames(tmp_path, caplog, monkeypatch,
                                                                                   synchronous):
    monkeypatch.delenv("GAMBOL_DEBUG", raising=False)
    f = script(tmp_path, "raiser", RAISER)
    h, host = harness([ControllerSpec(f, "Raiser")], synchronous=synchronous, step_budget_ms=0)
    with caplog.at_level(logging.ERROR, logger="gambol.scripting"):
        h.run(0.1)
    [err] = errors(h, "Raiser")
    assert err["file"] == str(f.resolve()) and err["line"] == line_of(f, "no_such_joint")
    tb = err["traceback"]
    # the script's two frames, the exception; none of the host's, the API's or concurrent.futures'
    assert "Traceback" in tb and tb.count(str(f.resolve())) == 2 and "ScriptAPIError" in tb, tb
    assert "gambol/scripting" not in tb and "concurrent" not in tb, tb
    [rec] = [r for r in caplog.records if "Raiser" in r.getMessage()]
    msg = rec.getMessage()
    assert "\n" not in msg and "Traceback" not in msg, msg
    assert f"{f.resolve()}:{err['line']}" in msg and "unknown joint 'no_such_joint'" in msg, msg
    # --debug / GAMBOL_DEBUG=1: the whole traceback, the toolkit's frames too
    monkeypatch.setenv("GAMBOL_DEBUG", "1")
    caplog.clear()
    g = script(tmp_path, "raiser2", RAISER.replace("Raiser", "Raiser2"))
    h, host = harness([ControllerSpec(g, "Raiser2")], synchronous=synchronous, step_budget_ms=0)
    with caplog.at_level(logging.ERROR, logger="gambol.scripting"):
        h.run(0.1)
    [err] = errors(h, "Raiser2")
    assert "gambol/scripting/api.py" in err["traceback"], err["traceback"]
    assert any("Traceback" in r.getMessage() and "api.py" in r.getMessage() for r in caplog.records)


EXITER = '''
import sys

class Exiter:
    def step(self):
        if getTime() >= 0.1:
            sys.exit(5)
'''

INTERRUPTER = '''
class Interrupter:
    def step(self):
        if getTime() >= 0.1:
            raise KeyboardInterrupt("from the script")
'''


def _faulted_alone(h: Harness, host: ScriptHost, f: Path, name: str, text: str, message: str) -> None:
    [err] = errors(h, name)
    assert err["file"] == str(f.resolve()) and err["line"] == line_of(f, text), err
    assert message in err["message"], err
    assert any(e["kind"] == "controller" and e.get("controller") == name and e.get("what") == "failed"
               for e in h.events)
    slots = {s.name: s for s in host.slots}
    assert slots[name].status == "error" and slots["Ticker"].status == "running"
    ticks = [e["t"] for e in h.events if e["kind"] == "tick"]
    assert max(ticks) > err["t"] + 0.2, (err["t"], max(ticks))   # the other script went on


@pytest.mark.parametrize("synchronous", [True, False])
def test_sys_exit_in_a_script_stops_that_script_not_the_host(tmp_path, synchronous):
    f = script(tmp_path, "exiter", EXITER)
    t = script(tmp_path, "ticker", TICKER)
    h, host = harness([ControllerSpec(f, "Exiter"), ControllerSpec(t, "Ticker")], synchronous=synchronous,
                      step_budget_ms=0)
    try:
        h.run(0.4)
        _faulted_alone(h, host, f, "Exiter", "sys.exit(5)", "SystemExit: 5")
    finally:
        host.shutdown()


def test_sys_exit_at_import_or_in_start_is_a_load_error(tmp_path):
    f = script(tmp_path, "early", "import sys\nsys.exit(3)\nclass Early:\n    def step(self):\n        pass\n")
    g = script(tmp_path, "starter", "import sys\nclass Starter:\n    def start(self):\n        sys.exit()\n"
                                    "    def step(self):\n        pass\n")
    h, host = harness([ControllerSpec(f, "Early"), ControllerSpec(g, "Starter")])
    h.run(0.05)
    assert {s.name: s.status for s in host.slots} == {"Early": "error", "Starter": "error"}
    lines = {e["controller"]: e["line"] for e in h.events if e["kind"] == "error"}
    assert lines == {"Early": 2, "Starter": 4}, h.events


def test_keyboard_interrupt_raised_by_a_script_stops_that_script(tmp_path, monkeypatch):
    f = script(tmp_path, "interrupter", INTERRUPTER)
    t = script(tmp_path, "ticker", TICKER)
    # off lockstep (a worker thread: signals reach only the main thread) it is always the script's own
    h, host = harness([ControllerSpec(f, "Interrupter"), ControllerSpec(t, "Ticker")], synchronous=False,
                      step_budget_ms=0)
    try:
        h.run(0.4)
        _faulted_alone(h, host, f, "Interrupter", "raise KeyboardInterrupt", "KeyboardInterrupt")
    finally:
        host.shutdown()
    # in the main thread with SIGINT handled by the node (it never raises KeyboardInterrupt): the script's
    monkeypatch.setattr(signal, "getsignal", lambda sig: (lambda *_: None))
    h, host = harness([ControllerSpec(f, "Interrupter"), ControllerSpec(t, "Ticker")])
    h.run(0.4)
    _faulted_alone(h, host, f, "Interrupter", "raise KeyboardInterrupt", "KeyboardInterrupt")
    # ... but where SIGINT raises KeyboardInterrupt (an in-process host, a test run), a Ctrl-C must still stop it
    monkeypatch.setattr(signal, "getsignal", lambda sig: signal.default_int_handler)
    h, host = harness([ControllerSpec(f, "Interrupter"), ControllerSpec(t, "Ticker")])
    with pytest.raises(KeyboardInterrupt):
        h.run(0.4)


SPINNER = '''
class Spinner:
    release = False      # set by the test: the busy loop ends

    def step(self):
        if getTime() >= 0.1:
            while not Spinner.release:
                pass
'''

QUIET = '''
class Quiet:
    def start(self):
        skeleton.setTargetPose("Crouch")

    def step(self):
        pass
'''


def test_a_busy_loop_is_blamed_on_its_script_not_on_the_scripts_it_starves(tmp_path):
    """A busy loop holds the interpreter: the other scripts' worker threads wait for it. The stall is the
    spinning script's (reported once, still running); the others are not reported as overrunning; when the host
    ends, the spinning script is named with its file and the line it spins on (and it cannot keep the process up:
    its worker is a daemon thread)."""
    f = script(tmp_path, "spinner", SPINNER)
    q = script(tmp_path, "quiet", QUIET)
    h, host = harness([ControllerSpec(f, "Spinner"), ControllerSpec(q, "Quiet")], synchronous=False,
                      step_budget_ms=10.0)
    spinner = host.slots[0]
    try:
        h.run(0.6)
        assert spinner.busy
        over = [e for e in h.events if e.get("what") == "overrun"]
        # (before the spin a loaded machine may make an ordinary step late: only the spin is looked at)
        spin = [e for e in over if e["controller"] == "Spinner" and e["still_running"] and e["t"] >= 0.1]
        assert len(spin) == 1, over                  # reported once (0.5 s of spinning, one a second)
        assert not [e for e in over if e["controller"] == "Quiet" and e["t"] >= spin[0]["t"]], over
        assert spinner.executor.thread.daemon
        [(message, data)] = host.fail_hung()
        where = f"{f.resolve()}:{line_of(f, 'while not Spinner.release')}"
        assert data["where"] == where and data["file"] == str(f.resolve()) and where in message, (message, data)
        assert spinner.status == "error"
    finally:
        type(spinner.instance).release = True
        if spinner.future is not None:
            spinner.future.result(timeout=30)
        host.shutdown()


BIG_OFFSET = '''
class BigOffset:
    def step(self):
        if getTime() >= 0.1 and not getattr(self, "tried", False):
            self.tried = True
            skeleton.setJointOffsets({"left_elbow": 0.2})       # fine
            skeleton.setJointOffsets({"left_elbow": 10.0})      # ten radians: far outside its range
'''


def test_a_joint_offset_far_outside_the_range_is_refused_at_the_call(tmp_path):
    f = script(tmp_path, "big", BIG_OFFSET)
    q = script(tmp_path, "quiet", QUIET)
    h, host = harness([ControllerSpec(q, "Quiet"), ControllerSpec(f, "BigOffset")])
    h.run(0.5)
    [err] = errors(h, "BigOffset")
    assert err["line"] == line_of(f, "10.0") and "ScriptAPIError" in err["message"], err
    assert "'left_elbow'" in err["message"] and "10.0" in err["message"] and "[0, 2.618]" in err["message"], err
    assert h.rejected == [], h.rejected[:3]           # the sim took every target of the layer
    quiet = {s.name: s for s in host.slots}["Quiet"]
    assert quiet.status == "running" and quiet.ctx.book.driven.any()


def test_a_target_pushed_beyond_the_sims_bounds_is_held_at_the_limit_and_reported(tmp_path):
    """An offset inside the joint's span on top of a target near the limit can still leave the sim's one-turn
    bound: that joint is held at its limit (reported), the rest of the layer goes through."""
    src = '''
    class Edge:
        def step(self):
            skeleton.setJointAngle(JOINT, 10.0)                  # clamped to its upper limit
            skeleton.setJointOffsets({JOINT: SPAN})              # its whole span on top
    '''
    m = mirror()
    i = int(np.argmax(2 * m.hi - m.lo))                  # the joint whose limit plus its span goes furthest
    joint, span = m.joint_names[i], float(m.hi[i] - m.lo[i])
    if m.hi[i] + span <= 2 * math.pi:
        pytest.skip("no joint can leave the sim's bound with an offset inside its span")
    f = script(tmp_path, "edge", src.replace("JOINT", repr(joint)).replace("SPAN", repr(span)))
    q = script(tmp_path, "quiet", QUIET)
    h, host = harness([ControllerSpec(q, "Quiet"), ControllerSpec(f, "Edge")])
    h.run(0.3)
    assert h.rejected == [], h.rejected[:3]
    bounds = [e for e in h.events if e["kind"] == "error" and e.get("what") == "target_bounds"]
    assert bounds and bounds[0]["joints"] == [joint] and bounds[0]["controllers"] == ["Edge"], bounds
    assert len(bounds) == 1                             # at most one a simulated second
    assert host.report()["targets_clamped"] > 1


HANG_GRAPH = """
name: hostile
duration: 2.0
nodes:
  - id: sim
    node: sim
    params: {{scene: flat, initial_pose: Stand}}
  - id: scripts
    node: scripts
    params:
      controllers:
{controllers}
      reload_check_s: 0
"""

HANG = '''
class Hang:
    def step(self):
        if getTime() >= 0.5:
            while True:
                pass
'''

EXIT_STEP = '''
import sys

class ExitStep:
    def step(self):
        if getTime() >= 0.3:
            sys.exit(5)
'''

RAISE_STEP = '''
class RaiseStep:
    def step(self):
        if getTime() >= 0.3:
            {}["missing_key"]
'''

BIG_ANGLE = '''
class BigAngle:
    def step(self):
        if getTime() >= 0.3:
            skeleton.setJointOffsets({"left_elbow": 10.0})
'''


@pytest.fixture(scope="module")
def hostile_run(tmp_path_factory):
    from tests.conftest import Launched, tempfile_short

    d = tmp_path_factory.mktemp("hostile")
    files = {}
    lines = []
    for name, cls, src in (("hang", "Hang", HANG), ("good", "Quiet", QUIET), ("exit_step", "ExitStep", EXIT_STEP),
                           ("raise_step", "RaiseStep", RAISE_STEP), ("big_angle", "BigAngle", BIG_ANGLE)):
        files[cls] = script(d, name, src)
        lines.append(f"        - {{file: {files[cls]}, class: {cls}}}")
    launch_file = d / "hostile.yaml"
    launch_file.write_text(HANG_GRAPH.format(controllers="\n".join(lines)))
    run = Launched([str(launch_file), "--headless"], Path(tempfile_short()) / "r",
                   env={"GAMBOL_DEBUG": ""})
    try:
        rc = run.wait(120)
        out = run.output()
        yield rc, out, run.report(), files
    finally:
        run.stop()


def test_hostile_scripts_in_a_graph_fault_alone_and_the_host_ends(hostile_run):
    rc, out, report, files = hostile_run
    assert rc == 1, out                               # controllers failed: the run says so
    # the host lived through sys.exit() and ended by itself, the hung worker thread notwithstanding
    assert report["nodes"]["scripts"]["exit_code"] == 0, (report["nodes"], out[-3000:])
    assert "did not stop" not in out and "Traceback" not in out, out[-3000:]
    ev = report["events"]
    failed = {c["controller"]: c for c in report["failed_controllers"]}
    assert set(failed) == {"Hang", "ExitStep", "RaiseStep", "BigAngle"}, failed
    assert failed["Hang"]["reason"] == "hung"
    by = {e["controller"]: e for e in ev if e["kind"] == "error" and e.get("controller")
          and e.get("what") != "overrun"}
    for cls, text in (("ExitStep", "sys.exit(5)"), ("RaiseStep", "missing_key"), ("BigAngle", "10.0"),
                      ("Hang", "while True")):
        assert by[cls]["file"] == str(files[cls].resolve()), by[cls]
        assert by[cls]["line"] == line_of(files[cls], text), by[cls]
    assert by["Hang"]["what"] == "hang" and str(files["Hang"].resolve()) in by["Hang"]["message"]
    # one line per error on the console, naming file and line
    assert f"{files['RaiseStep'].resolve()}:{by['RaiseStep']['line']}" in out
    assert f"{files['Hang'].resolve()}:{by['Hang']['line']}" in out
    # the stall is the hung script's: the good one is never reported overrunning once the hang began
    over = [e for e in ev if e.get("what") == "overrun"]
    hang_at = min((e["t"] for e in over if e["controller"] == "Hang" and e["still_running"] and e["t"] >= 0.5),
                  default=None)
    assert hang_at is not None, over
    assert not [e for e in over if e["controller"] == "Quiet" and e["t"] >= hang_at], over
    # the sim took the layer's targets throughout: the bad offset never reached it
    assert not [e for e in ev if e["source"] == "sim" and e["kind"] == "error" and e.get("topic") == "targets"]


def test_a_script_that_cannot_load_at_start_fails_the_run_naming_its_file(launch, tmp_path):
    # the host runs on (a fixed file is loaded by hot reload), but the run says the controller failed
    bad = tmp_path / "syntax.py"
    bad.write_text("class Bad\n    def step(self):\n        pass\n")
    graph = tmp_path / "bad.yaml"
    graph.write_text(textwrap.dedent(f"""\
        name: badscript
        duration: 0.5
        nodes:
          - id: sim
            node: sim
            params: {{scene: flat, initial_pose: Stand, seed: 0}}
          - id: scripts
            node: scripts
            params: {{controllers: [{{file: {bad}}}]}}
        """))
    run = launch(str(graph), "--headless", "--lockstep")
    assert run.wait(120) == 1, run.output()
    failed = run.report()["failed_controllers"]
    assert [(c["controller"], c["reason"]) for c in failed] == [("syntax", "load")], failed
    out = run.output()
    assert "Traceback" not in out and "syntax.py:1" in out, out[-3000:]
