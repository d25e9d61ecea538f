"""launch/moves.yaml (paper section 6): punch, kick, lean back, pick up the Box (attached to the hand) and hop, in
sequence, without falling, each move reaching its pose (key joints measured by the sequencer)."""

from __future__ import annotations


def flights(events: list[dict], feet: tuple[str, ...] = ("RightFoot", "LeftFoot")) -> list[float]:
    """Intervals (s) in which no foot touches the ground, from the sim's watched contact events."""
    down = dict.fromkeys(feet, True)
    out: list[float] = []
    lift = None
    for e in events:
        if e["kind"] not in ("contact_begin", "contact_end"):
            continue
        foot = next((b for b in (e.get("a"), e.get("b")) if b in down), None)
        if foot is None:
            continue
        down[foot] = e["kind"] == "contact_begin"
        if not any(down.values()) and lift is None:
            lift = e["t"]
        elif any(down.values()) and lift is not None:
            out.append(e["t"] - lift)
            lift = None
    return out


def test_moves_in_sequence(launch):
    # the feet's ground contacts are watched: the hop's flight is measured from them
    run = launch("moves", "--headless", "--lockstep",
                 "--set", 'sim.watch=[["RightFoot", "world"], ["LeftFoot", "world"]]')
    assert run.wait(150) == 0, run.output()
    report = run.report()
    seq = report["node_reports"]["sequencer"]
    visits = {(v["sequence"], v["state"]): v for v in seq["visits"]}
    order = [v["sequence"] for v in seq["visits"]]
    assert list(dict.fromkeys(order)) == ["punch", "kick", "lean_back", "pick_up", "hop"]
    standing = report["measurements"]["standing_height"]
    assert not [e for e in report["events"] if e["kind"] in ("fall", "error")]
    assert seq["root_min_frac"] > 0.6 and report["measurements"]["min_root_height"] > 0.6 * standing

    def err(seq_name: str, state: str, joint: str) -> float:
        return visits[(seq_name, state)]["key"][joint]["error_deg"]

    reached = {"punch right_shoulder_y": err("punch", "Punch", "right_shoulder_y"),
               "punch waist_z": err("punch", "Punch", "waist_z"),
               "kick left_hip_y": err("kick", "Kick", "left_hip_y"),
               "lean_back waist_y": err("lean_back", "Lean", "waist_y"),
               "pick_up right_shoulder_y": err("pick_up", "Reach", "right_shoulder_y"),
               "pick_up right_elbow (lift)": err("pick_up", "Lift", "right_elbow"),
               "hop knees (push)": max(err("hop", "Push", "right_knee"), err("hop", "Push", "left_knee"))}
    print("\nmoves, closest approach to each key joint's target (deg): "
          + ", ".join(f"{k} {v:.1f}" for k, v in reached.items()))
    assert max(reached.values()) < 10.0, reached
    # the pick-up: the hand came to the Box, the Box was attached and is off the floor, in the hand, at the end
    assert visits[("pick_up", "Grab")]["why"] == "sensor hand_at_box"
    attach = [e for e in report["events"] if e["kind"] == "attach"]
    assert [(a["link"], a["obj"]) for a in attach] == [("RightHand", "Box")]
    box, hand = report["bodies"]["Box"], report["bodies"]["RightHand"]
    assert box[2] > 0.4 and sum((a - b) ** 2 for a, b in zip(box, hand, strict=True)) ** 0.5 < 0.25
    # the hop: both feet left the ground (the loaded-foot sensor went off) and the pelvis rose above standing
    air = visits[("hop", "Air")]
    assert air["why"] == "sensor right_foot_loaded off" and air["root_max"] > standing + 0.03
    assert visits[("hop", "Land")]["why"].startswith("contact touching RightFoot/ground")
    # ... for at least 0.15 s: no foot on the ground (measured 0.21 s; 0.06 s before HopPush was retuned)
    hop_t = visits[("hop", "Push")]["t"]
    airborne = flights([e for e in report["events"] if e["t"] >= hop_t])
    print(f"\nmoves, hop (push at {hop_t:.2f} s): flights without foot contact (s) {[round(f, 3) for f in airborne]}")
    assert airborne and max(airborne) >= 0.15, airborne
    # kick and hop ran in planar mode, switched from their sequences
    planar = [(e["t"], e.get("on")) for e in report["events"] if e["kind"] == "physics" and e.get("op") == "planar"]
    assert [on for _t, on in planar] == [True, False, True]
