"""A script that raises, one that is slow, a hot reload and broken reloads, through the real graph.

The reloading controller edits its own file while the graph runs. The host looks at file times on the wall
clock (every 20 ms here), and a lockstep run can do 0.8 simulated seconds in 20 ms: so after each edit the
script waits, as a person would, until the host has surely looked (60 ms of wall time, then one more step)
before it edits again, and the test needs no timing of its own. Without that wait, CI once saw the last two
edits fall between two looks: one `reload_failed` instead of two."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

CRASHER = textwrap.dedent('''
    class Crasher:
        def start(self):
            skeleton.setJointAngle("left_elbow", 90.0, degrees=True)

        def step(self):
            emitEvent("crasher_alive")
            if getTime() >= 0.3:
                self.explode()

        def explode(self):
            raise RuntimeError("boom at " + str(round(getTime(), 2)))
''')

SLOW = textwrap.dedent('''
    import time

    class Slow:
        def step(self):
            if 0.2 <= getTime() < 0.21:
                time.sleep(0.08)
            emitEvent("slow_alive")
''')

RELOADER_V = textwrap.dedent('''
    import time
    from pathlib import Path

    VERSION = {version}
    NEXT = {next_source!r}

    class Reloader:
        def start(self):
            emitEvent("reloader_start", version=VERSION)
            self.wrote = False
            self.edited = None      # wall time of this version's last edit of its file
            self.seen = True        # the host has looked at the file since that edit

        def edit(self, text):
            Path(__file__).write_text(text)
            self.edited, self.seen = time.monotonic(), False

        def settle(self):
            """Whether the host has looked at the file since the last edit. It looks at the start of a step
            once 20 ms have passed since its last look: a step that begins after one that found 60 ms gone is
            past a look. Until then each step waits 10 ms (under the 30 ms budget)."""
            if self.seen:
                return True
            if time.monotonic() - self.edited >= 0.06:
                self.seen = True    # from the next step on
            else:
                time.sleep(0.01)
            return False

        def step(self):
            emitEvent("reloader_alive", version=VERSION)
            self.ready = self.settle()
            if NEXT and getTime() >= {write_at} and not self.wrote and self.ready:
                self.wrote = True
                self.edit(NEXT)
''')

BROKEN_SYNTAX = "class Reloader:\n    def step(self)\n        pass\n"


def reloader_source() -> str:
    """v1 writes v2 at 0.3 s; v2 writes a syntax error at 0.8 s and then (itself still running) a version
    whose start() raises at 1.2 s. The host must end on v2, having reported both broken edits."""
    raising_start = textwrap.dedent('''
        class Reloader:
            def start(self):
                raise ValueError("start refuses")

            def step(self):
                emitEvent("reloader_alive", version=4)
    ''')
    v2 = RELOADER_V.format(version=2, next_source=BROKEN_SYNTAX, write_at=0.8)
    v2 += textwrap.dedent(f'''
        RAISING = {raising_start!r}

        class _Later:
            pass

        _orig_step = Reloader.step

        def _step(self):
            _orig_step(self)
            if getTime() >= 1.2 and not getattr(self, "wrote2", False) and self.ready:
                self.wrote2 = True
                self.edit(RAISING)

        Reloader.step = _step
    ''')
    return RELOADER_V.format(version=1, next_source=v2, write_at=0.3)


LAUNCH = """
name: robust
duration: {duration}
nodes:
  - id: sim
    node: sim
    params: {{scene: flat, initial_pose: Stand}}
  - id: scripts
    node: scripts
    params:
      controllers:
{controllers}
      step_budget_ms: {budget}
      reload_check_s: 0.02
