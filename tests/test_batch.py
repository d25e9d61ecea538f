"""gambol batch: the grid, the table (the same for any --jobs), failures recorded, resume, a killed worker."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gambol.batch import grid, table

ROOT = Path(__file__).resolve().parents[1]
GRID = ["--grid", "push.direction=[+x, -y]", "--seeds", "2", "--set", "push.force=150", "--set", "push.t=0.5"]


def batch(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gambol.cli", "batch", *args, "--no-progress"], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def start_batch(*args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "gambol.cli", "batch", *args], cwd=ROOT, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.communicate(timeout=60)


def wait_for(cond, timeout: float = 180.0, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        v = cond()
        if v:
            return v
        time.sleep(0.02)
    raise AssertionError(f"timed out waiting for {what}")


def manifest(out: Path) -> list[dict]:
    p = out / "manifest.jsonl"
    return [json.loads(ln) for ln in p.read_text().splitlines()] if p.exists() else []


# -- the grid ------------------------------------------------------------------------------------------------
def test_grid_is_the_cartesian_product_in_order():
    axes = grid.parse_grid(["a.x=[1, 2]", "b.y=[p, q, r]"])
    runs = grid.build_runs(axes, {"c.z": 5}, grid.parse_seeds("2"))
    assert len(runs) == 12
    assert [r.labels for r in runs[:3]] == [{"a.x": 1, "b.y": "p", "sim.seed": 0},
                                             {"a.x": 1, "b.y": "p", "sim.seed": 1},
                                             {"a.x": 1, "b.y": "q", "sim.seed": 0}]
    assert runs[-1].overrides == {"c.z": 5, "a.x": 2, "b.y": "r", "sim.seed": 1}
    assert grid.parse_seeds("3..5") == [3, 4, 5] and grid.parse_seeds("1,4") == [1, 4]


def test_push_scenario_matches_bench_push_directions():
    from gambol.reactive.scenarios import DIRECTIONS, push_spec

    for name in DIRECTIONS:
        got = grid.expand({"push.direction": name, "push.force": 230.0, "push.t": 2.0})["sim.pushes"]
        assert got == [push_spec(name, 230.0, t=2.0, duration=0.2)]
    # an angle between the named ones: a held-out direction
    (p,) = grid.expand({"push.direction": 22.5, "push.force": 100})["sim.pushes"]
    assert p["force"][0] == pytest.approx(92.388, abs=1e-3) and p["force"][1] == pytest.approx(38.268, abs=1e-3)


@pytest.mark.parametrize("args, words", [
    (["a.x=1"], "non-empty YAML list"),
    (["nodot=[1]"], "NODE.PARAM"),
    (["a.x=[1", ], "not a YAML value"),
])
def test_bad_grid_argument_named(args, words):
    with pytest.raises(grid.GridError, match=words):
        grid.parse_grid(args)


def test_bad_push_key_and_run_keys():
    with pytest.raises(grid.GridError, match="push.dirction"):
        grid.expand({"push.dirction": "+x"})
    with pytest.raises(grid.GridError, match="push.direction 'up'"):
        grid.expand({"push.direction": "up"})
    ctx = {"launch": "abc", "duration": 1.0, "runner": "graph"}
    # a run's key is what it runs: two spellings of one push are one run, another duration is another run
    assert grid.run_key({"push.direction": "+y"}, ctx) == grid.run_key({"push.direction": 90}, ctx)
    assert grid.run_key({"push.direction": "+y"}, ctx) != grid.run_key({"push.direction": "+y"},
                                                                       {**ctx, "duration": 2.0})


def test_fields_and_summary():
    report = {"measurements": {"falls": 1, "pushes": [3, 4]}, "nodes": {"sim": {"status": "stopped"}}}
    assert table.get_field(report, "measurements.falls") == 1
    assert table.get_field(report, "measurements.pushes.1") == 4
    assert table.get_field(report, "measurements.nope") is None
    rows = [{"status": "ok", "f": 1.0}, {"status": "ok", "f": 3.0}, {"status": "timeout", "f": None},
            {"status": "ok", "f": 2.0}]
    s = table.summarize(rows, ["f"])
    assert (s["runs"], s["ok"], s["failed"]) == (4, 3, 1)
    assert s["fields"]["f"] == {"n": 3, "min": 1.0, "median": 2.0, "max": 3.0}


# -- real batches ------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> Path:
    """The small grid with --jobs 1: the table every other way of running it must reproduce."""
    out = tmp_path_factory.mktemp("b") / "jobs1"
    r = batch("stand", *GRID, "--duration", "1.5", "--jobs", "1", "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


def test_jobs_do_not_change_the_table(reference, tmp_path):
    out = tmp_path / "jobs2"
    r = batch("stand", *GRID, "--duration", "1.5", "--jobs", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert (out / "table.csv").read_text() == (reference / "table.csv").read_text()
    rows = (reference / "table.csv").read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith("index,push.direction,sim.seed,status,error,attempts,sim_time")
    cols = rows[0].split(",")
    hashes = {r.split(",")[1]: r.split(",")[cols.index("measurements.state_hash")] for r in rows[1:]}
    assert len(set(hashes.values())) == 2  # the two directions are different runs; seeds of one direction agree
    assert all(r.split(",")[3] == "ok" for r in rows[1:])
    s = json.loads((out / "summary.json").read_text())
    assert s["ok"] == 4 and s["fields"]["measurements.max_push_N"]["max"] == 150.0
    assert "4 runs: 4 ok, 0 failed" in r.stderr


def test_failed_and_hung_runs_are_rows_not_the_end(tmp_path):
    """ks_global 1000 at 10 Hz physics diverges (the sim halts: exit 3); 1 MHz physics cannot finish in the
    timeout (hung): both recorded with their error, the good run still runs."""
    out = tmp_path / "bad"
    r = batch("stand", "--set", "sim.control_rate=10", "--grid", "sim.ks_global=[1, 1000]",
              "--grid", "sim.physics_rate=[10, 1000000]", "--duration", "1", "--jobs", "2", "--timeout", "40",
              "--out", str(out))
    assert r.returncode == 1, r.stderr
    rows = {(m["overrides"]["sim.ks_global"], m["overrides"]["sim.physics_rate"]): m for m in manifest(out)}
    assert rows[(1, 10)]["status"] == "ok"
    assert rows[(1000, 10)]["status"] == "failed" and "halted" in rows[(1000, 10)]["error"]
    assert rows[(1, 1000000)]["status"] == "timeout" and "40 s" in rows[(1, 1000000)]["error"]
    text = (out / "table.csv").read_text()
    assert "physics halted" in text and "(hung)" in text
    assert "4 runs: 1 ok, 3 failed" in r.stderr


def test_bad_value_refused_before_any_run(tmp_path):
    r = batch("stand", "--grid", "sim.scene=[flat, nowhere_scene]", "--duration", "1", "--out", str(tmp_path / "x"))
    assert r.returncode == 2
    assert "--grid sim.scene=\"nowhere_scene\"" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "x").exists()


def test_interrupted_batch_resumes(reference, tmp_path):
    out = tmp_path / "resume"
    proc = start_batch("stand", *GRID, "--duration", "1.5", "--jobs", "1", "--out", str(out))
    try:
        wait_for(lambda: manifest(out), what="the first finished run")
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        stop(proc)
    assert proc.returncode == 130, err
    first = manifest(out)
    assert 1 <= len(first) < 4
    assert "the same command resumes" in err
    partial = (out / "table.csv").read_text()
    assert "pending" in partial
    kept = {m["key"]: (out / "runs" / m["key"] / "report.json").stat().st_mtime_ns for m in first}
    r = batch("stand", *GRID, "--duration", "1.5", "--jobs", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert f"{4 - len(first)} ran, {len(first)} already done" in r.stderr
    for key, mtime in kept.items():  # done runs were not run again
        assert (out / "runs" / key / "report.json").stat().st_mtime_ns == mtime
    assert (out / "table.csv").read_text() == (reference / "table.csv").read_text()


def _running(out: Path, index: int, not_pid: int | None = None) -> tuple[int, Path] | None:
    """(pid of the worker running run `index`, its folder) once its graph is running (its supervisor said so)
    and before it has a result."""
    for m in out.glob("runs/*/job.json"):
        try:
            job = json.loads(m.read_text())
            pid = int((m.parent / "worker.pid").read_text())
            log = (m.parent / "worker.log").read_text()
        except (OSError, ValueError):
            continue
        if job.get("index") == index and pid != not_pid and "running, run dir" in log \
                and not (m.parent / "result.json").exists():
            return pid, m.parent
    return None


def test_killed_worker_is_retried_once_then_marked_lost(tmp_path):
    """Kill run 0's worker mid-run: run 0 is run again and ends ok. Kill run 1's worker on both attempts: it is
    marked lost. Nothing else is lost: every other row is as in a batch nobody killed. (60 s runs: the kill
    lands while the graph steps, not between runs.)"""
    args = ["stand", *GRID, "--duration", "60", "--fields", "sim_time,measurements.state_hash"]
    out = tmp_path / "kill"
    proc = start_batch(*args, "--jobs", "1", "--out", str(out), "--no-progress")
    try:
        for index, times in ((0, 1), (1, 2)):
            last = None
            for _ in range(times):
                pid, run_dir = wait_for(lambda i=index, p=last: _running(out, i, p), what=f"run {index}'s worker")
                os.kill(pid, signal.SIGKILL)
                last = pid
        _, err = proc.communicate(timeout=600)
    finally:
        stop(proc)
    m = {e["index"]: e for e in manifest(out)}
    assert m[0]["status"] == "ok" and m[0]["attempts"] == 2, err
    assert m[1]["status"] == "lost" and m[1]["attempts"] == 2 and "signal 9" in m[1]["error"]
    assert m[2]["status"] == m[3]["status"] == "ok"
    assert proc.returncode == 1
    r = batch(*args, "--jobs", "2", "--out", str(tmp_path / "nokill"))
    assert r.returncode == 0, r.stderr
    ref = (tmp_path / "nokill" / "table.csv").read_text().splitlines()
    got = (out / "table.csv").read_text().splitlines()
    assert got[0] == ref[0] and got[3:] == ref[3:]
    # run 0 retried: the same numbers as the reference's, only the attempts column differs
    assert got[1].replace(",ok,,2,", ",ok,,1,") == ref[1]
    assert ",lost," in got[2] and got[2].endswith(",,")  # a lost run has no numbers


def test_graph_and_inprocess_runners_and_fresh_workers_give_the_same_table(reference, tmp_path):
    """The runner seam: the multi-process lockstep graph and the in-process composition, in reused or fresh
    worker processes, give the reference table (the runs' keys differ by runner, their numbers do not)."""
    from gambol.batch.worker import inprocess_available

    if not inprocess_available():
        pytest.skip("gambol.inprocess is not in this tree")
    for runner, extra in (("graph", []), ("inprocess", []), ("inprocess", ["--fresh-workers"])):
        out = tmp_path / f"{runner}{len(extra)}"
        r = batch("stand", *GRID, "--duration", "1.5", "--jobs", "2", "--runner", runner, *extra, "--out", str(out))
        assert r.returncode == 0, r.stderr
        assert json.loads((out / "batch.json").read_text())["runner"] == runner
        assert (out / "table.csv").read_text() == (reference / "table.csv").read_text(), (runner, extra)


def test_bench_batch_pairs_jobs_with_their_bare_baseline() -> None:
    """`gambol bench batch --quick`: one pair of batches, the tables the same, each speedup beside the bare one."""
    from gambol.benches import batch as bench_batch

    out = bench_batch.run(quick=True, progress=False)
    assert out["same_table"] is True and out["rounds"] == 1 and len(out["pairs"]) == 1
    pair = out["pairs"][0]
    assert pair["jobs1"]["runs"] == pair["jobs2"]["runs"] == 8
    assert pair["bare_mj_step_per_s"]["one_process"] > 0 and pair["bare_parallel_speedup"] > 0
    assert out["speedup"] == pair["speedup"] == round(pair["jobs2"]["runs_per_s"] / pair["jobs1"]["runs_per_s"], 3)
