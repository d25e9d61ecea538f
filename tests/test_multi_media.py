"""A recorded fight of several characters (launch/spar.yaml, docs/multi.md) out to the media tools: `gambol render`
draws the whole scene, each character posed from its own State and in its own colour; `gambol export` and
`gambol plot` take one character, named by `--character`, and say which there are when it is missing. All three
said "no state messages from 'sim'" before: a multi-character sim publishes `red/state` and `blue/state`."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from test_media_render import read_mp4

from gambol.recording import LogReader

ROOT = Path(__file__).resolve().parents[1]
ENV = {**os.environ, "MUJOCO_GL": "egl", "SDL_VIDEODRIVER": "dummy", "SDL_AUDIODRIVER": "dummy"}


def _gambol(*args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gambol.cli", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=ROOT, env=ENV)


@pytest.fixture(scope="module")
def spar_log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("spar")
    log = folder / "spar.log"
    r = _gambol("launch", "spar", "--headless", "--lockstep", "--in-process", "--duration", "0.6", "--quiet",
                "--record", str(log), "--run-dir", str(folder / "run"))
    assert r.returncode == 0 and log.exists(), r.stdout + r.stderr
    return log


def _first_root(log: Path, topic: str) -> np.ndarray:
    with LogReader(log) as reader:
        for rec in reader.records(topics=[topic]):
            msg = rec.decode()
            return np.asarray(msg["body_pos"]).reshape(-1, 3)[list(msg["body_names"]).index("Pelvis")]
    raise AssertionError(f"no {topic} in {log}")


def test_export_names_the_characters_when_none_is_given(spar_log: Path, tmp_path: Path) -> None:
    r = _gambol("export", str(spar_log), "--out", str(tmp_path / "x.bvh"))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "the log has 2 characters (red, blue): give --character red" in r.stderr, r.stderr
    r = _gambol("export", str(spar_log), "--out", str(tmp_path / "x.bvh"), "--character", "rde")
    assert r.returncode == 2 and "no character 'rde' in the log (did you mean 'red'?)" in r.stderr, r.stderr
    assert not (tmp_path / "x.bvh").exists()


@pytest.mark.parametrize("who", ["red", "blue"])
def test_export_of_one_character_is_that_character_where_it_stood(spar_log: Path, tmp_path: Path, who: str) -> None:
    out = tmp_path / f"{who}.bvh"
    r = _gambol("export", str(spar_log), "--out", str(out), "--character", who, "--fps", "10")
    assert r.returncode == 0, r.stderr
    motion = out.read_text().split("MOTION")[1].strip().splitlines()
    assert motion[0].strip() == "Frames: 7"                            # t = 0.0 .. 0.6 s at 10 fps
    x, y, z = (float(v) for v in motion[2].split()[:3])          # the root's offset, Y-up (gambol x, z, -y)
    pelvis = _first_root(spar_log, f"{who}/state")
    assert abs(x - pelvis[0]) < 0.01 and abs(y - pelvis[2]) < 0.01 and abs(z + pelvis[1]) < 0.01, (x, y, z, pelvis)


def test_the_two_exports_are_apart_as_the_characters_were(spar_log: Path, tmp_path: Path) -> None:
    roots = {}
    for who in ("red", "blue"):
        out = tmp_path / f"{who}.glb"
        r = _gambol("export", str(spar_log), "--out", str(out), "--character", who, "--json")
        assert r.returncode == 0, r.stderr
        roots[who] = _first_root(spar_log, f"{who}/state")
        assert out.stat().st_size > 1000
    assert np.linalg.norm(roots["red"][:2] - roots["blue"][:2]) > 0.3    # two bodies, not one twice


def test_plot_of_one_character_keeps_its_own_events(spar_log: Path, tmp_path: Path) -> None:
    from gambol.media.plot import load_series

    with pytest.raises(ValueError, match=r"the log has 2 characters \(red, blue\): give --character"):
        load_series(spar_log)
    blue = load_series(spar_log, character="blue")
    red = load_series(spar_log, character="red")
    assert len(blue["t"]) > 50 and len(red["t"]) == len(blue["t"])
    assert abs(blue["com"][0][0] - red["com"][0][0]) > 0.3              # each its own centre of mass
    sources = {e["source"] for e in blue["events"]}
    assert "blue_guard" in sources and not {"red_combo", "red_reactive"} & sources, sources
    assert not any(e.get("character") == "red" for e in blue["events"])
    r = _gambol("plot", str(spar_log), "--out", str(tmp_path / "blue.png"), "--character", "blue")
    assert r.returncode == 0 and (tmp_path / "blue.png").stat().st_size > 10_000, r.stderr


def test_render_draws_both_characters_each_in_its_colour(spar_log: Path, tmp_path: Path) -> None:
    out = tmp_path / "spar.mp4"
    r = _gambol("render", str(spar_log), "--out", str(out), "--width", "320", "--height", "240", "--fps", "10")
    assert r.returncode == 0, r.stderr
    frames = read_mp4(out)
    assert len(frames) == 7
    img = frames[-1].astype(int)
    red = (img[..., 0] > 150) & (img[..., 1] < 110) & (img[..., 2] < 110)
    blue = (img[..., 2] > 150) & (img[..., 0] < 110) & (img[..., 1] < 150)
    assert red.sum() > 300 and blue.sum() > 300, (red.sum(), blue.sum())   # both drawn, told apart
    cols = {k: np.flatnonzero(m.any(axis=0)) for k, m in (("red", red), ("blue", blue))}
    assert abs(cols["red"].mean() - cols["blue"].mean()) > 10              # side by side, not one on the other


def test_a_forged_header_is_one_line_naming_the_log(spar_log: Path, tmp_path: Path) -> None:
    """A damaged or forged header (an entry's character a number, a position a word): one line naming the log,
    not a TypeError from the model builder."""
    from gambol.recording import LogWriter

    with LogReader(spar_log) as reader:
        header, records = reader.header, [(r.topic, r.payload, r.stamp) for r in reader.records()]
    header["nodes"]["sim"]["params"]["characters"] = [{"id": "red", "character": 7}, {"id": "blue", "pos": "far"}]
    forged = tmp_path / "forged.log"
    w = LogWriter(forged, header)
    for topic, payload, stamp in records:
        w.write(topic, payload, stamp)
    w.close({})
    for args, words in ((["export", str(forged), "--out", str(tmp_path / "x.bvh"), "--character", "red"],
                         "the log header's character of red is '7', not a name or a path"),
                        (["render", str(forged), "--out", str(tmp_path / "x.mp4")],
                         "cannot rebuild the scene from the log header: sim.characters[1].pos")):
        r = _gambol(*args)
        lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
        assert r.returncode == 2 and len(lines) == 1 and words in lines[0] and str(forged) in lines[0], r.stderr


def test_a_forged_single_character_header_is_one_line_too(tmp_path: Path) -> None:
    from test_recorder_damage import make_log

    from gambol.recording import LogWriter

    log = tmp_path / "one.log"
    make_log(log, seconds=0.2)
    with LogReader(log) as reader:
        header, records = reader.header, [(r.topic, r.payload, r.stamp) for r in reader.records()]
    header["nodes"]["sim"]["params"]["character"] = 7
    forged = tmp_path / "forged1.log"
    w = LogWriter(forged, header)
    for topic, payload, stamp in records:
        w.write(topic, payload, stamp)
    w.close({})
    for args in (["render", str(forged), "--out", str(tmp_path / "x.mp4")],
                 ["export", str(forged), "--out", str(tmp_path / "x.bvh")]):
        r = _gambol(*args)
        assert r.returncode == 2 and "the log header's character of sim is '7', not a name or a path" in r.stderr, \
            r.stderr
