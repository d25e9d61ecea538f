"""The input latency building block runs and measures the real path."""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")

BENCH = Path(__file__).resolve().parent.parent / "bench" / "input_device.py"


def test_bench_input_latency_small_run():
    spec = importlib.util.spec_from_file_location("bench_input_device", BENCH)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    result = mod.bench_input_latency(n=30)
    assert result["n"] == 30
    assert 0 < result["p50_ms"] <= result["p99_ms"] <= result["max_ms"]
    # SDL delivers a virtual button on the next event pump: one poll, never a second
    assert result["polls_per_press_max"] == 1
    assert result["idle_poll_us"] > 0
