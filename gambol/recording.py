"""Recorded logs of a running graph: the file format, a writer, a reader with an index, and replay.

A log (docs/recording.md) is one msgpack stream:

* the **header**, a map: ``{"format": "gambol-log", "version": 1, "launch", "name", "start_time", "nodes",
  "index_every"}`` (``nodes``: each node's id, executable, params and published topics, from its config);
* **message records** ``[0, wall_time, stamp, topic, payload, crc]``: the payload bytes exactly as received
  from the bus (never re-encoded), the receiver's wall clock (Unix seconds), the message's ``stamp``
  (simulation seconds) and ``crc32`` over ``topic + payload + wall/stamp`` so damage inside a record is seen;
* **index records** ``[1, {"prev": OFFSET | -1, "entries": [[record_no, offset, stamp, wall], ...]}]``
  every ``index_period_s`` wall seconds: checkpoints taken every ``index_every`` records and at every new
  whole simulated second (``stamp``: the largest stamp of all records before the checkpoint, so seeking
  to time T may start at the last checkpoint with ``stamp < T``), back-linked so the whole table is found
  from the last one;
* on a clean close a **summary** ``[2, {...counts, last_index...}]`` and a fixed 11-byte **trailer**
  ``[3, uint64 offset of the summary]`` (bytes ``92 03 cf`` + 8 bytes big-endian) a reader finds at the end.

The file is written record by record and flushed with every index record, so after a crash it is a valid
log up to the last complete record; the reader stops at the first incomplete or damaged record and says
where (byte offset and record number).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import struct
import sys
import time
import zlib
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import msgpack

FORMAT = "gambol-log"
VERSION = 1
TAG_MESSAGE, TAG_INDEX, TAG_SUMMARY, TAG_TRAILER = 0, 1, 2, 3
TRAILER_PREFIX = b"\x92\x03\xcf"  # fixarray(2), 3, uint64
TRAILER_SIZE = len(TRAILER_PREFIX) + 8
MAX_RECORD_BYTES = 64 * 1024 * 1024  # a corrupt length prefix must not make the reader allocate gigabytes
RECORDER_NODE = "gambol.nodes.recorder"


class LogError(ValueError):
    """A file that is not a gambol log (or an unsupported version of one)."""


def record_crc(topic: str, payload: bytes, wall: float, stamp: float) -> int:
    return zlib.crc32(payload, zlib.crc32(topic.encode() + struct.pack("<dd", wall, stamp)))


# =================================================================================================
# writing
# =================================================================================================
# how far past a span's end (sim seconds) a reader goes on looking for records stamped inside it: the recorder
# logs in arrival order, and one publisher's stream can lag another's by a few ticks (ZeroMQ's fair queueing)
ARRIVAL_SLACK_S = 1.0


class LogWriter:
    """Append records to a log; ``close()`` writes the summary and trailer. Not thread-safe."""

    def __init__(self, path: str | Path, header: dict[str, Any], *, index_every: int = 500,
                 index_period_s: float = 1.0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.index_every = max(1, int(index_every))
        self.index_period_s = float(index_period_s)
        self._fh: IO[bytes] | None = open(self.path, "wb")  # noqa: SIM115 - lives as long as the writer
        head = {"format": FORMAT, "version": VERSION, "index_every": self.index_every, **header}
        self.pos = 0
        self._write(msgpack.packb(head, use_bin_type=True, default=_plain))
        self._fh.flush()
        self.records = 0
        self.counts: dict[str, int] = {}
        self.bytes_by_topic: dict[str, int] = {}
        self._pending: list[list[float | int]] = []
        self._last_index = -1
        self._index_records = 0
        self._next_index_wall = time.monotonic() + self.index_period_s
        self._checkpoint_second = -math.inf
        self.first_stamp: float | None = None
        self.last_stamp = -math.inf

    def _write(self, data: bytes) -> None:
        assert self._fh is not None, "log already closed"
        self._fh.write(data)
        self.pos += len(data)

    def write(self, topic: str, payload: bytes, stamp: float, wall: float | None = None) -> None:
        """One message record: ``payload`` exactly as received."""
        wall = time.time() if wall is None else float(wall)
        stamp = float(stamp)
        offset = self.pos
        sec = math.floor(stamp) if math.isfinite(stamp) else self._checkpoint_second
        if self.records % self.index_every == 0 or sec > self._checkpoint_second:
            # the checkpoint carries the largest stamp *before* it: every earlier record is at or below it,
            # so a reader seeking to time T may skip everything before a checkpoint whose stamp is < T
            before = self.last_stamp if self.records else -math.inf
            self._pending.append([self.records, offset, before, wall])
            self._checkpoint_second = max(self._checkpoint_second, sec)
        rec = [TAG_MESSAGE, wall, stamp, topic, bytes(payload), record_crc(topic, payload, wall, stamp)]
        self._write(msgpack.packb(rec, use_bin_type=True))
        self.records += 1
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.bytes_by_topic[topic] = self.bytes_by_topic.get(topic, 0) + len(payload)
        if self.first_stamp is None:
            self.first_stamp = stamp
        self.last_stamp = max(self.last_stamp, stamp)
        if time.monotonic() >= self._next_index_wall:
            self.write_index()

    def index_if_due(self) -> None:
        """Write an index record if the index period has passed (keeps a log fresh when traffic is sparse)."""
        if not self.closed and time.monotonic() >= self._next_index_wall:
            self.write_index()

    def write_index(self) -> None:
        """Write the checkpoints taken since the last index record, then flush (bounds what a crash loses)."""
        self._next_index_wall = time.monotonic() + self.index_period_s
        if self._pending:
            offset = self.pos
            self._write(msgpack.packb([TAG_INDEX, {"prev": self._last_index, "entries": self._pending}]))
            self._last_index = offset
            self._index_records += 1
            self._pending = []
        assert self._fh is not None
        self._fh.flush()

    def close(self, extra: dict[str, Any] | None = None) -> None:
        if self._fh is None:
            return
        self.write_index()
        summary_at = self.pos
        summary = {"records": self.records, "counts": self.counts, "bytes": self.bytes_by_topic,
                   "last_index": self._last_index, "index_records": self._index_records,
                   "first_stamp": self.first_stamp,
                   "last_stamp": self.last_stamp if self.records else None, "end_time": time.time(),
                   **(extra or {})}
        self._write(msgpack.packb([TAG_SUMMARY, summary], use_bin_type=True, default=_plain))
        self._write(TRAILER_PREFIX + struct.pack(">Q", summary_at))
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()
        self._fh = None

    @property
    def closed(self) -> bool:
        return self._fh is None


def _plain(o: Any) -> Any:
    """msgpack fallback for header values (numpy scalars/arrays from params)."""
    if hasattr(o, "tolist"):
        return o.tolist()
    return str(o)


# =================================================================================================
# reading
# =================================================================================================
@dataclass(frozen=True)
class Record:
    number: int  # message records count from 0; index/summary records are not numbered
    offset: int  # byte offset of the record in the file
    wall: float
    stamp: float
    topic: str
    payload: bytes

    def decode(self) -> dict[str, Any]:
        from gambol import codec

        return codec.decode(self.topic, self.payload)


@dataclass(frozen=True)
class Damage:
    """Where a damaged or truncated log stops being readable."""

    offset: int
    record: int
    reason: str

    def __str__(self) -> str:
        return f"stopped at byte {self.offset} (record {self.record}): {self.reason}"


@dataclass(frozen=True)
class Checkpoint:
    record: int
    offset: int
    stamp: float
    wall: float


class LogReader:
    """Read a log written by :class:`LogWriter` (or what is left of it).

    ``records()`` yields :class:`Record` in file order and stops at the first damaged record; afterwards
    ``damage`` says where (``None`` if the log read to its end). ``closed_cleanly`` is true when the
    summary and trailer were found (then ``summary`` and the full ``index`` are available without a scan).
    """

    def __init__(self, path: str | Path) -> None:
        import stat

        self.path = Path(path)
        # a folder, a FIFO (open() would wait for a writer forever) or a device is refused before it is opened
        try:
            st = self.path.stat()
        except OSError as exc:
            raise LogError(f"{self.path}: cannot read the log: {exc.strerror or exc}") from None
        if not stat.S_ISREG(st.st_mode):
            kind = "a folder" if stat.S_ISDIR(st.st_mode) else "not a regular file"
            raise LogError(f"{self.path}: not a gambol log ({kind})")
        self.size = st.st_size
        try:
            self._fh = open(self.path, "rb")  # noqa: SIM115 - closed by close() / the context manager
        except OSError as exc:
            raise LogError(f"{self.path}: cannot read the log: {exc.strerror or exc}") from None
        unpacker = self._unpacker(0)
        try:
            header = unpacker.unpack()
        except Exception as exc:
            self._fh.close()
            raise LogError(f"{self.path}: not a gambol log (no readable header: {type(exc).__name__})") from None
        if not isinstance(header, dict) or header.get("format") != FORMAT:
            self._fh.close()
            raise LogError(f"{self.path}: not a gambol log (header format {_get(header, 'format')!r})")
        problem = header_problem(header)
        if problem:
            self._fh.close()
            raise LogError(f"{self.path}: not a gambol log ({problem})")
        if header.get("version", 0) > VERSION:
            self._fh.close()
            raise LogError(f"{self.path}: log format version {header['version']} is newer than this gambol "
                           f"reads ({VERSION})")
        self.header: dict[str, Any] = header
        self.data_start = unpacker.tell()
        self.damage: Damage | None = None
        self.summary: dict[str, Any] | None = None
        self.index: list[Checkpoint] = []
        self.closed_cleanly = False
        self._read_trailer()

    # -- plumbing ---------------------------------------------------------------------------------
    @staticmethod
    def _unpacker_on(fh: IO[bytes], offset: int) -> msgpack.Unpacker:
        fh.seek(offset)
        return msgpack.Unpacker(fh, raw=False, max_buffer_size=MAX_RECORD_BYTES, strict_map_key=False)

    def _unpacker(self, offset: int) -> msgpack.Unpacker:
        return self._unpacker_on(self._fh, offset)

    def _object_at(self, offset: int) -> Any:
        return self._unpacker(offset).unpack()

    def _read_trailer(self) -> None:
        if self.size < self.data_start + TRAILER_SIZE:
            return
        self._fh.seek(self.size - TRAILER_SIZE)
        tail = self._fh.read(TRAILER_SIZE)
        if not tail.startswith(TRAILER_PREFIX):
            return
        (summary_at,) = struct.unpack(">Q", tail[len(TRAILER_PREFIX):])
        try:
            obj = self._object_at(summary_at)
            if not (isinstance(obj, list) and len(obj) == 2 and obj[0] == TAG_SUMMARY and isinstance(obj[1], dict)):
                return
            summary = obj[1]
            chain: list[list[Checkpoint]] = []
            at = int(summary.get("last_index", -1))
            visited: set[int] = set()
            while at >= 0 and at not in visited:
                visited.add(at)
                idx = self._object_at(at)
                if not (isinstance(idx, list) and idx[0] == TAG_INDEX):
                    return  # a broken chain: fall back to scanning
                chain.append([Checkpoint(int(e[0]), int(e[1]), float(e[2]), float(e[3])) for e in idx[1]["entries"]])
                at = int(idx[1]["prev"])
        except Exception:
            return
        self.summary = summary
        self.index = [c for part in reversed(chain) for c in part]
        self.closed_cleanly = True

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> LogReader:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # -- records ----------------------------------------------------------------------------------
    def _start_for(self, start: float | None) -> tuple[int, int]:
        """(byte offset, record number) of the last checkpoint at or before sim time ``start``."""
        offset, number = self.data_start, 0
        if start is None:
            return offset, number
        for cp in self.index:  # cp.stamp: the largest stamp of the records before the checkpoint
            if cp.stamp >= start:
                break
            offset, number = cp.offset, cp.record
        return offset, number

    def records(self, topics: list[str] | set[str] | None = None, start: float | None = None,
                end: float | None = None) -> Iterator[Record]:
        """Message records in file order (optionally only ``topics`` and stamps in [start, end])."""
        wanted = set(topics) if topics else None
        offset, number = self._start_for(start)
        self.damage = None
        with open(self.path, "rb") as fh:  # its own handle: read_at() may be called between records
            yield from self._scan(fh, offset, number, wanted, start, end)

    def _scan(self, fh: IO[bytes], offset: int, number: int, wanted: set[str] | None, start: float | None,
              end: float | None) -> Iterator[Record]:
        unpacker = self._unpacker_on(fh, offset)
        seen_index: list[Checkpoint] = []
        while True:
            at = offset + unpacker.tell()
            if at >= self.size:
                break
            try:
                obj = unpacker.unpack()
            except msgpack.OutOfData:
                self.damage = Damage(at, number, f"truncated: the file ends inside a record ({self.size - at} bytes "
                                                 "left of it)")
                break
            except Exception as exc:
                detail = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
                self.damage = Damage(at, number, f"corrupt record, not readable msgpack ({detail})")
                break
            problem = _check_record(obj)
            if problem:
                self.damage = Damage(at, number, problem)
                break
            tag = obj[0]
            if tag == TAG_MESSAGE:
                rec = Record(number, at, obj[1], obj[2], obj[3], obj[4])
                number += 1
                if end is not None and rec.stamp > end:
                    # records are in arrival order, one publisher's stream beside another's: a State stamped
                    # `end` can come after another node's messages stamped past it (seen: 4 ticks late)
                    if rec.stamp > end + ARRIVAL_SLACK_S:
                        break
                    continue
                if (wanted is None or rec.topic in wanted) and (start is None or rec.stamp >= start):
                    yield rec
            elif tag == TAG_INDEX and not self.closed_cleanly:
                seen_index.extend(Checkpoint(int(e[0]), int(e[1]), float(e[2]), float(e[3]))
                                  for e in obj[1]["entries"])
            elif tag == TAG_SUMMARY and self.summary is None:
                self.summary = obj[1]
            elif tag == TAG_TRAILER:
                if offset + unpacker.tell() != self.size:
                    self.damage = Damage(at, number, "data after the end marker")
                break
        if not self.closed_cleanly and offset == self.data_start and seen_index:
            self.index = seen_index

    def read_at(self, offset: int) -> Record:
        """The message record at ``offset`` (from a checkpoint or an earlier scan); its number is -1."""
        obj = self._object_at(offset)
        problem = _check_record(obj)
        if problem or obj[0] != TAG_MESSAGE:
            raise LogError(f"{self.path}: no valid message record at byte {offset}: {problem or 'not a message'}")
        return Record(-1, offset, obj[1], obj[2], obj[3], obj[4])


def _is_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def _is_str_list(v: Any) -> bool:
    return isinstance(v, list) and all(isinstance(x, str) for x in v)


def header_problem(header: dict[str, Any]) -> str:
    """'' when the fields of a log header have the types the readers rely on, else what is wrong (checked once,
    where a log is opened, so `plot`, `render`, `export` and `replay` never trip over a malformed header)."""
    if "version" in header and not _is_int(header["version"]):
        return f"header 'version' is not a whole number: {header['version']!r}"
    if "index_every" in header and not _is_int(header["index_every"]):
        return "header 'index_every' is not a whole number"
    for key in ("launch", "name", "start_iso", "recorder"):
        if header.get(key) is not None and not isinstance(header[key], str):
            return f"header {key!r} is not a string"
    st = header.get("start_time")
    if st is not None and (isinstance(st, bool) or not isinstance(st, (int, float))):
        return "header 'start_time' is not a number"
    nodes = header.get("nodes")
    if nodes is not None and not isinstance(nodes, dict):
        return "header 'nodes' is not a mapping"
    for nid, info in (nodes or {}).items():
        if not isinstance(nid, str) or not isinstance(info, dict):
            return f"header 'nodes' entry {nid!r} is not a mapping of a node id to its config"
        if info.get("executable") is not None and not isinstance(info["executable"], str):
            return f"header node {nid!r}: 'executable' is not a string"
        for key in ("params", "policies"):
            if info.get(key) is not None and not isinstance(info[key], dict):
                return f"header node {nid!r}: {key!r} is not a mapping"
        if info.get("publishes") is not None and not _is_str_list(info["publishes"]):
            return f"header node {nid!r}: 'publishes' is not a list of topic names"
    if header.get("topics") is not None and not _is_str_list(header["topics"]):
        return "header 'topics' is not a list of topic names"
    return ""


def _get(obj: Any, key: str) -> Any:
    return obj.get(key) if isinstance(obj, dict) else None


def _check_record(obj: Any) -> str:
    """'' when ``obj`` is a well-formed record, else what is wrong with it."""
    if not isinstance(obj, list) or not obj or not isinstance(obj[0], int):
        return f"not a record (a {type(obj).__name__})"
    tag = obj[0]
    if tag == TAG_MESSAGE:
        if len(obj) != 6:
            return f"message record with {len(obj)} fields (expected 6)"
        _, wall, stamp, topic, payload, crc = obj
        if not (isinstance(wall, float) and isinstance(stamp, float) and isinstance(topic, str)
                and isinstance(payload, bytes) and isinstance(crc, int)):
            return "message record with fields of the wrong type"
        if record_crc(topic, payload, wall, stamp) != crc:
            return f"checksum mismatch in a '{topic}' record"
        return ""
    if tag == TAG_INDEX:
        if len(obj) != 2 or not isinstance(obj[1], dict) or not isinstance(obj[1].get("entries"), list):
            return "malformed index record"
        return ""
    if tag == TAG_SUMMARY:
        return "" if len(obj) == 2 and isinstance(obj[1], dict) else "malformed summary record"
    if tag == TAG_TRAILER:
        return "" if len(obj) == 2 and isinstance(obj[1], int) else "malformed end marker"
    return f"unknown record tag {tag}"


def sim_node(header: dict[str, Any]) -> tuple[str, dict[str, Any]] | None:
    """(id, params) of the simulation node named in a log header: id ``sim`` or a node running gambol.nodes.sim."""
    nodes = header.get("nodes") or {}
    if "sim" in nodes:
        return "sim", dict(nodes["sim"].get("params") or {})
    for nid, info in nodes.items():
        if str(info.get("executable", "")).endswith("gambol.nodes.sim"):
            return nid, dict(info.get("params") or {})
    return None


def log_character(header: dict[str, Any], character: str | None, path: str | Path, what: str,
                  option: str = "--character") -> tuple[str, str, dict[str, Any]]:
    """Whose States a log reader takes: (sim node id, the State's topic, the sim params that build that
    character's model). One character: the log's sim (``character`` may name another sim node of the log).
    Several (`sim.characters`, docs/multi.md): ``character`` is one of their ids, its States are on
    ``ID/state`` and its model is the entry's character; without it, an error listing them (``what``: what is
    made of one character, e.g. "BVH file")."""
    from gambol.suggest import did_you_mean

    nodes = header.get("nodes") or {}
    found = sim_node(header)
    if character is not None and character in nodes and (found is None or character != found[0]):
        own = nodes[character].get("params")   # another sim node of the log
        return character, "state", named_model(dict(own) if isinstance(own, dict) else {}, path, character)
    if found is None:
        raise ValueError(f"{path}: the log header names no simulation node (id 'sim')"
                         + (f"; give {option}" if option else ""))
    sim_id, params = found
    entries = [c for c in params.get("characters") or [] if isinstance(c, dict) and c.get("id")]
    if not entries:
        if character is not None and character != sim_id:
            raise ValueError(f"{path}: no node {character!r} in the log (nodes: {', '.join(nodes) or '-'})")
        return sim_id, "state", named_model(params, path, sim_id)
    ids = [str(c["id"]) for c in entries]
    if character is None or character == sim_id:
        raise ValueError(f"{path}: the log has {len(ids)} characters ({', '.join(ids)}): give {option} "
                         f"{ids[0]} (one character per {what})")
    if character not in ids:
        raise ValueError(f"{path}: no character {character!r} in the log{did_you_mean(character, ids)} "
                         f"(characters: {', '.join(ids)})")
    entry = entries[ids.index(character)]
    own = {k: entry[k] for k in ("character", "initial_pose") if entry.get(k) is not None}
    return sim_id, f"{character}/state", named_model({**{k: v for k, v in params.items() if k != "characters"},
                                                       **own}, path, character)


def named_model(params: dict[str, Any], path: str | Path, who: str) -> dict[str, Any]:
    """The params, once their scene and character are names or paths (a damaged or forged header's are not)."""
    for key in ("scene", "character", "initial_pose"):
        value = params.get(key)
        if value is not None and not isinstance(value, str):
            raise ValueError(f"{path}: the log header's {key} of {who} is {str(value)[:40]!r}, not a name or a path")
    for key in ("physics_rate", "control_rate"):   # (the model's time step is built from them)
        value = params.get(key)
        try:   # a number (or a numeric string, as float() always took it)
            rate = math.nan if isinstance(value, bool) else float(value if value is not None else 1.0)
        except (TypeError, ValueError):
            rate = math.nan
        if not (math.isfinite(rate) and rate > 0):
            raise ValueError(f"{path}: the log header's {key} of {who} is {str(value)[:40]!r}, not a rate > 0")
    return params


# =================================================================================================
# the recorder in a graph (`gambol launch --record`)
# =================================================================================================
def recorder_spec(graph: Any, path: str | Path, node_id: str = "recorder", **params: Any):
    """A NodeSpec for a recorder that subscribes to every topic a node of ``graph`` publishes.

    Built the way ``gambol.launchfile.load`` builds a Python node's spec; ``lockstep`` is off so the
    recorder never holds the simulation back.
    """
    from gambol import params as params_mod
    from gambol.launchfile import IMPLICIT_OUTPUTS, NodeSpec, Respawn
    from gambol.runner import load_node_class

    cls = load_node_class(RECORDER_NODE)
    desc = cls.describe()
    taken = {n.id for n in graph.nodes}
    base, k = node_id, 2
    while node_id in taken:
        node_id, k = f"{base}_{k}", k + 1
    topics = sorted({t for n in graph.nodes for t in n.outputs})
    given = {"path": str(Path(path).resolve()), "launch": str(graph.file), "name": str(graph.name),
             "nodes": {n.id: {"executable": n.executable, "params": dict(n.params), "publishes": list(n.outputs),
                              "policies": dict(n.policies), "lockstep": bool(graph.lockstep)}
                       for n in graph.nodes}, **params}
    resolved = params_mod.resolve(cls.PARAMS, given, node_id)
    return NodeSpec(node_id, [sys.executable, "-m", "gambol.runner", RECORDER_NODE], RECORDER_NODE, resolved,
                    topics, [], list(dict.fromkeys([*desc.get("outputs", []), *IMPLICIT_OUTPUTS])),
                    dict(desc.get("policies") or {}), Respawn(), False, False, {}, 0, desc, False)


def add_recorder(graph: Any, path: str | Path, **params: Any):
    """Add a recorder node (see :func:`recorder_spec`) to a validated graph; returns its NodeSpec."""
    spec = recorder_spec(graph, path, **params)
    graph.nodes.append(spec)
    return spec


# =================================================================================================
# `gambol replay LOG`
# =================================================================================================
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("log", help="a log written by 'gambol launch --record'")
    p.add_argument("--rate", type=float, default=1.0,
                   help="pace: 1 = as recorded, 2 = twice as fast, 0 = as fast as possible")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="replay only these topics")
    p.add_argument("--start", type=float, help="first simulated second to replay")
    p.add_argument("--end", type=float, help="last simulated second to replay")
    p.add_argument("--run-dir", help="directory for the socket and graph.json (default: a fresh one)")
    p.add_argument("--wait-for", nargs="+", metavar="TOPIC", default=[],
                   help="before replaying, wait until each of these topics has a subscriber")
    p.add_argument("--wait-timeout", type=float, default=30.0, help="seconds to wait for --wait-for")
    p.add_argument("--linger", type=float, default=0.5, help="seconds to stay up after the last message")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")


