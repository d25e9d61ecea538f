"""The viewer with several characters (docs/multi.md): both posed from their own States, one overlay each;
a real window under Xvfb on the live sparring graph, with a screenshot."""

from __future__ import annotations

import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
from test_viewer_node import xdisplay  # noqa: F401  (the fixture)
from ui_support import need_commands

PAIR = [{"id": "red", "pos": [0.0, 0.0], "heading_deg": 0}, {"id": "blue", "pos": [0.75, 0.0], "heading_deg": 180}]


def test_viewer_poses_each_character_from_its_own_state_with_an_overlay_each(short_tmp: Path) -> None:
    from gambol.nodes.viewer import Viewer

    from gambol.sim.multi import MultiWorld

    v = Viewer({"id": "viewer", "run_dir": str(short_tmp), "params": {"scene": "flat", "characters": PAIR}})
    v.configure()
    mw = MultiWorld("flat", PAIR, initial_pose="Stand")
    mw["red"].set_pose("keyframe", "Jab", blend=0.1)
    guard = mw["blue"].poses.get("Guard").as_dict()
    arms = [j for j in guard if "shoulder" in j or "elbow" in j]
    mw["blue"].set_targets("script", arms, [guard[j] for j in arms], blend=0.1, expiry=0)   # the cover: arms only
    for _ in range(40):
        mw.tick()
    for c in ("red", "blue"):
        v.on_message(f"{c}/state", {**mw[c].state(), "source": "sim"})
    for c, cst in v.latest_by.items():
        v.posers[c].apply(v.data, cst)
    m = v.model
    import mujoco

    for name in ("red/LeftHand", "blue/LeftHand", "red/Head", "blue/RightForearm"):
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        assert np.allclose(v.data.xpos[bid], mw.data.xpos[bid], atol=1e-6), name
    texts = dict(v.texts(mw["red"].state()))
    tl, bl = texts[mujoco.mjtGridPos.mjGRID_TOPLEFT], texts[mujoco.mjtGridPos.mjGRID_BOTTOMLEFT]
    assert tl[0].startswith("[red]") and bl[0].startswith("[blue]")
    rows = dict(zip(bl[0].split("\n")[1:], bl[1].split("\n")[1:], strict=True))
    assert rows["right_arm"] == "script" and rows["right_leg"] == "hold"   # blue's guard on its script layer
    rows = dict(zip(tl[0].split("\n")[1:], tl[1].split("\n")[1:], strict=True))
    assert rows["left_arm"] == "keyframe"


def test_viewer_window_under_xvfb_shows_both_characters_in_their_colours(xdisplay: str, short_tmp: Path) -> None:  # noqa: F811
    """A real window (GLFW on Xvfb) fed red/state and blue/state by a stand-in sim; a screenshot of it has the
    red character and the blue one in it."""
    need_commands("import", "xwininfo", install="imagemagick x11-utils")  # the screenshot
    import json
    import queue
    import sys
    import threading

    from PIL import Image

    from gambol.bus import LATEST, Bus
    from gambol.sim.multi import MultiWorld

    endpoint = f"ipc://{short_tmp}/sim.pub"
    cfg = {"id": "viewer", "run_dir": str(short_tmp), "bind": None, "heartbeat_s": 0.2, "expect": {},
           "params": {"characters": PAIR, "cheat_sheet": False},
           "sim_params": {"scene": "flat", "initial_pose": "Stand", "characters": PAIR},
           "subscribe": {"red/state": [endpoint], "blue/state": [endpoint]}}
    (short_tmp / "viewer.config.json").write_text(json.dumps(cfg))
    mw = MultiWorld("flat", PAIR, initial_pose="Stand")
    mw["red"].set_pose("keyframe", "Jab", blend=0.2)
    pub = Bus("sim", endpoint, policies={"red/state": LATEST, "blue/state": LATEST})
    env = {k: v for k, v in os.environ.items() if k not in ("WAYLAND_DISPLAY",)}
    env.update({"DISPLAY": xdisplay, "MUJOCO_GL": "glfw"})
    proc = subprocess.Popen([sys.executable, "-m", "gambol.runner", "viewer", "--config",
                             str(short_tmp / "viewer.config.json")], stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=env)
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=lambda: [lines.put(x) for x in proc.stderr], daemon=True).start()  # type: ignore[union-attr]
    seen: list[str] = []
    shot = short_tmp / "pair.png"
    try:
        assert not pub.wait_subscribers({"red/state": 1, "blue/state": 1}, 120), "the viewer never subscribed"
        deadline = time.monotonic() + 300
        img = None
        while time.monotonic() < deadline:
            assert proc.poll() is None, "viewer died:\n" + "\n".join(seen)
            mw.tick()
            for c in ("red", "blue"):
                pub.publish(f"{c}/state", "State", mw.time, mw[c].state())
            try:
                seen.append(lines.get(timeout=0.05))
            except queue.Empty:
                pass
            if not any("first frame drawn" in x for x in seen) or mw.tick_count % 20:
                continue
            xenv = {**os.environ, "DISPLAY": xdisplay}
            tree = subprocess.run(["xwininfo", "-root", "-tree"], env=xenv, capture_output=True, text=True,
                                  timeout=30).stdout
            win = next((ln.split()[0] for ln in tree.splitlines() if '"MuJoCo' in ln), None)
            if win is None:
                continue
            subprocess.run(["import", "-window", win, str(shot)], env=xenv, check=True, timeout=60)
            img = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
            r, g, b = img[..., 0], img[..., 1], img[..., 2]
            red = np.count_nonzero((r > 150) & (g < 110) & (b < 110))
            blue = np.count_nonzero((b > 150) & (r < 110) & (g < 150))
            if red > 200 and blue > 200:
                break
        assert img is not None, "no window was drawn:\n" + "\n".join(seen)
        assert red > 200 and blue > 200, (red, blue)     # both characters, each in its colour
        if os.environ.get("GAMBOL_KEEP_SHOT"):
            shutil.copy(shot, os.environ["GAMBOL_KEEP_SHOT"])
        proc.send_signal(15)
        assert proc.wait(30) == 0
        assert not any("Traceback" in x for x in seen)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        pub.close()
