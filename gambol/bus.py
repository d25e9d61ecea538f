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
from collections.abc import Callable, Iterable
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
# What a lockstep ack may claim (Bus.check_claims): on a topic this bus hears from the participant, no more than it
# received (the ack comes after them on the same connection); on another, no more than this far past its last
# accepted claim (no node publishes a million messages in one tick; 2**62 is a lie, not a burst).
CLAIM_STEP = 1 << 20
# The XPUB reads only subscription notices: `\x01` or `\x00` and a topic name. A frame over this is refused by
# ZeroMQ before it is allocated (that connection is closed: one 100 MB frame took the sim to 363 MB), and a
# longer name is none this node publishes; ZeroMQ keeps every subscribed name in its trie (2000 names of 20 KB
# took the sim to 1.7 GB). The limit holds for the handshake's frames too: CURVE's INITIATE is ~300 bytes (256
# refused it).
XPUB_MAX_NOTICE = 512
# The latest-value re-send to a newcomer goes to every subscriber of the topic (an XPUB cannot send to one): at
# most once per topic in this many seconds, the later ones of a burst deferred to its end, not dropped, so every
# late joiner still gets the current value (a subscribe/unsubscribe loop made the sim re-send its State 146,000
# times to every controller).
RESEND_MIN_S = 0.05
XPUB_DRAIN = 2000  # subscription notices read per poll at most: a flood of them cannot hold the node's loop
# Connection checks (Bus.check_connections): a connection ZeroMQ closed for a protocol error (a frame over
# ZMQ_MAXMSGSIZE) without reconnecting is reconnected once it has stayed down this long.
CHECK_EVERY_S = 0.2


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
    monitor: Any = None        # ZeroMQ's socket monitor: disconnects, retries (Bus.check_connections)
    down_since: float | None = None  # disconnected, and ZeroMQ did not say it retries
    cuts: int = 0              # times ZeroMQ closed this connection for good and the bus reconnected it


_MON_EVENTS = int(zmq.EVENT_DISCONNECTED | zmq.EVENT_CONNECT_RETRIED | zmq.EVENT_HANDSHAKE_SUCCEEDED)
_EV_DISCONNECTED = int(zmq.EVENT_DISCONNECTED)


