"""The in-process transport: every Python node of a graph in one process, each on its own greenlet.

A `Hub` runs the nodes cooperatively on one thread (greenlets: a switch is ~1 us and wakes no thread), and a
`LocalBus` per node takes the place of `gambol.bus.Bus`: a publish appends the encoded payload to each local
subscriber's queue, a poll that finds nothing switches to the hub, which resumes a node that has mail (or whose
wait timed out). The payload is the same msgpack the sockets carry and goes through the same checks
(`Bus._accept`: sizes, kinds, forged sources, sequence numbers), so a node sees exactly what it would see over
ZeroMQ and a lockstep run gives the same ``state_hash`` (docs/architecture.md, "In-process composition"). Beside
the payload goes the message decoding it would give, when the sender has it (codec.encode_message): the receiver
checks that instead of unpacking the bytes again.

A C++ node loaded from its twin (gambol.inprocess_cpp) has a LocalBus too. Nodes that are neither stay processes: a
LocalBus whose graph has such a peer also binds its real endpoint (an XPUB, for their subscriptions) and connects
real SUB sockets to theirs; the hub waits on those sockets with ``zmq_poll`` when no greenlet can run.
"""

from __future__ import annotations

import os
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any

import greenlet
import zmq

from gambol import codec
from gambol.bus import LATEST, QUEUED, XPUB_MAX_NOTICE, Bus, TopicStats, _close_monitor, _Conn, _peek_header
from gambol.node import Spin

_zmq_poll = zmq.zmq_poll
_PEEK_HEAD = 256  # the bytes of a payload its (source, seq) header is read from
_NOBLOCK = int(zmq.NOBLOCK)


@dataclass(eq=False)
class _LocalConn:
    """One subscriber's connection to one in-process publisher: who sent a message is the connection's peer."""

    endpoint: str
    peer: str | None
    bus: LocalBus
    # ([topic bytes, payload], message or None): the frames, as ZeroMQ would carry them, and the message already
    # decoded when the sender had it (LocalBus._send): the receiver checks it as the payload, without unpacking
    queue: deque = field(default_factory=deque)
    topics: set[str] = field(default_factory=set)
    handled: dict[str, int] = field(default_factory=dict)
    paused: bool = False
    # its receiver reads only the bytes (a C++ node loaded in process, gambol.inprocess_cpp): no decoded message
    raw_only: bool = False
    # what a publish dropped past the high-water mark, per (source, wire topic): [first, last] seq ranges. The
    # receiver counts a gap when a later message comes; the ones no later message reveals (a flood at the end) are
    # added by its topic_stats, so nothing dropped here goes uncounted
    overflow: dict[tuple[str, str], list[list[int]]] = field(default_factory=dict)
    hwm: int = 1000  # the largest high-water mark of its topics: past it a publish to it is dropped, as ZeroMQ does


class _Task:
    """One greenlet the hub runs: a node's whole life (configure .. shutdown), or the supervisor's loop."""

    def __init__(self, hub: Hub, name: str, fn: Callable[[], int | None]) -> None:
        self.name = name
        self.fn = fn
        self.glet = greenlet.greenlet(self._main, parent=hub.glet)
        self.bus: LocalBus | None = None  # the bus it waits on (mail wakes it), None: only the deadline does
        self.deadline = 0.0               # monotonic seconds; 0: runnable now
        self.returncode: int | None = None
        self.error: BaseException | None = None
        self.kill_requested: int | None = None  # a signal number: end it as a process killed by it would end

    def _main(self) -> None:
        try:
            rc = self.fn()
            self.returncode = int(rc or 0)
        except greenlet.GreenletExit:
            self.returncode = -(self.kill_requested or 9)
        except SystemExit as exc:
            self.returncode = exc.code if isinstance(exc.code, int) else 1
        except BaseException as exc:  # noqa: BLE001 - a node's crash is its exit code, the graph goes on
            self.error = exc
            self.returncode = 1
            import logging
            import traceback

            logging.getLogger(self.name).error("crashed:\n%s", traceback.format_exc())

    @property
    def done(self) -> bool:
        return self.returncode is not None

    def runnable(self, now: float) -> bool:
        if self.kill_requested is not None:
            return True
        if self.bus is not None and self.bus.has_mail():
            return True
        return now >= self.deadline


