"""Shared fixtures: run gambol graphs as real processes and always clean them up."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# Headless by default, so the README's bare `python -m pytest -q` works with no display (a value the user
# exported wins): offscreen rendering through EGL, SDL with no window and no sound.
for _k, _v in (("MUJOCO_GL", "egl"), ("SDL_VIDEODRIVER", "dummy"), ("SDL_AUDIODRIVER", "dummy")):
    os.environ.setdefault(_k, _v)


def pytest_configure(config: pytest.Config) -> None:
    """Long silent steps inside tests (the C++ build on first use: minutes) print their progress on the
    terminal, past pytest's output capture."""
    import cpp_support

    def show(line: str) -> None:
        reporter = config.pluginmanager.get_plugin("terminalreporter")
        capture = config.pluginmanager.get_plugin("capturemanager")
        if reporter is None:
            return
        if capture is not None:
            with capture.global_and_fixture_disabled():
                reporter.write_line(line)
        else:
            reporter.write_line(line)

    cpp_support.progress = show
    config.addinivalue_line("markers", "newcomer: the scripted newcomer test (a clone, a fresh venv, the README's "
                            "first command; minutes, network for pip). Deselect locally with -m 'not newcomer'")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except OSError:
        return False
    try:  # a zombie is dead for our purposes
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except OSError:
        return False


def graph_pids(run_dir: Path) -> list[int]:
    p = run_dir / "graph.json"
    if not p.exists():
        return []
    try:
        g = json.loads(p.read_text())
    except json.JSONDecodeError:
        return []
    return [n["pid"] for n in g["nodes"].values() if n.get("pid")]


class Launched:
    """A `gambol launch` subprocess with its run dir; `.stop()` ends it and every node it started."""

    def __init__(self, args: list[str], run_dir: Path, env: dict[str, str] | None = None) -> None:
        self.run_dir = run_dir
        self.report_path = run_dir.parent / f"{run_dir.name}-report.json"
        cmd = [sys.executable, "-m", "gambol.cli", "launch", *args, "--run-dir", str(run_dir),
               "--report", str(self.report_path)]
        self.seen_pids: set[int] = set()
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                                     env={**os.environ, **(env or {})}, cwd=ROOT)

    def wait_graph(self, timeout: float = 60.0, predicate=None) -> dict:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            p = self.run_dir / "graph.json"
            if p.exists():
                try:
                    g = json.loads(p.read_text())
                except json.JSONDecodeError:
                    g = None
                if g is not None:
                    self.seen_pids.update(n["pid"] for n in g["nodes"].values() if n.get("pid"))
                    if predicate is None or predicate(g):
                        return g
            if self.proc.poll() is not None:
                raise AssertionError(f"launch ended early (rc {self.proc.returncode}):\n{self.output()}")
            time.sleep(0.05)  # polling a file the supervisor writes; not synchronising processes
        raise AssertionError(f"graph condition not met in {timeout} s:\n{self.output(tail=True)}")

    def wait(self, timeout: float = 120.0) -> int:
        try:
            return self.proc.wait(timeout)
        except subprocess.TimeoutExpired:
            self.stop()
            raise AssertionError("launch did not end in time") from None

    def output(self, tail: bool = False) -> str:
        if self.proc.poll() is None:
            return "(still running)"
        out = self.proc.stdout.read() if self.proc.stdout else ""
        self._out = getattr(self, "_out", "") + out
        return self._out[-6000:] if tail else self._out

    def report(self) -> dict:
        return json.loads(self.report_path.read_text())

    def stop(self) -> None:
        self.seen_pids.update(graph_pids(self.run_dir))
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        for pid in self.seen_pids:
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)

    def leftover(self) -> list[int]:
        self.seen_pids.update(graph_pids(self.run_dir))
        return [p for p in self.seen_pids if _alive(p)]

    @contextlib.contextmanager
    def sim_messages(self, graph: dict, *topics: str, before: str = "the kill") -> Iterator[Iterator[list[bytes]]]:
        """A SUB socket on the sim's ``topics`` of this running graph (``graph``: from wait_graph): yields an
        iterator of [topic, payload] that fails the test if the graph ends while it waits (``before``: what it
        ended before, for the message); the socket is closed when the with block ends."""
        import zmq

        ctx = zmq.Context()
        try:
            sub = ctx.socket(zmq.SUB)
            sub.setsockopt(zmq.LINGER, 0)
            for topic in topics:
                sub.connect(graph["nodes"]["sim"]["publishes"][topic])
            for topic in topics:
                sub.setsockopt(zmq.SUBSCRIBE, topic.encode())

            def messages() -> Iterator[list[bytes]]:
                while True:
                    while not sub.poll(100):
                        assert self.proc.poll() is None, f"the graph ended before {before}:\n{self.output(tail=True)}"
                    yield sub.recv_multipart()

            yield messages()
        finally:
            ctx.destroy(linger=0)


@pytest.fixture
def launch(tmp_path_factory) -> Iterator:
    started: list[Launched] = []
    base = Path(tempfile_short())

    def _launch(*args: str, env: dict[str, str] | None = None) -> Launched:
        run_dir = base / f"r{len(started)}"
        launched = Launched(list(args), run_dir, env)
        started.append(launched)
        return launched

    yield _launch
    for launched in started:
        launched.stop()


def tempfile_short() -> str:
    """ipc:// paths must stay short (108 bytes): pytest's tmp dirs can be too long."""
    import tempfile

    return tempfile.mkdtemp(prefix="gbt", dir="/tmp")


@pytest.fixture
def short_tmp() -> Iterator[Path]:
    """A short temporary directory (ipc:// socket paths must fit in 108 bytes), with stats/."""
    import shutil

    d = Path(tempfile_short())
    (d / "stats").mkdir()
    yield d
    shutil.rmtree(d, ignore_errors=True)
