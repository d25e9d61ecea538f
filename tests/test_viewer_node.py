"""The viewer node: a MuJoCo viewer window under Xvfb fed by state, clean SIGTERM, headless fallback."""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from ui_support import need_commands

from gambol.bus import LATEST, Bus

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def xdisplay() -> Iterator[str]:
    """A private Xvfb server (the display number comes back through -displayfd: no guessing, no sleeps)."""
    need_commands("Xvfb", "xvfb-run", install="xvfb")
    r, w = os.pipe()
    proc = subprocess.Popen(["Xvfb", "-displayfd", str(w), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
                            pass_fds=(w,), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    os.close(w)
    try:
        with os.fdopen(r) as fh:
            num = fh.readline().strip()
        assert num.isdigit(), "Xvfb did not report a display"
        yield f":{num}"
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


class ViewerProcess:
    """The viewer node as a process, fed by a fake `sim` that publishes real State messages from a World."""

    def __init__(self, run_dir: Path, display: str | None, params: dict | None = None) -> None:
        from gambol.sim.world import World

        self.run_dir = run_dir
        endpoint = f"ipc://{run_dir}/sim.pub"
        (run_dir / "sim.config.json").write_text(json.dumps({"id": "sim", "params": {"scene": "flat",
                                                                                       "initial_pose": "Stand"}}))
        cfg = {"id": "viewer", "run_dir": str(run_dir), "params": params or {}, "bind": None,
               "subscribe": {"state": [endpoint]}, "expect": {}, "heartbeat_s": 0.2}
        (run_dir / "viewer.config.json").write_text(json.dumps(cfg))
        self.world = World("flat", "humanoid", initial_pose="Stand")
        self.pub = Bus("sim", endpoint, policies={"state": LATEST})
        env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY", "MUJOCO_GL")}
        if display:
            env["DISPLAY"] = display
        self.proc = subprocess.Popen([sys.executable, "-m", "gambol.runner", "viewer", "--config",
                                      str(run_dir / "viewer.config.json")], stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True, env=env, cwd=ROOT)
        self.lines: queue.Queue[str] = queue.Queue()
        self.seen: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.put(line.rstrip())

    def feed_until(self, *needles: str, timeout: float = 60.0) -> None:
        """Publish state (100 Hz of sim time, as fast as the viewer's log lines come) until it logged every needle."""
        assert not self.pub.wait_subscribers({"state": 1}, timeout), "the viewer never subscribed to state"
        deadline = time.monotonic() + timeout
        while not all(any(n in s for s in self.seen) for n in needles):
            assert time.monotonic() < deadline, f"viewer never logged {needles}; it said:\n" + "\n".join(self.seen)
            assert self.proc.poll() is None, "viewer died:\n" + "\n".join(self.seen)
            self.world.tick()
            self.pub.publish("state", "State", self.world.time, self.world.state())
            try:
                self.seen.append(self.lines.get(timeout=0.01))
            except queue.Empty:
                pass

    def terminate(self, timeout: float = 20.0) -> int:
        self.proc.send_signal(signal.SIGTERM)
        rc = self.proc.wait(timeout)
        return rc

    def stats(self) -> dict:
        return json.loads((self.run_dir / "stats" / "viewer.json").read_text())

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        self.pub.close()


def test_viewer_under_xvfb_draws_state_and_stops_cleanly_on_sigterm(xdisplay: str, short_tmp: Path) -> None:
    v = ViewerProcess(short_tmp, xdisplay)
    try:
        v.feed_until("viewer window open", "first state", "first frame drawn")
        assert v.terminate() == 0
        rep = v.stats()["report"]
        assert rep["headless"] is False
        assert rep["states_seen"] > 0 and rep["frames"] > 0
        assert not any("Traceback" in s for s in v.seen)
    finally:
        v.close()


def test_viewer_without_a_display_keeps_consuming_state_headless(short_tmp: Path) -> None:
    v = ViewerProcess(short_tmp, None)
    try:
        v.feed_until("runs headless", "first state")
        assert v.terminate() == 0
        rep = v.stats()["report"]
        assert "no display" in rep["headless"]
        assert rep["states_seen"] > 0 and rep["frames"] == 0
        assert sum("no display" in s for s in v.seen) == 1  # said once
    finally:
        v.close()


def test_viewer_without_a_display_can_exit_at_once(short_tmp: Path) -> None:
    v = ViewerProcess(short_tmp, None, params={"no_display": "exit"})
    try:
        assert v.proc.wait(60) == 0
    finally:
        v.close()
    assert "no display" in v.stats()["report"]["headless"]


def test_overlay_shows_layers_per_joint_group_poses_modifiers_controllers_and_actions(short_tmp: Path) -> None:
    from gambol.nodes.viewer import Viewer

    from gambol.sim.world import World

    v = Viewer({"id": "viewer", "run_dir": str(short_tmp), "params": {"scene": "flat"}})
    v.configure()
    world = World("flat", "humanoid", initial_pose="Stand")
    legs = [j for j in world.joint_names if j.startswith("right_") and ("hip" in j or "knee" in j or "ankle" in j)]
    world.set_targets("reactive", legs[:2], [0.1, 0.1], expiry=0)  # two right-leg joints on the reactive layer
    world.set_targets("keyframe", [j for j in world.joint_names if j.startswith("left_")],
                      [0.0] * sum(j.startswith("left_") for j in world.joint_names), expiry=0, pose="Crouch")
    world.tick()
    st = world.state()
    st["modifiers"] = {"planar": {"axis": "y"}}
    v.on_message("events", {"event": "controller", "t": 1.0, "source": "balance", "data": {"name": "balance on"}})
    v.on_message("actions", {"name": "select_pose", "value": 1.0})
    v.on_message("targets", {"layer": "keyframe", "pose": "Crouch"})
    v.on_state({**st, "source": "sim"})
    left, right = (col.split("\n") for col in v.overlay(st))
    rows = dict(zip(left, right, strict=True))
    assert rows["left_leg"] == "keyframe" and rows["left_arm"] == "keyframe"
    n_right_leg = len(v.limbs["right_leg"])
    assert n_right_leg > 4 and rows["right_leg"] == f"hold:{n_right_leg - 2}/reactive:2"  # most first
    assert rows["spine"] == "hold"
    assert rows["pose keyframe"] == "Crouch" and rows["physics"] == "planar"
    assert "balance on" in rows["controller"] and rows["actions"] == "select_pose +1.00"
