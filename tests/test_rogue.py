"""A rogue node in the balance graph (issue 17: identity, bounds on messages, the rogue-node test).

The rogue (gambol/chaos.py, the chaos node's rogue_* params) is not a lockstep participant. At t = 1 s it
sends on `targets`:
garbage bytes, wrong-schema maps, the wrong kind, targets with wrong shapes and non-finite numbers, targets
forged as `balance` with seq 2**62 (before the fix the sim then ignored every later real target of balance as a
duplicate and the character fell at the 150 N push of t = 2 s), one 10 MB message and a flood of 20000 targets
the sim must refuse; then a refused marker per state for 3 s so that every gap is seen.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest
import yaml
from conftest import Launched, tempfile_short

ROOT = Path(__file__).resolve().parents[1]
ROGUE = {"id": "rogue", "node": "chaos", "lockstep": False,
         "params": {"rogue_at": 1.0, "forge_as": "balance", "flood": 20000, "huge_mb": 10.0, "rogue_tail_s": 3.0}}


def _with_rogue(tmp_path: Path, **params) -> Path:
    doc = yaml.safe_load((ROOT / "launch" / "balance.yaml").read_text())
    rogue = {**ROGUE, "params": {**ROGUE["params"], **params}}
    doc["nodes"].append(rogue)
    out = tmp_path / "balance_rogue.yaml"
    out.write_text(yaml.safe_dump(doc))
    return out


def _run(launch, path: str, *args: str) -> dict:
    run = launch(path, "--headless", *args)
    assert run.wait(300) == 0, run.output()
    return run.report()


@pytest.fixture(scope="module")
def launch_module() -> Iterator:
    """The conftest `launch` fixture, for the module: both lockstep runs are shared by three tests."""
    started: list[Launched] = []
    base = Path(tempfile_short())

    def _launch(*args: str) -> Launched:
        launched = Launched(list(args), base / f"r{len(started)}")
        started.append(launched)
        return launched

    yield _launch
    for launched in started:
        launched.stop()


@pytest.fixture(scope="module")
def lockstep_runs(tmp_path_factory, launch_module) -> tuple[dict, dict]:
    tmp = tmp_path_factory.mktemp("rogue")
    base = _run(launch_module, str(ROOT / "launch" / "balance.yaml"), "--lockstep")
    rogue = _run(launch_module, str(_with_rogue(tmp)), "--lockstep")
    return base, rogue


def test_the_rogue_does_not_change_the_lockstep_state_hash(lockstep_runs) -> None:
    base, rogue = lockstep_runs
    assert rogue["node_reports"]["rogue"]["sent"]["flood"] == 20000  # the attack did happen
    assert rogue["measurements"]["state_hash"] == base["measurements"]["state_hash"]
    # it stands after the push (the forged targets did not block balance's own)
    assert rogue["bodies"]["Pelvis"][2] > 0.9 * rogue["measurements"]["standing_height"]


def test_every_bad_message_of_the_rogue_is_counted(lockstep_runs) -> None:
    base, rogue = lockstep_runs
    sent = rogue["node_reports"]["rogue"]["sent"]
    st = rogue["topic_stats_by_node"]["sim"]["targets"]
    base_received = base["topic_stats_by_node"]["sim"]["targets"]["received"]  # balance's, bit-exact in lockstep
    assert st["malformed"] == sent["garbage"] + sent["bad_schema"] + sent["wrong_kind"]
    assert st["forged"] == sent["forged"] == 5
    assert st["oversize"] == sent["huge"] == 1
    assert st["duplicates"] == 0 and st["restarts"] == 0
    from_rogue = st["received"] - base_received
    # every well-formed target of the rogue that was delivered was refused by the sim, and counted
    assert rogue["measurements"]["rejected_commands"] == from_rogue > 0
    # conservation: each message the rogue sent was delivered or counted as dropped (gaps, malformed, forged,
    # oversize), and the count did not overflow
    assert from_rogue + st["dropped"] == sum(sent.values())
    assert st["dropped"] < 10**6
    # the flood went over the burst budget and waited for later ticks
    assert st["throttled"] > 0
    # bounded error events: the first 20 rejections and then one per 1000, not one per message
    rejected_events = [e for e in rogue["events"] if e["kind"] == "error" and e.get("by") == "rogue"]
    assert 20 <= len(rejected_events) <= 20 + from_rogue // 1000 + 1


def test_the_sims_memory_is_back_near_its_baseline_after_the_flood(lockstep_runs) -> None:
    base, rogue = lockstep_runs
    rss = rogue["measurements"]["rss_mb"]
    assert rss["end"] - rss["start"] < 20.0, rss
    print("rss (MB) with the rogue", rss, "without", base["measurements"]["rss_mb"])


def test_a_flood_in_realtime_is_throttled_and_the_character_stands(launch, tmp_path: Path) -> None:
    rep = _run(launch, str(_with_rogue(tmp_path)), "--duration", "4")
    m = rep["measurements"]
    st = rep["topic_stats_by_node"]["sim"]["targets"]
    sent = rep["node_reports"]["rogue"]["sent"]
    assert sent["flood"] == 20000 and st["forged"] == 5 and st["oversize"] == 1
    assert st["throttled"] > 0
    assert rep["bodies"]["Pelvis"][2] > 0.9 * m["standing_height"]
    assert m["rss_mb"]["end"] - m["rss_mb"]["start"] < 20.0, m["rss_mb"]
    # measured, not asserted (the machine is shared): late ticks while the rogue attacked
    print(f"realtime with the rogue: late_ticks {m['late_ticks']} of {m['ticks']}, max lateness "
          f"{m['max_lateness_ms']:.1f} ms, rss {m['rss_mb']}")


def test_a_rogue_on_events_is_dropped_as_malformed_not_taken_as_events(tmp_path: Path, monkeypatch) -> None:
    """The rogue's targets on `events` (every node publishes events, so every node and the supervisor read them):
    the supervisor's bus refuses their kind and counts them, instead of failing on each one as an event it could
    not take and saying so once per message (10229 lines in process, the flood reaching it)."""
    from gambol import inprocess
    from gambol.supervisor import Supervisor

    monkeypatch.setenv("MUJOCO_GL", "egl")
    said: list[str] = []
    monkeypatch.setattr(Supervisor, "_say", lambda self, line: said.append(line))
    doc = yaml.safe_load((ROOT / "launch" / "stand.yaml").read_text())
    doc["nodes"].append({**ROGUE, "params": {**ROGUE["params"], "rogue_at": 0.3, "rogue_topic": "events",
                                             "huge_mb": 1.0, "flood": 3000, "rogue_tail_s": 0.5}})
    path = tmp_path / "stand_rogue.yaml"
    path.write_text(yaml.safe_dump(doc))
    rep = inprocess.run(path, [], 1.5, run_dir=tmp_path / "run")
    assert rep["exit_code"] == 0
    assert "bad_events" not in rep, rep.get("bad_events")
    assert not [line for line in said if "could not be taken" in line]
    assert rep["topics"]["events"]["dropped"] >= 3000
