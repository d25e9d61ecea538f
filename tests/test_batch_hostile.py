"""gambol batch and tune around a batch: a damaged --out folder (reports, manifest, table), --out a file or
another batch's folder, a full disk, Ctrl-C while the table is written (docs/batch.md "Failures, hangs, kills
and resuming")."""

from __future__ import annotations

import concurrent.futures as cf
import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from gambol.batch import core, execute, worker
from gambol.batch import grid as grid_mod
from gambol.batch.expr import Expr, ExprError

ROOT = Path(__file__).resolve().parents[1]
STAND = ["stand", "--grid", "sim.seed=[0, 1, 2, 3]", "--duration", "0.5", "--jobs", "2"]


def gambol(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "gambol.cli", *args, "--no-progress"], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)


def lines(out: Path) -> list[bytes]:
    return (out / "manifest.jsonl").read_bytes().splitlines()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("hostile") / "ref"
    r = gambol("batch", *STAND, "--out", str(out))
    assert r.returncode == 0, r.stderr
    return out


def copy(reference: Path, tmp_path: Path) -> Path:
    out = tmp_path / "b"
    shutil.copytree(reference, out)
    return out


def keys_by_index(out: Path) -> dict[int, str]:
    return {json.loads(ln)["index"]: json.loads(ln)["key"] for ln in lines(out)}


