"""The recorder node's logic (nodes/recorder.py wires it): logs every message on the topics it subscribes to,
byte for byte (gambol/recording.py).

`gambol launch FILE --record OUT.log` adds it (gambol.recording.add_recorder) subscribed to every topic
any node publishes. It is not a lockstep participant and ZeroMQ drops instead of blocking, so it never
slows the simulation; what it misses shows up as gaps (sequence jumps) in its report.
"""

from __future__ import annotations

import time
from typing import Any

from gambol.bus import QUEUED, Bus, CurveConfig
from gambol.node import Node, Param
from gambol.recording import LogWriter

# What of each node goes into the log header (the `nodes` param, filled by gambol.recording.recorder_spec from
# the validated graph, not read from the other nodes' config files); `curve` keys and sockets are left out.
HEADER_KEYS = ("executable", "params", "publishes", "policies", "lockstep")


class Recorder(Node):
    """Logs every subscribed topic to a file (raw payloads, wall time, stamps, a seekable index)."""

    PARAMS = {
        "path": Param("str", None, "log file to write", required=True),
        "index_every": Param("int", 500, "a seek checkpoint every this many records (and every sim second)", min=1),
        "index_period_s": Param("float", 1.0, "wall seconds between index records (each one flushes the file)",
                                min=0.01),
        "drain_timeout_s": Param("float", 2.0, "at shutdown, wait this long for every peer's last heartbeat",
                                 min=0.0),
        "launch": Param("str", "", "launch file of the graph (for the header)"),
        "name": Param("str", "", "name of the graph (for the header)"),
        "nodes": Param("dict", {}, "node id -> executable, or {executable, params, publishes, policies, lockstep}, "
                       "for the header (the log's readers find the sim by it)"),
        "export": Param("list", [], "files to bake the log into once the graph has stopped: run.bvh, run.glb, "
                        "run.rrd (`gambol launch` runs gambol.motion.export on the closed log; docs/motion.md)"),
        "export_fps": Param("float", 30.0, "frames per second of `export`", min=0.1),
    }
    INPUTS: dict[str, bool] = {}  # the topics come from the launch (`inputs:`) or add_recorder
    OUTPUTS: dict[str, str] = {}
    RATE = 2.0  # update(): keep the index and the on-disk file fresh when traffic is sparse
    LOCKSTEP = False

    def configure(self) -> None:
        nodes: dict[str, Any] = {}
        for nid, info in self.params["nodes"].items():
            if nid == self.id:
                continue
            info = {"executable": info} if isinstance(info, str) else dict(info)
            nodes[nid] = {k: info[k] for k in HEADER_KEYS if k in info}
            nodes[nid].setdefault("executable", "")
        header = {"launch": self.params["launch"], "name": self.params["name"], "start_time": time.time(),
                  "start_iso": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "recorder": self.id, "nodes": nodes,
                  "topics": sorted(self.config.get("subscribe") or {})}
        self.writer = LogWriter(self.params["path"], header, index_every=self.params["index_every"],
                                index_period_s=self.params["index_period_s"])
        self.by_source: dict[str, dict[str, int]] = {}
        self.finalized: set[str] = set()
        self.log.info("recording %d topics to %s", len(header["topics"]), self.params["path"])

    def _make_bus(self) -> Bus:
        cfg = self.config
        curve = CurveConfig.from_dict(cfg["curve"]) if cfg.get("curve") else None
        # peers: a message is logged under its real sender (a forged source is counted and dropped, not logged)
        return Bus(self.id, cfg.get("bind"), cfg.get("subscribe") or {}, policies=self.bus_policies(), curve=curve,
                   sink=self._record, peers=cfg.get("peers") or {})

    def bus_policies(self) -> dict[str, str]:
        # Queued on the receiving side for every topic: a latest-value receiver would discard superseded states.
        return {t: QUEUED for t in self.config.get("subscribe") or {}}

    def bus_sink(self) -> Any:
        return self._record   # in process (gambol.inprocess) as in a process: every accepted message logged

    def _record(self, topic: str, payload: bytes, msg: dict[str, Any]) -> None:
        if self.writer.closed:
            return
        self.writer.write(topic, payload, msg["stamp"])
        src = msg["source"]
        per = self.by_source.setdefault(src, {})
        per[topic] = per.get(topic, 0) + 1
        if topic == "_hb" and msg.get("status") == "finalizing":
            self.finalized.add(src)  # a node's last message (docs/protocol.md section 10)

    def update(self, now: float) -> None:
        self.writer.index_if_due()

    def deactivate(self) -> None:
        """Drain: every peer ends with a `finalizing` heartbeat; wait for those (bounded) before closing."""
        assert self.bus is not None
        peers = set(self.config.get("peers") or {})
        deadline = time.monotonic() + self.params["drain_timeout_s"]
        while peers - self.finalized and time.monotonic() < deadline:
            self.bus.poll(20)
        self.bus.poll(0)
        missing = sorted(peers - self.finalized)
        stats = self.bus.topic_stats()
        topics = {t: {"written": self.writer.counts.get(t, 0), "dropped": st["dropped"]}
                  for t, st in stats.items() if t in (self.config.get("subscribe") or {})}
        self.writer.close({"dropped": {t: v["dropped"] for t, v in topics.items()}, "by_source": self.by_source,
                           "unfinished_peers": missing})
        self.report.update({
            "path": str(self.writer.path), "records": self.writer.records, "bytes": self.writer.pos,
            "topics": topics, "by_source": self.by_source, "unfinished_peers": missing,
            "sim_span": [self.writer.first_stamp, self.writer.last_stamp] if self.writer.records else None,
        })
        if missing:
            self.log.warning("closed the log without the last heartbeat of %s (its last messages may be missing)",
                             ", ".join(missing))
        self.log.info("wrote %d records (%d bytes) to %s", self.writer.records, self.writer.pos, self.writer.path)

    def shutdown(self) -> None:
        if hasattr(self, "writer") and not self.writer.closed:
            self.writer.close({"aborted": True})

