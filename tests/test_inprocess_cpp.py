"""C++ nodes loaded into an in-process graph as shared objects (gambol/inprocess_cpp.py, cpp/include/gambol/link.h):
when they are loaded and when not, their life on the hub (stop, kill, refused params), and that they check what they
are given as a process checks what its socket receives. The hashes of the shipped C++ demos: tests/test_inprocess.py."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import pytest

from gambol import inprocess
from gambol.inprocess_bus import Hub
from gambol.inprocess_cpp import LinkedNode, twin_of

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(autouse=True)
def _env(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.delenv("GAMBOL_CPP_IN_PROCESS", raising=False)


@pytest.fixture(scope="module")
def bin_dir() -> Path:
    from cpp_support import built_bin_dir

    return built_bin_dir()


NOD = """name: nod_copy
duration: 1
nodes:
  - id: sim
    node: sim
    params: {scene: flat, initial_pose: Stand, seed: 0}
  - id: nod
    exec: ./gambol_nod
    params: {amplitude_deg: 15.0, frequency: 0.5, engage_blend: 0.0}
"""


def test_a_node_is_loaded_only_beside_its_twin(bin_dir: Path, tmp_path: Path) -> None:
    """The executable alone runs as a process; with its .so beside it, the same graph loads it, same trajectory."""
    shutil.copy2(bin_dir / "gambol_nod", tmp_path / "gambol_nod")
    (tmp_path / "nod.yaml").write_text(NOD)
    alone = inprocess.run(tmp_path / "nod.yaml", [], 1.0, run_dir=tmp_path / "alone")
    shutil.copy2(bin_dir / "gambol_nod.so", tmp_path / "gambol_nod.so")
    loaded = inprocess.run(tmp_path / "nod.yaml", [], 1.0, run_dir=tmp_path / "loaded")
    assert alone["exit_code"] == loaded["exit_code"] == 0
    assert alone["in_process_linked"] == [] and loaded["in_process_linked"] == ["nod"]
    assert alone["measurements"]["state_hash"] == loaded["measurements"]["state_hash"]


def test_when_a_node_stays_a_process(bin_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    exe = str(bin_dir / "gambol_nod")
    assert twin_of([exe], {}) == Path(exe + ".so")
    assert twin_of([exe, "--verbose"], {}) is None       # arguments of its own: the executable is what was asked
    assert twin_of([exe], {"GAMBOL_LOG": "DEBUG"}) is None  # an environment of its own: only a process has one
    assert twin_of([str(bin_dir / "gambol_msgtool")], {}) is None  # no twin built
    monkeypatch.setenv("GAMBOL_CPP_IN_PROCESS", "0")
    assert twin_of([exe], {}) is None


def test_a_loaded_node_checks_what_it_is_given(bin_dir: Path, tmp_path: Path) -> None:
    """Garbage on a topic the C++ node reads (events, which every node publishes): the node counts each one as
    malformed, as its process does with its socket's, and the run goes on."""
    launch = tmp_path / "garbage.yaml"
    launch.write_text(NOD.replace("./gambol_nod", str(bin_dir / "gambol_nod")) + """  - id: chaos
    node: gambol.chaos
    params: {garbage_at: 0.2, garbage_topic: events, garbage_count: 4}
""")
    rep = inprocess.run(launch, [], 1.0, run_dir=tmp_path / "run")
    assert rep["exit_code"] == 0 and rep["in_process_linked"] == ["nod"], rep["nodes"]
    assert rep["measurements"]["lockstep_stalls"] == 0
    stats = json.loads((tmp_path / "run" / "stats" / "nod.json").read_text())
    assert stats["topics"]["events"]["malformed"] == 8, stats["topics"]["events"]   # 4 of each of 2 kinds
    assert any("events" in e for e in stats["bus_errors"])
    assert stats["topics"]["_ack"]["published"] >= 100  # it went on answering every tick


def _config(tmp_path: Path, **extra) -> Path:
    cfg = {"id": "nod", "run_dir": str(tmp_path), "bind": f"ipc://{tmp_path}/nod.pub", "subscribe": {},
           "params": {}, "lockstep": False, "heartbeat_s": 0.05, "handshake_timeout_s": 0.2, **extra}
    path = tmp_path / "nod.json"
    path.write_text(json.dumps(cfg))
    return path


def _life(bin_dir: Path, tmp_path: Path, action, **extra) -> tuple[LinkedNode, list[str]]:
    """Run a linked nod on a hub of its own beside a task that does ``action(node)`` once it has heard it."""
    path = _config(tmp_path, **extra)
    hub = Hub()
    node = LinkedNode(hub, bin_dir / "gambol_nod.so", path, json.loads(path.read_text()), {}, False)
    node.task = hub.spawn("nod", node.life)
    seen: list[str] = []

    def other() -> int:
        for _ in range(1000):  # until the node has published something (its heartbeat), then act once
            if node.bus is not None and node.bus.stats.get("_hb") and node.bus.stats["_hb"].published:
                break
            hub.wait(None, 0.01)
        seen.append("acted")
        action(node)
        return 0

    hub.spawn("other", other)
    hub.run()
    return node, seen


