"""Typed publish/subscribe over ZeroMQ, as docs/protocol.md describes.

One XPUB socket per node for everything it publishes (so subscriptions are visible: the handshake
and the late-joiner re-send need that), and one SUB socket per publisher endpoint it listens to (a
"connection"): the connection a message came in on says who really sent it (the node the config names
for that endpoint), whatever its `source` field claims. Sequence numbers per (sender, topic) let a
receiver count what it missed; malformed, oversized and forged payloads are counted as dropped on their
topic and logged, never raised. Policies and bounds come from the schema's topic table (codec.topics()).
"""

from __future__ import annotations

import logging
import os
import select
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import msgpack
import zmq

from gambol import codec

log = logging.getLogger("gambol.bus")

LATEST = "latest"
QUEUED = "queued"

# Policies of the well-known topics, from the schema's topic table (docs/protocol.md section 6); anything else
# is queued.
DEFAULT_POLICIES: dict[str, str] = {t: spec.policy for t, spec in codec.topics().items() if spec.policy == LATEST}
# A seq jump of more than this is no plausible loss (2**32 messages at 150k/s is 8 hours): it counts as one gap
# and one lost message, the new baseline, so a hostile or corrupt counter cannot overflow the dropped count.
MAX_GAP = 2**32
SEQ_LIMIT = 2**63  # seq is a signed 64-bit integer >= 1 (the C++ runtime reads it as int64_t)
_NOBLOCK = int(zmq.NOBLOCK)
_zmq_poll = zmq.zmq_poll


@dataclass
class TopicStats:
    published: int = 0
    received: int = 0
    dropped: int = 0
    superseded: int = 0
    duplicates: int = 0
    malformed: int = 0
    restarts: int = 0
    gaps: int = 0       # seq jumps (each counted in dropped with its size, at most MAX_GAP)
    oversize: int = 0   # payloads over the topic's max_bytes, dropped unread (also in dropped)
    forged: int = 0     # a source that is not the connection's sender (also in dropped)
    throttled: int = 0  # times a connection hit this topic's burst in one tick and waited for the next

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


@dataclass
class CurveConfig:
    """CURVE keys: every XPUB is a server with ``server_secret``; every SUB a client with its own pair."""

    server_public: bytes
    server_secret: bytes
    client_public: bytes
    client_secret: bytes
    allowed_clients: list[bytes] = field(default_factory=list)

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CurveConfig:
        def b(k: str) -> bytes:
            return d[k].encode() if isinstance(d[k], str) else d[k]

        return cls(b("server_public"), b("server_secret"), b("client_public"), b("client_secret"),
                   [c.encode() if isinstance(c, str) else c for c in d.get("allowed_clients", [])])


_PEEK_OVER = 1 << 20  # a payload larger than this is kept as a ZeroMQ frame, never copied (see _Oversize)
_TRIM_OVER = 1 << 20  # after dropping a payload larger than this, give the freed heap back to the OS


class _Oversize:
    """A payload too large to copy: its length, and its first bytes on slicing (header peek)."""

    def __init__(self, frame: zmq.Frame) -> None:
        self.frame = frame
        self.n = len(frame)
        self.head = bytes(memoryview(frame.buffer)[:256])

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, sl: slice) -> bytes:
        return self.head


def _peek_header(head: bytes) -> tuple[str, int] | None:
    """(source, seq) from the first bytes of a payload (encoders write the header first), if they are there."""
    try:
        up = msgpack.Unpacker(raw=False, strict_map_key=True)
        up.feed(head)
        n = up.read_map_header()
        got: dict[str, Any] = {}
        for _ in range(min(n, 4)):
            k = up.unpack()
            got[k] = up.unpack()
    except Exception:  # truncated or not a map: no header to use
        return None
    src, seq = got.get("source"), got.get("seq")
    if type(src) is str and type(seq) is int and 0 < seq < SEQ_LIMIT:
        return src, seq
    return None


def _trim_heap() -> None:
    """glibc's malloc_trim: return freed heap pages to the OS. One huge message freed in the middle of the heap
    otherwise stays resident for the rest of the run (measured: +20 MB for one 10 MB message)."""
    global _malloc_trim
    if _malloc_trim is None:
        try:
            import ctypes

            _malloc_trim = ctypes.CDLL("libc.so.6").malloc_trim
        except (OSError, AttributeError):
            _malloc_trim = False
    if _malloc_trim:
        _malloc_trim(0)


