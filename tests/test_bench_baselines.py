"""Every `gambol bench` carries a same-run bare baseline and the ratio to it (issue 20), finite and positive.

Short runs; no timing assertions (the figures move with the machine's load): only that the baseline was
measured and the ratio is the figure over it.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import pytest


def _positive(x: object) -> bool:
    return isinstance(x, int | float) and math.isfinite(x) and x > 0


def _bench(name: str, timeout: float = 600) -> dict:
    out = subprocess.run([sys.executable, "-m", "gambol.cli", "bench", name, "--quick", "--json"],
                         capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, out.stderr[-2000:]
    return json.loads(out.stdout)


def test_interleave_alternates_blocks_and_ratio_refuses_bad_baselines() -> None:
    from gambol.benches._baseline import interleave, ratio

    order: list[str] = []
    got = interleave({"a": lambda: order.append("a") or 1, "b": lambda: order.append("b") or 2}, 3)
    assert order == ["a", "b"] * 3 and got == {"a": [1, 1, 1], "b": [2, 2, 2]}
    assert ratio(3.0, 2.0) == 1.5
    assert ratio(1.0, 0.0) is None and ratio(1.0, float("nan")) is None and ratio(None, 1.0) is None


def test_physics_meter_times_work_against_bare_mj_step_of_the_same_model() -> None:
    from gambol.benches._baseline import PhysicsMeter

    from gambol.sim.world import World

    world = World("flat", initial_pose="Stand")
    meter = PhysicsMeter(bare_sim_s=0.1)
    for _ in range(2):
        with meter.block(world):
            for _ in range(20):
                world.tick()
    rep = meter.report()
    assert rep["blocks"] == 2
    assert rep["sim_s"] == pytest.approx(2 * 20 * world.control_dt)
    assert rep["bare_sim_s"] == pytest.approx(0.2)
    assert _positive(rep["wall_per_sim_s"]) and _positive(rep["bare_wall_per_sim_s"]) and _positive(rep["ratio"])
    assert rep["ratio"] == pytest.approx(rep["wall_per_sim_s"] / rep["bare_wall_per_sim_s"], rel=1e-3)


def test_bare_pyzmq_round_trip_block() -> None:
    from gambol.benches._baseline import BarePyzmq

    with BarePyzmq() as z:
        us = z.block(200)
        assert len(us) == 200 and (us > 0).all()
        rep = z.report()
    assert rep["n"] == 200 and _positive(rep["p50"]) and rep["p50"] <= rep["p99"] <= rep["max"]


def test_bench_bus_has_its_bare_pyzmq_baseline() -> None:
    r = _bench("bus")
    assert _positive(r["bare_rtt_us"]["p50"]) and _positive(r["bare_rtt_us"]["p99"])
    assert r["ratio_p50"] == pytest.approx(r["rtt_us"]["p50"] / r["bare_rtt_us"]["p50"])
    assert _positive(r["ratio_p99"])


def test_bench_sim_has_bare_mj_step_bare_pyzmq_and_lockstep_ratios() -> None:
    r = _bench("sim")
    assert _positive(r["bare_step_us"]) and _positive(r["step_ratio"])
    assert r["bare_pyzmq_rtt_us"]["n"] >= 1000 and _positive(r["bare_pyzmq_rtt_us"]["p50"])
    for rate in (100, 500):
        bare, ratio = r[f"lockstep_{rate}hz_bare_rtf"], r[f"lockstep_{rate}hz_ratio"]
        assert _positive(bare) and _positive(ratio), (rate, bare, ratio)
        runs = r[f"lockstep_{rate}hz_ratio_runs"]
        assert len(runs) == len(r[f"lockstep_rtf_{rate}hz_runs"]) == len(r[f"lockstep_{rate}hz_bare_rtf_runs"])
        for rtf, b, q in zip(r[f"lockstep_rtf_{rate}hz_runs"], r[f"lockstep_{rate}hz_bare_rtf_runs"], runs,
                             strict=True):
            assert q == pytest.approx(rtf / b, rel=0.02)


def test_bench_push_has_wall_per_simulated_second_against_bare_physics() -> None:
    from gambol.benches import push
    from gambol.benches._baseline import PhysicsMeter

    # the JSON of the cheapest mode (PD alone: a full quick search in-process) ...
    r = push.run(quick=True, progress=False, modes=("off",))
    speed = r["speed"]["off"]
    assert speed["blocks"] > 0 and speed["sim_s"] > 0 and speed["bare_sim_s"] > 0
    for key in ("wall_per_sim_s", "bare_wall_per_sim_s", "ratio"):
        assert _positive(speed[key]), (key, speed)
    # ... and the python mode's meter on one trial (its whole search takes minutes on a loaded machine)
    meter = PhysicsMeter()
    push.survives(100.0, "+x", "python", meter=meter)
    rep = meter.report()
    assert rep["blocks"] == 1 and _positive(rep["ratio"]) and rep["sim_s"] > push.PUSH_T


def test_push_cpp_trial_is_metered_against_bare_physics() -> None:
    from gambol.benches import push
    from gambol.benches._baseline import PhysicsMeter

    if not push.cpp_available():
        pytest.skip("the C++ balance node is not built (cpp/build/bin/gambol_balance)")
    meter = PhysicsMeter()
    push.cpp_survives(50.0, "+x", meter=meter)
    rep = meter.report()
    assert rep["blocks"] == 1 and rep["sim_s"] == pytest.approx(push.PUSH_T + 3.0)
    assert _positive(rep["wall_per_sim_s"]) and _positive(rep["bare_wall_per_sim_s"]) and _positive(rep["ratio"])


def test_bench_input_has_the_bare_pad_path_interleaved(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from gambol.benches import input as bench

    r = bench.run(progress=False, presses=40, rates=(500.0,))
    bare = r["bare_latency_ms"]
    assert _positive(bare["p50"]) and bare["p50"] <= bare["p99"] <= bare["max"]
    assert r["runs"][0]["bare_latency_ms"]["n"] == 40   # every bare press came back
    assert _positive(r["ratio_p50"]) and _positive(r["ratio_p99"])
    assert r["ratio_p99"] == pytest.approx(r["latency_ms"]["p99"] / bare["p99"], rel=1e-2)