def _write_replay_graph(run_dir: Path, endpoint: str, topics: list[str], log: Path, status: str) -> None:
    data = {"launch": str(log), "name": f"replay of {log.name}", "run_dir": str(run_dir), "replay_of": str(log),
            "supervisor_pid": os.getpid(), "lockstep": False, "transport": "ipc",
            "nodes": {"replay": {"pid": os.getpid(), "executable": "gambol replay", "argv": sys.argv,
                                 "status": status, "restarts": 0, "publishes": {t: endpoint for t in topics},
                                 "subscribes": {}}},
            "topics": {t: {"publishers": ["replay"], "subscribers": [], "endpoints": [endpoint]} for t in topics}}
    tmp = run_dir / ".graph.json.tmp"
    tmp.write_text(json.dumps(data, indent=1))
    tmp.replace(run_dir / "graph.json")


def replay(log_path: str | Path, run_dir: Path, *, rate: float = 1.0, topics: list[str] | None = None,
           start: float | None = None, end: float | None = None, wait_for: list[str] | tuple = (),
           wait_timeout: float = 30.0, linger: float = 0.5, progress: Any = None) -> dict[str, Any]:
    """Re-publish a log's messages (raw bytes, original source and seq) on ``ipc://RUN_DIR/replay.pub``.
    The run dir is locked for the replay, as a graph's supervisor locks its own (RunDirBusy if another holds it):
    `gambol topic echo` and the rest tell a live run by that lock."""
    from gambol.bus import LATEST, Bus
    from gambol.supervisor import lock_run_dir

    lock_fd = lock_run_dir(Path(run_dir))
    try:
        reader = LogReader(log_path)
    except BaseException:
        os.close(lock_fd)
        raise
    try:
        nodes = reader.header.get("nodes") or {}
        policies: dict[str, str] = {}
        for info in nodes.values():
            policies.update(info.get("policies") or {})
        known = sorted({t for info in nodes.values() for t in info.get("publishes", [])}
                       | set((reader.summary or {}).get("counts", {})))
        replayed_topics = sorted(set(topics)) if topics else known
        endpoint = f"ipc://{run_dir}/replay.pub"
        bus = Bus("replay", endpoint, policies={t: p for t, p in policies.items() if p == LATEST})
        sent: dict[str, int] = {}
        by_source: dict[str, dict[str, int]] = {}
        try:
            _write_replay_graph(run_dir, endpoint, replayed_topics, Path(log_path), "running")
            if wait_for:
                short = bus.wait_subscribers({t: 1 for t in wait_for}, wait_timeout)
                if short:
                    print(f"gambol replay: no subscriber for {sorted(short)} after {wait_timeout} s; going on",
                          file=sys.stderr)
            t0 = time.monotonic()
            first_wall: float | None = None
            n = 0
            for rec in reader.records(topics=topics, start=start, end=end):
                if first_wall is None:
                    first_wall = rec.wall
                if rate > 0:
                    due = t0 + (rec.wall - first_wall) / rate
                    while (left := due - time.monotonic()) > 0:
                        bus.poll(min(left, 0.05) * 1000.0)  # serve subscription notices while waiting
                bus.send_raw(rec.topic, rec.payload)
                sent[rec.topic] = sent.get(rec.topic, 0) + 1
                src = source_of(rec.payload)
                by_source.setdefault(src, {})
                by_source[src][rec.topic] = by_source[src].get(rec.topic, 0) + 1
                n += 1
                if n % 1000 == 0:
                    bus.poll(0)
                    if progress:
                        progress(n)
            t_end = time.monotonic() + linger
            while (left := t_end - time.monotonic()) > 0:
                bus.poll(min(left, 0.05) * 1000.0)
            wall = time.monotonic() - t0
        finally:
            bus.close()
            _write_replay_graph(run_dir, endpoint, replayed_topics, Path(log_path), "exited")
        damage = reader.damage
        return {"log": str(log_path), "run_dir": str(run_dir), "endpoint": endpoint, "records": sum(sent.values()),
                "topics": sent, "by_source": by_source, "wall_time": wall, "closed_cleanly": reader.closed_cleanly,
                "stopped": None if damage is None else {"offset": damage.offset, "record": damage.record,
                                                        "reason": damage.reason}}
    finally:
        reader.close()
        os.close(lock_fd)


