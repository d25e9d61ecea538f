"""The playground's viewer used as a person uses it: a real window under a private Xvfb, keys and mouse
from xdotool, screenshots from Xvfb's frame buffer.

What a user does and what must follow:
- the window opens on the attract mode with the controls cheat sheet at the top right; H hides it;
- Space pauses the sim (its clock stops while the wall clock runs), Right steps one control tick, Space
  goes on; `-` twice is slow motion x0.25 (measured from the State stream), `=` twice is real time again;
- double-click the character and Ctrl + right-drag it: pushes on that body reach the sim (PhysicsCommand);
- Backspace resets the sim;
all of it as events in the run report (the sim's `sim` events name the viewer as their source).

`python tests/test_viewer_controls.py` runs the same and writes the screenshots to docs/img
(play_attract.png, play_cheatsheet.png).
"""

from __future__ import annotations

import os
import queue
import re
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from test_viewer_realtime import read_xwd  # noqa: E402
from ui_support import need_commands  # noqa: E402


@pytest.fixture(autouse=True)
def _desktop_tools() -> None:
    need_commands("Xvfb", "xdotool", install="xvfb xdotool")


TICK = 1.0 / 200  # play.yaml's control period
BOX = ((33, 36, 42), (40, 45, 51))  # the two shades of the boxes MuJoCo's viewer draws text on (mujoco 4.0)
SHEET = (0.6, 0.0, 1.0, 0.6)      # where the cheat sheet is drawn (top right), as fractions of the window
OVERLAY = (0.0, 0.0, 0.4, 0.6)    # the overlay of what drives the character (top left)


