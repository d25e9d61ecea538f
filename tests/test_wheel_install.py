"""What a user gets from `pip install gambol`: a wheel, not the editable install every other test runs.

From a copy of the checkout (pip builds in the tree it is given: build/, *.egg-info and .so files must not land
in the checkout) one wheel is built with no build isolation (the test env's setuptools, numpy and mujoco headers)
and installed with --no-deps into a fresh venv that sees the test env's packages (numpy, mujoco, zmq) but not its
editable gambol. Then, from a folder unrelated to the checkout, as a user would: the compiled modules import from
the venv, a shipped lockstep demo runs and gives the editable install's state hash, a C++ demo says in one line
that it needs the C++ build, and no installed file points into the checkout. The wheel holds every file the
package reads at run time (launch files, assets, sequences, params schemas, studio web files, examples, message
definitions and vectors) and nothing at the top level of site-packages but `gambol`; the build prints no
setuptools warning. The sdist (PEP 517, the same backend) carries what the wheel does plus the C sources, the
docs, the C++ nodes and the whole test suite.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import sysconfig
import tarfile
import tomllib
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
WAIT = 300  # s, for each build/run step on a loaded 2-core machine (the usual figures: 10-40 s)
IGNORE = shutil.ignore_patterns("__pycache__", "*.pyc", "*.so", "*.egg-info", "build", ".venv*")
# files the package reads at run time, by suffix (the check that each source folder's are all in the wheel)
RUNTIME_SUFFIXES = {".py", ".yaml", ".xml", ".json", ".msgpack", ".html", ".css", ".js"}
EXTENSIONS = ("gambol/sim/_statepack", "gambol/sim/_simtick", "gambol/_msgcheck")
# setuptools' warnings (a deprecated option; a data folder that is not a package): none may be printed
# (pip shows them as "FILE:LINE: BuildBackendWarning: ...", the build package as "WARNING ...")
BUILD_WARNING = re.compile(r"^\s*WARNING\b.*|\b[A-Z]\w*Warning: .*|.*\bis deprecated\b.*", re.MULTILINE)


def _run(argv: list[str], cwd: Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    """Run to the end; on a hang, end the whole process group (a graph's nodes too) and fail."""
    p = subprocess.Popen(argv, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    try:
        out, err = p.communicate(timeout=WAIT)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate()
        pytest.fail(f"{' '.join(argv)} did not end in {WAIT} s")
    return subprocess.CompletedProcess(argv, p.returncode, out, err)


def _package_dirs() -> dict[str, str]:
    """Source folder -> its folder in the wheel (pyproject.toml's package-dir: nodes/ -> gambol/nodes/, ...)."""
    cfg = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    return {src: pkg.replace(".", "/") for pkg, src in cfg["package-dir"].items()}


def _has_compiler() -> bool:
    cc = (sysconfig.get_config_var("CC") or "").split()
    return bool(cc) and shutil.which(cc[0]) is not None


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> dict:
    base = tmp_path_factory.mktemp("wheel")
    src = base / "src"
    src.mkdir()
    for name in ("pyproject.toml", "setup.py", "MANIFEST.in", "README.md"):
        if (ROOT / name).exists():
            shutil.copy2(ROOT / name, src / name)
    for d in [*_package_dirs(), "docs", "cpp", "tests"]:
        shutil.copytree(ROOT / d, src / d, ignore=IGNORE)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "GAMBOL_PROJECT")}
    try:
        import setuptools.command.bdist_wheel  # noqa: F401 - built into setuptools >= 70.1
    except ImportError:
        pytest.fail("building a wheel with no build isolation needs setuptools >= 70.1 (the test extra: "
                    "pip install -e '.[test]')")
    out = base / "dist"
    b = _run([sys.executable, "-m", "pip", "wheel", "-v", "--no-deps", "--no-build-isolation", "--no-index",
              "-w", str(out), str(src)], base, env)
    assert b.returncode == 0, f"pip wheel failed:\n{b.stdout[-3000:]}\n{b.stderr[-3000:]}"
    (whl,) = out.glob("gambol-*.whl")
    # the sdist through the same PEP 517 backend, no isolation (no `build` package needed)
    s = _run([sys.executable, "-c", "import sys, setuptools.build_meta as m; print(m.build_sdist(sys.argv[1]))",
              str(base / "sdist")], src, env)
    assert s.returncode == 0, f"build_sdist failed:\n{s.stderr[-3000:]}"
    (sdist,) = (base / "sdist").glob("gambol-*.tar.gz")
    venv = base / "venv"
    v = _run([sys.executable, "-m", "venv", "--without-pip", "--system-site-packages", str(venv)], base, env)
    assert v.returncode == 0, v.stderr
    vpy = venv / "bin" / "python"
    i = _run([sys.executable, "-m", "pip", "--python", str(vpy), "install", "--no-deps", "--no-index", str(whl)],
             base, env)
    assert i.returncode == 0, f"pip install failed:\n{i.stdout[-2000:]}\n{i.stderr[-2000:]}"
    site = Path(_run([str(vpy), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], base,
                     env).stdout.strip())
    # A venv made from a venv sees the base interpreter's packages, not the outer venv's: the test env's site
    # folders as plain path lines, after the venv's own (its .pth files, the editable gambol's finder among them,
    # are not run: the wheel's gambol is the only one)
    here = {sysconfig.get_paths()[k] for k in ("purelib", "platlib")}
    (site / "zz_test_env.pth").write_text("".join(f"{p}\n" for p in sorted(here)))
    elsewhere = base / "elsewhere"
    elsewhere.mkdir()
    return {"whl": whl, "sdist": sdist, "log": b.stdout + b.stderr + s.stderr, "venv": venv, "site": site,
            "elsewhere": elsewhere, "env": env}


