"""The C++ build, for tests: cpp/tools/build.py loaded once (it is not part of the installed package)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def build_helper():
    name = "gambol_cpp_build"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "cpp" / "tools" / "build.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


def built_bin_dir() -> Path:
    """cpp/build/bin, built (incrementally); skips the test when there is no C++ toolchain."""
    helper = build_helper()
    why = helper.missing_tools()
    if why:
        pytest.skip(f"C++ toolchain missing: {why}")
    return helper.ensure_built()
