"""The playground in autonomous mode runs its configured behaviour: the jump and the paper's dunk."""

from __future__ import annotations


def test_autonomous_play_jumps_dunks_scores_and_stands(launch) -> None:
    run = launch("play", "--headless", "--lockstep", "--duration", "10", "--set", "director.mode=autonomous")
    assert run.wait(180) == 0, run.output()
    rep = run.report()
    kinds = [e["kind"] for e in rep["events"] if e["kind"] in ("attach", "detach", "score")]
    assert kinds[:3] == ["attach", "detach", "score"], kinds
    assert not [e for e in rep["events"] if e["kind"] == "fall"]
    assert rep["bodies"]["Pelvis"][2] > 0.9 * rep["measurements"]["standing_height"]
    assert rep["nodes"]["fall"]["status"] == "stopped"  # the reactive node ran (off) alongside