def test_the_build_prints_no_setuptools_warning(built) -> None:
    said = sorted({m.group(0).strip() for m in BUILD_WARNING.finditer(built["log"])})
    assert not said, f"the wheel/sdist build warns: {said}"


def test_the_wheel_holds_every_runtime_file_and_only_gambol(built) -> None:
    names = set(zipfile.ZipFile(built["whl"]).namelist())
    tops = {n.split("/")[0] for n in names}
    others = sorted(t for t in tops if t != "gambol" and not re.fullmatch(r"gambol-[^/]+\.dist-info", t))
    assert not others, f"top-level entries in site-packages besides gambol: {others}"
    expected = set()
    for src, pkg in _package_dirs().items():
        for p in (ROOT / src).rglob("*"):
            rel = p.relative_to(ROOT / src)
            if p.is_file() and p.suffix in RUNTIME_SUFFIXES and not {"__pycache__", "build"} & set(rel.parts):
                expected.add(f"{pkg}/{rel.as_posix()}")
    missing = sorted(expected - names)
    assert not missing, f"files the package reads at run time are not in the wheel: {missing}"
    for must in ("gambol/launch/nod.yaml", "gambol/launch/params/stepping.yaml", "gambol/messages/schema.yaml",
                 "gambol/studio/static/index.html", "gambol/examples/nod.params.yaml",
                 "gambol/reactive/balance.params.yaml", "gambol/assets/sequences/moves.yaml"):
        assert must in names, must
    if _has_compiler():
        for ext in EXTENSIONS:
            assert any(n.startswith(ext + ".") and n.endswith(".so") for n in names), f"{ext} was not compiled"
    meta = zipfile.ZipFile(built["whl"]).read(next(n for n in names if n.endswith(".dist-info/METADATA")))
    assert "License: Apache-2.0" in meta.decode(), "the license (setup.py) is not in the wheel's metadata"
    extra = sorted(n for n in names if n.startswith("gambol/") and n not in expected and not n.endswith(".so"))
    assert not extra, f"files in the wheel that are not the package's: {extra}"


def test_the_sdist_carries_the_c_sources_docs_cpp_and_tests(built) -> None:
    with tarfile.open(built["sdist"]) as tf:
        names = {n.split("/", 1)[1] for n in tf.getnames() if "/" in n}
    for must in ("gambol/_msgcheck.c", "gambol/sim/_simtick.c", "gambol/sim/_statepack.c", "setup.py",
                 "launch/nod.yaml", "messages/vectors/ack.msgpack", "docs/cpp.md",
                 "cpp/CMakeLists.txt", "cpp/nodes/nod/nod.cpp", "cpp/tools/build.py", "tests/conftest.py",
                 "tests/cpp_support.py", "tests/test_wheel_install.py"):
        assert must in names, f"the sdist lacks {must}"
    junk = sorted(n for n in names if n.endswith((".so", ".pyc")) or n.startswith("cpp/build/"))
    assert not junk, f"build products in the sdist: {junk}"


def test_installed_gambol_runs_a_lockstep_demo_away_from_the_checkout(built, tmp_path) -> None:
    vpy, env, here = built["venv"] / "bin" / "python", built["env"], built["elsewhere"]
    mods = _run([str(vpy), "-c", "import gambol, gambol.sim._simtick, gambol.sim._statepack, gambol._msgcheck, "
                 "gambol.launch; print(gambol.__file__); print(gambol.launch.__file__)"], here, env)
    assert mods.returncode == 0, mods.stderr
    for f in mods.stdout.split():
        assert Path(f).is_relative_to(built["venv"]), f"imported from outside the venv: {f}"
    # no installed text file names the checkout
    pointing = [str(p) for p in (built["site"] / "gambol").rglob("*") if p.is_file() and p.suffix != ".so"
                and "__pycache__" not in p.parts and str(ROOT) in p.read_text(errors="replace")]
    assert not pointing, f"installed files that point into the checkout: {pointing}"
    argv = ["launch", "nod", "--headless", "--lockstep", "--duration", "0.5", "--quiet"]
    run = _run([str(built["venv"] / "bin" / "gambol"), *argv, "--report", str(tmp_path / "wheel.json")], here, env)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "Traceback" not in run.stderr, run.stderr
    ref = _run([sys.executable, "-m", "gambol.cli", *argv, "--report", str(tmp_path / "editable.json")], tmp_path,
               env)
    assert ref.returncode == 0, ref.stderr[-3000:]
    hashes = [json.loads((tmp_path / f"{k}.json").read_text())["measurements"]["state_hash"]
              for k in ("wheel", "editable")]
    assert hashes[0] == hashes[1], "the wheel's run differs from the editable install's"
    # a C++ demo without the C++ build: one line saying so, exit code 2, no traceback
    cpp = _run([str(built["venv"] / "bin" / "gambol"), "launch", "nod_cpp", "--headless", "--lockstep",
                "--duration", "0.5"], here, env)
    assert cpp.returncode == 2, cpp.stderr
    lines = cpp.stderr.strip().splitlines()
    assert len(lines) == 1 and "not found" in lines[0] and "build" in lines[0], cpp.stderr