def test_missing_or_damaged_reports_are_run_again(reference, tmp_path):
    """An ok run whose report.json is gone, junk, not an object or huge is not 'done': its row would have
    empty cells. It is run again, counted and said, and the table is the uninterrupted one."""
    out = copy(reference, tmp_path)
    keys = keys_by_index(out)
    (out / "runs" / keys[0] / "report.json").unlink()
    (out / "runs" / keys[1] / "report.json").write_bytes(os.urandom(3000))
    (out / "runs" / keys[2] / "report.json").write_text("[1, 2]")
    (out / "table.csv").write_text("garbage\n")
    r = gambol("batch", *STAND, "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "3 finished runs' report.json missing or damaged: those runs run again" in r.stderr
    assert "3 ran, 1 already done" in r.stderr and "Traceback" not in r.stderr
    assert (out / "table.csv").read_text() == (reference / "table.csv").read_text()


def test_huge_report_is_not_read(reference, tmp_path):
    out = copy(reference, tmp_path)
    keys = keys_by_index(out)
    with open(out / "runs" / keys[3] / "report.json", "wb") as fh:  # sparse: no disk used
        fh.truncate(core.MAX_REPORT_BYTES + 1)
    r = gambol("batch", *STAND, "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "1 finished run's report.json missing or damaged" in r.stderr and "1 ran, 3 already done" in r.stderr
    assert (out / "table.csv").read_text() == (reference / "table.csv").read_text()


def test_damaged_manifest_lines_are_moved_aside_once(reference, tmp_path):
    """Binary junk and a line cut mid-write (no newline at the end, as a kill -9 or a full disk leaves it):
    skipped, kept in manifest.damaged.jsonl, said once; the cut run runs again; the manifest is clean after."""
    out = copy(reference, tmp_path)
    good = lines(out)
    junk = os.urandom(200).replace(b"\n", b"x")
    (out / "manifest.jsonl").write_bytes(b"\n".join(good[:3]) + b"\n" + junk + b"\n" + good[3][:40])
    r = gambol("batch", *STAND, "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "2 damaged lines" in r.stderr and "moved to manifest.damaged.jsonl" in r.stderr, r.stderr
    assert "1 ran, 3 already done" in r.stderr and "Traceback" not in r.stderr
    assert (out / "table.csv").read_text() == (reference / "table.csv").read_text()
    assert [json.loads(ln)["key"] for ln in lines(out)] == [json.loads(ln)["key"] for ln in good[:3]] + \
        [json.loads(good[3])["key"]]
    assert (out / "manifest.damaged.jsonl").read_bytes() == junk + b"\n" + good[3][:40] + b"\n"
    again = gambol("batch", *STAND, "--out", str(out))
    assert again.returncode == 0 and "damaged line" not in again.stderr and "0 ran, 4 already done" in again.stderr


def test_hand_edited_entry_is_run_again(reference, tmp_path):
    out = copy(reference, tmp_path)
    text = (out / "manifest.jsonl").read_text()
    assert '"sim.seed": 2}' in text
    (out / "manifest.jsonl").write_text(text.replace('"sim.seed": 2}', '"sim.seed": 9}'))
    r = gambol("batch", *STAND, "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "1 entry whose overrides do not match their key (edited by hand)" in r.stderr
    assert "1 ran, 3 already done" in r.stderr
    assert (out / "table.csv").read_text() == (reference / "table.csv").read_text()


def test_another_batchs_folder_is_said(reference, tmp_path):
    """--out of a batch of another launch file: its finished runs are counted, not mixed into the table."""
    out = copy(reference, tmp_path)
    r = gambol("batch", "hold", "--grid", "sim.seed=[0, 1]", "--duration", "0.5", "--jobs", "2", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "4 finished runs in its manifest are not in this batch (a batch of " in r.stderr
    assert "stand.yaml): kept there, not in this table" in r.stderr
    assert len((out / "table.csv").read_text().splitlines()) == 3


@pytest.mark.parametrize("cmd", [["batch", *STAND],
                                 ["tune", "stand", "--param", "sim.ks_global=0.5..2", "--objective",
                                  "measurements.falls", "--duration", "0.5"]])
def test_out_a_file_is_refused(tmp_path, cmd):
    f = tmp_path / "afile"
    f.write_text("mine\n")
    r = gambol(*cmd, "--out", str(f))
    assert r.returncode == 2
    assert r.stderr.strip().splitlines()[-1] == f"gambol {cmd[0]}: --out {f}: is a file, not a folder"
    assert f.read_text() == "mine\n"


def test_full_disk_when_writing_the_table(reference, tmp_path):
    """The table cannot be written (/dev/full stands for a full disk): one line, exit 1, the runs kept; once
    there is room the same command writes the same table without running anything."""
    out = copy(reference, tmp_path)
    (out / "table.csv").unlink()
    (out / ".table.csv.tmp").symlink_to("/dev/full")
    r = gambol("batch", *STAND, "--out", str(out))
    assert r.returncode == 1, r.stderr
    assert r.stderr.strip().splitlines()[-1] == (
        f"gambol batch: {out}: cannot write the table: No space left on device; the runs recorded before are "
        "kept: free space and the same command resumes")
    (out / ".table.csv.tmp").unlink()
    r = gambol("batch", *STAND, "--out", str(out))
    assert r.returncode == 0 and "0 ran, 4 already done" in r.stderr
    assert (out / "table.csv").read_text() == (reference / "table.csv").read_text()


def test_full_disk_when_recording_a_run(tmp_path):
    m = core.Manifest(tmp_path)
    m.path = Path("/dev/full")
    with pytest.raises(core.BatchIOError, match="/dev/full: cannot write: No space left on device"):
        m.record({"key": "k", "status": "ok"})
    assert "k" not in m.entries and not m.ends_clean  # the next line starts on a line of its own


def test_report_not_written_is_lost_not_failed(tmp_path, monkeypatch):
    """A worker that cannot write report.json (a full disk) has a lost run (retried, run again by a resume),
    not a failed one (which a resume would keep)."""
    monkeypatch.setattr(worker, "run_job", lambda job: (0, {"sim_time": 1.0}))
    (tmp_path / ".report.json.tmp").symlink_to("/dev/full")
    (tmp_path / "job.json").write_text(json.dumps({"out": str(tmp_path)}))
    worker.do_job(tmp_path / "job.json")
    res = json.loads((tmp_path / "result.json").read_text())
    assert res["status"] == "lost" and "cannot write report.json: No space left on device" in res["error"]


def test_log_tail_reads_only_the_end(tmp_path, monkeypatch):
    log = tmp_path / "worker.log"
    with open(log, "wb") as fh:
        fh.write(b"x" * 3_000_000 + b"\nthe last words\n\n")
    monkeypatch.setattr(Path, "read_text", lambda *a, **k: pytest.fail("read the whole log"))
    assert execute._tail(log) == "the last words"


class _Done:
    """A backend whose runs end at once with a report (no processes)."""

    capacity = 2

    def submit(self, plan, run, out):
        out.mkdir(parents=True, exist_ok=True)
        (out / "report.json").write_text(json.dumps({"sim_time": 0.5, "index": run.index}))
        fut = cf.Future()
        fut.set_result({"status": "ok", "error": "", "wall_s": 0.0})
        return fut

    def collect(self, fut, out):
        return fut.result()

    def cancel(self, futures):
        pass

    def close(self):
        pass


def test_ctrl_c_while_the_table_is_written_leaves_it_whole(tmp_path, monkeypatch):
    """A Ctrl-C that lands while the table is being written: the table and summary are finished, nothing
    raises (the batch had nothing left to stop)."""
    runs = grid_mod.build_runs(grid_mod.parse_grid(["sim.seed=[0, 1, 2]"]), {}, [])
    plan = core.plan_of(ROOT / "launch" / "stand.yaml", runs, ["sim.seed"], 0.5, "inprocess", ["sim_time", "index"])
    real = core.table_mod.write_table

    def interrupted(*a, **k):
        os.kill(os.getpid(), signal.SIGINT)
        return real(*a, **k)

    monkeypatch.setattr(core.table_mod, "write_table", interrupted)
    res = core.run(plan, _Done(), tmp_path / "b", progress=False)
    assert not res.interrupted and [r["status"] for r in res.rows] == ["ok"] * 3
    assert (tmp_path / "b" / "table.csv").read_text().splitlines()[1:] == ["0,0,ok,,1,0.5,0", "1,1,ok,,1,0.5,1",
                                                                           "2,2,ok,,1,0.5,2"]
    assert json.loads((tmp_path / "b" / "summary.json").read_text())["ok"] == 3


def test_objective_field_null_or_missing_is_named():
    with pytest.raises(ExprError, match="field 'measurements.max_push_N' is null in this run's report"):
        Expr("measurements.max_push_N")({"measurements": {"max_push_N": None}})
    with pytest.raises(ExprError, match="the report has no field 'measurements.nosuch'"):
        Expr("measurements.nosuch")({"measurements": {}})


def test_tune_objective_missing_names_the_run(tmp_path):
    pytest.importorskip("cma", reason="the tune extra is not installed: pip install -e '.[tune]'")
    out = tmp_path / "t"
    r = gambol("tune", "stand", "--param", "sim.ks_global=0.5..2", "--objective", "measurements.nosuch",
               "--duration", "0.5", "--generations", "1", "--popsize", "2", "--jobs", "2", "--out", str(out))
    assert r.returncode == 2 and "Traceback" not in r.stderr
    last = r.stderr.strip().splitlines()[-1]
    assert "the report has no field 'measurements.nosuch' (run 0 of " in last
    assert f"{out}/gen-000/runs/" in last and last.endswith("report.json)")


def test_parquet_never_half_written(tmp_path, monkeypatch):
    """A write of table.parquet that dies midway (a kill, a full disk) leaves the previous one whole."""
    pq = pytest.importorskip("pyarrow.parquet")
    runs = grid_mod.build_runs(grid_mod.parse_grid(["sim.seed=[0, 1]"]), {}, [])
    plan = core.plan_of(ROOT / "launch" / "stand.yaml", runs, ["sim.seed"], 0.5, "inprocess", ["sim_time"])
    out = tmp_path / "b"
    core.run(plan, _Done(), out, progress=False)
    before = (out / "table.parquet").read_bytes()

    def dies(table, where, **k):
        Path(where).write_bytes(b"PAR1 cut")
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pq, "write_table", dies)
    with pytest.raises(core.BatchIOError, match="cannot write the table: No space left on device"):
        core.run(plan, _Done(), out, progress=False)
    assert (out / "table.parquet").read_bytes() == before
