"""launch/skis.yaml (paper figure 4): the same forward torso push with normal feet and with ski feet. The normal
feet fall to it; on skis the character stands, the sequence restores the normal feet and it still stands."""

from __future__ import annotations


def skis_run(launch, skis: bool) -> dict:
    run = launch("skis", "--headless", "--lockstep", "--set", f"sequencer.flags={{skis: {str(skis).lower()}}}")
    assert run.wait(90) == 0, run.output()
    return run.report()


def test_skis_survive_a_push_the_normal_feet_fall_to(launch):
    skis, feet = skis_run(launch, True), skis_run(launch, False)
    for r in (skis, feet):
        pushes = [e for e in r["events"] if e["kind"] == "physics" and e.get("op") == "push"]
        assert [(p["body"], p["force"], p["t"]) for p in pushes] == [("Torso", [250.0, 0.0, 0.0], 2.0)]
    standing = skis["measurements"]["standing_height"]
    geometry = [(e["t"], e.get("variant"), e.get("phase")) for e in skis["events"]
                if e["kind"] == "physics" and e.get("op") == "geometry"]
    assert [(v, p) for _t, v, p in geometry] == [("ski", None), ("ski", "done"), ("normal", None), ("normal", "done")]
    assert geometry[0][0] < 2.0 < geometry[2][0]           # skis on before the push, normal feet after it
    visits = {v["state"]: v for v in skis["node_reports"]["sequencer"]["visits"]}
    print(f"\nskis: 250 N x 0.2 s: on skis the root stays >= {visits['OnSkis']['root_min_frac']:.1%}, after the feet "
          f"are restored >= {visits['Standing']['root_min_frac']:.1%}; normal feet: "
          f"{feet['node_reports']['sequencer']['root_min_frac']:.1%} (fell)")
    assert not [e for e in skis["events"] if e["kind"] == "fall"]
    assert visits["OnSkis"]["root_min_frac"] >= 0.8
    assert visits["Standing"]["duration"] >= 0.4 and visits["Standing"]["root_min_frac"] >= 0.9
    assert skis["bodies"]["Pelvis"][2] >= 0.9 * standing
    assert "geometry" not in [e.get("op") for e in feet["events"] if e["kind"] == "physics"]
    assert [e for e in feet["events"] if e["kind"] == "fall"]
    assert feet["bodies"]["Pelvis"][2] < 0.6 * standing