class Hub:
    """Runs tasks on greenlets of this thread until all have ended; owns the local endpoints."""

    SLICE_S = 0.02  # a task that never waits (a lockstep sim without participants) lets the others run this often

    def __init__(self) -> None:
        self.glet = greenlet.getcurrent()
        self.tasks: list[_Task] = []
        self.current: _Task | None = None
        self.publishers: dict[str, LocalBus] = {}                       # endpoint -> its in-process publisher
        self.subscribers: dict[tuple[str, str], list[_LocalConn]] = {}  # (endpoint, topic) -> connections
        self.local_endpoints: set[str] = set()  # the endpoints of in-process nodes (known before any bus exists)
        self.context: zmq.Context | None = None  # for the sockets to nodes that stay processes
        self.switches = 0
        self.spin: Spin | None = None  # set_spin: the idle wait on processes
        self.spins = 0
        self.spin_hits = 0
        self._next = 0
        self._slice_end = 0.0

    # -- endpoints ---------------------------------------------------------------------------------
    def is_local(self, endpoint: str) -> bool:
        return endpoint in self.local_endpoints

    def bind(self, endpoint: str, bus: LocalBus) -> None:
        self.publishers[endpoint] = bus

    def subscribe(self, endpoint: str, topic: str, conn: _LocalConn) -> None:
        self.subscribers.setdefault((endpoint, topic), []).append(conn)
        pub = self.publishers.get(endpoint)
        if pub is not None:
            pub.resend_latest(topic, conn)

    def subscriber_count(self, endpoint: str, topic: str) -> int:
        return len(self.subscribers.get((endpoint, topic), ()))

    # -- tasks -------------------------------------------------------------------------------------
    def spawn(self, name: str, fn: Callable[[], int | None]) -> _Task:
        task = _Task(self, name, fn)
        self.tasks.append(task)
        return task

    def wait(self, bus: LocalBus | None, timeout_s: float) -> None:
        """From a task: give the thread to the others until ``bus`` has mail or ``timeout_s`` passed."""
        task = self.current
        if task is None:  # called outside the hub's tasks (a tool using a LocalBus directly): just wait
            if timeout_s > 0:
                time.sleep(min(timeout_s, 0.01))
            return
        task.bus = bus
        task.deadline = time.monotonic() + max(0.0, timeout_s)
        self.glet.switch()
        task.bus = None
        task.deadline = 0.0

    def maybe_yield(self) -> None:
        """From a task that polls without waiting: let the others run once its time slice is over."""
        if self.current is not None and time.monotonic() >= self._slice_end:
            self.wait(None, 0.0)

    def run(self) -> None:
        """Until every task has ended: resume one that can run (round robin), else sleep until one can."""
        assert greenlet.getcurrent() is self.glet, "Hub.run must be called from the thread that made the hub"
        tasks = self.tasks
        while True:
            now = time.monotonic()
            n = len(tasks)
            task = None
            alive = False
            for i in range(n):  # twice a lockstep tick: no list or property call per task here
                t = tasks[(self._next + i) % n]
                if t.returncode is not None:
                    continue
                alive = True
                if t.runnable(now):
                    task = t
                    self._next = (self._next + i + 1) % n
                    break
            if task is None:
                if not alive:
                    return
                self._idle([t for t in tasks if not t.done], now)
                continue
            self.current = task
            self._slice_end = now + self.SLICE_S
            self.switches += 1
            try:
                if task.kill_requested is not None and task.glet:
                    task.glet.throw(greenlet.GreenletExit)
                else:
                    task.glet.switch()
            finally:
                self.current = None
            if task.glet.dead and task.returncode is None:  # killed before it ever ran
                task.returncode = -(task.kill_requested or 9)

    def _idle(self, live: list[_Task], now: float) -> None:
        """No task can run: wait for the earliest deadline, or for a socket to a node that is a process."""
        until = min(t.deadline for t in live)
        wait_s = max(0.0, min(until - now, 0.05))
        items = [it for t in live if t.bus is not None for it in t.bus.zmq_items()]
        if items:
            if self.spin is not None and self._spin_idle(items, min(wait_s, 1e-6 * self.spin.us(self))):
                return
            _zmq_poll(items, int(wait_s * 1000))
        elif wait_s > 0:
            time.sleep(wait_s)

    def set_spin(self, budget_us: float) -> None:
        """Busy-poll up to ``budget_us`` before blocking when every task waits on a node that is a process (a
        lockstep graph with C++ controllers): the answer comes within a few hundred microseconds, and a blocked
        poll pays a thread wake-up on top. Adaptive as the nodes' own spin (gambol.node.Spin): it pauses while
        the machine's cores are taken, or while spinning does not pay. 0: block at once."""
        self.spin = Spin(budget_us) if budget_us > 0.0 else None
        if self.spin is not None:
            self.spin.rebase(self)

    def _spin_idle(self, items: list, spin_s: float) -> bool:
        """Non-blocking polls of ``items`` for up to ``spin_s``; whether one became ready (counted in spins and
        spin_hits, which the Spin reads). Each miss yields the CPU to the process being waited for."""
        if spin_s <= 0.0:
            return False
        self.spins += 1
        end = time.perf_counter() + spin_s
        while not _zmq_poll(items, 0):
            if time.perf_counter() >= end:
                return False
            os.sched_yield()
        self.spin_hits += 1
        return True

    def close(self) -> None:
        if self.context is not None:
            self.context.destroy(linger=0)  # every bus is closed by now; a socket left open must not hang the exit
            self.context = None


