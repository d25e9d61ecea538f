"""`gambol studio` as a command: it serves the page on 127.0.0.1 behind the run's token, ends every process it
started on Ctrl-C, and `gambol bench studio` prints its figures (docs/studio.md)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import urllib.error
import urllib.request

import pytest
from studio_support import end, gambol_cmd, need_browser, wait_for


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:  # a zombie is gone for our purpose
        return open(f"/proc/{pid}/stat").read().split()[2] != "Z"
    except OSError:
        return False


def test_studio_serves_with_a_token_and_ends_every_process(tmp_path):
    project, run_dir = tmp_path / "project", tmp_path / "run"
    project.mkdir()
    proc = subprocess.Popen(gambol_cmd("studio", "--project", str(project), "--no-browser", "--run-dir",
                                       str(run_dir)), stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env=dict(os.environ, GAMBOL_PROJECT=""), start_new_session=True)
    try:
        url = wait_for(lambda: (run_dir / "studio.url").is_file() and (run_dir / "studio.url").read_text().strip(),
                       90, "the studio's URL")
        assert url.startswith("http://127.0.0.1:") and "token=" in url
        page = urllib.request.urlopen(url, timeout=30).read().decode()
        assert "gambol studio" in page
        bare = url.split("?")[0]
        try:
            urllib.request.urlopen(bare, timeout=30)
            raise AssertionError("the page was served without the token")
        except urllib.error.HTTPError as exc:
            assert exc.code == 403
        pids = wait_for(lambda: (run_dir / "graph.json").is_file()
                        and json.loads((run_dir / "graph.json").read_text())["nodes"], 30, "graph.json")
        assert set(pids) == {"sim", "studio"}
        pids = {k: int(v["pid"]) for k, v in pids.items()}
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(60)
        assert rc in (0, 130), proc.stderr.read().decode()[-2000:]
        wait_for(lambda: not any(_alive(p) for p in pids.values()), 30, "every node process to end")
    finally:
        end(proc)


def test_bench_studio_prints_its_figures(tmp_path):
    need_browser()
    out = subprocess.run([sys.executable, "-m", "gambol.cli", "bench", "studio", "--json", "--quick"],
                         capture_output=True, text=True, timeout=600, env=dict(os.environ, GAMBOL_PROJECT=""))
    assert out.returncode == 0, out.stderr[-3000:]
    r = json.loads(out.stdout)
    assert set(r["latency_ms"]) >= {"p50", "p99", "max"} and r["latency_ms"]["n"] + r["latency_ms"]["missed"] == 60
    assert r["latency_ms"]["p50"] <= r["latency_ms"]["p99"] <= r["latency_ms"]["max"]
    assert r["fps"] > 0 and 0.0 <= r["late_fraction"] <= 1.0 and r["sim_ticks"] > 0
    assert r["baseline_zmq_round_trip_ms"]["p50"] > 0


def test_studio_over_a_launch_file_runs_its_nodes_too(tmp_path):
    project, run_dir = tmp_path / "project", tmp_path / "run"
    project.mkdir()
    proc = subprocess.Popen(gambol_cmd("studio", "walk2d", "--project", str(project), "--no-browser", "--run-dir",
                                       str(run_dir)), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=dict(os.environ, GAMBOL_PROJECT=""), start_new_session=True)
    try:
        wait_for(lambda: (run_dir / "studio.url").is_file() and (run_dir / "studio.url").read_text().strip(), 90,
                 "the studio's URL")
        graph = json.loads((run_dir / "graph.json").read_text())
        assert set(graph["nodes"]) == {"sim", "sequencer", "studio"} and not graph["lockstep"]
        cfg = json.loads((run_dir / "studio.config.json").read_text())
        assert cfg["params"]["mode"] == "off"   # the walk shows; the animator turns the preview on
    finally:
        end(proc)


@pytest.mark.parametrize("option, says", [
    (["--port", "99999"], "--port 99999: node 'studio': param 'port': 99999 is above the maximum 65535"),
    (["--character", "nobody"], "--character nobody: node 'sim': unknown character 'nobody'"),
    (["--scene", "nowhere"], "--scene nowhere: node 'sim': unknown scene 'nowhere'"),
])
def test_a_bad_studio_option_is_blamed_on_the_option(tmp_path, option, says):
    # the studio writes a launch file from its options: an error names the option, not that temporary file
    out = subprocess.run(gambol_cmd("studio", "--project", str(tmp_path), "--no-browser", "--duration", "1",
                                    *option), capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, GAMBOL_PROJECT=""))
    assert out.returncode == 2, out.stderr
    assert says in out.stderr and "studio.yaml" not in out.stderr, out.stderr
