"""A careless user's inputs to the file and batch commands (`plot`, `export`, `render`, `replay`, `mocap import`,
`batch`, `tune`): each is one line naming the option or file(:line), exit 2; never a traceback, never the
"(SomeError; --debug shows the traceback)" of a bug, never a hang or a grid built in memory."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import msgpack
import pytest
from conftest import ROOT, Launched, tempfile_short

from gambol.batch import grid
from gambol.batch.expr import Expr, ExprError
from gambol.motion.bvh import BvhError, read_bvh
from gambol.recording import LogError, LogReader


def gambol(*args: str, cwd: Path = ROOT, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gambol.cli", *args], capture_output=True, text=True, cwd=cwd,
                          timeout=timeout)


def refused(res: subprocess.CompletedProcess, *words: str) -> str:
    """Exit 2 with one line on stderr that has every one of ``words``, and no bug message."""
    err = res.stderr.strip()
    assert res.returncode == 2, (res.returncode, res.stderr[-2000:])
    assert "Traceback" not in err and "--debug shows" not in err, err[-2000:]
    assert len(err.splitlines()) == 1, err
    for w in words:
        assert w in err, (w, err)
    return err


@pytest.fixture(scope="module")
def stand_log():
    """A 1 s recording of the shipped `stand` graph."""
    base = Path(tempfile_short())
    log = base / "stand.log"
    run = Launched(["stand", "--headless", "--lockstep", "--duration", "1", "--record", str(log)], base / "run")
    try:
        assert run.wait(120) == 0, run.output()
        yield log
    finally:
        run.stop()
        shutil.rmtree(base, ignore_errors=True)


# -- 1. a malformed log header ----------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def bad_header_log(tmp_path_factory) -> Path:
    p = tmp_path_factory.mktemp("hdr") / "hdr_bad.log"
    p.write_bytes(msgpack.packb({"format": "gambol-log", "version": 1, "nodes": 5, "topics": "x"}))
    return p


@pytest.mark.parametrize("cmd", [["plot", "--out", "x.png"], ["export", "--out", "x.bvh"],
                                 ["render", "--out", "x.mp4"], ["replay", "--rate", "0"]])
def test_a_malformed_log_header_is_named_by_every_reader(bad_header_log, tmp_path, cmd):
    res = gambol(cmd[0], str(bad_header_log), *cmd[1:], cwd=tmp_path)
    refused(res, "hdr_bad.log: not a gambol log (header 'nodes' is not a mapping)")


@pytest.mark.parametrize("header, words", [
    ({"version": "1"}, "'version' is not a whole number"),
    ({"nodes": {"sim": 3}}, "'nodes' entry 'sim'"),
    ({"nodes": {"sim": {"params": [1]}}}, "node 'sim': 'params' is not a mapping"),
    ({"nodes": {"sim": {"publishes": "state"}}}, "node 'sim': 'publishes' is not a list"),
    ({"topics": "x"}, "'topics' is not a list"),
    ({"name": 5}, "'name' is not a string"),
])
def test_header_fields_of_the_wrong_type_are_refused_when_the_log_is_opened(tmp_path, header, words):
    p = tmp_path / "h.log"
    p.write_bytes(msgpack.packb({"format": "gambol-log", "version": 1, **header}))
    with pytest.raises(LogError, match="not a gambol log") as e:
        LogReader(p)
    assert words in str(e.value)


# -- 2. BVH ---------------------------------------------------------------------------------------------------
CLIP = """HIERARCHY
ROOT Pelvis
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation
  JOINT RightThigh
  {
    OFFSET 0 -0.06 0.09
    CHANNELS 3 Yrotation Xrotation Zrotation
    End Site
    {
      OFFSET 0 -0.4 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.0333333
0 0.97 0 0 0 0 0 0 10
0 0.97 0 0 0 0 0 0 12
"""


def _clip_with(tmp_path: Path, line: int, text: str) -> Path:
    lines = CLIP.splitlines()
    lines[line - 1] = text
    p = tmp_path / "c.bvh"
    p.write_text("\n".join(lines) + "\n")
    return p


@pytest.mark.parametrize("line, text, words", [
    (8, "    OFFSET nan -0.06 0.09", "OFFSET x: 'nan' is not a finite number"),
    (8, "    OFFSET 0 inf 0.09", "OFFSET y: 'inf' is not a finite number"),
    (18, "Frame Time: nan", "the frame time: 'nan' is not a finite number"),
    (17, "Frames: 999999999999", "'Frames: 999999999999', but the rest of the file holds at most"),
    (20, "0 0.97 0 0 0 0 0 0 inf", "frame 2: 'inf' is not a finite number"),
    (19, "0 nan 0 0 0 0 0 0 10", "frame 1: 'nan' is not a finite number"),
])
def test_non_finite_and_impossible_bvh_numbers_name_their_line(tmp_path, line, text, words):
    p = _clip_with(tmp_path, line, text)
    with pytest.raises(BvhError) as e:
        list(read_bvh(p).frames())
    assert str(e.value).startswith(f"{p}:{line}: ") and words in str(e.value), str(e.value)


def test_a_deeply_nested_bvh_is_a_line_error_not_a_recursion_error(tmp_path):
    n = 5000
    text = ["HIERARCHY", "ROOT R", "{", " OFFSET 0 0 0", " CHANNELS 6 Xposition Yposition Zposition Yrotation "
            "Xrotation Zrotation"]
    for i in range(n):
        text += [f"JOINT J{i}", "{", "OFFSET 0 0 0", "CHANNELS 3 Yrotation Xrotation Zrotation"]
    text += ["}"] * (n + 1) + ["MOTION", "Frames: 1", "Frame Time: 0.1", " ".join(["0"] * (6 + 3 * n))]
    p = tmp_path / "deep.bvh"
    p.write_text("\n".join(text) + "\n")
    res = gambol("mocap", "import", str(p), "--character", "humanoid", "--out", str(tmp_path / "mo"))
    err = refused(res, f"{p}:", "hierarchy nested too deeply")
    assert int(err.split(f"{p}:")[1].split(":")[0]) > 1000  # the line of the JOINT that is one too deep


def test_mocap_key_every_nan_is_named(tmp_path):
    p = tmp_path / "c.bvh"
    p.write_text(CLIP)
    refused(gambol("mocap", "import", str(p), "--character", "humanoid", "--out", str(tmp_path / "mo"),
                   "--key-every", "nan"), "--key-every nan")


# -- 3. tune --------------------------------------------------------------------------------------------------
def test_an_objective_too_complex_is_refused_not_a_recursion_error():
    with pytest.raises(ExprError, match="objective too complex"):
        Expr("+".join(["1"] * 20000))
    with pytest.raises(ExprError, match="objective too complex"):
        Expr("+".join(["1"] * 500))          # short enough, but 500 deep
    assert Expr("+".join(["1"] * 50))({}) == 50.0


TUNE = ["tune", "stand", "--param", "sim.ks_global=0.5..2", "--duration", "0.2", "--no-progress"]


@pytest.mark.parametrize("args, words", [
    (["--objective", "+".join(["1"] * 20000)], ["objective too complex"]),
    (["--objective", "1", "--sigma", "-1"], ["--sigma -1"]),
    (["--objective", "1", "--cma-seed", "-1"], ["--cma-seed -1", "2**32 - 1"]),
    (["--objective", "1", "--popsize", "1000000"], ["--popsize 1000000", "2 to 1000"]),
    (["--objective", "1", "--holdout", "push.direction="], ["--holdout 'push.direction='"]),
    (["--objective", "1", "--holdout-seeds", "-4"], ["--holdout-seeds '-4'"]),
    (["--objective", "1", "--jobs", "0"], ["--jobs 0"]),
])
def test_tune_options_are_refused_by_the_name_the_user_typed(tmp_path, args, words):
    refused(gambol(*TUNE, "--out", str(tmp_path / "t"), *args), *words)
    assert not (tmp_path / "t").exists()  # refused before anything started


def test_a_tune_whose_every_objective_is_not_finite_fails_and_writes_no_params(tmp_path):
    pytest.importorskip("cma", reason="the tune extra is not installed: pip install -e '.[tune]'")
    out = tmp_path / "t"
    res = gambol(*TUNE, "--objective", "0/0", "--generations", "1", "--popsize", "2", "--jobs", "2",
                 "--out", str(out), timeout=600)
    assert res.returncode == 2, res.stderr
    assert "2 runs gave a non-finite objective (counted as failed)" in res.stderr
    assert "no candidate got an objective" in res.stderr and "no params written" in res.stderr
    assert "Traceback" not in res.stderr
    assert not (out / "tuned.params.yaml").exists()


# -- 4. batch -------------------------------------------------------------------------------------------------
def test_a_huge_grid_is_refused_before_it_is_built():
    t0 = time.monotonic()
    with pytest.raises(grid.GridError, match="1000000000000 seeds: more than the 100000 runs"):
        grid.parse_seeds("1000000000000")
    with pytest.raises(grid.GridError, match="more than the 100000 runs"):
        grid.parse_seeds("0..1000000000")
    axes = grid.parse_grid([f"a.k{i}=[1, 2, 3, 4, 5, 6, 7, 8, 9, 10]" for i in range(5)])
    with pytest.raises(grid.GridError, match=r"100000000 runs \(10 x 10 x 10 x 10 x 10 x 1000 seeds\)"):
        grid.build_runs(axes, {}, list(range(1000)))
    assert time.monotonic() - t0 < 5.0  # counted, not built
    assert len(grid.build_runs(axes[:2], {}, [0, 1], limit=200)) == 200


@pytest.mark.parametrize("args, words", [
    (["--seeds", "1000000000000"], ["--seeds '1000000000000'", "100000 runs"]),
    (["--timeout", "-5"], ["--timeout -5"]),
    (["--jobs", "0"], ["--jobs 0: at least 1"]),
    (["--grid", "sim.ks_global=[1, .nan]"], ["--grid sim.ks_global: must be a finite number, got nan"]),
    (["--duration", "1e300"], ["--duration 1e+300"]),
])
def test_batch_options_are_refused_naming_the_option(tmp_path, args, words):
    refused(gambol("batch", "stand", "--out", str(tmp_path / "b"), "--no-progress", *args, timeout=60), *words)
    assert not (tmp_path / "b").exists()


# -- 5. export, render, plot: numbers and output files ------------------------------------------------------------
@pytest.mark.parametrize("cmd, words", [
    (["export", "--out", "y.bvh", "--fps", "1e9"], ["--fps 1e+09", "at most 1000"]),
    (["export", "--out", "y.bvh", "--fps", "nan"], ["--fps nan"]),
    (["export", "--out", "y.bvh", "--from", "2", "--to", "1"], ["--to (1) is before --from (2)"]),
    (["render", "--out", "y.mp4", "--fps", "nan"], ["--fps nan"]),
    (["render", "--out", "y.mp4", "--width", "100000", "--height", "100000"], ["100000x100000", "8192"]),
    (["render", "--out", "ex/x.xyz"], ["--out ex/x.xyz: unknown video format '.xyz'"]),
    (["render", "--out", "ex"], ["--out ex: is a directory"]),
    (["plot", "--out", "ex"], ["--out ex: is a directory"]),
    (["plot", "--out", "y.png", "--events", "nosuch"], ["--events nosuch", "kinds in it"]),
    (["replay", "--rate", "nan"], ["--rate nan"]),
    (["replay", "--start", "5", "--end", "1"], ["--end 1 is before --start 5"]),
    (["replay", "--topics", "nosuch"], ["--topics nosuch", "its topics: _hb, events, state"]),
])
def test_log_commands_refuse_bad_numbers_and_names(stand_log, tmp_path, cmd, words):
    (tmp_path / "ex").mkdir()
    refused(gambol(cmd[0], str(stand_log), *cmd[1:], cwd=tmp_path), *words)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ex"]  # nothing written
    assert not any((tmp_path / "ex").iterdir())


def test_plot_says_the_file_it_really_wrote(stand_log, tmp_path):
    res = gambol("plot", str(stand_log), "--out", "noext", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "noext.png").exists() and "wrote noext.png " in res.stderr