def test_stop_ends_a_loaded_node_as_sigterm_ends_its_process(bin_dir: Path, tmp_path: Path) -> None:
    node, seen = _life(bin_dir, tmp_path, lambda n: n.stop())
    assert seen == ["acted"] and node.task.returncode == 0
    stats = json.loads((tmp_path / "stats" / "nod.json").read_text())  # its shutdown ran: the stats file
    assert stats["node"] == "nod" and stats["topics"]["_hb"]["published"] >= 2


def test_a_kill_ends_a_loaded_node_at_once(bin_dir: Path, tmp_path: Path) -> None:
    def kill(n: LinkedNode) -> None:
        n.task.kill_requested = 9

    node, seen = _life(bin_dir, tmp_path, kill)
    assert seen == ["acted"] and node.task.returncode == -9
    assert not (tmp_path / "stats" / "nod.json").exists()  # killed: no shutdown, as a killed process has none


def test_refused_params_are_exit_2_with_the_nodes_line_in_the_log(bin_dir: Path, tmp_path: Path,
                                                                  caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO)
    node, _ = _life(bin_dir, tmp_path, lambda n: None, params={"amplitude_deg": "loud"})
    assert node.task.returncode == 2
    lines = [r.getMessage() for r in caplog.records if r.name == "nod" and r.levelno == logging.ERROR]
    assert lines and "amplitude_deg" in lines[0], lines


def test_a_loaded_node_bound_to_a_character(bin_dir: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """The C++ balance bound to red beside the Python one on blue (docs/multi.md): loaded, it reads `red/state`
    and publishes `red/targets` as its process does, and the two characters' trajectory is the same."""
    launch = tmp_path / "pair.yaml"
    launch.write_text(f"""name: pair
duration: 2
nodes:
  - id: sim
    node: sim
    params:
      initial_pose: Stand
      characters:
        - {{id: red, pos: [0, 0], pushes: [{{t: 0.5, body: Torso, force: [150, 0, 0], duration: 0.2}}]}}
        - {{id: blue, pos: [0, 2]}}
      claims: {{}}
  - id: red_balance
    exec: {bin_dir / "gambol_balance"}
    character: red
  - id: blue_balance
    node: balance
    character: blue
""")
    loaded = inprocess.run(launch, [], 2.0, run_dir=tmp_path / "loaded")
    monkeypatch.setenv("GAMBOL_CPP_IN_PROCESS", "0")
    alone = inprocess.run(launch, [], 2.0, run_dir=tmp_path / "alone")
    assert loaded["exit_code"] == alone["exit_code"] == 0
    assert loaded["in_process_linked"] == ["red_balance"] and alone["in_process_linked"] == []
    assert loaded["measurements"]["state_hash"] == alone["measurements"]["state_hash"]
    assert loaded["measurements"]["lockstep_stalls"] == 0
    stats = loaded["topic_stats_by_node"]["red_balance"]
    assert stats["red/targets"]["published"] > 100 and "targets" not in stats and "blue/targets" not in stats


OTHER_ABI = """int gambol_link_abi(void) { return 99; }
int gambol_node_run_linked(int argc, char** argv, const void* link) { return 0; }
void gambol_link_push(void) {}
"""


@pytest.mark.parametrize("twin", ["garbage", "not_a_node", "stale", "other_abi"])
def test_a_twin_that_cannot_stand_in_is_said_and_the_node_runs_as_a_process(twin: str, bin_dir: Path,
                                                                            tmp_path: Path) -> None:
    """A twin that does not load, that is some other library, or that is older than its executable (only the
    executable was rebuilt: the twin would run old code) is not loaded; the report and the terminal say why."""
    import os
    import time

    import gambol._msgcheck as other_library

    shutil.copy2(bin_dir / "gambol_nod", tmp_path / "gambol_nod")
    so = tmp_path / "gambol_nod.so"
    if twin == "garbage":
        so.write_bytes(b"\x7fELF not really" * 10)
    elif twin == "not_a_node":
        shutil.copy(other_library.__file__, so)  # a fresh file: not older than the executable
    elif twin == "stale":
        shutil.copy2(bin_dir / "gambol_nod.so", so)
        old = time.time() - 3600
        os.utime(so, (old, old))
    else:  # a twin built against another gambol's link.h
        import subprocess

        (tmp_path / "other.c").write_text(OTHER_ABI)
        subprocess.run(["cc", "-shared", "-fPIC", "-o", str(so), str(tmp_path / "other.c")], check=True)
    (tmp_path / "nod.yaml").write_text(NOD)
    rep = inprocess.run(tmp_path / "nod.yaml", [], 1.0, run_dir=tmp_path / "run")
    assert rep["exit_code"] == 0 and rep["in_process_linked"] == []
    why = rep["in_process_not_linked"]["nod"]
    assert str(so) in why and {"garbage": "does not load", "not_a_node": "not a gambol node's twin",
                               "stale": "older than", "other_abi": "link version 99"}[twin] in why, why

