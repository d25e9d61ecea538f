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


def test_realtime_input_node_stops_receiving_states_after_the_first(tmp_path: Path) -> None:
    """Issue 20: in realtime the input node needs the first State only; the rest (500 a second here) would wake
    its 1 kHz loop and be decoded for nothing. It unsubscribes: of the sim's States it receives a handful."""
    import json

    from gambol import launchfile, supervisor

    launch = tmp_path / "rt_input.yaml"
    launch.write_text("name: rt_input\nnodes:\n"
                      "  - id: sim\n    node: sim\n"
                      "    params: {scene: flat, initial_pose: Stand, control_rate: 500, physics_rate: 1000}\n"
                      "  - id: input\n    node: input\n    params: {backends: [sdl], window: never}\n")
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    rc, rep = supervisor.run_graph(launchfile.load(launch), run_dir, headless=True, duration=2.0, quiet=True,
                                   echo_logs=False)
    assert rc == 0, rep["nodes"]
    sim = json.loads((run_dir / "stats" / "sim.json").read_text())["topics"]["state"]["published"]
    got = json.loads((run_dir / "stats" / "input.json").read_text())["topics"]["state"]["received"]
    assert sim >= 500 and 1 <= got <= 0.1 * sim, (got, sim)
    assert rep["node_reports"]["input"].get("state_unsubscribed") is True