class Bus:
    """The sockets of one node. Not thread-safe: use it from the node's loop only.

    ``peers`` maps node ids to the endpoints they bind (the node config's ``peers``): a message that comes in
    on a peer's connection must carry that peer's id as its `source`, else it is counted as ``forged`` and
    dropped. A connection to an endpoint no peer is named for (a tool, a replay of a recording) is trusted
    for the sources it carries, except the names of configured peers. ``strict_kinds``: drop (as malformed)
    a message whose kind is not the one the topic table names for its topic (node runtimes set it).
    ``publishes``: the (wire) topics this node publishes; a subscription to any other is not counted and gets no
    re-send (it is counted in ``hostile``). None: any topic (a tool's bus).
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
        publishes: Iterable[str] | None = None,
        sink: Callable[[str, bytes, dict[str, Any]], None] | None = None,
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
        self.sink = sink  # (topic, payload, message) of every accepted message: the recorder's log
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
        self._init_guards(publishes)
        self._auth = None
        self._curve = curve
        self.pub: zmq.Socket | None = None
        self.endpoint = bind
        if bind:
            self.pub = self.ctx.socket(zmq.XPUB)
            self.pub.setsockopt(zmq.XPUB_VERBOSE, 1)
            self.pub.setsockopt(zmq.LINGER, 200)
            self.pub.setsockopt(zmq.MAXMSGSIZE, XPUB_MAX_NOTICE)  # it receives subscription notices only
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
        self._ep_of: dict[str, str] = dict(peers or {})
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
    def _init_guards(self, publishes: Iterable[str] | None) -> None:
        """The bookkeeping against misbehaving peers (shared with gambol.inprocess_bus.LocalBus)."""
        self._publishes: set[str] | None = None if publishes is None else \
            {self._wire.get(t, t) for t in publishes} | {"events", "_hb", "_ack", "_log"}
        # what this node's XPUB refused: notices that are not a subscription, or name a topic it does not publish;
        # subscriptions whose re-send was merged into one already due (RESEND_MIN_S); ZeroMQ's cuts of its
        # connections (check_connections); refused lockstep ack claims (check_claims)
        self.hostile: dict[str, int] = {"notices_refused": 0, "resends_merged": 0, "connection_cuts": 0,
                                        "claims_refused": 0}
        self._resent_at: dict[str, float] = {}
        self._resend_due: set[str] = set()
        self._claims: dict[tuple[str, str], int] = {}  # the last accepted ack claim per (participant, topic)
        self._cut_pending: dict[int, float] = {}      # id(conn) -> until when its next gap is the cut message
        self._next_check = 0.0

    def hostile_counts(self) -> dict[str, int]:
        """The misbehaviour counters that are not zero (a node's stats file, under ``bus``)."""
        return {k: v for k, v in self.hostile.items() if v}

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
        # allocating it, but it treats that as a protocol error and closes the connection for good (libzmq 4.3.5
        # does not reconnect after one): check_connections sees that on the socket's monitor, counts it and
        # reconnects. The topics' own, smaller max_bytes are checked in _accept instead: dropped and counted as
        # `oversize`, the connection stays. (A 10 MB frame costs one short-lived 10 MB buffer; glibc maps and
        # unmaps it.)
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
        monitor = sock.get_monitor_socket(_MON_EVENTS)
        sock.connect(ep)
        conn = _Conn(ep, self._peer_of.get(ep), sock, max_bytes, hwm, monitor=monitor)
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

    def check_connections(self, now: float | None = None) -> None:
        """Reconnect a connection ZeroMQ closed for good (at most every CHECK_EVERY_S; poll and the node's
        heartbeat call it).

        A frame over ZMQ_MAXMSGSIZE (or another protocol error) makes libzmq 4.3 close that connection and not
        reconnect: the sender was cut off for the rest of the run, nothing counted. The socket monitor says it:
        a disconnect after which ZeroMQ does not retry (an ordinary disconnect, a peer that ended, is followed at
        once by a retry). Such a connection is counted (``connection_cuts``), logged once, and connected again;
        the message it was cut for is counted as ``oversize`` on the topic of the sender's next gap within 5 s
        (not `_hb` or `_ack`: those go on meanwhile), and what the sender sent meanwhile shows as that gap."""
        if now is None:
            now = time.monotonic()
        if now < self._next_check:
            return
        self._next_check = now + CHECK_EVERY_S
        for conn in self._conns.values():
            mon = conn.monitor
            if mon is None:
                continue
            while True:
                try:
                    frames = mon.recv_multipart(_NOBLOCK)
                except zmq.Again:
                    break
                except zmq.ZMQError:
                    break
                ev = int.from_bytes(frames[0][:2], "little") if frames and len(frames[0]) >= 2 else 0
                if ev == _EV_DISCONNECTED:
                    conn.down_since = now
                else:  # ZeroMQ retries by itself, or the connection is up
                    conn.down_since = None
            # down since an earlier check (its retry would have been reported with the disconnect): cut for good
            if conn.down_since is not None and conn.down_since < now:
                self._reconnect_cut(conn, now)

    def _reconnect_cut(self, conn: _Conn, now: float) -> None:
        conn.down_since = None
        conn.cuts += 1
        self.hostile["connection_cuts"] += 1
        who = f"'{conn.peer}'" if conn.peer is not None else "an unnamed publisher"
        reason = (f"the connection from {who} ({conn.endpoint}) was closed by ZeroMQ: a message over the "
                  f"{conn.max_bytes} byte ceiling (ZMQ_MAXMSGSIZE) or a protocol error; reconnected, the message is "
                  f"dropped (counted as oversize) and what {who} sent meanwhile is counted as a gap")
        if conn.cuts == 1 or conn.cuts % 100 == 0:
            log.warning("%s: %s (%d so far)", self.node_id, reason, conn.cuts)
        self.errors.append(reason)
        del self.errors[:-50]
        try:
            conn.sock.disconnect(conn.endpoint)
        except zmq.ZMQError:  # ZeroMQ already forgot it
            pass
        conn.sock.connect(conn.endpoint)  # the SUB sends its subscriptions again on the new connection
        self._cut_pending[id(conn)] = now + 5.0

    def _cut_message(self, st: TopicStats, key: tuple[str, str], seq: int) -> None:
        """The first message of a reconnected connection: a gap before it holds the message it was cut for."""
        conn = self._cur
        until = self._cut_pending.get(id(conn))
        if until is None:
            return
        last = self._last_seen.get(key)
        if time.monotonic() > until:
            del self._cut_pending[id(conn)]  # no gap to put it on: counted in connection_cuts only
        elif key[1] not in ("_hb", "_ack") and last is not None and seq > last + 1:
            # (not the runtime's heartbeats and acks: they go on while the connection is down, and are small)
            del self._cut_pending[id(conn)]
            st.oversize += 1  # already in dropped (the gap); not a gap of its own if it was the only one lost
            if seq == last + 2:
                st.gaps -= 1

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
        seq = self._seq.get(topic, 0) + 1
        payload = codec.encode(kind, seq, stamp, self.node_id, fields)
        self._seq[topic] = seq   # claimed once encoded: a message that cannot be encoded leaves no gap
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

    def _conn_for_peer(self, peer: str) -> Any:
        """The connection this bus hears ``peer`` on, or None."""
        ep = self._ep_of.get(peer)
        return self._conns.get(ep) if ep is not None else None

    def check_claims(self, source: str, published: Any) -> tuple[dict[str, int], list[str]]:
        """A lockstep ack's ``published`` ({topic: last seq}) as far as it can be true, and why any claim was not.

        On a topic this bus hears from ``source`` a claim may not pass what was received from it: its ack comes
        after those messages on the same connection, so anything higher is a lie (it would make every participant
        wait for messages that never come). On another topic (the sim does not read `events`) a claim may not
        run more than CLAIM_STEP past the last accepted one. A refused claim keeps that bound's value (what was
        received, or the last accepted claim); a key or value of the wrong type is left out. The honest map is
        returned as it came (the same object)."""
        conn = self._conn_for_peer(source)
        heard = conn.topics if conn is not None else ()
        seen, claims = self._last_seen, self._claims
        bad: list[str] | None = None
        for t, c in published.items() if type(published) is dict else ():
            if type(t) is not str or type(c) is not int or not 0 <= c < SEQ_LIMIT:
                bad = bad or []
                bad.append(f"'{str(t)[:64]}': {str(c)[:64]} is not a topic and a seq")
                continue
            key = (source, t)
            if t in heard:
                limit = seen.get(key, 0)
                if c > limit:
                    bad = bad or []
                    bad.append(f"'{t}' up to seq {c}, but {limit} is the last received from it")
            else:
                limit = claims.get(key, 0) + CLAIM_STEP
                if c > limit:
                    bad = bad or []
                    bad.append(f"'{t}' up to seq {c}, more than {CLAIM_STEP} past its last claim "
                               f"{limit - CLAIM_STEP}")
                else:
                    claims[key] = c
        if bad is None:
            return published, []
        self.hostile["claims_refused"] += len(bad)
        out: dict[str, int] = {}
        for t, c in published.items() if type(published) is dict else ():
            if type(t) is not str or type(c) is not int or not 0 <= c < SEQ_LIMIT:
                continue
            key = (source, t)
            if t in heard:
                out[t] = min(c, seen.get(key, 0))
            else:
                out[t] = claims.get(key, 0) if c > claims.get(key, 0) + CLAIM_STEP else c
        return out, bad

    def published_seqs(self) -> dict[str, int]:
        return {t: s for t, s in self._seq.items() if not t.startswith("_")}

    # -- receiving -----------------------------------------------------------------------------
    def _service_xpub(self) -> None:
        """Read subscription notices; re-send the last value of latest-value topics to a newcomer."""
        assert self.pub is not None
        self._read_notices(self.pub, self.subscriptions)
        if self._resend_due:
            self._flush_resends()

    def _read_notices(self, sock: zmq.Socket, subs: dict[str, int]) -> None:
        """Count the subscription notices waiting on XPUB ``sock`` into ``subs``; a subscription to a latest-value
        topic makes its last value due for a re-send (_flush_resends). A notice that is not one (`\x01` or
        `\x00` and a topic this node publishes) is refused and counted, never acted on."""
        for _ in range(XPUB_DRAIN):
            try:
                note = sock.recv(_NOBLOCK)
            except zmq.Again:
                return
            topic = self._notice_topic(note)
            if topic is None:
                continue
            if note[0] == 1:
                subs[topic] = subs.get(topic, 0) + 1
                if topic not in self._last_payload:
                    continue
                if topic not in self._resend_due:
                    self._resend_due.add(topic)
                    continue
                # a re-send of this topic is due already: this newcomer gets that one
                n = self.hostile["resends_merged"] = self.hostile.get("resends_merged", 0) + 1
                if n == 1000 or n % 100000 == 0:
                    log.warning("%s: subscriptions to '%s' keep arriving (a subscribe/unsubscribe loop?): its "
                                "latest value is re-sent at most every %g s (%d re-sends merged so far)",
                                self.node_id, topic, RESEND_MIN_S, n)
            else:
                subs[topic] = max(0, subs.get(topic, 0) - 1)

    def _notice_topic(self, note: bytes) -> str | None:
        """The topic of a subscription notice, or None (refused: counted, one log line for the first)."""
        why = None
        if not note or note[0] not in (0, 1):
            why = "not a subscription notice"
        else:
            try:
                topic = note[1:].decode()
            except UnicodeDecodeError:
                topic, why = "", "a topic name that is not UTF-8"
            pubs = self._publishes
            if why is None and pubs is not None and topic not in pubs and topic not in self._seq \
                    and not (topic == "" or any(t.startswith(topic) for t in pubs)):
                why = f"topic '{topic[:64]}', which this node does not publish"
            if why is None:
                return topic
        n = self.hostile["notices_refused"] = self.hostile["notices_refused"] + 1
        if n == 1 or n % 10000 == 0:
            log.warning("%s: refused a subscription notice on its publisher socket: %s (%d so far)",
                        self.node_id, why, n)
        return None

    def _notice_sock(self) -> Any:
        """The XPUB whose subscribers the latest-value re-sends go to."""
        return self.pub

    def _flush_resends(self, now: float | None = None) -> None:
        """Re-send the last value of each topic a newcomer subscribed to, at most once per RESEND_MIN_S per topic
        (a re-send goes to every subscriber); a topic re-sent too recently waits for the end of its interval."""
        sock = self._notice_sock()
        if sock is None:
            self._resend_due.clear()
            return
        if now is None:
            now = time.monotonic()
        for topic in list(self._resend_due):
            at = self._resent_at.get(topic)
            if at is not None and now - at < RESEND_MIN_S:
                continue
            self._resend_due.discard(topic)
            last = self._last_payload.get(topic)
            if last is None:
                continue
            self._resent_at[topic] = now
            sock.send_multipart((topic.encode(), last))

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
            self._track_dropped(st, topic, _peek_header(frames[1][:_PEEK_OVER]))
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
                self._track_dropped(st, topic, _peek_header(frames[1][:_PEEK_OVER]))
                return None
        if self.strict_kinds and spec.kind and msg["kind"] != spec.kind:
            self._count_malformed(topic, f"topic '{topic}': field 'kind': expected {spec.kind} on this topic, "
                                  f"got {msg['kind']}")
            self._track_dropped(st, topic, (msg["source"], msg["seq"]))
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
        if self._cut_pending:
            self._cut_message(st, (src, topic), seq)
        if not self._track(st, (src, topic), seq):
            return None
        st.received += 1
        if self.sink is not None:
            self.sink(topic, frames[1], msg)
        return topic, msg

    def _track_dropped(self, st: TopicStats, topic: str, head: tuple[str, int] | None) -> None:
        """A message dropped as oversize or malformed, sent by the connection's own peer, whose header names the
        seq that comes next: it is tracked, so the next message shows no gap for it (it is counted once, as what
        it was). Any other seq it names is not believed: a broken message must not move the baseline."""
        conn = self._cur
        if head is None or conn is None or head[0] != conn.peer:
            return
        key = (head[0], topic)
        last = self._last_seen.get(key)
        if last is not None and head[1] == last + 1:
            self._last_seen[key] = head[1]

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
            # who sent it is the connection it came in on (a malformed message's own `source` proves nothing)
            conn = self._cur
            sender = "" if conn is None else f" from {conn.peer or 'an unnamed peer'} ({conn.endpoint})"
            log.warning("%s: dropped a malformed message%s (%d so far): %s", self.node_id, sender, st.malformed,
                        reason)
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
        if self._resend_due:
            self._flush_resends()
        if self._conns and time.monotonic() >= self._next_check:  # a connection cut off gets no traffic
            self.check_connections()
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
            _close_monitor(c)
            c.sock.close(linger=0)
        if self.pub is not None:
            self.pub.close(linger=200)
        if self._auth is not None:
            self._auth.stop()


def _close_monitor(conn: Any) -> None:
    """End a connection's socket monitor (before its socket closes)."""
    mon = getattr(conn, "monitor", None)
    if mon is None:
        return
    conn.monitor = None
    try:
        conn.sock.disable_monitor()
    except zmq.ZMQError:
        pass
    mon.close(linger=0)