@contextmanager
def xvfb(fbdir: Path, size: str = "1280x960x24") -> Iterator[str]:
    """A private Xvfb whose screen is also the file fbdir/Xvfb_screen0; yields its DISPLAY."""
    r, w = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(w), "-screen", "0", size, "-nolisten", "tcp", "-fbdir",
                             str(fbdir)], pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(w)
    try:
        with os.fdopen(r) as fh:
            yield ":" + fh.readline().strip()
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class Lines:
    """The launch's output, read on a thread: wait for a line matching a pattern (with a timeout)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.q: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, args=(proc,), daemon=True).start()

    def _read(self, proc: subprocess.Popen) -> None:
        assert proc.stdout is not None
        for line in proc.stdout:
            self.q.put(line.rstrip())

    def tail(self, n: int = 60) -> str:
        """The last ``n`` lines read (those not yet waited for too: for a failure's message)."""
        while True:
            try:
                self.seen.append(self.q.get_nowait())
            except queue.Empty:
                return "\n".join(self.seen[-n:])

    def poll(self, pattern: str, timeout: float) -> str | None:
        """The next line matching a pattern within timeout seconds, or None (the lines read are kept)."""
        try:
            return self.wait(pattern, timeout)
        except AssertionError:
            return None

    def wait(self, pattern: str, timeout: float = 90.0) -> str:
        rx = re.compile(pattern)
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.q.get(timeout=0.5)
            except queue.Empty:
                continue
            self.seen.append(line)
            if rx.search(line):
                return line
        raise AssertionError(f"no line matching {pattern!r} in {timeout} s:\n" + "\n".join(self.seen[-40:]))


def _t(line: str) -> float:
    return float(re.search(r" t=([0-9.]+) ", line).group(1))


class Desktop:
    """xdotool on one window of the private display."""

    def __init__(self, display: str, fbdir: Path, output: Callable[[], str] = lambda: "") -> None:
        """``output``: the graph's output so far, shown when no window appears (a viewer that failed says why)."""
        self.env = {**os.environ, "DISPLAY": display}
        self.fbdir = fbdir
        try:
            out = subprocess.run(["xdotool", "search", "--sync", "--name", "MuJoCo"], env=self.env,
                                 capture_output=True, text=True, timeout=120).stdout.split()
        except subprocess.TimeoutExpired:
            out = []
        assert out, "no MuJoCo viewer window appeared in 120 s; the graph's output:\n" + output()
        self.win = out[0]
        geo = subprocess.run(["xdotool", "getwindowgeometry", self.win], env=self.env, capture_output=True,
                             text=True, timeout=30).stdout
        w, h = re.search(r"Geometry: (\d+)x(\d+)", geo).groups()
        self.size = (int(w), int(h))

    def do(self, *args: str) -> None:
        subprocess.run(["xdotool", *args], env=self.env, check=True, timeout=30)

    def key(self, name: str) -> None:
        self.do("key", "--window", self.win, name)

    def screen(self) -> np.ndarray:
        s = read_xwd(self.fbdir / "Xvfb_screen0")
        return s[: self.size[1], : self.size[0]]


def _text_box(img: np.ndarray, box: tuple[float, float, float, float]) -> int:
    """Pixels of the viewer's text boxes (their exact two shades: the scene never draws those) in a box
    given as fractions (x0, y0, x1, y1) of the image."""
    h, w = img.shape[:2]
    x0, y0, x1, y1 = int(box[0] * w), int(box[1] * h), int(box[2] * w), int(box[3] * h)
    part = img[y0:y1, x0:x1].astype(int)
    return int(sum((part == np.array(c)).all(axis=2).sum() for c in BOX))


def _state_rate(run_dir: Path, seconds: float) -> float:
    """Simulated seconds per wall second, from the State stream the sim publishes."""
    from gambol.bus import Bus

    bus = Bus("probe", None, {"state": [f"ipc://{run_dir}/sim.pub"]})
    try:
        first = last = None
        deadline = time.monotonic() + seconds + 30
        while time.monotonic() < deadline:
            for topic, msg in bus.poll(100):
                if topic == "state":
                    now = time.monotonic()
                    if first is None:
                        first = (now, float(msg["time"]))
                    last = (now, float(msg["time"]))
            if first is not None and last is not None and last[0] - first[0] >= seconds:
                return (last[1] - first[1]) / (last[0] - first[0])
        raise AssertionError("no states from the sim")
    finally:
        bus.close()


def play_with_the_viewer(base: Path, shots: Path | None = None) -> dict:
    """Run the playground in a window and use it; returns what was seen (and the run report)."""
    import json

    from conftest import Launched

    seen: dict = {}
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "WAYLAND_DISPLAY")}
    with xvfb(base) as display:
        saved = dict(os.environ)
        os.environ.clear()
        os.environ.update({**env, "DISPLAY": display, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"})
        try:
            run = Launched(["play"], base / "run")   # realtime, with the viewer window (no --headless)
        finally:
            os.environ.clear()
            os.environ.update(saved)
        try:
            lines = Lines(run.proc)
            desk = Desktop(display, base, lines.tail)
            lines.wait(r'"what": "attract", .*"step": "punch"')
            # the window draws a few frames a second here (software GL): wait until its texts are up
            deadline = time.monotonic() + 60
            while time.monotonic() < deadline and (_text_box(desk.screen(), SHEET) < 20000
                                                   or _text_box(desk.screen(), OVERLAY) < 20000):
                time.sleep(0.2)  # polling the frame buffer file Xvfb rewrites; not synchronising processes
            with_sheet = desk.screen()
            seen["sheet_on"] = _text_box(with_sheet, SHEET)
            # drag: select the character (double-click its middle) and pull it sideways, as a person does: click
            # again if the window did not pick it, hold the drag until the body is pushed. Software GL draws a
            # few frames a second (fewer under load) and the window handles its mouse events once a frame, so a
            # quick drag can begin and end between two frames; waiting on the viewer's log lines instead of a
            # fixed time makes the test as patient as the machine needs.
            w, h = desk.size
            cx, cy = w // 2, int(h * 0.47)
            for _ in range(5):
                desk.do("mousemove", "--window", desk.win, str(cx), str(cy), "click", "--repeat", "2", "--delay",
                        "60", "1")
                if lines.poll(r"\[viewer\] .*drag: selected body", 15.0):
                    break
            else:
                raise AssertionError("five double-clicks on the character selected no body:\n"
                                     + "\n".join(lines.seen[-40:]))
            desk.do("keydown", "ctrl", "mousedown", "3")
            pushes, deadline, i = 0, time.monotonic() + 90, 0
            while pushes < 2 and time.monotonic() < deadline:
                i += 1
                desk.do("mousemove", "--window", desk.win, str(cx + 40 + 30 * (i % 5)), str(cy))
                if lines.poll(r"\[viewer\] .*drag: push", 1.0):
                    pushes += 1
            desk.do("mouseup", "3", "keyup", "ctrl")
            # the cheat sheet off (the drawn frame lags the keys by up to a second or two on software GL)
            desk.key("h")
            # pause, step, go on
            desk.key("space")
            pause = lines.wait(r'\[sim\] .* sim \{.*"what": "pause"')
            t_pause_wall = time.monotonic()
            time.sleep(3.0)  # for the picture: the window shows the pause (a `clock: PAUSED` row) by then
            paused_screen = desk.screen()
            seen["sheet_off"] = _text_box(paused_screen, SHEET)
            desk.key("Right")
            step = lines.wait(r'\[sim\] .* sim \{.*"what": "step"')
            time.sleep(1.0)  # a second of wall time with the sim paused: its clock must not move
            desk.key("space")
            resume = lines.wait(r'\[sim\] .* sim \{.*"what": "resume"')
            seen["paused_wall_s"] = time.monotonic() - t_pause_wall
            seen["pause_t"], seen["step_t"], seen["resume_t"] = _t(pause), _t(step), _t(resume)
            seen["rate_1"] = _state_rate(base / "run", 2.0)
            desk.key("minus")
            desk.key("minus")
            lines.wait(r'sim \{.*"what": "speed".*"realtime_factor": 0.25')
            seen["rate_quarter"] = _state_rate(base / "run", 3.0)
            desk.key("equal")
            desk.key("equal")
            lines.wait(r'sim \{.*"what": "speed".*"realtime_factor": 1.0')
            desk.key("BackSpace")
            lines.wait(r"\[viewer\] .*key: reset")
            # the sim's reset after the key (a director's reset of the attract mode may come between: its
            # `controller` reset line comes first, so count the sim's resets against the director's)
            extra = 0
            while True:
                line = lines.wait(r'(\[sim\] .* physics \{.*"op": "reset")|(controller \{.*"what": "reset")')
                if " controller " in line:
                    extra += 1
                elif extra:
                    extra -= 1
                else:
                    break
            if shots is not None:
                import matplotlib

                matplotlib.use("Agg")
                import matplotlib.pyplot as plt

                plt.imsave(shots / "play_cheatsheet.png", with_sheet)
                plt.imsave(shots / "play_paused.png", paused_screen)
        finally:
            run.proc.send_signal(2)
            try:
                run.proc.wait(60)
            finally:
                run.stop()
    seen["report"] = json.loads(run.report_path.read_text())
    seen["output"] = "\n".join(lines.seen)
    return seen


def test_the_playground_viewer_used_with_keys_and_mouse(short_tmp: Path) -> None:
    seen = play_with_the_viewer(short_tmp)
    rep = seen["report"]
    # the cheat sheet was drawn (text at the top right) and H took it away
    viewer = rep["node_reports"]["viewer"]
    assert seen["sheet_on"] > 20000, seen
    assert viewer["controls"]["help_toggles"] == 1 and viewer["cheat_sheet_shown"] is False, viewer
    assert viewer["controls"]["keys"] >= 9, viewer
    # Space paused the clock for over a second of wall time: the step moved it one tick, no more
    assert seen["paused_wall_s"] > 1.0
    assert seen["step_t"] == pytest.approx(seen["pause_t"], abs=1e-9)
    assert seen["resume_t"] == pytest.approx(seen["pause_t"] + TICK, abs=1e-6), seen
    # slow motion: the State stream never ran faster than a quarter of real time (the realtime loop paces to
    # deadlines; a loaded machine can only make it slower, so only the upper bound is a fact), and it ran
    assert 0.0 < seen["rate_quarter"] < 0.3, seen
    sim_events = [e for e in rep["events"] if e["kind"] == "sim"]
    assert [e["what"] for e in sim_events] == ["pause", "step", "resume", "speed", "speed", "speed", "speed"]
    assert {e["by"] for e in sim_events} == {"viewer"}
    # the drag: pushes on one character body, sent by the viewer, applied by the sim
    assert rep["node_reports"]["viewer"]["controls"]["pushes"] >= 2, rep["node_reports"]["viewer"]
    pushed = [e for e in rep["events"] if e["kind"] == "physics" and e.get("op") == "push"
              and e.get("force") not in ([500.0, 0.0, 0.0],)]
    assert pushed and len({e["body"] for e in pushed}) == 1, pushed
    # Backspace: one sim reset more than the attract mode's own (the director's `reset` events)
    resets = [e for e in rep["events"] if e["kind"] == "physics" and e.get("op") == "reset" and "reason" in e]
    director_resets = [e for e in rep["events"] if e["kind"] == "controller" and e.get("what") == "reset"]
    assert len(resets) == len(director_resets) + 1, (resets, director_resets)
    assert rep["nodes"]["viewer"]["status"] in ("stopped", "exited")


def attract_shot(base: Path, out: Path) -> str:
    """A screenshot of the attract mode at its best moment, the dunk's `score`, with the cheat sheet hidden.
    In lockstep (the viewer watches at the graph's pace): on this loaded machine the realtime dunk misses
    when the script's steps overrun."""
    import matplotlib
    from conftest import Launched

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "WAYLAND_DISPLAY")}
    with xvfb(base) as display:
        saved = dict(os.environ)
        os.environ.clear()
        os.environ.update({**env, "DISPLAY": display, "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"})
        try:
            run = Launched(["play", "--lockstep"], base / "run2")
        finally:
            os.environ.clear()
            os.environ.update(saved)
        try:
            lines = Lines(run.proc)
            desk = Desktop(display, base, lines.tail)
            lines.wait(r'"step": "punch"')
            desk.key("h")
            try:
                line = lines.wait(r"\] t=[0-9.]+ score ", timeout=240)
                time.sleep(0.3)  # the viewer draws the newest state a moment later
            except AssertionError:
                line = "no score"
            plt.imsave(out, desk.screen())
            return line
        finally:
            run.proc.send_signal(2)
            try:
                run.proc.wait(60)
            finally:
                run.stop()


if __name__ == "__main__":  # pragma: no cover - screenshots for the docs
    import tempfile

    base = Path(tempfile.mkdtemp(prefix="gbc", dir="/tmp"))
    out = play_with_the_viewer(base, ROOT / "docs" / "img")
    print({k: v for k, v in out.items() if k not in ("report", "output")})
    print(attract_shot(base, ROOT / "docs" / "img" / "play_attract.png"))