class LocalBus(Bus):
    """A Bus for a node of an in-process graph: local peers by queues, peers that are processes by ZeroMQ."""

    def __init__(self, hub: Hub, node_id: str, bind: str | None, subscribe: dict[str, list[str]] | None = None, *,
                 policies: dict[str, str] | None = None, peers: dict[str, str] | None = None,
                 strict_kinds: bool = False, external_subscribers: bool = False, namespace: str = "",
                 publishes: Iterable[str] | None = None,
                 sink: Callable[[str, bytes, dict[str, Any]], None] | None = None) -> None:
        """``external_subscribers``: a node that is a process subscribes to this one (bind a real XPUB too).
        ``namespace``: bound to one character, as Bus (its topics by their plain names; docs/multi.md).
        ``publishes``: as Bus (the subscriptions its real XPUB accepts). ``sink``: as Bus's."""
        self.hub = hub
        self.node_id = node_id
        self._bind_namespace(namespace)
        if self._wire and policies:
            policies = {self._wire.get(t, t): p for t, p in policies.items()}
        self.policies = {**_default_policies(), **(policies or {})}
        self.strict_kinds = strict_kinds
        self.sink = sink  # as Bus's (the recorder's log): every accepted message, in process too
        self.stats: dict[str, TopicStats] = {}
        self._seq: dict[str, int] = {}
        self._last_payload: dict[str, bytes] = {}
        self._topic_bytes: dict[str, bytes] = {}
        self._last_seen: dict[tuple[str, str], int] = {}
        self.peer_last_heard: dict[str, float] = {}
        self._zsubscriptions: dict[str, int] = {}
        self.errors: list[str] = []
        self.spins = 0
        self.spin_hits = 0
        self.tick_budget = False
        self.exempt_peers: set[str] = set()
        self._init_guards(publishes)
        self._auth = None
        self._curve = None
        self.endpoint = bind
        # `pub` says "this node publishes" to the node runtime (events, heartbeats); the real XPUB, for nodes that
        # are processes, is `_xpub`
        self.pub = _LocalPub(self) if bind else None  # type: ignore[assignment]
        self._xpub: zmq.Socket | None = None
        self._local_pub = bind is not None
        self._subs_cache: dict[str, list[_LocalConn]] = {}
        if bind:
            hub.bind(bind, self)
            if external_subscribers:
                self.ctx = _context(hub)
                self._xpub = self.ctx.socket(zmq.XPUB)
                self._xpub.setsockopt(zmq.XPUB_VERBOSE, 1)
                self._xpub.setsockopt(zmq.LINGER, 200)
                self._xpub.setsockopt(zmq.MAXMSGSIZE, XPUB_MAX_NOTICE)  # subscription notices only
                self._xpub.setsockopt(zmq.SNDHWM, max(codec.topic(t).hwm for t in (*self.policies, "events", "_hb")))
                self._xpub.bind(bind)
        self._peer_of: dict[str, str] = {ep: p for p, ep in (peers or {}).items()}
        self._ep_of: dict[str, str] = dict(peers or {})
        self._named = set(self._peer_of.values())
        self._conns: dict[str, _Conn] = {}       # zmq connections to nodes that are processes
        self._conn_of_sock: dict[zmq.Socket, _Conn] = {}
        self._lconns: dict[str, _LocalConn] = {}  # queue connections to in-process nodes
        self._cur: Any = None
        self._trim_due = False
        self._topics: set[str] = set()
        self._topic_names: dict[bytes, str] = {}
        self._latest: set[str] = set()
        self._specs: dict[str, codec.TopicSpec] = {}
        by_ep: dict[str, list[str]] = {}
        for topic, endpoints in (subscribe or {}).items():
            for ep in endpoints:
                by_ep.setdefault(ep, []).append(topic)
        for ep, ts in by_ep.items():
            if not hub.is_local(ep):
                self.ctx = _context(hub)
                self._connect(ep, ts)
        for topic, endpoints in (subscribe or {}).items():
            self.add_subscription(topic, endpoints)
        self._rebuild_items()

    # -- setup ---------------------------------------------------------------------------------
    def add_subscription(self, topic: str, endpoints: Iterable[str]) -> None:
        eps = list(endpoints)
        remote = [ep for ep in eps if not self.hub.is_local(ep)]
        if remote:
            Bus.add_subscription(self, topic, remote)
        for ep in eps:
            if ep in remote:
                continue
            conn = self._lconns.get(ep)
            if conn is None:
                conn = self._lconns[ep] = _LocalConn(ep, self._peer_of.get(ep), self)
            if topic not in conn.topics:
                conn.topics.add(topic)
                conn.hwm = max(codec.topic(t).hwm for t in conn.topics)
                self._register_topic(topic)
                self.hub.subscribe(ep, topic, conn)
        self._register_topic(topic)

    def _register_topic(self, topic: str) -> None:
        if topic not in self._topics:
            self._topics.add(topic)
            self._topic_names[topic.encode()] = topic
            self._specs[topic] = codec.topic(topic)
            if self.policies.get(topic, QUEUED) == LATEST:
                self._latest.add(topic)
            self.stats.setdefault(topic, TopicStats())

    def _rebuild_items(self) -> None:
        # Bus.poll reads the connections to processes; the XPUB's notices are read here (_service_xpub)
        self._sub_items = [(c.sock, zmq.POLLIN) for c in self._conns.values() if not c.paused]
        self._poll_items = self._sub_items
        self._zitems = self._sub_items + ([(self._xpub, zmq.POLLIN)] if self._xpub is not None else [])
        self._fds = []

    def zmq_items(self) -> list[tuple[Any, int]]:
        return self._zitems

    def has_mail(self) -> bool:
        for c in self._lconns.values():
            if c.queue and not c.paused:
                return True
        return bool(self._zitems) and bool(_zmq_poll(self._zitems, 0))

    # -- publishing ----------------------------------------------------------------------------
    @property
    def subscriptions(self) -> dict[str, int]:  # type: ignore[override]
        """Subscribers per topic: in-process ones, and the processes' ones that the XPUB has seen."""
        out = dict(self._zsubscriptions)
        if self.endpoint:
            for (ep, topic), conns in self.hub.subscribers.items():
                if ep == self.endpoint:
                    out[topic] = out.get(topic, 0) + len(conns)
        return out

    @subscriptions.setter
    def subscriptions(self, value: dict[str, int]) -> None:
        self._zsubscriptions = value

    def publish(self, topic: str, kind: str, stamp: float, fields: dict[str, Any]) -> int:
        assert self._local_pub, f"node {self.node_id} has no publisher socket"
        if self._wire:
            topic = self._wire.get(topic, topic)
        seq = self._seq.get(topic, 0) + 1   # claimed once encoded, as Bus.publish
        if kind != "Heartbeat" and self.hub.subscribers.get((self.endpoint, topic)):  # type: ignore[arg-type]
            # local receivers get the message with the bytes: no msgpack round trip (codec.encode_message). Not
            # a heartbeat: copying its nested per-topic counters in Python costs more than unpacking them in C
            payload, msg = codec.encode_message(kind, seq, stamp, self.node_id, fields)
        else:
            payload, msg = codec.encode(kind, seq, stamp, self.node_id, fields), None
        self._seq[topic] = seq
        self._send(topic, payload, msg)
        return seq

    def send_raw(self, topic: str, payload: bytes) -> None:
        if self._wire:
            topic = self._wire.get(topic, topic)
        conns = self.hub.subscribers.get((self.endpoint, topic))  # type: ignore[arg-type]
        msg = None
        if (conns is not None and sum(not c.raw_only for c in conns) > 1
                and len(payload) <= codec.topic(topic).max_bytes):
            # bytes packed elsewhere (the sim's State, in C) for several local receivers: decoded once here, each
            # receiver gets its own copy of the message (a bad payload: each receiver decodes and counts it)
            try:
                msg = codec.decode(topic, payload)
            except codec.DecodeError:
                msg = None
        self._send(topic, payload, msg)

    def _send(self, topic: str, payload: bytes, msg: dict[str, Any] | None) -> None:
        """``payload`` on wire topic ``topic`` to every subscriber; ``msg``: its decoded message, if known."""
        tb = self._topic_bytes.get(topic)
        if tb is None:
            tb = self._topic_bytes[topic] = topic.encode()
        first = True
        for conn in self.hub.subscribers.get((self.endpoint, topic), ()):  # type: ignore[arg-type]
            if len(conn.queue) < conn.hwm:  # a subscriber that stopped reading: the receiver counts the gap
                if conn.raw_only:
                    conn.queue.append(([tb, payload], None))
                elif first or msg is None:
                    conn.queue.append(([tb, payload], msg))
                    first = False
                else:  # a receiver may change its message: each has its own
                    conn.queue.append(([tb, payload], codec.message_copy(msg)))
            else:
                _overflowed(conn, topic, payload, msg)
        if self._xpub is not None:
            self._xpub.send(tb, zmq.SNDMORE)
            self._xpub.send(payload)
        st = self.stats.get(topic)
        if st is None:
            st = self.stats[topic] = TopicStats()
        st.published += 1
        if self.policies.get(topic, QUEUED) == LATEST:
            self._last_payload[topic] = payload

    def topic_stats(self) -> dict[str, dict[str, int]]:
        """As Bus's, with what local publishers dropped past this node's high-water marks and no later message
        showed as a gap (counted once: a gap seen already is not counted again)."""
        out = Bus.topic_stats(self)
        for conn in self._lconns.values():
            for (src, topic), ranges in conn.overflow.items():
                last = self._last_seen.get((src, topic), 0)
                unseen = sum(max(0, hi - max(lo, last + 1) + 1) for lo, hi in ranges)
                if unseen:
                    st = out.setdefault(topic, TopicStats().as_dict())
                    st["dropped"] += unseen
                    st["gaps"] = st.get("gaps", 0) + 1
        return out

    def _service_xpub(self) -> None:
        """As Bus._service_xpub, counting into the processes' share of ``subscriptions``."""
        assert self._xpub is not None
        self._read_notices(self._xpub, self._zsubscriptions)
        if self._resend_due:
            self._flush_resends()

    def _notice_sock(self) -> Any:
        return self._xpub

    def _conn_for_peer(self, peer: str) -> Any:
        ep = self._ep_of.get(peer)
        if ep is None:
            return None
        return self._lconns.get(ep) or self._conns.get(ep)

    def resend_latest(self, topic: str, conn: _LocalConn) -> None:
        """A newcomer subscribed: it gets the last value of a latest-value topic, as the XPUB re-send does."""
        last = self._last_payload.get(topic)
        if last is not None:
            conn.queue.append(([topic.encode(), last], None))

    # -- receiving -----------------------------------------------------------------------------
    def new_tick(self) -> None:
        for c in self._lconns.values():
            if c.handled:
                c.handled.clear()
            c.paused = False
        Bus.new_tick(self)

    def poll(self, timeout_ms: float, spin_us: float = 0.0) -> list[tuple[str, dict[str, Any]]]:
        """As Bus.poll; waiting is giving the thread to the other nodes (no spinning: spinning here would only
        keep the node being waited for from running)."""
        if not self.has_mail():
            if timeout_ms == 0.0:
                self.hub.maybe_yield()
            else:
                deadline = time.monotonic() + (timeout_ms * 1e-3 if timeout_ms > 0 else 1e9)
                while True:
                    self.hub.wait(self, deadline - time.monotonic())
                    if self.has_mail() or time.monotonic() >= deadline:
                        break
        out: list[tuple[str, dict[str, Any]]] = []
        if self._xpub is not None:
            self._service_xpub()
        if self._poll_items:
            # the processes' messages (and XPUB notices), checked and batched as ever (their names already plain)
            out.extend(Bus.poll(self, 0.0))
        now = time.monotonic()
        latest = self._latest
        superseding = False
        accept = self._accept
        for conn in self._lconns.values():
            q = conn.queue
            if not q or conn.paused:
                continue
            self._cur = conn
            budget = self.tick_budget and conn.peer not in self.exempt_peers
            while q:
                frames, pre = q.popleft()
                got = accept(frames, now, pre)
                if got is not None:
                    out.append(got)
                    if got[0] in latest:
                        superseding = True
                if budget and self._spend(conn, frames[0]):
                    break
        self._cur = None
        return self._batch(out, superseding)  # Bus's: latest values, plain names

    def wait_subscribers(self, expect: dict[str, int], timeout_s: float) -> dict[str, int]:
        deadline = time.monotonic() + timeout_s
        while True:
            if self._xpub is not None:
                self._service_xpub()
            subs = self.subscriptions
            short = {t: n - subs.get(t, 0) for t, n in expect.items() if subs.get(t, 0) < n}
            left = deadline - time.monotonic()
            if not short or left <= 0:
                return short
            self.hub.wait(None, min(0.01, left))

    def close(self) -> None:
        for conns in self.hub.subscribers.values():
            conns[:] = [c for c in conns if c.bus is not self]
        if self.endpoint and self.hub.publishers.get(self.endpoint) is self:
            del self.hub.publishers[self.endpoint]
        for c in self._conns.values():
            _close_monitor(c)
            c.sock.close(linger=0)
        if self._xpub is not None:
            self._xpub.close(linger=200)


