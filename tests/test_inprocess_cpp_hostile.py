"""A user's C++ node loaded in process (gambol/inprocess_cpp.py, cpp/include/gambol/link.h) that misbehaves: it
throws what is not a std::exception, logs a NUL, holds the graph's one thread, or its twin is rebuilt while the
process that loaded it runs on (a batch worker). The node is built here as a user builds one (docs/cpp.md: outside
cpp/nodes, against the header-only runtime), once per module."""

from __future__ import annotations

import logging
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from gambol import inprocess

ROOT = Path(__file__).resolve().parents[1]

SOURCE = r"""
#include "gambol/reactive.hpp"
#include <chrono>
#include <thread>
namespace {
class Hostile : public gambol::ReactiveController {
 public:
  Hostile() : ReactiveController("a node that misbehaves on tick `after`", "hostile", {}, gambol::Policy::Latest) {
    param("mode", mode_, "none | throw_int | nul_log | block | configure_publish");
    param("after", after_, "the tick it misbehaves on");
    param("block_s", block_s_, "how long `block` holds the thread");
  }
 protected:
  void configure() override {
    if (mode_ == "configure_publish") {  // too early: a process has no XPUB yet
      gambol::msg::Event ev;
      ev.event = "early";
      ev.data = gambol::Value::object();
      publish("events", ev);
    }
    set_default_claims({"neck_x"});
  }
  std::optional<gambol::Targets> update(const gambol::StateView&) override {
    if (++n_ == after_) {
      if (mode_ == "throw_int") throw 42;
      if (mode_ == "nul_log") log_warning(std::string("before") + std::string(1, '\0') + "after");
      if (mode_ == "block") std::this_thread::sleep_for(std::chrono::duration<double>(block_s_));
    }
    gambol::Targets t;
    t.q.set("neck_x", 0.1);
    t.pose = "hold";
    return t;
  }
 private:
  std::string mode_ = "none";
  int after_ = 5;
  double block_s_ = 0.0;
  int n_ = 0;
};
}  // namespace
GAMBOL_NODE_MAIN(Hostile)
"""


@pytest.fixture(autouse=True)
def _env(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "egl")
    monkeypatch.delenv("GAMBOL_CPP_IN_PROCESS", raising=False)


@pytest.fixture(scope="module")
def node(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The executable and its twin (NAME and NAME.so), compiled from SOURCE."""
    cxx = shutil.which("g++") or shutil.which("c++")
    if cxx is None:
        pytest.skip("no C++ compiler (g++) to build the test node")
    from cpp_support import built_bin_dir

    built_bin_dir()  # the generated headers
    d = tmp_path_factory.mktemp("hostile")
    (d / "hostile.cpp").write_text(SOURCE)
    flags = ["-std=c++17", "-O1", "-fPIC", "-fvisibility=hidden", "-DMSGPACK_DEFAULT_API_VERSION=3",
             "-DMSGPACK_NO_BOOST", f"-I{ROOT / 'cpp' / 'include'}", f"-I{ROOT / 'cpp' / 'build' / 'generated'}"]
    subprocess.run([cxx, *flags, "-c", str(d / "hostile.cpp"), "-o", str(d / "hostile.o")], check=True, timeout=600)
    subprocess.run([cxx, str(d / "hostile.o"), "-o", str(d / "hostile"), "-lzmq"], check=True, timeout=600)
    subprocess.run([cxx, "-shared", str(d / "hostile.o"), "-o", str(d / "hostile.so"), "-lzmq"], check=True,
                   timeout=600)
    return d / "hostile"


def _launch(tmp_path: Path, exe: Path, **params) -> Path:
    p = ", ".join(f"{k}: {v}" for k, v in params.items())
    path = tmp_path / "hostile.yaml"
    path.write_text(f"""name: hostile
duration: 0.5
nodes:
  - id: sim
    node: sim
    params: {{scene: flat, initial_pose: Stand, seed: 0}}
  - id: hostile
    exec: {exe}
    params: {{{p}}}
""")
    return path


def test_a_non_std_exception_fails_the_node_not_the_whole_run(node: Path, tmp_path: Path) -> None:
    # in a child process: without the catch, `throw 42` would cross into the host and abort it (std::terminate)
    launch = _launch(tmp_path, node, mode="throw_int")
    code = ("import json, sys; from gambol import inprocess; r = inprocess.run(sys.argv[1]); "
            "print(json.dumps(r['nodes']['hostile']))")
    out = subprocess.run([sys.executable, "-c", code, str(launch)], capture_output=True, text=True, timeout=300,
                         cwd=tmp_path, env={**os.environ, "MUJOCO_GL": "egl"})
    assert out.returncode == 0, out.stderr[-2000:]
    assert "terminate called" not in out.stderr
    assert '"exit_code": 1' in out.stdout and "not a std::exception" in out.stdout, out.stdout


def test_a_publish_before_the_bus_is_up_is_refused_as_in_a_process(node: Path, tmp_path: Path) -> None:
    report = inprocess.run(_launch(tmp_path, node, mode="configure_publish"), run_dir=tmp_path / "run")
    assert report["in_process_linked"] == ["hostile"]
    hostile = report["nodes"]["hostile"]
    assert hostile["exit_code"] == 2 and "configure failed: publish('events') before the bus is up" in \
        hostile["error"], hostile


def test_a_nul_in_a_log_line_does_not_cut_it(node: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO)
    report = inprocess.run(_launch(tmp_path, node, mode="nul_log"), run_dir=tmp_path / "run")
    assert report["in_process_linked"] == ["hostile"]
    lines = [r.getMessage() for r in caplog.records if r.name == "hostile" and r.levelno == logging.WARNING]
    assert lines == ["before\\x00after"], lines


def test_a_node_holding_the_thread_is_named(node: Path, tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO)
    report = inprocess.run(_launch(tmp_path, node, mode="block", block_s=1.5), run_dir=tmp_path / "run")
    assert report["in_process_linked"] == ["hostile"] and report["exit_code"] == 0
    lines = [r.getMessage() for r in caplog.records if r.name == "hostile" and "held" in r.getMessage()]
    assert len(lines) == 1 and "node 'hostile' held the graph's one thread for 1." in lines[0], lines


def test_a_twin_rebuilt_after_this_process_loaded_it_is_loaded_anew(node: Path, tmp_path: Path,
                                                                    caplog: pytest.LogCaptureFixture) -> None:
    caplog.set_level(logging.INFO)
    d = tmp_path / "bin"
    d.mkdir()
    exe = d / "hostile"
    shutil.copy2(node, exe)
    shutil.copy2(node.with_suffix(".so"), d / "hostile.so")
    launch = _launch(tmp_path, exe)
    first = inprocess.run(launch, run_dir=tmp_path / "run1")
    assert first["in_process_linked"] == ["hostile"]
    # a rebuilt twin that differs (its start line), a new file in its place as the linker writes it: the loader
    # alone would hand the old library back to this process
    (d / "new.so").write_bytes(node.with_suffix(".so").read_bytes().replace(b"running (", b"RUNNING ("))
    os.replace(d / "new.so", d / "hostile.so")
    os.utime(exe)
    caplog.clear()
    second = inprocess.run(launch, run_dir=tmp_path / "run2")
    assert second["in_process_linked"] == ["hostile"], second.get("in_process_not_linked")
    starts = [r.getMessage() for r in caplog.records if r.name == "hostile" and "(active" in r.getMessage()]
    assert len(starts) == 1 and starts[0].startswith("RUNNING ("), starts
    assert second["measurements"]["state_hash"] == first["measurements"]["state_hash"]
