"""gambol tune and gambol batch as a careless user and as an attacker: objectives refused when parsed (not after a
generation), typos named with the closest field, params that are also swept, ranges rounded out of themselves,
seeds twice, the same run twice, a tune whose every run fails, Ctrl-C mid-tune, no matplotlib, a result file
that cannot be written, --ray addresses, huge numbers in the table (docs/batch.md)."""

from __future__ import annotations

import csv
import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gambol import launchfile
from gambol.batch import grid, table, tune
from gambol.batch.expr import Expr, ExprError

ROOT = Path(__file__).resolve().parents[1]
TUNE = ["tune", "stand", "--param", "sim.ks_global=0.5..2", "--duration", "0.1", "--jobs", "2", "--no-progress"]


def gambol(*args: str, timeout: float = 600, pre: str = "") -> subprocess.CompletedProcess:
    """The CLI in a fresh interpreter; ``pre``: Python run first (to hide a module)."""
    code = f"import sys\n{pre}\nfrom gambol.cli import main\nsys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-W", "default::ResourceWarning", "-c", code, *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def refused(r: subprocess.CompletedProcess, *words: str) -> None:
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    for w in words:
        assert w in r.stderr, r.stderr


# -- the objective ----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, words", [
    ("abs(measurements.falls, 2)", "abs() of 2 values"),          # was a TypeError after a whole generation
    ("9" * 400 + " * measurements.falls", "not a finite float"),  # was an OverflowError after a generation
    ("1e400 + measurements.falls", "not a finite float"),
])
def test_objective_refused_when_parsed(text, words):
    with pytest.raises(ExprError, match=words.replace("(", r"\(").replace(")", r"\)")):
        Expr(text)


def test_missing_field_names_the_closest():
    report = {"measurements": {"falls": 0, "min_root_height": 0.9}, "bodies": {"Torso": [0, 0, 1]}}
    with pytest.raises(ExprError, match=r"no field 'measurements.fals' \(did you mean 'measurements.falls'\?\)"):
        Expr("measurements.fals")(report)
    with pytest.raises(ExprError, match=r"'bodies.Torso' is a list of 3"):
        Expr("bodies['Torso'][7]")(report)


@pytest.mark.parametrize("text", ["measurements.x > 1", "min(1, measurements.x)", "max(measurements.x, 1)",
                                  "not measurements.x", "measurements.x and 1", "measurements.falls or measurements.x"])
def test_a_nan_field_gives_nan_not_a_quiet_0_or_1(text):
    """A NaN field is a run without a value (penalised): `nan > 1` was 0.0, and min(1, nan) was 1 but
    min(nan, 1) nan."""
    assert math.isnan(Expr(text)({"measurements": {"x": math.nan, "falls": 0}}))


def test_an_integer_field_beyond_a_float_is_named():
    with pytest.raises(ExprError, match="field 'measurements.n' is an integer beyond a float"):
        Expr("measurements.n")({"measurements": {"n": 10**400}})


def test_objective_typo_cli_names_the_closest(tmp_path):
    r = gambol(*TUNE, "--objective", "measurements.min_root_heigth", "--generations", "1", "--popsize", "2",
               "--out", str(tmp_path / "t"))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "no field 'measurements.min_root_heigth' (did you mean 'measurements.min_root_height'?)" in r.stderr


# -- params -----------------------------------------------------------------------------------------------------
def test_a_narrow_range_is_not_rounded_out_of_itself():
    p = tune.TParam("sim", "ks_global", 1e-7, 2e-7, False, 1.5e-7, 1.5e-7)
    for u in (0.0, 0.3, 0.77, 1.0):
        assert 1e-7 <= p.value(u) <= 2e-7
    assert p.value(0.5) == pytest.approx(1.5e-7, rel=1e-4)
    wide = tune.TParam("sim", "ks_global", 0.5, 2.0, False, 1.0, 1.0)
    assert wide.value(0.123456789) == round(0.5 + 0.123456789 * 1.5, 6)  # a usual range: as before
    edge = tune.TParam("sim", "ks_global", 1.0000004, 2.0, False, 1.5, 1.5)
    assert edge.value(0.0) >= 1.0000004


@pytest.mark.parametrize("param, words", [
    ("sim.seed=0.5..3", "sim.seed is an int param: LO and HI must be whole numbers"),
    ("sim=0..1", "expected NODE.PARAM=LO..HI"),
])
def test_bad_param_ranges_refused(param, words):
    g = launchfile.load(launchfile.find_launch_file("stand"), lockstep=True)
    with pytest.raises(tune.TuneError, match=words):
        tune.parse_param(param, g)


@pytest.mark.parametrize("args, words", [
    (["--grid", "sim.ks_global=[1, 2]"], "--param sim.ks_global: also a --grid axis"),
    (["--holdout", "sim.ks_global=[1, 2]"], "--param sim.ks_global: also a --holdout axis"),
    (["--param", "sim.seed=0..5", "--seeds", "2"], "--param sim.seed: also given by --seeds"),
])
def test_a_param_also_swept_is_refused(tmp_path, args, words):
    """The candidate's value replaced the scenario's silently: every 'scenario' was the same run."""
    refused(gambol(*TUNE, "--objective", "measurements.min_root_height", *args, "--out", str(tmp_path / "t")),
            words)
    assert not (tmp_path / "t").exists()


