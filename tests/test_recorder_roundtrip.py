"""`gambol launch --record` logs every message of a real graph; `gambol replay` puts every one back on a bus."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from collections import Counter
from pathlib import Path

import pytest
from conftest import ROOT, Launched, tempfile_short

from gambol.bus import QUEUED, Bus
from gambol.recording import LogReader, source_of

GRAPH = textwrap.dedent("""\
    name: rec
    nodes:
      - id: sim
        node: sim
        params: {scene: flat, initial_pose: Stand, pushes: [{t: 0.5, body: Torso, force: [150, 0, 0], duration: 0.2}]}
      - id: hold
        node: hold
        params: {pose: Stand, layer: keyframe, expiry: 0.3}
    """)


@pytest.fixture(scope="module")
def recorded():
    base = Path(tempfile_short())
    (base / "rec.yaml").write_text(GRAPH)
    log = base / "run.log"
    run = Launched([str(base / "rec.yaml"), "--headless", "--lockstep", "--duration", "2", "--record", str(log)],
                   base / "run")
    try:
        assert run.wait(120) == 0, run.output()
        assert not run.leftover()
        yield {"log": log, "report": run.report(), "base": base}
    finally:
        run.stop()
        shutil.rmtree(base, ignore_errors=True)


def test_recorder_wrote_every_published_message(recorded) -> None:
    rep = recorded["report"]
    rec = rep["node_reports"]["recorder"]
    assert rec["unfinished_peers"] == []  # it saw every peer's last heartbeat before closing the log
    assert rep["nodes"]["recorder"]["exit_code"] == 0
    for topic in ("state", "targets", "events", "_hb"):
        published = sum(st.get(topic, {}).get("published", 0) for node, st in rep["topic_stats_by_node"].items()
                        if node != "recorder")
        written, dropped = rec["topics"][topic]["written"], rec["topics"][topic]["dropped"]
        assert published - dropped <= written <= published, (topic, published, written, dropped)
    for node in ("sim", "hold"):
        for topic, n in rec["by_source"][node].items():
            assert n + rec["topics"][topic]["dropped"] >= rep["topic_stats_by_node"][node][topic]["published"] >= n
    assert rec["by_source"]["sim"]["state"] == 201
    with LogReader(recorded["log"]) as r:
        assert r.closed_cleanly and r.summary["counts"] == {t: v["written"] for t, v in rec["topics"].items() if
                                                            v["written"]}
        assert r.header["nodes"]["sim"]["params"]["scene"] == "flat"
        assert r.header["nodes"]["sim"]["executable"].endswith("gambol.nodes.sim")
        assert "curve" not in json.dumps(r.header)
        kinds = {rec.decode()["event"] for rec in r.records(topics=["events"])}
    assert "push" in kinds or "physics" in kinds or "pose" in kinds, kinds


def test_replay_round_trips_every_message_byte_for_byte(recorded, short_tmp: Path) -> None:
    with LogReader(recorded["log"]) as r:
        logged = [(rec.topic, rec.payload) for rec in r.records()]
    topics = sorted({t for t, _ in logged})
    run_dir = short_tmp / "replay"
    run_dir.mkdir()
    endpoint = f"ipc://{run_dir}/replay.pub"
    # queued on our side too, so no state is superseded; we connect first, the replay waits for us
    sub = Bus("_test", None, {t: [endpoint] for t in topics}, policies={t: QUEUED for t in topics})
    got: list[tuple[str, bytes]] = []
    orig_accept = sub._accept

    def keep_raw(frames, now):
        res = orig_accept(frames, now)
        if res is not None:
            got.append((res[0], frames[1]))
        return res

    sub._accept = keep_raw  # type: ignore[method-assign]
    proc = subprocess.Popen([sys.executable, "-m", "gambol.cli", "replay", str(recorded["log"]), "--rate", "0",
                             "--run-dir", str(run_dir), "--wait-for", *topics, "--json", "--linger", "0.2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    try:
        deadline = time.monotonic() + 60
        while len(got) < len(logged) and time.monotonic() < deadline:
            sub.poll(100)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        sub.close()
    assert proc.returncode == 0, err
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["records"] == len(logged) and summary["stopped"] is None
    # ZeroMQ keeps order per publisher and topic; across topics the interleaving may differ
    for topic in topics:
        assert [p for t, p in got if t == topic] == [p for t, p in logged if t == topic], topic
    counts = Counter((source_of(p), t) for t, p in got)
    rec = recorded["report"]["node_reports"]["recorder"]
    assert counts == Counter({(src, t): n for src, per in rec["by_source"].items() for t, n in per.items()})
    assert json.loads((run_dir / "graph.json").read_text())["nodes"]["replay"]["status"] == "exited"


def test_topic_echo_works_against_a_replay(recorded, short_tmp: Path) -> None:
    run_dir = short_tmp / "echo"
    replay = subprocess.Popen([sys.executable, "-m", "gambol.cli", "replay", str(recorded["log"]), "--rate", "1",
                               "--topics", "state", "--run-dir", str(run_dir), "--wait-for", "state"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, cwd=ROOT)
    echo = None
    try:
        deadline = time.monotonic() + 30
        while not (run_dir / "graph.json").exists():
            assert time.monotonic() < deadline and replay.poll() is None, "replay did not write graph.json"
            time.sleep(0.02)  # polling for a file another process writes
        echo = subprocess.run([sys.executable, "-m", "gambol.cli", "topic", "echo", "state", "--run-dir",
                               str(run_dir), "--count", "3", "--json"], capture_output=True, text=True, timeout=60,
                              cwd=ROOT)
        assert echo.returncode == 0, echo.stderr
        lines = [json.loads(x) for x in echo.stdout.strip().splitlines()]
        assert len(lines) == 3 and all(m["kind"] == "State" and m["source"] == "sim" for m in lines)
        assert [m["seq"] for m in lines] == sorted(m["seq"] for m in lines)
        assert replay.wait(60) == 0
    finally:
        if replay.poll() is None:
            os.kill(replay.pid, signal.SIGKILL)
            replay.wait()


def test_a_killed_recorder_leaves_a_log_readable_to_its_last_complete_record(launch, short_tmp: Path) -> None:
    log = short_tmp / "killed.log"
    run = launch("stand", "--headless", "--duration", "30", "--record", str(log))
    g = run.wait_graph(predicate=lambda g: g["nodes"].get("recorder", {}).get("pid") and g["nodes"]["sim"]["pid"])
    deadline = time.monotonic() + 30
    while not (log.exists() and log.stat().st_size > 60_000):  # ~20 states on disk
        assert time.monotonic() < deadline, "the recorder wrote nothing"
        time.sleep(0.05)  # polling a file another process writes
    os.kill(g["nodes"]["recorder"]["pid"], signal.SIGKILL)
    run.stop()
    with LogReader(log) as r:
        recs = list(r.records(topics=["state"]))
        assert not r.closed_cleanly
        assert r.damage is None or "truncated" in r.damage.reason
    assert len(recs) >= 20
    seqs = [rec.decode()["seq"] for rec in recs]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))  # every state up to the kill, none lost


def test_in_process_record_logs_what_the_graph_logs(tmp_path: Path) -> None:
    """`--in-process --record`: the recorder on the in-process bus logs every message (it wrote a header and
    no record: its bus was swapped for a LocalBus without the log's sink), the States byte for byte those of
    the multi-process graph's log in lockstep, and the run report says how many it wrote."""
    logs, reports = {}, {}
    for mode in ("graph", "in_process"):
        logs[mode], reports[mode] = tmp_path / f"{mode}.log", tmp_path / f"{mode}.json"
        r = subprocess.run([sys.executable, "-m", "gambol.cli", "launch", "walk2d", "--headless", "--lockstep",
                            "--duration", "0.5", "--quiet", "--record", str(logs[mode]), "--report",
                            str(reports[mode]), *(["--in-process"] if mode == "in_process" else [])],
                           capture_output=True, text=True, timeout=300, cwd=ROOT,
                           env={**os.environ, "MUJOCO_GL": "egl"})
        assert r.returncode == 0, r.stdout + r.stderr

    def states(path: Path) -> list[bytes]:
        with LogReader(path) as reader:
            return [rec.payload for rec in reader.records(topics=["state"])]

    got, want = states(logs["in_process"]), states(logs["graph"])
    assert len(want) == 51 and got == want
    with LogReader(logs["in_process"]) as reader:
        topics = Counter(rec.topic for rec in reader.records())
    assert topics["targets"] == 51 and topics["events"] > 0, topics
    rec = json.loads(reports["in_process"].read_text())["node_reports"]["recorder"]
    assert rec["records"] == sum(topics.values()) and rec["topics"]["state"]["written"] == 51, rec
