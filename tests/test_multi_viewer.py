"""The viewer with several characters (docs/multi.md): both posed from their own States, one overlay each;
a real window under Xvfb on the live sparring graph, with a screenshot."""

from __future__ import annotations

import os
import shutil
import subprocess
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
from test_viewer_node import xdisplay  # noqa: F401  (the fixture)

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


def test_viewer_window_shows_the_sparring_pair_under_xvfb(launch, xdisplay: str, tmp_path: Path) -> None:  # noqa: F811
    if not shutil.which("import"):
        pytest.skip("ImageMagick `import` is not installed (screenshot)")
    from gambol.launchfile import find_launch_file

    spar = find_launch_file("spar").read_text()
    f = tmp_path / "spar_view.yaml"
    viewer = textwrap.indent(textwrap.dedent("""\
        - id: viewer
          node: viewer
          gui: true
          params:
            characters: [{id: red}, {id: blue}]
            cheat_sheet: false
        """), "  ")
    f.write_text(spar.replace("duration: 16", "duration: 60") + viewer)
    env = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "WAYLAND_DISPLAY")}
    env["DISPLAY"] = xdisplay
    run = launch(str(f), env=env)
    try:
        deadline = time.monotonic() + 240
        while "first frame drawn" not in run.output():
            assert time.monotonic() < deadline, run.output()
            assert run.proc.poll() is None, run.output()
            time.sleep(0.5)   # polling a log file for a line, not synchronising the graph
        shot = tmp_path / "spar_view.png"
        deadline = time.monotonic() + 60
        while True:   # the window's first frames on software GL: wait until the picture has content
            subprocess.run(["import", "-display", xdisplay, "-window", "root", str(shot)], check=True, timeout=60)
            from PIL import Image

            img = np.asarray(Image.open(shot).convert("RGB"), dtype=float)
            if img.std() > 10 or time.monotonic() > deadline:
                break
            time.sleep(1.0)
        assert img.std() > 10, "the window stayed blank"
        os.environ.get("GAMBOL_KEEP_SHOT") and shutil.copy(shot, os.environ["GAMBOL_KEEP_SHOT"])
    finally:
        run.stop()