# -- seeds and runs alike ---------------------------------------------------------------------------------------
@pytest.mark.parametrize("text, words", [
    ("1,1", "seed 1 is given twice"),
    ("1,,2", "expected N"),
    (",", "expected N"),
    ("0,-1", "a seed is >= 0, got -1"),
    ("-3..2", "a seed is >= 0, got -3"),
])
def test_bad_seed_lists_refused(text, words):
    with pytest.raises(grid.GridError, match=words):
        grid.parse_seeds(text)


def test_the_same_run_twice_runs_once(tmp_path):
    """+y and 90 are one run (one key): both were run at once into the same folder (attempts 2 in each row)."""
    out = tmp_path / "b"
    r = gambol("batch", "stand", "--grid", "push.direction=[+y, 90, -y]", "--duration", "0.1", "--jobs", "2",
               "--no-progress", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "1 of the 3 runs are the same run as an earlier one" in r.stderr and "2 ran" in r.stderr
    assert "ResourceWarning" not in r.stderr  # the workers' pipes are closed, not left to the collector
    rows = list(csv.DictReader((out / "table.csv").open()))
    assert [(x["push.direction"], x["status"], x["attempts"]) for x in rows] == [
        ("+y", "ok", "1"), ("90", "ok", "1"), ("-y", "ok", "1")]
    assert rows[0]["measurements.state_hash"] == rows[1]["measurements.state_hash"] != ""
    assert len((out / "manifest.jsonl").read_text().splitlines()) == 2


def test_fields_no_report_has_are_said(tmp_path):
    r = gambol("batch", "stand", "--duration", "0.1", "--fields", "measurements.fals,steps", "--no-progress",
               "--out", str(tmp_path / "b"))
    assert r.returncode == 0, r.stderr
    assert "--fields measurements.fals: no run's report has this field" in r.stderr
    assert "did you mean 'measurements.falls'?" in r.stderr and "--fields steps" not in r.stderr


def test_an_int_beyond_int64_in_the_table(tmp_path):
    pytest.importorskip("pyarrow")
    rows = [{"index": 0, "sim.seed": 99999999999999999999}, {"index": 1, "sim.seed": 3}]
    files = table.write_table(rows, ["index", "sim.seed"], tmp_path)  # was an OverflowError: no table at all
    import pyarrow.parquet as pq

    assert pq.read_table(files[1]).column("sim.seed").to_pylist() == ["99999999999999999999", "3"]


@pytest.mark.parametrize("address", ["nonsense", "127.0.0.1", "host:0", "host:99999", "ray://h:"])
def test_ray_address_refused_before_ray_is_needed(tmp_path, address):
    refused(gambol("batch", "stand", "--duration", "0.1", "--ray", address, "--out", str(tmp_path / "b")),
            f"--ray {address!r}: expected HOST:PORT")


# -- a tune that cannot get anywhere, and one that is stopped ---------------------------------------------------
def test_a_tune_whose_every_run_fails_stops_after_the_first_generation(tmp_path):
    r = gambol("tune", "stand", "--param", "sim.ks_global=900..1000", "--set", "sim.control_rate=10", "--set",
               "sim.physics_rate=10", "--objective", "measurements.min_root_height", "--generations", "50",
               "--popsize", "2", "--duration", "1", "--jobs", "2", "--no-progress", "--out", str(tmp_path / "t"))
    assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr
    assert "2 of 2 runs failed" in r.stderr and "generation 2/" not in r.stderr
    assert "no candidate got an objective in generation 1" in r.stderr and "physics halted" in r.stderr
    assert not (tmp_path / "t" / "tuned.params.yaml").exists()


def test_huge_objectives_still_rank_a_failed_candidate_last(tmp_path, monkeypatch):
    """Objectives below -1e6 (maximised) cost more than the fixed penalty: a failed candidate was the best."""
    pytest.importorskip("cma")
    import cma

    told = []
    real_tell = cma.CMAEvolutionStrategy.tell
    monkeypatch.setattr(cma.CMAEvolutionStrategy, "tell",
                        lambda self, xs, costs, *a, **k: (told.append(list(costs)), real_tell(self, xs, costs)))
    p = tune.TParam("sim", "ks_global", 0.5, 2.0, False, 1.0, 1.0)
    sc = tune.Scenarios([grid.Run(0, {})], [])
    t = tune.Tuner(Path("x.yaml"), [p], Expr("measurements.falls"), "mean", "max", sc, sc, 1.0, "inprocess", None,
                   None, tmp_path, progress=False, log=lambda s: None)

    def evaluate(cands, scen, folder):
        return [{"values": [None if i == 0 else -2e6 - i], "failed": int(i == 0), "nonfinite": 0,
                 "objective": None if i == 0 else -2e6 - i} for i in range(len(cands))]

    monkeypatch.setattr(t, "evaluate", evaluate)
    res = t.run(1, 3, 0.25, 1)
    assert res["train"]["tuned"] == -2e6 - 1
    assert told[0][0] > max(told[0][1:])


def _wait(cond, what: str, timeout: float = 300):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if cond():
            return
        time.sleep(0.05)
    raise AssertionError(f"timed out waiting for {what}")


def test_ctrl_c_mid_tune_keeps_the_history_and_says_the_best_so_far(tmp_path):
    out = tmp_path / "t"
    proc = subprocess.Popen([sys.executable, "-m", "gambol.cli", *TUNE, "--objective", "measurements.min_root_height",
                             "--generations", "200", "--popsize", "2", "--out", str(out)], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        _wait(lambda: (out / "gen-001" / "manifest.jsonl").exists() or proc.poll() is not None,
              "the second generation's first run")
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "the same command resumes" in err and "best so far {'sim.ks_global':" in err
    rows = list(csv.DictReader((out / "history.csv").open()))
    gens = {r["generation"] for r in rows}
    assert "0" in gens and len(rows) == 2 * len(gens)
    assert not (out / "tuned.params.yaml").exists()


def test_no_matplotlib_a_flat_objective_and_results_that_cannot_be_written(tmp_path):
    out = tmp_path / "t"
    args = [*TUNE, "--objective", "measurements.falls", "--generations", "1", "--popsize", "2", "--out", str(out)]
    out.mkdir()
    (out / "objective.png").write_bytes(b"an earlier tune's plot")
    r = gambol(*args, pre="sys.modules['matplotlib'] = None")
    assert r.returncode == 0, r.stderr
    assert "no objective.png: matplotlib is not installed (pip install 'gambol[media]')" in r.stderr
    assert not (out / "objective.png").exists()   # not this tune's: removed, not left to mislead
    assert "every candidate got the same objective (0)" in r.stderr
    r = gambol(*args)                              # again: resumed, and the params file replaced (said)
    assert r.returncode == 0 and "tuned.params.yaml: replaced the earlier tune's" in r.stderr, r.stderr
    (out / "tuned.params.yaml").unlink()
    (out / "tuned.params.yaml").mkdir()
    r = gambol(*args)
    assert r.returncode == 1 and "Traceback" not in r.stderr, r.stderr
    assert "tuned.params.yaml: cannot write" in r.stderr and "the runs are kept" in r.stderr
    assert json.loads((out / "gen-000" / "summary.json").read_text())["ok"] == 2


def signalled_tune(tmp_path: Path, pre: str, generations: int) -> subprocess.CompletedProcess:
    """A small tune into tmp_path/t whose ``pre`` sends its process a signal from inside: it ends interrupted."""
    r = gambol(*TUNE, "--objective", "measurements.falls", "--generations", str(generations), "--popsize", "2",
               "--out", str(tmp_path / "t"), pre=pre)
    assert r.returncode == 130, (r.returncode, r.stderr)
    return r


def test_sigterm_between_generations_is_an_interrupt_too(tmp_path: Path) -> None:
    """A scheduler's SIGTERM while CMA-ES picks the next generation (no batch of runs and its own handler is
    active then) ended the tune at once, without the finished generations or the resume line; now it is as
    Ctrl-C. The SIGTERM is sent from inside the search, after the first generation, where it lands for sure."""
    pre = ("import os, signal\nfrom gambol.batch import tune\n_log = tune.Tuner.__init__\n"
           "def init(self, *a, **k):\n    _log(self, *a, **k)\n    say = self.log\n"
           "    def log(s):\n        say(s)\n        if 'generation 1/' in s:\n"
           "            os.kill(os.getpid(), signal.SIGTERM)\n    self.log = log\n"
           "tune.Tuner.__init__ = init")
    r = signalled_tune(tmp_path, pre, generations=3)
    assert "gambol tune: interrupted; the same command resumes" in r.stderr, r.stderr
    assert (tmp_path / "t" / "history.csv").is_file()


def test_ctrl_c_while_a_generations_table_is_written_stops_the_tune(tmp_path: Path) -> None:
    """A Ctrl-C that came while a generation's table was being written was held (so the table is whole) and then
    forgotten: the tune ran on through every generation (seen in CI, fast generations). It now stops the tune once
    the table is written. The SIGINT is sent from inside that write, where it lands for sure."""
    pre = ("import os, signal\nfrom gambol.batch import table\n_w = table.write_table\nsent = []\n"
           "def write(*a, **k):\n    if not sent:\n        sent.append(1)\n"
           "        os.kill(os.getpid(), signal.SIGINT)\n"
           "    return _w(*a, **k)\ntable.write_table = write")
    r = signalled_tune(tmp_path, pre, generations=5)
    assert "generation 2/5" not in r.stderr and "interrupted; the same command resumes" in r.stderr, r.stderr
