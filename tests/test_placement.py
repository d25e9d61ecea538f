"""Lockstep CPU placement: the sim's main thread on one CPU, the participants' on others, I/O threads free;
a node's `cpus:` in the launch file, checked with file:line."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from gambol import launchfile, supervisor

CPUS = sorted(os.sched_getaffinity(0))


def test_place_lockstep_spreads_participants_over_the_other_cpus() -> None:
    assert launchfile.place_lockstep("sim", ["a", "b", "c"], [0, 1, 2]) == {"sim": [0], "a": [1], "b": [2], "c": [1]}
    assert launchfile.place_lockstep("sim", ["a"], [3, 5]) == {"sim": [3], "a": [5]}
    assert launchfile.place_lockstep("sim", ["a"], [0]) == {}      # one CPU: nothing to place
    assert launchfile.place_lockstep("sim", [], [0, 1]) == {}      # no participants: no relay
    assert launchfile.lockstep_io_cpus([0, 1, 2]) == [1, 2] and launchfile.lockstep_io_cpus([0]) == []


def test_only_the_main_thread_moves() -> None:
    """ZeroMQ's I/O thread, started before the placement, keeps every CPU."""
    script = textwrap.dedent(f"""
        import os, json, zmq
        from gambol.node import Node
        n = Node({{"id": "x", "cpus": [{CPUS[-1]}]}})
        ctx = zmq.Context()
        s = ctx.socket(zmq.PUB); s.bind("inproc://x")   # the I/O thread exists now
        for _ in range(100000):  # ZeroMQ's threads name themselves once running: until they have
            names = [open(f"/proc/self/task/{{t}}/comm").read() for t in os.listdir("/proc/self/task")]
            if any(n.startswith("ZMQbg/IO") for n in names):
                break
            os.sched_yield()
        n.place_main_thread()
        out = {{}}
        for tid in os.listdir("/proc/self/task"):
            comm = open(f"/proc/self/task/{{tid}}/comm").read().strip()
            out[comm if int(tid) != os.getpid() else "main"] = sorted(os.sched_getaffinity(int(tid)))
        print(json.dumps({{"threads": out, "placed": n.cpus}}))
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert got["placed"] == [CPUS[-1]]
    assert got["threads"]["main"] == [CPUS[-1]]
    io = [v for k, v in got["threads"].items() if k.startswith("ZMQbg/IO")]
    assert io and all(v == CPUS for v in io)


def test_io_cpus_place_the_io_threads() -> None:
    script = textwrap.dedent(f"""
        import os, json, zmq
        from gambol.bus import Bus
        b = Bus("x", "inproc://x", io_cpus=[{CPUS[-1]}])
        out = []
        for _ in range(100000):  # ZeroMQ's threads name themselves once running: until they have
            out = [sorted(os.sched_getaffinity(int(t))) for t in os.listdir("/proc/self/task")
                   if open(f"/proc/self/task/{{t}}/comm").read().startswith("ZMQbg/IO")]
            if out:
                break
            os.sched_yield()
        print(json.dumps({{"io": out, "main": sorted(os.sched_getaffinity(0))}}))
    """)
    r = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert got["io"] and all(v == [CPUS[-1]] for v in got["io"])
    assert got["main"] == CPUS


def _write(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "g.yaml"
    p.write_text(textwrap.dedent(text))
    return p


def test_bad_cpus_name_file_and_line(tmp_path: Path) -> None:
    p = _write(tmp_path, """\
        name: g
        nodes:
          - id: sim
            node: sim
          - id: hold
            node: hold
            cpus: [999]
    """)
    with pytest.raises(launchfile.LaunchError, match=r"g\.yaml:7: CPU 999 is not available here"):
        launchfile.load(p)
    p = _write(tmp_path, "name: g\nnodes:\n  - id: sim\n    node: sim\n    cpus: one\n")
    with pytest.raises(launchfile.LaunchError, match=r"g\.yaml:5: 'cpus' must be a non-empty list"):
        launchfile.load(p)
    p = _write(tmp_path, "name: g\nlockstep_cpus: always\nnodes:\n  - id: sim\n    node: sim\n")
    with pytest.raises(launchfile.LaunchError, match=r"g\.yaml:2: lockstep_cpus is auto or off"):
        launchfile.load(p)


def _stats(run_dir: Path) -> dict[str, dict]:
    return {f.stem: json.loads(f.read_text()) for f in (run_dir / "stats").glob("*.json")}


def _run_hold(tmp_path: Path, old: str, new: str, lockstep: bool) -> dict[str, dict]:
    """launch/hold.yaml with one edit, run briefly; each node's stats file."""
    p = tmp_path / "hold.yaml"
    p.write_text(launchfile.find_launch_file("hold").read_text().replace(old, new, 1))
    (tmp_path / "run").mkdir()
    rc, rep = supervisor.run_graph(launchfile.load(p, lockstep=lockstep), tmp_path / "run", headless=True,
                                   duration=0.5, quiet=True, echo_logs=False)
    assert rc == 0, rep["nodes"]
    return _stats(tmp_path / "run")


@pytest.mark.skipif(len(CPUS) < 2, reason="placement needs two CPUs")
@pytest.mark.parametrize("setting", ["auto", "off"])
def test_a_lockstep_graph_is_placed_unless_off(tmp_path: Path, setting: str) -> None:
    stats = _run_hold(tmp_path, "nodes:", f"lockstep_cpus: {setting}\nnodes:", lockstep=True)
    if setting == "auto":
        assert stats["sim"]["cpus"] == [CPUS[0]] and stats["hold"]["cpus"] == [CPUS[1]]
        assert stats["sim"]["io_cpus"] == CPUS[1:] and stats["hold"]["io_cpus"] == CPUS[1:]
    else:
        assert stats["sim"]["cpus"] is None and stats["hold"]["cpus"] is None
        assert stats["sim"]["io_cpus"] is None and stats["hold"]["io_cpus"] is None


def test_explicit_cpus_apply_in_realtime_too(tmp_path: Path) -> None:
    stats = _run_hold(tmp_path, "    node: hold\n", f"    node: hold\n    cpus: [{CPUS[-1]}]\n", lockstep=False)
    assert stats["hold"]["cpus"] == [CPUS[-1]] and stats["sim"]["cpus"] is None
