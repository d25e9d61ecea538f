"""`gambol bench input` end to end, short: every press is matched to the State that carries its target,
and the stages are in causal order."""

from __future__ import annotations

import math


def test_input_latency_bench_matches_every_press(monkeypatch):
    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    from gambol.benches import input as bench

    res = bench.measure(500.0, presses=30)
    assert res["presses"] == 30 and res["matched"] == 30, res
    lat = res["latency_ms"]
    assert lat["n"] == 30 and 0.0 < lat["p50"] <= lat["p99"] <= lat["max"] and math.isfinite(lat["max"])
    sdl = res["stages_ms"]["sdl"]
    # pad -> action out of poll happens before pad -> state with the new target
    assert 0.0 <= sdl["p50"] < lat["p50"] and sdl["max"] < lat["max"] + 1e-9


def test_match_pairs_each_press_with_the_first_state_on_its_pose():
    from gambol.benches.input import match

    pose_q = {"Punch": 1.5, "Kick": 0.2}
    presses = [("Punch", 10.0, 10.0005, 10.0006), ("Kick", 10.1, 10.1004, 10.1005)]
    target_rx = [("Punch", 10.0011), ("Kick", 10.1012)]
    changes = [(9.0, 0.07, 0.0, 0), (10.0031, 1.5, 1.0, 100), (10.1029, 0.2, 1.1, 110), (10.2, 0.07, 1.2, 120)]
    out = match(presses, target_rx, changes, pose_q)
    assert out["matched"] == 2 and out["unmatched"] == 0
    assert [round(x * 1e4) for x in out["total_s"]] == [31, 29]
    assert [round(x * 1e4) for x in out["director_s"]] == [11, 12]
    # a press whose pose never shows up is counted, not matched to a later state
    out = match(presses + [("Punch", 10.3, 10.3, 10.3)], target_rx, changes, pose_q)
    assert out["matched"] == 2 and out["unmatched"] == 1