def source_of(payload: bytes) -> str:
    """The `source` header field of a payload without decoding the whole message."""
    try:
        obj = msgpack.unpackb(payload, raw=False)
        return str(obj.get("source", "?"))
    except Exception:
        return "?"


def log_topics(reader: LogReader) -> list[str]:
    """The topics a log has: those its nodes publish (header) and those its summary counted."""
    nodes = reader.header.get("nodes") or {}
    counts = (reader.summary or {}).get("counts")
    return sorted({t for info in nodes.values() for t in info.get("publishes") or []}
                  | set(counts if isinstance(counts, dict) else {}))


def _check_replay_args(args: argparse.Namespace) -> None:
    """The numbers of `gambol replay`: refused before the log is replayed, naming the option."""
    def finite(option: str, v: float | None, low: float | None = 0.0) -> None:
        if v is not None and not (math.isfinite(v) and (low is None or v >= low)):
            raise LogError(f"{option} {v:g}: must be a finite number" + (f" >= {low:g}" if low is not None else ""))

    if not (math.isfinite(args.rate) and args.rate >= 0):
        raise LogError(f"--rate {args.rate:g}: must be a finite number >= 0 (0 = as fast as possible)")
    finite("--start", args.start, None)
    finite("--end", args.end, None)
    if args.start is not None and args.end is not None and args.end < args.start:
        raise LogError(f"--end {args.end:g} is before --start {args.start:g}")
    finite("--wait-timeout", args.wait_timeout)
    finite("--linger", args.linger)


