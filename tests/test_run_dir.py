"""Issue 17 item 2: a run dir belongs to one run at a time, and a report holds only the files its run wrote."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from gambol import supervisor
from tests.conftest import ROOT, Launched, _alive, tempfile_short

OLD_FINAL = {"run_id": "an-earlier-run", "sim_time": 999.0, "steps": 499500, "ticks": 99900, "wall_time": 1.0,
             "bodies": {"Torso": {"pos": [0, 0, 1.2]}}, "measurements": {"falls": 0, "state_hash": "old"}}


def _stand(tmp: Path) -> Path:
    path = tmp / "stand.yaml"
    path.write_text("name: stand\nduration: 600\nnodes:\n  - id: sim\n    node: sim\n"
                    "    params: {scene: flat, initial_pose: Stand}\n")
    return path


def test_lock_refuses_a_second_holder(tmp_path: Path) -> None:
    fd = supervisor.lock_run_dir(tmp_path)
    try:
        with pytest.raises(supervisor.RunDirBusy, match=rf"{tmp_path}.*supervisor pid {os.getpid()}"):
            supervisor.lock_run_dir(tmp_path)
    finally:
        os.close(fd)
    os.close(supervisor.lock_run_dir(tmp_path))  # free again once the holder let go


def test_second_graph_on_a_run_dir_is_refused_and_a_reused_dir_reports_only_its_run() -> None:
    tmp = Path(tempfile_short())
    run_dir = tmp / "run"
    (run_dir / "stats").mkdir(parents=True)
    # leftovers of an earlier run in the reused dir
    (run_dir / "sim_final.json").write_text(json.dumps(OLD_FINAL))
    (run_dir / "stats" / "sim.json").write_text(json.dumps({"node": "sim", "run_id": "an-earlier-run",
                                                            "topics": {"state": {"published": 123456}},
                                                            "report": {"old": True}}))
    first = Launched([str(_stand(tmp)), "--headless"], run_dir)
    try:
        g = first.wait_graph(120.0)
        sim_pid = g["nodes"]["sim"]["pid"]
        # the leftovers are gone as soon as the run took the dir
        assert not (run_dir / "sim_final.json").exists()
        assert not (run_dir / "stats" / "sim.json").exists()

        # a second graph on the same dir: refused at once, one line naming the dir and the holder's pid
        second = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", str(_stand(tmp)), "--headless",
                                 "--run-dir", str(run_dir)], capture_output=True, text=True, timeout=120, cwd=ROOT)
        assert second.returncode == 2, second.stderr
        lines = second.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in second.stderr, second.stderr
        assert str(run_dir) in lines[0] and f"pid {first.proc.pid}" in lines[0], lines[0]
        assert first.proc.poll() is None and _alive(sim_pid), "the refused graph disturbed the running one"

        # an old final state put back (as if left by an earlier run), then the sim killed before it writes its own
        (run_dir / "sim_final.json").write_text(json.dumps(OLD_FINAL))
        os.kill(sim_pid, signal.SIGKILL)
        assert first.wait(120.0) != 0
        rep = first.report()
        assert rep["sim_time"] != 999.0 and rep["steps"] == 0 and rep["measurements"] == {}, rep
        assert rep["bodies"] == {}
        assert any("sim_final.json" in m and "final state" in m for m in rep["missing"]), rep["missing"]
        assert "old" not in json.dumps(rep["node_reports"])
        assert "missing from this run: sim_final.json" in first.output()
    finally:
        first.stop()


def test_a_run_that_ends_well_reports_its_own_final_state() -> None:
    tmp = Path(tempfile_short())
    run_dir = tmp / "run"
    run_dir.mkdir()
    (run_dir / "sim_final.json").write_text(json.dumps(OLD_FINAL))
    path = tmp / "short.yaml"
    path.write_text("name: short\nlockstep: true\nduration: 0.2\nnodes:\n  - id: sim\n    node: sim\n")
    out = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", str(path), "--headless", "--run-dir",
                          str(run_dir), "--report", str(tmp / "rep.json")], capture_output=True, text=True,
                         timeout=180, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-3000:]
    rep = json.loads((tmp / "rep.json").read_text())
    assert rep["missing"] == [] and abs(rep["sim_time"] - 0.2) < 1e-9 and rep["steps"] == 100, rep
    assert rep["measurements"]["state_hash"] != "old"
    assert json.loads((run_dir / "sim_final.json").read_text())["run_id"] not in (None, "an-earlier-run")
