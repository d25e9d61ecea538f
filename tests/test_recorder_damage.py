"""The log format: index and seeking, and logs that are truncated, corrupt, unclosed or not logs at all."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from gambol import codec
from gambol.recording import LogError, LogReader, LogWriter

ROOT = Path(__file__).resolve().parents[1]


def make_log(path: Path, seconds: float = 2.0, close: bool = True, index_every: int = 50) -> LogWriter:
    """A log of a real simulation (World in-process, no graph): states at 100 Hz, the sim's events, heartbeats."""
    from gambol.sim.world import World

    params = {"scene": "flat", "character": "humanoid", "initial_pose": "Stand", "seed": 0,
              "physics_rate": 500.0, "control_rate": 100.0,
              "pushes": [{"t": 0.5, "body": "Torso", "force": [500, 0, 0], "duration": 0.2}]}
    world = World("flat", "humanoid", pushes=params["pushes"], initial_pose="Stand")
    header = {"launch": "synthetic", "name": "synthetic", "start_time": 0.0,
              "nodes": {"sim": {"executable": "gambol.nodes.sim", "params": params,
                                "publishes": ["state", "events", "_hb"], "policies": {"state": "latest"}}}}
    w = LogWriter(path, header, index_every=index_every, index_period_s=0.0)
    seq = {"state": 0, "events": 0, "_hb": 0}
    wall = 1000.0

    def put(topic: str, kind: str, t: float, fields: dict) -> None:
        nonlocal wall
        seq[topic] += 1
        wall += 0.001
        w.write(topic, codec.encode(kind, seq[topic], t, "sim", fields), t, wall)

    for k in range(int(round(seconds * 100)) + 1):
        put("state", "State", world.time, world.state())
        for ev in world.drain_events():
            put("events", "Event", ev["t"], {"event": ev["event"], "t": ev["t"], "data": ev.get("data", {})})
        if k % 20 == 0:
            put("_hb", "Heartbeat", world.time, {"node": "sim", "pid": 1, "status": "active"})
        if k < seconds * 100:
            world.tick()
    if close:
        w.close()
    else:
        w.write_index()  # flushed, like a recorder that was killed right after an index record
    return w


