"""Build the C++ side of gambol (cmake configure once, then an incremental build) and find its binaries.

Used by the pytest interop tests and usable by anything that needs the C++ nodes::

    from importlib.util import spec_from_file_location, module_from_spec   # or run this file
    bin_dir = build.ensure_built()        # cpp/build/bin, up to date with the sources

``python3 cpp/tools/build.py`` does the same from a shell and prints the bin directory. Concurrent
callers (several test sessions) are serialised by a lock file in the build directory.
"""

from __future__ import annotations

import fcntl
import os
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

CPP_DIR = Path(__file__).resolve().parents[1]
BUILD_DIR = CPP_DIR / "build"


class BuildError(RuntimeError):
    """cmake or the compiler failed; the message ends with the tail of their output."""


def missing_tools() -> str | None:
    """Why the C++ side cannot be built here (None: cmake and a C++ compiler are present)."""
    if shutil.which("cmake") is None:
        return "cmake is not installed (apt-get install cmake)"
    if not any(shutil.which(c) for c in ("c++", "g++", "clang++")):
        return "no C++ compiler (apt-get install g++)"
    return None


def _run(cmd: list[str], timeout: float, progress: Callable[[str], None] | None = None) -> None:
    """Run cmake; `progress` gets each output line as it comes (a first build takes minutes)."""
    lines: list[str] = []
    deadline = time.monotonic() + timeout
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    timer = threading.Timer(timeout, proc.kill)  # readline below blocks: the timer enforces the limit
    timer.start()
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line.rstrip())
            del lines[:-40]
            if progress is not None:
                progress(line.rstrip())
        proc.wait()
    finally:
        timer.cancel()
    if time.monotonic() >= deadline and proc.returncode != 0:
        raise BuildError(f"{' '.join(cmd)}: no result in {timeout:.0f} s")
    if proc.returncode != 0:
        raise BuildError(f"{' '.join(cmd)} failed (exit {proc.returncode}):\n" + "\n".join(lines))


def ensure_built(build_dir: Path = BUILD_DIR, jobs: int = 2, timeout: float = 900.0,
                 progress: Callable[[str], None] | None = None) -> Path:
    """Configure (if needed) and build; return the directory holding the executables. `progress`, if
    given, receives cmake's output line by line (the first build is minutes of compiling)."""
    why = missing_tools()
    if why:
        raise BuildError(why)
    build_dir.mkdir(parents=True, exist_ok=True)
    with open(build_dir / ".gambol-build.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        if not (build_dir / "CMakeCache.txt").exists():
            cmd = ["cmake", "-S", str(CPP_DIR), "-B", str(build_dir), "-DCMAKE_BUILD_TYPE=Release",
                   f"-DGAMBOL_PYTHON={sys.executable}"]
            if shutil.which("ninja"):
                cmd += ["-G", "Ninja"]
            _run(cmd, timeout, progress)
        # Incremental: a no-op when nothing changed, a rebuild of what did (sources, schema, generator).
        _run(["cmake", "--build", str(build_dir), "-j", str(jobs)], timeout, progress)
    return build_dir / "bin"


def binary(name: str, build_dir: Path = BUILD_DIR) -> Path:
    """Path of a built executable, e.g. binary('gambol_hold'); raises if it is not there."""
    p = build_dir / "bin" / name
    if not (p.is_file() and os.access(p, os.X_OK)):
        raise FileNotFoundError(f"{p} not built (run: python3 {Path(__file__)} )")
    return p


if __name__ == "__main__":
    try:
        print(ensure_built(progress=lambda line: print(line, file=sys.stderr, flush=True)))
    except BuildError as exc:
        print(exc, file=sys.stderr)
        sys.exit(1)