"""


def write_graph(d: Path, scripts: dict[str, tuple[str, str]], duration: float, budget: float = 30.0) -> Path:
    lines = []
    for name, (cls, source) in scripts.items():
        f = d / f"{name}.py"
        f.write_text(source)
        lines.append(f"        - {{file: {f}, class: {cls}}}")
    launch_file = d / "robust.yaml"
    launch_file.write_text(LAUNCH.format(duration=duration, controllers="\n".join(lines), budget=budget))
    return launch_file


@pytest.fixture(scope="module")
def lockstep_report(tmp_path_factory) -> tuple[dict, Path]:
    from tests.conftest import Launched, tempfile_short

    d = tmp_path_factory.mktemp("robust")
    launch_file = write_graph(d, {"crasher": ("Crasher", CRASHER), "slow": ("Slow", SLOW),
                                  "reloader": ("Reloader", reloader_source())}, duration=2.0)
    run = Launched([str(launch_file), "--headless", "--lockstep"], Path(tempfile_short()) / "r")
    try:
        # the graph runs to its end, and the run's exit status says a controller failed (issue 12)
        assert run.wait(120) == 1, run.output()
        return run.report(), d
    finally:
        run.stop()


def test_a_raising_script_is_reported_stopped_and_released(lockstep_report):
    report, d = lockstep_report
    ev = report["events"]
    errs = [e for e in ev if e["kind"] == "error" and e.get("controller") == "Crasher"]
    assert len(errs) == 1, errs
    err = errs[0]
    crasher = str((d / "crasher.py").resolve())
    # the innermost frame in the script: the raise inside explode() (line 12 of the file)
    assert err["where"] == f"{crasher}:12" and err["file"] == crasher and err["line"] == 12
    assert "RuntimeError: boom at 0.3" in err["message"] and "Traceback" in err["traceback"]
    assert ("Crasher", "failed") in [(e.get("controller"), e.get("what")) for e in ev if e["kind"] == "controller"]
    assert [(c["controller"], c["node"]) for c in report["failed_controllers"]] == [("Crasher", "scripts")]
    alive = [e["t"] for e in ev if e["kind"] == "crasher_alive"]
    assert max(alive) <= err["t"] + 1e-9                 # never called again
    # its joints went back to the layers below: the script layer empties (no other script drives joints)
    released = [e for e in ev if e["kind"] == "layer" and e.get("layer") == "script" and e.get("state") != "active"]
    assert released and released[0]["t"] >= err["t"] - 1e-9
    # and the host and the graph kept going
    assert max(e["t"] for e in ev if e["kind"] == "slow_alive") > 1.9
    assert report["nodes"]["scripts"]["status"] in ("stopped", "exited") and report["sim_time"] >= 2.0


def test_a_slow_step_is_reported_with_its_duration(lockstep_report):
    report, _ = lockstep_report
    over = [e for e in report["events"] if e.get("what") == "overrun"]
    # lockstep: an overrun is a count and an `overrun` event, not an `error` (issue 19 item 7)
    assert over and all(e["kind"] == "overrun" for e in over)
    slow = [e for e in over if e["controller"] == "Slow"]
    assert len(slow) == 1 and slow[0]["ms"] >= 80.0 and slow[0]["budget_ms"] == 30.0
    assert abs(slow[0]["t"] - 0.2) < 0.011
    stats = report["node_reports"]["scripts"]["controllers"]["Slow"]
    assert stats["overruns"] == 1 and stats["max_ms"] >= 80.0


def test_hot_reload_and_broken_reloads_keep_the_last_good_version(lockstep_report):
    report, d = lockstep_report
    ev = report["events"]
    versions = [e["version"] for e in ev if e["kind"] == "reloader_alive"]
    assert versions[0] == 1 and versions[-1] == 2 and 4 not in versions
    assert versions == sorted(versions)                  # 1 ... then 2 for good
    states = [e.get("what") for e in ev if e["kind"] == "script" and e.get("controller") == "Reloader"]
    assert states.count("reloaded") == 1 and states.count("reload_failed") == 2
    errs = [e for e in ev if e["kind"] == "error" and e.get("controller") == "Reloader"]
    path = str((d / "reloader.py").resolve())
    syntax = [e for e in errs if "SyntaxError" in e["message"]]
    start = [e for e in errs if "start refuses" in e["message"]]
    assert len(syntax) == 1 and syntax[0]["where"] == f"{path}:2" and syntax[0]["phase"] == "reload"
    assert len(start) == 1 and start[0]["where"] == f"{path}:4"
    assert [e["version"] for e in ev if e["kind"] == "reloader_start"] == [1, 2]
    # after both broken edits version 2 is still the one that runs
    t_last_error = max(e["t"] for e in errs)
    assert any(e["t"] > t_last_error and e["version"] == 2 for e in ev if e["kind"] == "reloader_alive")


def test_off_lockstep_a_hanging_script_does_not_stall_the_others(tmp_path, launch):
    hang = textwrap.dedent('''
        import time

        class Hang:
            def step(self):
                if getTime() >= 0.3 and not getattr(self, "hung", False):
                    self.hung = True
                    emitEvent("hang_begin")
                    time.sleep(1.0)
                    emitEvent("hang_end")
    ''')
    ticker = textwrap.dedent('''
        class Ticker:
            def step(self):
                emitEvent("tick")
    ''')
    launch_file = write_graph(tmp_path, {"hang": ("Hang", hang), "ticker": ("Ticker", ticker)}, duration=2.0,
                              budget=5.0)
    run = launch(str(launch_file), "--headless")
    assert run.wait(60) == 0, run.output()
    report = run.report()
    ev = report["events"]
    begin = next(e["t"] for e in ev if e["kind"] == "hang_begin")
    # an event keeps the time of the State its step was called with, the one the hang's overrun is reported
    # at, not the time its step came back 1 s later (it was stamped so, and the window below then looked at
    # the ticks after the hang, not during it)
    hang_overrun = [e["t"] for e in ev if e.get("what") == "overrun" and e.get("controller") == "Hang"
                    and e.get("still_running")]
    before = [t for t in hang_overrun if t < begin]   # ordinary steps over the 5 ms budget on a loaded machine
    during = [t for t in hang_overrun if t >= begin]
    assert begin >= 0.3 and during, (begin, hang_overrun)
    if not before or begin - before[-1] >= 1.0:
        assert during[0] == begin, (begin, hang_overrun)   # reported on the tick it hung, stamped with its time
    else:  # inside the second of an earlier report: reported on the first tick after that second, still running
        assert before[-1] + 1.0 <= during[0] < begin + 1.0, (begin, hang_overrun)
    assert next(e["t"] for e in ev if e["kind"] == "hang_end") == begin
    ticks = [e["t"] for e in ev if e["kind"] == "tick"]
    ticking = [t for t in ticks if begin + 0.1 < t < begin + 0.9]
    # realtime, 100 Hz: the ticker kept stepping while the other script slept a full second (80 states
    # in that window; a stalled host would see none of them, a loaded machine may skip some)
    assert len(ticking) > 20, (begin, len(ticking), report["measurements"].get("late_fraction"))
    # the hang's overrun is reported while the step is still running (on a loaded machine an earlier step may
    # overrun the 5 ms budget too, and be reported once it has finished: those come before hang_begin)
    over = [e for e in ev if e["kind"] == "error" and e.get("what") == "overrun" and e["controller"] == "Hang"
            and e["t"] >= begin]
    assert over and over[0]["still_running"] is True, over
    assert report["node_reports"]["scripts"]["synchronous"] is False
    assert any(e["kind"] == "hang_end" for e in ev)
