"""The lockstep tick trace (GAMBOL_TRACE_DIR) and its analysis: stages line up across processes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from gambol.benches.trace_ticks import analyse


def _write(d: Path, node: str, marks: list[tuple[str, int]]) -> None:
    (d / f"{node}.trace.json").write_text(json.dumps(marks))


def test_stages_are_the_differences_between_the_marks(tmp_path: Path) -> None:
    us = 1000  # marks are in ns
    sim, hold = [], []
    for k in range(5):
        t = k * 1000 * us
        sim += [("s_state0", t), ("s_sent", t + 100 * us), ("s_acked", t + 400 * us), ("s_applied", t + 430 * us)]
        hold += [("c_ready", t + 150 * us), ("c_done", t + 250 * us), ("c_acked", t + 260 * us)]
    _write(tmp_path, "sim", sim)
    _write(tmp_path, "hold", hold)
    out = analyse(tmp_path, skip=0)
    assert out["participants"] == ["hold"] and out["ticks"] == 4  # the last tick has no next state
    s = out["stages"]
    assert s["build_send"]["mean_us"] == 100.0 and s["to_hold"]["mean_us"] == 50.0
    assert s["hold_step"]["mean_us"] == 100.0 and s["hold_ack"]["mean_us"] == 10.0
    assert s["back_from_hold"]["mean_us"] == 140.0 and s["apply"]["mean_us"] == 30.0
    assert s["physics"]["mean_us"] == 570.0 and s["total"]["mean_us"] == 1000.0
    assert out["rtf_from_mean_tick"] == 10.0  # 1 ms a 10 ms tick


def test_a_late_stamp_on_a_loaded_machine_does_not_lose_the_tick(tmp_path: Path) -> None:
    # a process preempted between sending and stamping: the sim's s_sent after the answer was ready (tick 2),
    # the participant's c_acked after the sim had the ack (tick 3); both ticks still count
    us = 1000
    sim, hold = [], []
    for k in range(6):
        t = k * 1000 * us
        sim += [("s_state0", t), ("s_sent", t + (160 if k == 2 else 100) * us), ("s_acked", t + 400 * us),
                ("s_applied", t + 430 * us)]
        hold += [("c_ready", t + 150 * us), ("c_done", t + 250 * us), ("c_acked", t + (420 if k == 3 else 260) * us)]
    _write(tmp_path, "sim", sim)
    _write(tmp_path, "hold", hold)
    out = analyse(tmp_path, skip=0)
    assert out["ticks"] == 5
    assert out["stages"]["to_hold"]["mean_us"] == (4 * 50 - 10) / 5  # the late one shows as a negative hop


def test_a_missing_sim_trace_says_how_to_make_one(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="GAMBOL_TRACE_DIR"):
        analyse(tmp_path)


def test_a_traced_graph_run_gives_every_stage(launch, short_tmp: Path) -> None:
    trace_dir = short_tmp / "trace"
    run = launch("hold", "--headless", "--lockstep", "--duration", "3", env={"GAMBOL_TRACE_DIR": str(trace_dir)})
    assert run.wait(120) == 0, run.output()
    out = analyse(trace_dir, skip=10)
    assert out["participants"] == ["hold"] and out["ticks"] >= 250
    for stage in ("build_send", "to_hold", "hold_step", "hold_ack", "back_from_hold", "apply", "physics"):
        assert out["stages"][stage]["p50_us"] > 0.0, stage