@pytest.fixture(scope="module")
def log_file(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("logs") / "synthetic.log"
    make_log(path)
    return path


def all_records(path: Path):
    with LogReader(path) as r:
        recs = list(r.records())
        return recs, r.damage, r


def replay_cli(log: Path, run_dir: Path) -> tuple[int, dict, str]:
    out = subprocess.run([sys.executable, "-m", "gambol.cli", "replay", str(log), "--rate", "0", "--linger", "0",
                          "--run-dir", str(run_dir), "--json"], capture_output=True, text=True, timeout=60, cwd=ROOT)
    return out.returncode, json.loads(out.stdout.strip().splitlines()[-1]), out.stderr


def test_clean_log_has_summary_index_and_every_record(log_file: Path) -> None:
    recs, damage, r = all_records(log_file)
    assert damage is None and r.closed_cleanly
    assert r.summary["records"] == len(recs)
    assert r.summary["counts"]["state"] == 201
    assert [rec.number for rec in recs] == list(range(len(recs)))
    # checkpoints every 50 records and at each whole simulated second, all found through the back-linked chain
    assert {c.record for c in r.index} >= {0, 50, 100, 150, 200}
    assert {recs[c.record].stamp for c in r.index} >= {0.0, 1.0, 2.0}
    assert all(c.stamp == max((x.stamp for x in recs[:c.record]), default=-math.inf) for c in r.index)
    assert any(rec.topic == "events" and rec.decode()["event"] == "fall" for rec in recs)  # the push felled it


def test_seeking_by_time_gives_the_same_records_as_a_full_scan(log_file: Path) -> None:
    recs, _, _ = all_records(log_file)
    with LogReader(log_file) as r:
        cp = max((c for c in r.index if c.stamp < 1.25), key=lambda c: c.record)
        assert cp.offset > r.data_start  # it really skips ahead
        sought = list(r.records(start=1.25, end=1.75))
    expected = [x for x in recs if 1.25 <= x.stamp <= 1.75]
    assert [(x.number, x.offset, x.payload) for x in sought] == [(x.number, x.offset, x.payload) for x in expected]
    assert len(sought) > 50


def test_truncated_log_reads_up_to_the_cut_and_says_where(log_file: Path, short_tmp: Path) -> None:
    recs, _, _ = all_records(log_file)
    victim = recs[len(recs) // 2]
    cut = short_tmp / "cut.log"
    data = log_file.read_bytes()
    cut.write_bytes(data[:victim.offset + 100])  # ends 100 bytes into a record
    got, damage, r = all_records(cut)
    assert not r.closed_cleanly
    assert [x.payload for x in got] == [x.payload for x in recs[:victim.number]]
    assert damage is not None and damage.offset == victim.offset and damage.record == victim.number
    assert "truncated" in damage.reason
    rc, out, err = replay_cli(cut, short_tmp / "run")
    assert rc == 1
    assert out["records"] == victim.number
    assert out["stopped"]["offset"] == victim.offset and out["stopped"]["record"] == victim.number
    assert f"stopped at byte {victim.offset} (record {victim.number})" in err


def test_corrupt_log_replays_up_to_the_damage_and_says_where(log_file: Path, short_tmp: Path) -> None:
    recs, _, _ = all_records(log_file)
    victim = next(x for x in recs[len(recs) // 3:] if x.topic == "state")
    data = bytearray(log_file.read_bytes())
    at = data.index(victim.payload, victim.offset) + len(victim.payload) // 2
    data[at:at + 8] = bytes(b ^ 0x5A for b in data[at:at + 8])  # flip bits inside the state payload
    bad = short_tmp / "bad.log"
    bad.write_bytes(bytes(data))
    got, damage, _ = all_records(bad)
    assert len(got) == victim.number
    assert damage is not None and (damage.offset, damage.record) == (victim.offset, victim.number)
    assert "checksum" in damage.reason
    rc, out, err = replay_cli(bad, short_tmp / "run")
    assert rc == 1 and out["records"] == victim.number
    assert out["stopped"]["offset"] == victim.offset and "checksum" in err


def test_garbage_in_the_middle_is_damage_not_a_crash(log_file: Path, short_tmp: Path) -> None:
    recs, _, _ = all_records(log_file)
    victim = recs[40]
    data = bytearray(log_file.read_bytes())
    data[victim.offset] = 0xC1  # the one byte msgpack never uses
    bad = short_tmp / "garbage.log"
    bad.write_bytes(bytes(data))
    got, damage, _ = all_records(bad)
    assert len(got) == 40 and damage is not None and damage.offset == victim.offset and damage.record == 40


def test_unclosed_log_of_a_killed_recorder_is_valid_to_its_last_flushed_record(short_tmp: Path) -> None:
    path = short_tmp / "killed.log"
    w = make_log(path, seconds=1.0, close=False)
    got, damage, r = all_records(path)
    assert damage is None and not r.closed_cleanly
    assert len(got) == w.records
    assert r.index and r.index[0].record == 0  # the scan picked up the index records on its way
    rc, out, err = replay_cli(path, short_tmp / "run")
    assert rc == 0 and out["records"] == w.records and "no end marker" in err


def test_not_a_log_is_refused_naming_the_file(short_tmp: Path) -> None:
    junk = short_tmp / "junk.log"
    junk.write_bytes(b"hello, I am not a log\n")
    with pytest.raises(LogError, match="junk.log"):
        LogReader(junk)
    out = subprocess.run([sys.executable, "-m", "gambol.cli", "replay", str(junk)], capture_output=True, text=True,
                         timeout=30, cwd=ROOT, env={**os.environ})
    assert out.returncode == 2 and "junk.log: not a gambol log" in out.stderr


def test_a_span_ends_by_stamp_not_by_the_first_record_past_it(tmp_path: Path) -> None:
    """The recorder logs in arrival order: a controller's targets stamped 2.00-2.03 came before the sim's State
    stamped 2.00 (a lockstep walk2d log of the CI), and a reader stopped at the first record past `end`, so an
    export `--to 2` lost its last frame (30 frames, not 31)."""
    path = tmp_path / "late.log"
    header = {"launch": "synthetic", "name": "synthetic", "start_time": 0.0, "nodes": {}}
    w = LogWriter(path, header, index_every=50, index_period_s=0.0)
    order = [("state", 1.99), ("targets", 2.0), ("targets", 2.01), ("targets", 2.03), ("state", 2.0),
             ("state", 2.01), ("state", 3.5), ("state", 1.5)]   # the last: past the slack, not looked for
    for n, (topic, t) in enumerate(order):
        w.write(topic, codec.encode("Ping", n + 1, t, "x", {"n": n}), t, 1000.0 + n)
    w.close()
    with LogReader(path) as r:
        got = [(rec.topic, rec.stamp) for rec in r.records(topics=["state"], start=1.9, end=2.0)]
    assert got == [("state", 1.99), ("state", 2.0)], got