def run(args: argparse.Namespace) -> int:
    from gambol.supervisor import make_run_dir

    try:
        _check_replay_args(args)
        with LogReader(args.log) as reader:
            known = log_topics(reader)
        unknown = [t for t in args.topics or [] if t not in known]
        if unknown:
            raise LogError(f"--topics {' '.join(unknown)}: not in the log {args.log} (its topics: "
                           f"{', '.join(known) or 'none'})")
    except (OSError, LogError) as exc:
        print(f"gambol replay: {exc}", file=sys.stderr)
        return 2
    run_dir = make_run_dir(args.run_dir)
    print(f"gambol replay: {args.log} on {run_dir}", file=sys.stderr, flush=True)
    from gambol.supervisor import RunDirBusy

    try:
        out = replay(args.log, run_dir, rate=args.rate, topics=args.topics, start=args.start, end=args.end,
                     wait_for=args.wait_for, wait_timeout=args.wait_timeout, linger=args.linger)
    except RunDirBusy as exc:
        print(f"gambol replay: {exc}", file=sys.stderr)
        return 2
    counts = ", ".join(f"{t}={c}" for t, c in sorted(out["topics"].items()))
    print(f"gambol replay: {out['records']} records in {out['wall_time']:.2f} s ({counts})", file=sys.stderr)
    if out["stopped"]:
        s = out["stopped"]
        print(f"gambol replay: log damaged: stopped at byte {s['offset']} (record {s['record']}): {s['reason']}",
              file=sys.stderr)
    elif not out["closed_cleanly"]:
        print("gambol replay: the log has no end marker (the recorder did not close it); replayed all of it",
              file=sys.stderr)
    if args.json:
        print(json.dumps(out))
    return 1 if out["stopped"] else 0
