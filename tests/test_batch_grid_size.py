"""gambol batch with a very large grid (docs/batch.md "Limits"): every distinct value is checked against the
launch file before any run (one load a value, about 1 ms: the largest axis a command line holds is some 20 s),
so a check of many values says its progress on stderr instead of a silent terminal; a product over --max-runs is
refused at once, before that check. No timing here: what is printed and what is checked."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

from gambol import launchfile
from gambol.batch import core
from gambol.batch import grid as grid_mod

ROOT = Path(__file__).resolve().parents[1]
N = core.CHECK_PROGRESS_MIN + 50
# N good seeds, then one the launch file refuses: the check walks them all, says its progress, then refuses
BIG = "sim.seed=[" + ",".join(str(i) for i in range(N)) + ", x]"
REFUSAL = "gambol batch: --grid sim.seed=\"x\": --set 'sim.seed=\"x\"': node 'sim': param 'seed': expected int"


def batch(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gambol.cli", "batch", "stand", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=600)


def test_large_grid_check_says_its_progress(tmp_path):
    out = tmp_path / "b"
    r = batch("--grid", BIG, "--out", str(out))
    assert r.returncode == 2, r.stderr
    err = r.stderr.splitlines()
    assert "Traceback" not in r.stderr
    assert err[-1].startswith(REFUSAL), err[-1]
    checking = [ln for ln in err if ln.startswith("gambol batch: checking the grid against stand.yaml: ")]
    # a log gets a line each tenth (no spam), from 0 of the N+1 distinct values on
    assert checking[0].endswith(f": 0/{N + 1} distinct values"), checking
    assert 5 <= len(checking) <= 11, checking
    assert checking == err[:-1], err   # nothing else said before the refusal
    assert not out.exists()            # refused before any run


def test_no_progress_checks_silently(tmp_path):
    r = batch("--grid", BIG, "--out", str(tmp_path / "b"), "--no-progress")
    assert r.returncode == 2
    assert r.stderr.splitlines()[-1].startswith(REFUSAL)
    assert len(r.stderr.splitlines()) == 1, r.stderr


def test_small_grid_check_is_silent_and_a_terminal_gets_one_redrawn_line():
    path = launchfile.find_launch_file("stand").resolve()
    small = grid_mod.parse_grid(["sim.seed=[0, 1, 2]"])
    stream = io.StringIO()
    core.validate(path, grid_mod.build_runs(small, {}, []), small, progress=stream)
    assert stream.getvalue() == ""

    class Tty(io.StringIO):
        def isatty(self) -> bool:
            return True

    big = grid_mod.parse_grid([f"sim.seed=[{','.join(str(i) for i in range(N))}]"])
    tty = Tty()
    core.validate(path, grid_mod.build_runs(big, {}, []), big, progress=tty)
    text = tty.getvalue()
    assert text.startswith("\r\x1b[K") and text.endswith(f": {N}/{N} distinct values\n"), text[-200:]
    assert text.count("\n") == 1 and text.count("\r") <= 101


def test_huge_product_is_refused_before_the_check(tmp_path):
    axis = "[" + ",".join(str(i) for i in range(1000)) + "]"
    r = batch("--grid", f"sim.seed={axis}", "--grid", f"push.force={axis}", "--grid", f"push.t={axis}",
              "--out", str(tmp_path / "b"))
    assert r.returncode == 2
    assert r.stderr.splitlines() == ["gambol batch: 1000000000 runs (1000 x 1000 x 1000): more than the 100000 "
                                     "runs a batch takes (gambol batch --max-runs N raises the limit)"], r.stderr


def test_a_tunes_large_grid_check_says_its_progress_too(tmp_path):
    r = subprocess.run([sys.executable, "-m", "gambol.cli", "tune", "stand", "--param", "sim.ks_global=0.5..2",
                        "--objective", "sim_time", "--grid", BIG, "--out", str(tmp_path / "t")], cwd=ROOT,
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    err = r.stderr.splitlines()
    checking = [ln for ln in err if ln.startswith("gambol tune: checking the grid against stand.yaml: ")]
    assert checking and checking[0].endswith(f": 0/{N + 1} distinct values"), err[:3]
    assert "--grid sim.seed=\"x\"" in err[-1], err[-1]


def test_a_negative_seed_is_refused_by_the_check_not_in_the_run(tmp_path):
    """numpy refuses a negative seed: the sim's param says so, so the grid's check refuses it before any run
    (it passed the check and every such run failed at the sim's configure)."""
    r = batch("--grid", "sim.seed=[0, -1]", "--out", str(tmp_path / "b"))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "param 'seed': -1 is below the minimum 0" in r.stderr.splitlines()[-1], r.stderr
    assert not (tmp_path / "b").exists()
