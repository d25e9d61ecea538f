"""launch/block.yaml (paper figure 3): a ball thrown at the chest, the hands raised to block. With the root-force cut
the root stays above 80 % of standing height through the impact and 2 s after; without it the same throw knocks the
character over."""

from __future__ import annotations


def block_run(launch, cut: bool) -> dict:
    run = launch("block", "--headless", "--lockstep", "--set", f"sequencer.flags={{cut_forces: {str(cut).lower()}}}")
    assert run.wait(90) == 0, run.output()
    return run.report()


def visit(report: dict, state: str) -> dict:
    return next(v for v in report["node_reports"]["sequencer"]["visits"] if v["state"] == state)


def ball_hits(report: dict) -> set[str]:
    return {e["b"] if e["a"] == "Ball" else e["a"] for e in report["events"]
            if e["kind"] == "contact_begin" and "Ball" in (e["a"], e["b"]) and "Pedestal" not in (e["a"], e["b"])}


def test_block_with_and_without_the_root_force_cut(launch):
    cut, plain = block_run(launch, True), block_run(launch, False)
    for r in (cut, plain):
        pushes = [e for e in r["events"] if e["kind"] == "physics" and e.get("op") == "push"]
        assert [(p["body"], p["force"], p["t"]) for p in pushes] == [("Ball", [-640.0, 0.0, 167.0], 1.0)]
        block = visit(r, "Block")
        assert block["t"] < 1.1 and visit(r, "Impact")["t"] > block["t"] + 0.15   # hands go up before the hit
        assert block["key"]["right_shoulder_y"]["error_deg"] < 10 and block["key"]["left_shoulder_y"]["error_deg"] < 10
        assert {"LeftForearm", "RightForearm"} <= ball_hits(r)                       # the forearms take the ball
    standing = cut["measurements"]["standing_height"]
    impact, after = visit(cut, "Impact"), visit(cut, "Recover")
    phases = [e.get("phase") for e in cut["events"] if e["kind"] == "physics" and e.get("op") == "cut_forces"]
    print(f"\nblock: with the cut the root stays >= {impact['root_min_frac']:.1%} of standing for "
          f"{impact['duration']:.2f} s after the impact; without it the root drops to "
          f"{visit(plain, 'Impact')['root_min_frac']:.1%}")
    assert phases[:3] == ["armed", "triggered", "ended"]
    assert impact["duration"] >= 2.0 - 1e-6 and impact["root_min_frac"] >= 0.8 and after["root_min_frac"] >= 0.8
    assert not [e for e in cut["events"] if e["kind"] == "fall"]
    assert cut["bodies"]["Pelvis"][2] >= 0.8 * standing
    # without the cut: no cut_forces at all, and the same throw knocks the character over
    assert not [e for e in plain["events"] if e["kind"] == "physics" and e.get("op") == "cut_forces"]
    falls = [e for e in plain["events"] if e["kind"] == "fall"]
    assert falls and falls[0]["t"] > visit(plain, "Impact")["t"]
    assert plain["bodies"]["Pelvis"][2] < 0.6 * standing