_malloc_trim: Any = None


@dataclass(eq=False)
class _Conn:
    """One SUB socket connected to one publisher endpoint: who sent a message is the connection it came in on."""

    endpoint: str
    peer: str | None  # the node the config names for this endpoint; None: not named (tools, replays)
    sock: zmq.Socket
    max_bytes: int
    hwm: int
    topics: set[str] = field(default_factory=set)
    handled: dict[str, int] = field(default_factory=dict)  # messages per topic this tick (burst budget)
    paused: bool = False


class Bus:
    """The sockets of one node. Not thread-safe: use it from the node's loop only.

    ``peers`` maps node ids to the endpoints they bind (the node config's ``peers``): a message that comes in
    on a peer's connection must carry that peer's id as its `source`, else it is counted as ``forged`` and
    dropped. A connection to an endpoint no peer is named for (a tool, a replay of a recording) is trusted
    for the sources it carries, except the names of configured peers. ``strict_kinds``: drop (as malformed)
    a message whose kind is not the one the topic table names for its topic (node runtimes set it).
    """

    def __init__(
        self,
        node_id: str,
        bind: str | None,
        subscribe: dict[str, list[str]] | None = None,
        *,
        policies: dict[str, str] | None = None,
        curve: CurveConfig | None = None,
        context: zmq.Context | None = None,
        io_cpus: list[int] | None = None,
        peers: dict[str, str] | None = None,
        strict_kinds: bool = False,
        namespace: str = "",
    ) -> None:
        self.node_id = node_id
        # bound to one character (docs/multi.md): the node says `state`, `targets`, ...; on the wire (and in
        # everything the bus counts or names: stats, seqs, barriers) they are `red/state`, `red/targets`
        self._bind_namespace(namespace)
        if self._wire and policies:
            policies = {self._wire.get(t, t): p for t, p in policies.items()}
        self.ctx = context or zmq.Context.instance()
        # The CPUs ZeroMQ's I/O threads may run on (lockstep placement keeps them off the sim's CPU). Takes effect
        # only if this context has no socket yet: its I/O threads start with the first one.
        for cpu in io_cpus or ():
            self.ctx.set(zmq.THREAD_AFFINITY_CPU_ADD, int(cpu))
        self.policies = {**DEFAULT_POLICIES, **(policies or {})}
        self.strict_kinds = strict_kinds
        self.stats: dict[str, TopicStats] = {}
        self._seq: dict[str, int] = {}
        self._last_payload: dict[str, bytes] = {}
        self._topic_bytes: dict[str, bytes] = {}
        self._last_seen: dict[tuple[str, str], int] = {}
        self.peer_last_heard: dict[str, float] = {}
        self.subscriptions: dict[str, int] = {}
        self.errors: list[str] = []
        self.spins = 0  # polls that spun before blocking, and how many of them got a message while spinning
        self.spin_hits = 0
        # realtime tick budget (new_tick): while on, a connection that handled `burst` messages of a topic in this
        # tick waits for the next one; connections of these peers are exempt (lockstep participants)
        self.tick_budget = False
        self.exempt_peers: set[str] = set()
        self._auth = None
        self._curve = curve
        self.pub: zmq.Socket | None = None
        self.endpoint = bind
        if bind:
            self.pub = self.ctx.socket(zmq.XPUB)
            self.pub.setsockopt(zmq.XPUB_VERBOSE, 1)
            self.pub.setsockopt(zmq.LINGER, 200)
            # one socket carries every topic of this node: its mark is the largest of the topics it declares
            # (a node declares them all; a bare Bus, a tool's, gets the table's default)
            sndhwm = max(codec.topic(t).hwm for t in (*policies, "events", "_hb", "_ack")) if policies \
                else codec.topic_defaults().hwm
            self.pub.setsockopt(zmq.SNDHWM, sndhwm)
            if curve is not None:
                self._start_auth(curve)
                self.pub.curve_server = True
                self.pub.curve_publickey = curve.server_public
                self.pub.curve_secretkey = curve.server_secret
            self.pub.bind(bind)
            if bind.startswith("tcp://") and bind.endswith(":0"):
                self.endpoint = self.pub.getsockopt_string(zmq.LAST_ENDPOINT)
        self._peer_of: dict[str, str] = {ep: p for p, ep in (peers or {}).items()}
        self._named = set(self._peer_of.values())
        self._conns: dict[str, _Conn] = {}
        self._conn_of_sock: dict[zmq.Socket, _Conn] = {}
        self._cur: _Conn | None = None  # the connection being drained (read by _accept)
        self._trim_due = False
        self._topics: set[str] = set()
        self._topic_names: dict[bytes, str] = {}  # subscribed topic bytes -> name (no decode per message)
        self._latest: set[str] = set()  # subscribed latest-value topics
        self._specs: dict[str, codec.TopicSpec] = {}
        # every connection's socket options are fixed before it connects: group the topics by endpoint first
        by_ep: dict[str, list[str]] = {}
        for topic, endpoints in (subscribe or {}).items():
            for ep in endpoints:
                by_ep.setdefault(ep, []).append(topic)
        for ep, ts in by_ep.items():
            self._connect(ep, ts)
        for topic, endpoints in (subscribe or {}).items():
            self.add_subscription(topic, endpoints)
        self._rebuild_items()

    # -- setup -------------------------------------------------------------------------------
    def _start_auth(self, curve: CurveConfig) -> None:
        from zmq.auth.thread import ThreadAuthenticator

        self._auth = ThreadAuthenticator(self.ctx, log=logging.getLogger("gambol.auth"))
        self._auth.start()
        allowed = set(curve.allowed_clients) | {curve.client_public}

        class _Keys:
            def callback(self, domain: str, key: bytes) -> bool:  # noqa: D401 - zmq.auth interface
                ok = key in allowed
                if not ok:
                    log.warning("refused a CURVE peer with an unknown public key")
                return ok

        self._auth.configure_curve_callback(domain="*", credentials_provider=_Keys())

    def _connect(self, ep: str, topics: Iterable[str]) -> _Conn:
        """The connection to ``ep``, made with the bounds of ``topics`` if it is new."""
        conn = self._conns.get(ep)
        if conn is not None:
            return conn
        specs = [codec.topic(t) for t in topics]
        # ZMQ_MAXMSGSIZE is the hard ceiling (topic_defaults.max_bytes): ZeroMQ refuses a frame over it before
        # allocating it, but it treats that as a protocol error and closes the connection for good (libzmq 4.3 does
        # not reconnect after one), so the sender would be cut off and nothing counted per topic. The topics'
        # own, smaller max_bytes are checked in _accept instead: dropped and counted as `oversize`, the
        # connection stays. (A 10 MB frame costs one short-lived 10 MB buffer; glibc maps and unmaps it.)
        max_bytes = codec.topic_defaults().max_bytes
        hwm = max((sp.hwm for sp in specs), default=codec.topic_defaults().hwm)
        sock = self.ctx.socket(zmq.SUB)
        sock.setsockopt(zmq.LINGER, 0)
        sock.setsockopt(zmq.RCVHWM, hwm)
        sock.setsockopt(zmq.MAXMSGSIZE, max_bytes)
        # A peer that binds after this connects (nodes start in parallel) is retried every 10 ms, not ZeroMQ's
        # 100 ms: in lockstep the first tick waits for it. A peer that stays away backs off to 1 s.
        sock.setsockopt(zmq.RECONNECT_IVL, 10)
        sock.setsockopt(zmq.RECONNECT_IVL_MAX, 1000)
        if self._curve is not None:
            sock.curve_serverkey = self._curve.server_public
            sock.curve_publickey = self._curve.client_public
            sock.curve_secretkey = self._curve.client_secret
        sock.connect(ep)
        conn = _Conn(ep, self._peer_of.get(ep), sock, max_bytes, hwm)
        self._conns[ep] = conn
        self._conn_of_sock[sock] = conn
        return conn

    def add_subscription(self, topic: str, endpoints: Iterable[str]) -> None:
        """Subscribe ``topic`` on the connections to ``endpoints`` (made if new: they take this topic's bounds)."""
        new_conn = False
        for ep in endpoints:
            new_conn |= ep not in self._conns
            conn = self._connect(ep, [topic])
            if topic not in conn.topics:
                conn.sock.setsockopt(zmq.SUBSCRIBE, topic.encode())
                conn.topics.add(topic)
        if topic not in self._topics:
            self._topics.add(topic)
            self._topic_names[topic.encode()] = topic
            self._specs[topic] = codec.topic(topic)
            if self.policies.get(topic, QUEUED) == LATEST:
                self._latest.add(topic)
            self.stats.setdefault(topic, TopicStats())
        if new_conn and hasattr(self, "_poll_items"):
            self._rebuild_items()

    def drop_subscription(self, topic: str) -> None:
        """Unsubscribe ``topic`` on every connection (messages already queued are still delivered)."""
        for conn in self._conns.values():
            if topic in conn.topics:
                conn.sock.setsockopt(zmq.UNSUBSCRIBE, topic.encode())
                conn.topics.discard(topic)

    def _rebuild_items(self) -> None:
        """The poll list: every connection not waiting for the next tick, then the XPUB (subscription notices)."""
        self._sub_items = [(c.sock, zmq.POLLIN) for c in self._conns.values() if not c.paused]
        self._poll_items = self._sub_items + ([(self.pub, zmq.POLLIN)] if self.pub is not None else [])
        # the sockets' signalling fds, for waits shorter than zmq_poll's whole milliseconds
        self._fds = [sock.getsockopt(zmq.FD) for sock, _ in self._poll_items]

    def new_tick(self) -> None:
        """A control tick begins: every connection gets its burst budget afresh (see ``tick_budget``)."""
        paused = False
        for c in self._conns.values():
            if c.handled:
                c.handled.clear()
            if c.paused:
                c.paused = False
                paused = True
        if paused:
            self._rebuild_items()

    def _bind_namespace(self, namespace: str) -> None:
        """Bound to one character: the plain topic names the node uses <-> the names on the wire."""
        self.namespace = namespace
        self._wire: dict[str, str] = {t: f"{namespace}/{t}" for t in codec.character_topics()} if namespace else {}
        self._local: dict[str, str] = {w: t for t, w in self._wire.items()}

    # -- publishing ----------------------------------------------------------------------------
    def publish(self, topic: str, kind: str, stamp: float, fields: dict[str, Any]) -> int:
        """Encode and send one message; returns its seq."""
        assert self.pub is not None, f"node {self.node_id} has no publisher socket"
        if self._wire:
            topic = self._wire.get(topic, topic)
        seq = self.claim_seq(topic)
        payload = codec.encode(kind, seq, stamp, self.node_id, fields)
        self.send_raw(topic, payload)
        return seq

    def claim_seq(self, topic: str) -> int:
        """The seq of the next message on ``topic``, for a payload encoded elsewhere and sent with send_raw."""
        if self._wire:
            topic = self._wire.get(topic, topic)
        seq = self._seq.get(topic, 0) + 1
        self._seq[topic] = seq
        return seq

    def send_raw(self, topic: str, payload: bytes) -> None:
        """Send an already encoded payload (counted as published on ``topic``)."""
        pub = self.pub
        assert pub is not None
        if self._wire:
            topic = self._wire.get(topic, topic)
        tb = self._topic_bytes.get(topic)
        if tb is None:
            tb = self._topic_bytes[topic] = topic.encode()
        # two plain sends instead of send_multipart (whose per-frame Python checks cost ~1.5 us a message);
        # blocking XPUB sends never raise zmq.Again
        pub.send(tb, zmq.SNDMORE)
        pub.send(payload)
        st = self.stats.get(topic)
        if st is None:
            st = self.stats[topic] = TopicStats()
        st.published += 1
        if self.policies.get(topic, QUEUED) == LATEST:
            self._last_payload[topic] = payload

    @property
    def subscribed_topics(self) -> frozenset[str]:
        return frozenset(self._topics)

    def last_seq(self, topic: str) -> int:
        return self._seq.get(self._wire.get(topic, topic), 0)

    def last_seen(self, source: str, topic: str) -> int:
        """The last seq received from ``source`` on ``topic`` (0 if none)."""
        return self._last_seen.get((source, topic), 0)

    def barrier_behind(self, barrier: dict[str, dict[str, int]], me: str) -> dict[tuple[str, str], int]:
        """What of a lockstep barrier ({source: {topic: seq}}) has not arrived here yet: the (source, topic) this
        bus subscribes to (not ``state``, not ``me``'s own) whose last seq seen is below the barrier's. Called
        once a participant's tick, so it reads the tables directly (no frozenset, no call per key)."""
        seen, topics = self._last_seen, self._topics
        return {(src, t): seq for src, ts in barrier.items() if src != me for t, seq in ts.items()
                if t in topics and t != "state" and seen.get((src, t), 0) < seq}

    def published_seqs(self) -> dict[str, int]:
        return {t: s for t, s in self._seq.items() if not t.startswith("_")}

    # -- receiving -----------------------------------------------------------------------------
    def _service_xpub(self) -> None:
        """Read subscription notices; re-send the last value of latest-value topics to a newcomer."""
        assert self.pub is not None
        while True:
            try:
                note = self.pub.recv(zmq.NOBLOCK)
            except zmq.Again:
                return
            if not note:
                continue
            topic = note[1:].decode(errors="replace")
            if note[0] == 1:
                self.subscriptions[topic] = self.subscriptions.get(topic, 0) + 1
                last = self._last_payload.get(topic)
                if last is not None:
                    self.pub.send_multipart((topic.encode(), last))
            elif note[0] == 0:
                self.subscriptions[topic] = max(0, self.subscriptions.get(topic, 0) - 1)

    def _accept(self, frames: list[bytes], now: float, msg: dict[str, Any] | None = None
                ) -> tuple[str, dict[str, Any]] | None:
        """Check one message read from connection ``self._cur``; the decoded message, or None (counted).
        ``msg``: the payload's message, already decoded (an in-process sender's, gambol.inprocess_bus): every
        check but the decoding itself is made as for the payload."""
        if len(frames) != 2:
            topic = frames[0].decode(errors="replace") if frames else "?"
            self._count_malformed(topic, f"expected 2 frames, got {len(frames)}")
            return None
        topic = self._topic_names.get(frames[0])  # type: ignore[call-overload]
        if topic is None:
            return None  # prefix match of a longer topic name: not ours, not a drop
        spec = self._specs[topic]
        st = self.stats[topic]
        size = len(frames[1])
        if size > spec.max_bytes:
            st.oversize += 1
            self._count_bad(st, topic, f"topic '{topic}': payload of {size} bytes is over the topic's "
                            f"max_bytes {spec.max_bytes}", st.oversize)
            # its seq, if the header says one and the sender is the connection's: the next message then shows no
            # gap for this one (it is counted once, as oversize)
            head = _peek_header(frames[1][:_PEEK_OVER])
            conn = self._cur
            if head is not None and conn is not None and head[0] == conn.peer:
                self._track(st, (head[0], topic), head[1])
            if size > _TRIM_OVER:
                frames[1] = b""
                self._trim_due = True  # once the frame is freed (end of this poll)
            return None
        if msg is None:
            if type(frames[1]) is _Oversize:  # large but within this topic's bound: copied after all
                frames[1] = frames[1].frame.bytes  # type: ignore[union-attr]
            try:
                msg = codec.decode(topic, frames[1])
            except codec.DecodeError as exc:
                self._count_malformed(topic, str(exc))
                return None
        if self.strict_kinds and spec.kind and msg["kind"] != spec.kind:
            self._count_malformed(topic, f"topic '{topic}': field 'kind': expected {spec.kind} on this topic, "
                                  f"got {msg['kind']}")
            return None
        src = msg["source"]
        conn = self._cur
        real = conn.peer if conn is not None else None
        if (src != real) if real is not None else (src in self._named):
            st.forged += 1
            sender = f"'{real}'" if real is not None else (conn.endpoint if conn is not None else "?")
            self._count_bad(st, topic, f"topic '{topic}': a message claiming source '{src}' came from {sender}: "
                            f"dropped", st.forged)
            return None
        seq = msg["seq"]
        if not 0 < seq < SEQ_LIMIT:
            self._count_malformed(topic, f"topic '{topic}': field 'seq': {seq} is not in 1 .. 2**63-1")
            return None
        self.peer_last_heard[src] = now
        if not self._track(st, (src, topic), seq):
            return None
        st.received += 1
        return topic, msg

    def _track(self, st: TopicStats, key: tuple[str, str], seq: int) -> bool:
        """Sequence bookkeeping of one message from a checked sender; False for a duplicate (to be ignored)."""
        last = self._last_seen.get(key)
        if last is not None and seq != last + 1:
            if seq > last:
                st.gaps += 1
                st.dropped += min(seq - last - 1, MAX_GAP)
            elif seq == last:
                st.duplicates += 1  # a latest-value re-send to a newcomer that this receiver had already
                return False
            else:
                st.restarts += 1  # the publisher restarted (or its counter went back): the new baseline
        self._last_seen[key] = seq
        return True

    def _count_bad(self, st: TopicStats, topic: str, reason: str, n: int) -> None:
        st.dropped += 1
        if n <= 5 or n % 1000 == 0:
            log.warning("%s: %s (%d so far)", self.node_id, reason, n)
        self.errors.append(reason)
        del self.errors[:-50]

    def _count_malformed(self, topic: str, reason: str) -> None:
        st = self.stats.setdefault(topic, TopicStats())
        st.malformed += 1
        st.dropped += 1
        if st.malformed <= 5 or st.malformed % 1000 == 0:
            log.warning("%s: dropped a malformed message (%d so far): %s", self.node_id, st.malformed, reason)
        self.errors.append(reason)
        del self.errors[:-50]

    def poll(self, timeout_ms: float, spin_us: float = 0.0) -> list[tuple[str, dict[str, Any]]]:
        """Wait up to ``timeout_ms`` for traffic; return every decoded message now available.

        Latest-value topics keep only the newest message per (source, topic) in one batch; the older
        ones count as superseded. Queued topics keep every message, in arrival order per connection.

        ``spin_us``: when nothing is waiting yet, check without blocking for up to this many microseconds
        before blocking. An answer that comes within the spin is picked up without a thread wake-up (~50-100
        us when the CPU it sleeps on is idle); a quiet socket costs at most ``spin_us`` of CPU per call.
        Whether to spin is the caller's policy (gambol.node.Spin decides it from measured contention).
        """
        # zmq_poll on the raw item list: pyzmq's getsockopt(EVENTS) and recv_multipart look each option up in
        # a Python enum (~0.5 us a call), which added up to a third of this runtime's per-message cost
        spin = spin_us > 0.0 and timeout_ms > 0.0
        ready = _zmq_poll(self._poll_items, 0) if spin or timeout_ms < 1.0 else None
        if not ready and spin:
            t0 = time.perf_counter()
            ready = self._spin(t0 + min(spin_us * 1e-6, timeout_ms * 1e-3))
            timeout_ms -= (time.perf_counter() - t0) * 1e3
            self.spins += 1
            self.spin_hits += bool(ready)
            if not ready and timeout_ms <= 0.0:
                return []
        if not ready and 0.0 < timeout_ms < 1.0:
            # zmq_poll counts whole milliseconds (0 would return at once and make the caller spin for the rest
            # of its wait); select() on the sockets' fds waits microseconds, then zmq_poll says what is there
            select.select(self._fds, [], [], timeout_ms * 1e-3)
            ready = _zmq_poll(self._poll_items, 0)
        elif not ready and (timeout_ms >= 1.0 or timeout_ms < 0.0):
            # whole milliseconds, truncated, and negative = no limit: as zmq.Poller.poll does
            ready = _zmq_poll(self._poll_items, int(timeout_ms) if timeout_ms >= 0.0 else -1)
        if not ready:
            return []
        conns = []
        for sock, _ev in ready:
            if sock is self.pub:
                self._service_xpub()
            else:
                conns.append(self._conn_of_sock[sock])
        if not conns:
            return []
        out: list[tuple[str, dict[str, Any]]] = []
        now = time.monotonic()
        latest = self._latest
        superseding = False
        paused = False
        for conn in conns:
            self._cur = conn
            recv = conn.sock.recv
            one = [(conn.sock, zmq.POLLIN)]
            budget = self.tick_budget and conn.peer not in self.exempt_peers
            for n in range(100_000):  # bounded drain
                try:
                    first = recv(_NOBLOCK, copy=False)
                except zmq.Again:
                    break
                frames = [first.bytes]
                more = first.more
                while more:  # a gambol message has two frames; anything else is counted as malformed
                    part = recv(_NOBLOCK, copy=False)
                    # an oversized payload is not copied into Python at all: its first bytes are enough (_accept)
                    frames.append(part.bytes if len(part) <= _PEEK_OVER else _Oversize(part))
                    more = part.more
                got = self._accept(frames, now)
                if got is not None:
                    out.append(got)
                    if got[0] in latest:
                        superseding = True
                if budget and self._spend(conn, frames[0]):
                    paused = True
                    break
                # the usual batch is one or two messages: asking is cheaper than ending on zmq.Again (~3 us); in a
                # long batch (a flood) the one exception at its end is cheaper than asking after every message
                if n < 4 and not _zmq_poll(one, 0):
                    break
        self._cur = None
        if self._trim_due:
            first = part = frames = got = None  # noqa: F841 - the last references to the huge frame
            self._trim_due = False
            _trim_heap()
        if paused:
            self._rebuild_items()
        return self._batch(out, superseding)

    # The two halves of a poll's bookkeeping that Bus.poll and LocalBus.poll share: one call per poll, and one per
    # message only on a connection under the tick budget (none on the lockstep path: participants are exempt).
    def _spend(self, conn: Any, topic_frame: bytes) -> bool:
        """One message of a budgeted connection handled; True: it hit its topic's burst and waits for the next
        tick (new_tick). A flood on one connection must not eat the tick; meanwhile ZeroMQ (or the local queue)
        holds at most its high-water mark."""
        t = self._topic_names.get(topic_frame, "")  # type: ignore[call-overload]
        h = conn.handled[t] = conn.handled.get(t, 0) + 1
        spec = self._specs.get(t)
        if spec is not None and h >= spec.burst:
            self.stats[t].throttled += 1
            conn.paused = True
            return True
        return False

    def _batch(self, out: list[tuple[str, dict[str, Any]]], superseding: bool) -> list[tuple[str, dict[str, Any]]]:
        """A poll's accepted messages as the node gets them: of a latest-value topic only the newest message per
        (source, topic), at its own place (the older ones count as superseded); a character's topics by their
        plain names."""
        if superseding:
            latest = self._latest
            seen: set[tuple[str, str]] = set()
            keep: list[tuple[str, dict[str, Any]]] = []
            for m in reversed(out):
                topic = m[0]
                if topic in latest:
                    key = (m[1]["source"], topic)
                    if key in seen:
                        self.stats[topic].superseded += 1
                        continue
                    seen.add(key)
                keep.append(m)
            if len(keep) != len(out):
                keep.reverse()
                out = keep
        if self._local:
            loc = self._local
            return [(loc.get(t, t), m) for t, m in out]
        return out

    def _spin(self, until: float) -> list:
        """Non-blocking checks until ``until`` (perf_counter seconds); the ready items once there are any.

        Each miss yields the CPU: the message being waited for has to pass through a ZeroMQ I/O thread, and on
        a 2-core machine whose other core runs the answering node that thread may be queued behind this very
        spin. Without the yield it waited out a scheduler slice now and then (ticks of 1-3 ms in the lockstep
        trace); with it the lockstep graph ran 14.7-17.3x against 10.8-14.1x (docs/performance.md)."""
        items = self._poll_items
        clock = time.perf_counter
        yield_ = os.sched_yield
        while True:
            ready = _zmq_poll(items, 0)
            if ready or clock() >= until:
                return ready
            yield_()

    def wait_subscribers(self, expect: dict[str, int], timeout_s: float) -> dict[str, int]:
        """Block until the XPUB has seen ``expect[topic]`` subscriptions per topic; return the shortfall."""
        if self.pub is None:
            return {}
        deadline = time.monotonic() + timeout_s
        while True:
            short = {t: n - self.subscriptions.get(t, 0) for t, n in expect.items()
                     if self.subscriptions.get(t, 0) < n}
            left = deadline - time.monotonic()
            if not short or left <= 0:
                return short
            if self.pub.poll(min(50, left * 1000), zmq.POLLIN):
                self._service_xpub()

    def topic_stats(self) -> dict[str, dict[str, int]]:
        return {t: s.as_dict() for t, s in self.stats.items()}

    def close(self) -> None:
        for c in self._conns.values():
            c.sock.close(linger=0)
        if self.pub is not None:
            self.pub.close(linger=200)
        if self._auth is not None:
            self._auth.stop()
