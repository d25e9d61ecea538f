"""Issue 17 item 6: nodes still in their handshake when the supervisor is killed (kill -9) end at once.

Before: a node caught SIGTERM (the parent death signal) and only set a flag, then sat out the rest of its
handshake (handshake_timeout_s, 20 s by default; 60 s here): the graph's nodes lived on ~17 s."""

from __future__ import annotations

import json
import os
import signal
import stat
import sys
import time
from pathlib import Path

from tests.conftest import ROOT, Launched, _alive, tempfile_short

GHOST = """#!{python}
# A peer that never comes: it declares inputs, so the others wait for its subscriptions, and never connects.
import json, sys, time
if "--describe" in sys.argv:
    print(json.dumps({{"params": {{}}, "inputs": ["state", "targets"], "required_inputs": [], "outputs": [],
                      "policies": {{}}, "lockstep": True, "doc": "never connects"}}))
    sys.exit(0)
while True:
    time.sleep(1)
"""


def _graph(tmp: Path, with_cpp: bool) -> Path:
    ghost = tmp / "ghost.py"
    ghost.write_text(GHOST.format(python=sys.executable))
    ghost.chmod(ghost.stat().st_mode | stat.S_IXUSR)
    cpp = ROOT / "cpp" / "build" / "bin" / "gambol_balance"
    nodes = [
        "  - id: sim\n    node: sim\n    params: {scene: flat, initial_pose: Stand}",
        "  - id: balance\n    node: balance",
        f"  - id: ghost\n    exec: {ghost}",
    ]
    if with_cpp:
        nodes.append(f"  - id: balance_cpp\n    exec: {cpp}\n    params: {{activation: both}}")
    path = tmp / "handshake.yaml"
    path.write_text("name: stuck\nlockstep: true\nhandshake_timeout_s: 60\nduration: 30\nnodes:\n"
                    + "\n".join(nodes) + "\n")
    return path


def test_nodes_in_handshake_end_with_a_killed_supervisor() -> None:
    tmp = Path(tempfile_short())
    cpp = ROOT / "cpp" / "build" / "bin" / "gambol_balance"
    with_cpp = cpp.is_file() and os.access(cpp, os.X_OK)
    run_dir = tmp / "run"
    launched = Launched([str(_graph(tmp, with_cpp))], run_dir)
    try:
        g = launched.wait_graph(120.0)
        pids = {nid: n["pid"] for nid, n in g["nodes"].items()}
        expected = {"sim", "balance", "ghost"} | ({"balance_cpp"} if with_cpp else set())
        assert set(pids) == expected
        # the sim is past configure and in its handshake once its socket exists (it binds, then waits for the
        # ghost's subscription that never comes); the controllers wait for the ghost too
        deadline = time.monotonic() + 120.0
        while not (run_dir / "sim.pub").exists():
            assert time.monotonic() < deadline, launched.output(tail=True)
            assert _alive(pids["sim"]), "the sim died before its handshake"
            time.sleep(0.05)  # polling for a file the node makes; not synchronising
        assert all(_alive(p) for p in pids.values())
        killed = time.monotonic()
        os.kill(launched.proc.pid, signal.SIGKILL)
        launched.proc.wait(10)
        gone: dict[str, float] = {}
        deadline = killed + 30.0
        while len(gone) < len(pids) and time.monotonic() < deadline:
            for nid, pid in pids.items():
                if nid not in gone and not _alive(pid):
                    gone[nid] = time.monotonic() - killed
            time.sleep(0.02)
        print("node end after the supervisor's kill -9 (s):", json.dumps({k: round(v, 3) for k, v in gone.items()}))
        left = sorted(set(pids) - set(gone))
        assert not left, f"still alive 30 s after the supervisor died: {left}"
        # well inside the 60 s handshake the nodes used to sit out; generous for a loaded 2-core machine
        assert max(gone.values()) < 10.0, gone
    finally:
        launched.stop()


def test_a_node_stopped_in_its_handshake_still_reports_where_it_ran() -> None:
    """A short realtime run can end while a starved node is still in its handshake (CI: a 0.5 s run next to two
    real-time nodes on 2 cores). Such a node used to leave without its stats: the report had no runtime for it.
    Here the ghost never subscribes, so the balance controller waits in its handshake until Ctrl-C."""
    tmp = Path(tempfile_short())
    path = _graph(tmp, with_cpp=False)
    path.write_text(path.read_text().replace("lockstep: true\n", ""))    # realtime: the live path's stop
    run_dir = tmp / "run"
    launched = Launched([str(path), "--headless"], run_dir)
    try:
        launched.wait_graph(120.0)
        deadline = time.monotonic() + 120.0
        while not (run_dir / "balance.pub").exists():   # bound: past configure, in its handshake
            assert time.monotonic() < deadline, launched.output(tail=True)
            time.sleep(0.05)  # polling for a file the node makes; not synchronising
        launched.proc.send_signal(signal.SIGINT)
        assert launched.wait(60) == 0, launched.output()
        report = launched.report()
        assert report["nodes"]["balance"]["status"] == "stopped", report["nodes"]
        runtime = report["node_runtime"]
        assert runtime["balance"]["priority"] == "normal", runtime
        stats = json.loads((run_dir / "stats" / "balance.json").read_text())
        assert stats["node"] == "balance" and "state" in stats["topics"], stats
    finally:
        launched.stop()
