"""`gambol render LOG --out run.mp4`: an mp4 whose frames show the character (offscreen EGL, libx264)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_recorder_damage import make_log

ROOT = Path(__file__).resolve().parents[1]
W, H, FPS = 160, 120, 10


@pytest.fixture(scope="module")
def fall_log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("render") / "fall.log"
    make_log(path, seconds=1.5)
    return path


def read_mp4(path: Path) -> list[np.ndarray]:
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    meta = next(gen)
    w, h = meta["size"]
    return [np.frombuffer(f, dtype=np.uint8).reshape(h, w, 3) for f in gen]


def test_render_cli_writes_an_mp4_with_a_progress_bar(fall_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.mp4"
    res = subprocess.run([sys.executable, "-m", "gambol.cli", "render", str(fall_log), "--out", str(out),
                          "--width", str(W), "--height", str(H), "--fps", str(FPS), "--end", "1.0"],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 0, res.stderr
    assert f"{FPS + 1}/{FPS + 1} frames" in res.stderr and "ETA" in res.stderr
    frames = read_mp4(out)
    assert len(frames) == FPS + 1  # t = 0.0, 0.1, ..., 1.0
    assert frames[0].shape == (H, W, 3)
    assert all(f.std() > 10 for f in frames)  # not blank


def test_frames_show_the_character_where_the_camera_tracks_it(fall_log: Path) -> None:
    from gambol.media.render import Framer, world_from_sim_params
    from gambol.recording import LogReader, sim_node

    with LogReader(fall_log) as r:
        _, params = sim_node(r.header)
        state = next(rec for rec in r.records(topics=["state"], start=0.3)).decode()
    framer = Framer(world_from_sim_params(params), W, H)
    try:
        with_char = framer.frame(state).astype(int)
        m = framer.model
        body_is_char = np.isin(m.geom_bodyid, [framer.world.body_id(b) for b in framer.world.character_bodies])
        m.geom_rgba[body_is_char, 3] = 0.0  # the same view without the character
        empty = framer.frame(state).astype(int)
    finally:
        framer.close()
    diff = np.abs(with_char - empty).sum(axis=2) > 40
    assert 0.02 < diff.mean() < 0.6, diff.mean()  # the character covers a part of the frame, not all of it
    ys, xs = np.nonzero(diff)
    # the tracking camera keeps it in the middle: the changed pixels centre near the image centre
    assert abs(xs.mean() - W / 2) < W * 0.2 and abs(ys.mean() - H / 2) < H * 0.3


def test_render_refuses_bad_options_clearly(fall_log: Path, tmp_path: Path) -> None:
    res = subprocess.run([sys.executable, "-m", "gambol.cli", "render", str(fall_log), "--out",
                          str(tmp_path / "x.mp4"), "--camera", "nosuchcam", "--width", "64", "--height", "48"],
                         capture_output=True, text=True, timeout=60, cwd=ROOT)
    assert res.returncode == 2 and "nosuchcam" in res.stderr and "track, fixed" in res.stderr
    res = subprocess.run([sys.executable, "-m", "gambol.cli", "render", str(fall_log), "--out",
                          str(tmp_path / "x.mp4"), "--width", "161"], capture_output=True, text=True, timeout=60,
                         cwd=ROOT)
    assert res.returncode == 2 and "even" in res.stderr
