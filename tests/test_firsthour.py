"""A newcomer's first hour (issue 19): the working directory does not matter, the CLI lists what it ships,
talks only about live graphs, answers with one clear line (did you mean ...?) and --debug shows tracebacks."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from gambol import rundirs
from gambol.introspect import hz_stats, to_yaml

ROOT = Path(__file__).resolve().parents[1]
GAMBOL = Path(sys.executable).with_name("gambol")  # the console script pip installed next to the interpreter


def gambol_cmd() -> list[str]:
    """`gambol` as a user runs it (the console script); `python -P -m gambol.cli` where there is none."""
    return [str(GAMBOL)] if GAMBOL.exists() else [sys.executable, "-P", "-m", "gambol.cli"]


def run(*args: str, cwd: Path = ROOT, timeout: float = 120, env: dict[str, str] | None = None
        ) -> subprocess.CompletedProcess:
    return subprocess.run([*gambol_cmd(), *args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


def one_line_error(out: subprocess.CompletedProcess) -> str:
    """The CLI failed with one message line and no traceback."""
    assert out.returncode != 0, out
    err = out.stderr.strip()
    assert "Traceback" not in err, err
    assert len(err.splitlines()) == 1, err
    return err


def read_line(proc: subprocess.Popen, timeout: float) -> str:
    """The next stdout line of `proc`, failing after `timeout` seconds instead of blocking forever."""
    assert proc.stdout is not None
    ready, _, _ = select.select([proc.stdout], [], [], timeout)
    assert ready, f"no output in {timeout} s"
    return proc.stdout.readline()


def dead_pid() -> int:
    p = subprocess.Popen(["true"])
    p.wait()
    return p.pid


# -- 19.2: the working directory ---------------------------------------------------------------------------
def test_a_folder_named_gambol_in_the_working_directory_does_not_shadow_the_package(tmp_path: Path) -> None:
    """Standing in the folder that holds the clone (`X/gambol`), every node of a short lockstep play run exits 0
    (before: the input node crashed, `gambol.__file__` None, the clone imported as a namespace package)."""
    holder = tmp_path / "x"
    (holder / "gambol" / "nodes").mkdir(parents=True)  # the clone's own top level: no __init__.py
    (holder / "gambol" / "README.md").write_text("a clone\n")
    run_dir = Path(tempfile_short()) / "r"
    report = tmp_path / "r.json"
    out = run("launch", "play", "--headless", "--lockstep", "--duration", "3", "--set", "input.replay=demo",
              "--quiet", "--run-dir", str(run_dir), "--report", str(report), cwd=holder, timeout=300)
    assert out.returncode == 0, out.stderr[-4000:]
    rep = json.loads(report.read_text())
    assert rep["nodes"] and all(n["exit_code"] == 0 for n in rep["nodes"].values()), rep["nodes"]
    assert "input" in rep["nodes"]
    assert rep["sim_time"] == pytest.approx(3.0, abs=0.02)
    # 19.11: both speeds, in the report and on the summary line
    assert rep["sim_per_wall"] == pytest.approx(rep["sim_time"] / rep["wall_time"])
    assert rep["realtime_factor"] > rep["sim_per_wall"]  # the sim loop alone: start-up excluded
    summary = [ln for ln in out.stderr.splitlines() if " ended: " in ln][-1]
    assert "realtime_factor=" in summary and "sim_per_wall=" in summary, summary


def tempfile_short() -> str:
    import tempfile

    return tempfile.mkdtemp(prefix="gbf", dir="/tmp")


# -- 19.8: launch --list ---------------------------------------------------------------------------------------
def test_launch_list_names_every_shipped_file_with_its_description() -> None:
    shipped = sorted(p.stem for p in (ROOT / "launch").glob("*.yaml"))
    out = run("launch", "--list")
    assert out.returncode == 0, out.stderr
    lines = {ln.split()[0]: ln.split(None, 1)[1] for ln in out.stdout.splitlines()[1:] if len(ln.split()) > 1}
    assert sorted(lines) == shipped, out.stdout
    for name in shipped:
        data = yaml.safe_load((ROOT / "launch" / f"{name}.yaml").read_text())
        assert str(data.get("description", "")).strip(), f"launch/{name}.yaml has no description"
        assert lines[name] == data["description"].strip()
    bare = run("launch")
    assert bare.returncode == 2 and bare.stdout == out.stdout


def test_an_unknown_launch_name_gets_a_suggestion() -> None:
    err = one_line_error(run("launch", "walk2"))
    assert "no such launch file" in err and "did you mean 'walk2d'" in err, err


# -- 19.10: one line, did you mean, --debug -----------------------------------------------------------------
def test_pose_show_typo_is_one_line_with_a_suggestion_and_debug_shows_the_traceback() -> None:
    err = one_line_error(run("pose", "show", "Punchh"))
    assert "unknown pose 'Punchh'" in err and "did you mean 'Punch'" in err, err
    dbg = run("--debug", "pose", "show", "Punchh")
    assert dbg.returncode != 0 and "Traceback" in dbg.stderr and "UnknownPoseError" in dbg.stderr
    env = run("pose", "show", "Punchh", env={"GAMBOL_DEBUG": "1"})
    assert "Traceback" in env.stderr


def test_joint_and_body_names_get_suggestions() -> None:
    from gambol.sim.world import UnknownBodyError, UnknownJointError, World

    w = World("flat", "humanoid", initial_pose="")
    with pytest.raises(UnknownJointError, match="did you mean 'right_knee'"):
        w.joint_index("right_kne")
    with pytest.raises(UnknownBodyError, match="did you mean 'Torso'"):
        w.body_id("torsoo")
    with pytest.raises(UnknownJointError) as nothing_close:
        w.joint_index("zzzzzz")
    assert "did you mean" not in str(nothing_close.value)


# -- 19.9: only live graphs ------------------------------------------------------------------------------------
def _dead_run(tmp: Path) -> Path:
    d = tmp / "dead"
    d.mkdir()
    g = {"name": "hold", "run_dir": str(d), "supervisor_pid": dead_pid(), "launch": "hold.yaml",
         "nodes": {"sim": {"pid": dead_pid(), "executable": "gambol.nodes.sim", "status": "running",
                           "restarts": 0}},
         "topics": {"state": {"publishers": ["sim"], "subscribers": [], "endpoints": [f"ipc://{d}/sim.pub"]}}}
    (d / "graph.json").write_text(json.dumps(g))
    return d


@pytest.mark.parametrize("args", [("node", "list"), ("topic", "list"), ("topic", "echo", "state"),
                                  ("topic", "hz", "state")])
def test_introspection_of_an_ended_run_says_so_at_once(tmp_path: Path, args: tuple[str, ...]) -> None:
    """A graph.json left by a run that ended: an answer at once (before: echo and hz listened forever,
    node list showed the dead nodes as `running`)."""
    d = _dead_run(tmp_path)
    err = one_line_error(run(*args, "--run-dir", str(d), timeout=30))
    assert "no graph is running" in err and "has ended" in err, err


@pytest.mark.parametrize("args", [("node", "list"), ("topic", "echo", "state"), ("topic", "hz", "state")])
def test_introspection_without_any_run(tmp_path: Path, args: tuple[str, ...]) -> None:
    err = one_line_error(run(*args, "--run-dir", str(tmp_path / "none"), timeout=30))
    assert "no graph is running" in err, err


def test_introspection_of_a_live_graph(launch, tmp_path: Path) -> None:
    g_run = launch("hold", "--headless", "--duration", "60")
    g_run.wait_graph(predicate=lambda g: all(n["pid"] for n in g["nodes"].values()))
    rd = str(g_run.run_dir)

    def ok(*args: str) -> str:
        out = run(*args, "--run-dir", rd, timeout=60)
        assert out.returncode == 0, out.stderr
        return out.stdout

    # node list and topic list read graph.json without importing the bus, numpy or mujoco (they answer at once)
    probe = ("import sys, time; t = time.monotonic(); from gambol.cli import main; "
             f"main(['node', 'list', '--run-dir', {rd!r}]); main(['topic', 'list', '--run-dir', {rd!r}]); "
             "print('HEAVY', sorted(m for m in ('zmq', 'numpy', 'mujoco', 'msgpack') if m in sys.modules)); "
             "print('SECONDS', time.monotonic() - t)")
    out = subprocess.run([sys.executable, "-P", "-c", probe], capture_output=True, text=True, timeout=60)
    assert "HEAVY []" in out.stdout, out.stdout + out.stderr
    print(out.stdout.splitlines()[-1])  # seen with -s: the figure the report quotes

    nodes = ok("node", "list")
    assert "graph 'hold'" in nodes and "True" in nodes
    typed = ok("topic", "list", "-t")
    assert "state [State]" in typed and "targets [PoseTarget]" in typed, typed

    one = ok("topic", "echo", "state", "--once")
    doc = yaml.safe_load(one.split("\n---")[0])
    assert doc["kind"] == "State" and doc["source"] == "sim" and isinstance(doc["time"], float)
    assert " values, min " in one  # long arrays are summarised, not dumped
    assert isinstance(doc["q"], list) and "..." in doc["q"]
    full = yaml.safe_load(ok("topic", "echo", "state", "--once", "--full").split("\n---")[0])
    assert len(full["q"]) == len(full["joint_names"]) > 6 and "..." not in full["q"]
    field = ok("topic", "echo", "state", "--count", "3", "--field", "time")
    times = [float(x) for x in field.split("---") if x.strip()]
    assert len(times) == 3 and times == sorted(times), field
    bad_out = run("topic", "echo", "state", "--once", "--field", "tme", "--run-dir", rd)
    bad = one_line_error(bad_out)
    assert "no field 'tme'" in bad and "did you mean 'time'" in bad and bad_out.returncode == 2, bad
    typo_out = run("topic", "echo", "stat", "--run-dir", rd)
    typo = one_line_error(typo_out)
    assert "did you mean 'state'" in typo and typo_out.returncode == 2, typo   # a mistake in what was asked

    hz = ok("topic", "hz", "state", "--count", "3").strip().splitlines()
    assert len(hz) == 3 and all(ln.startswith("state: rate ") and "jitter" in ln and "gaps" in ln for ln in hz), hz
    last = [json.loads(x) for x in ok("topic", "hz", "state", "--count", "2", "--json").splitlines()][-1]
    assert 30 < last["rate_hz"] < 200 and last["messages"] > 20, last  # 100 Hz control in realtime, loaded box

    # with no limit it reports until Ctrl-C, then ends cleanly (exit 0, no traceback)
    # stderr to a file, not a pipe nobody reads until the end: a full pipe would block the tool's writes and
    # hold it past the Ctrl-C (the CI run of 2026-12-21 timed out here once)
    err_file = (tmp_path / "hz.err").open("w+")
    hz_proc = subprocess.Popen([*gambol_cmd(), "topic", "hz", "state", "--run-dir", rd], stdout=subprocess.PIPE,
                               stderr=err_file, text=True)
    try:
        lines = [read_line(hz_proc, 60) for _ in range(3)]
        assert all(ln.startswith("state: ") for ln in lines), lines
        assert hz_proc.poll() is None  # still reporting
        hz_proc.send_signal(signal.SIGINT)
        assert hz_proc.wait(60) == 0, (tmp_path / "hz.err").read_text()[-2000:]
        assert "Traceback" not in (tmp_path / "hz.err").read_text()
    finally:
        if hz_proc.poll() is None:
            hz_proc.kill()
            hz_proc.wait()
        err_file.close()

    g_run.stop()
    err = one_line_error(run("node", "list", "--run-dir", rd))
    assert "has ended" in err, err


def test_topic_hz_statistics() -> None:
    s = hz_stats([0.0, 0.01, 0.02, 0.04])
    assert s is not None
    assert s["rate_hz"] == pytest.approx(3 / 0.04) and s["min_ms"] == pytest.approx(10) and s["max_ms"] == (
        pytest.approx(20))
    assert hz_stats([1.0]) is None


def test_echo_yaml_is_valid_and_summarises_long_arrays() -> None:
    import numpy as np

    msg = {"kind": "State", "time": 0.5, "names": ["a", "b: c", "true"], "q": np.arange(30.0),
           "pos": np.zeros((3, 3)), "contacts": [{"a": "world", "b": "Foot", "force": 1.5}], "empty": {},
           "flags": {"x": True, "y": None}}
    text = "\n".join(to_yaml(msg))
    back = yaml.safe_load(text)
    assert back["names"] == ["a", "b: c", "true"] and back["time"] == 0.5
    assert back["q"][:6] == [0, 1, 2, 3, 4, 5] and "# 30 values, min 0, max 29" in text
    assert back["pos"] == [[0, 0, 0]] * 3 and back["contacts"][0]["force"] == 1.5
    assert back["flags"] == {"x": True, "y": None} and back["empty"] == {}
    assert yaml.safe_load("\n".join(to_yaml(msg, full=True)))["q"] == list(range(30))


# -- 19.9: old run directories -----------------------------------------------------------------------------------
def test_old_run_dirs_are_cleaned_keeping_the_last_n_and_every_live_one(tmp_path: Path, monkeypatch) -> None:
    base = tmp_path / "runs"
    base.mkdir()
    dead = dead_pid()
    names = [f"20260101-{i:06d}-{dead}" for i in range(30)]
    for n in names:
        (base / n).mkdir()
    live = base / names[0]  # the oldest, but its supervisor (this process) still runs
    (live / "graph.json").write_text(json.dumps({"supervisor_pid": os.getpid()}))
    (base / "mine").mkdir()  # not a name gambol gives: never touched
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    monkeypatch.setattr(rundirs, "default_run_base", lambda: base)
    from gambol import supervisor

    monkeypatch.setattr(supervisor, "default_run_base", lambda: base)
    new = supervisor.make_run_dir(None)
    left = sorted(p.name for p in base.iterdir() if p.is_dir() and not p.is_symlink())
    kept_default = [n for n in left if n.count("-") == 2]
    assert live.name in left and "mine" in left and new.name in left
    assert len(kept_default) == rundirs.KEEP_RUN_DIRS + 1  # the last 20 (the new one included) + the live one
    assert names[-(rundirs.KEEP_RUN_DIRS - 1):] == [n for n in kept_default if n not in (live.name, new.name)]
    assert (base / "latest").resolve() == new.resolve()


# -- 19.3: progress of the C++ build -----------------------------------------------------------------------------
def test_the_cpp_build_streams_its_output_lines_as_they_come() -> None:
    """cpp/tools/build.py hands every cmake line to `progress` while it runs (the first build is minutes of
    compiling that pytest showed nothing of), keeps the tail for a failure and still enforces its timeout."""
    import cpp_support
    from cpp_support import _build_progress, build_helper

    build = build_helper()
    seen: list[str] = []
    build._run([sys.executable, "-c", "print('[1/2] Building CXX object a.o', flush=True); print('done')"], 60,
               progress=seen.append)
    assert seen == ["[1/2] Building CXX object a.o", "done"]
    with pytest.raises(build.BuildError, match=r"failed \(exit 3\):\nboom"):
        build._run([sys.executable, "-c", "print('boom'); raise SystemExit(3)"], 60)
    with pytest.raises(build.BuildError, match="no result in"):
        build._run([sys.executable, "-c", "import time; time.sleep(30)"], 0.5)
    shown: list[str] = []
    old = cpp_support.progress
    cpp_support.progress = shown.append
    try:
        for line in ("[3/10] Building CXX object CMakeFiles/x.dir/a.cpp.o", "ninja: no work to do.",
                     "-- Detecting CXX compiler ABI info", "[10/10] Linking CXX executable bin/gambol_hold"):
            _build_progress(line)
    finally:
        cpp_support.progress = old
    assert shown == ["C++ build: [3/10] Building CXX object CMakeFiles/x.dir/a.cpp.o",
                     "C++ build: [10/10] Linking CXX executable bin/gambol_hold"]


def test_node_processes_get_minus_p_and_only_the_folder_of_a_foreign_node_module(tmp_path: Path,
                                                                                  monkeypatch) -> None:
    from gambol.supervisor import safe_path_argv

    env: dict[str, str] = {}
    assert safe_path_argv([sys.executable, "-m", "gambol.runner", "gambol.nodes.sim"], env) == [
        sys.executable, "-P", "-m", "gambol.runner", "gambol.nodes.sim"]
    assert "PYTHONPATH" not in env
    assert safe_path_argv(["/opt/bin/gambol_balance", "-m", "x"], env) == ["/opt/bin/gambol_balance", "-m", "x"]
    # a node module the launch file named from the user's own folder (validation imported it from there)
    (tmp_path / "mynodes").mkdir()
    (tmp_path / "mynodes" / "__init__.py").write_text("")
    (tmp_path / "mynodes" / "poker.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import mynodes.poker  # noqa: F401

    env = {"PYTHONPATH": "/elsewhere"}
    argv = safe_path_argv([sys.executable, "-m", "gambol.runner", "mynodes.poker:Poker"], env)
    assert argv[1] == "-P" and env["PYTHONPATH"] == f"{tmp_path}{os.pathsep}/elsewhere"