def _overflowed(conn: _LocalConn, topic: str, payload: bytes, msg: dict[str, Any] | None) -> None:
    """A message dropped for ``conn``'s full queue: its seq joins the connection's overflow ranges (the ranges a
    receiver has passed already are let go, so a long flood keeps a few numbers, not one per message)."""
    head = (msg["source"], msg["seq"]) if msg is not None else _peek_header(payload[:_PEEK_HEAD])
    if head is None:
        return
    src, seq = head
    ranges = conn.overflow.setdefault((src, topic), [])
    if ranges and ranges[-1][1] + 1 == seq:
        ranges[-1][1] = seq
    else:
        ranges.append([seq, seq])
    last = conn.bus._last_seen.get((src, topic), 0)
    while len(ranges) > 1 and ranges[0][1] <= last:
        ranges.pop(0)


class _LocalPub:
    """LocalBus.pub: says the node publishes, and takes the raw frames a fault-injection node sends (gambol.chaos)
    as the XPUB would: to every subscriber of the topic, unchecked here (the receivers check them)."""

    def __init__(self, bus: LocalBus) -> None:
        self.bus = bus

    def send_multipart(self, frames: Iterable[bytes]) -> None:
        fr = [bytes(f) for f in frames]
        if not fr:
            return
        bus = self.bus
        topic = fr[0].decode(errors="replace")
        for conn in bus.hub.subscribers.get((bus.endpoint, topic), ()):  # type: ignore
            if len(conn.queue) < conn.hwm:
                conn.queue.append((fr, None))
            elif len(fr) == 2:
                _overflowed(conn, topic, fr[1], None)
        if bus._xpub is not None:
            bus._xpub.send_multipart(fr)


def _context(hub: Hub) -> zmq.Context:
    if hub.context is None:
        hub.context = zmq.Context()
    return hub.context


def _default_policies() -> dict[str, str]:
    from gambol.bus import DEFAULT_POLICIES

    return DEFAULT_POLICIES
