"""Typed publish/subscribe over ZeroMQ, as docs/protocol.md describes.

One XPUB socket per node for everything it publishes (so subscriptions are visible: the handshake
and the late-joiner re-send need that), one SUB socket connected to every publisher it listens to.
Sequence numbers per (source, topic) let a receiver count what it missed; malformed payloads are
counted as dropped on their topic and logged, never raised.
"""

from __future__ import annotations

import logging
import os
import select
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import zmq

from gambol import codec

log = logging.getLogger("gambol.bus")

LATEST = "latest"
QUEUED = "queued"

# Policies of the well-known topics (docs/protocol.md section 6); anything else is queued.
DEFAULT_POLICIES: dict[str, str] = {"state": LATEST, "input/raw": LATEST}
HWM = {LATEST: 64, QUEUED: 100_000}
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


class Bus:
    """The sockets of one node. Not thread-safe: use it from the node's loop only."""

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
    ) -> None:
        self.node_id = node_id
        self.ctx = context or zmq.Context.instance()
        # The CPUs ZeroMQ's I/O threads may run on (lockstep placement keeps them off the sim's CPU). Takes effect
        # only if this context has no socket yet: its I/O threads start with the first one.
        for cpu in io_cpus or ():
            self.ctx.set(zmq.THREAD_AFFINITY_CPU_ADD, int(cpu))
        self.policies = {**DEFAULT_POLICIES, **(policies or {})}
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
        self._auth = None
        self.pub: zmq.Socket | None = None
        self.endpoint = bind
        if bind:
            self.pub = self.ctx.socket(zmq.XPUB)
            self.pub.setsockopt(zmq.XPUB_VERBOSE, 1)
            self.pub.setsockopt(zmq.LINGER, 200)
            self.pub.setsockopt(zmq.SNDHWM, HWM[QUEUED])
            if curve is not None:
                self._start_auth(curve)
                self.pub.curve_server = True
                self.pub.curve_publickey = curve.server_public
                self.pub.curve_secretkey = curve.server_secret
            self.pub.bind(bind)
            if bind.startswith("tcp://") and bind.endswith(":0"):
                self.endpoint = self.pub.getsockopt_string(zmq.LAST_ENDPOINT)
        self.sub = self.ctx.socket(zmq.SUB)
        self.sub.setsockopt(zmq.LINGER, 0)
        self.sub.setsockopt(zmq.RCVHWM, HWM[QUEUED])
        # A peer that binds after this connects (nodes start in parallel) is retried every 10 ms, not ZeroMQ's
        # 100 ms: in lockstep the first tick waits for it. A peer that stays away backs off to 1 s.
        self.sub.setsockopt(zmq.RECONNECT_IVL, 10)
        self.sub.setsockopt(zmq.RECONNECT_IVL_MAX, 1000)
        if curve is not None:
            self.sub.curve_serverkey = curve.server_public
            self.sub.curve_publickey = curve.client_public
            self.sub.curve_secretkey = curve.client_secret
        self._connected: set[str] = set()
        self._topics: set[str] = set()
        self._topic_names: dict[bytes, str] = {}  # subscribed topic bytes -> name (no decode per message)
        self._latest: set[str] = set()  # subscribed latest-value topics
        for topic, endpoints in (subscribe or {}).items():
            self.add_subscription(topic, endpoints)
        self.poller = zmq.Poller()
        self.poller.register(self.sub, zmq.POLLIN)
        if self.pub is not None:
            self.poller.register(self.pub, zmq.POLLIN)
        self._sub_items = [(self.sub, zmq.POLLIN)]
        self._poll_items = self._sub_items + ([(self.pub, zmq.POLLIN)] if self.pub is not None else [])
        # the sockets' signalling fds, for waits shorter than zmq_poll's whole milliseconds
        self._fds = [sock.getsockopt(zmq.FD) for sock, _ in self._poll_items]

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

    def add_subscription(self, topic: str, endpoints: Iterable[str]) -> None:
        for ep in endpoints:
            if ep not in self._connected:
                self.sub.connect(ep)
                self._connected.add(ep)
        if topic not in self._topics:
            self.sub.setsockopt(zmq.SUBSCRIBE, topic.encode())
            self._topics.add(topic)
            self._topic_names[topic.encode()] = topic
            if self.policies.get(topic, QUEUED) == LATEST:
                self._latest.add(topic)
            self.stats.setdefault(topic, TopicStats())

    # -- publishing ----------------------------------------------------------------------------
    def publish(self, topic: str, kind: str, stamp: float, fields: dict[str, Any]) -> int:
        """Encode and send one message; returns its seq."""
        assert self.pub is not None, f"node {self.node_id} has no publisher socket"
        seq = self.claim_seq(topic)
        payload = codec.encode(kind, seq, stamp, self.node_id, fields)
        self.send_raw(topic, payload)
        return seq

    def claim_seq(self, topic: str) -> int:
        """The seq of the next message on ``topic``, for a payload encoded elsewhere and sent with send_raw."""
        seq = self._seq.get(topic, 0) + 1
        self._seq[topic] = seq
        return seq

    def send_raw(self, topic: str, payload: bytes) -> None:
        """Send an already encoded payload (counted as published on ``topic``)."""
        pub = self.pub
        assert pub is not None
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
        return self._seq.get(topic, 0)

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

    def _accept(self, frames: list[bytes], now: float) -> tuple[str, dict[str, Any]] | None:
        if len(frames) != 2:
            topic = frames[0].decode(errors="replace") if frames else "?"
            self._count_malformed(topic, f"expected 2 frames, got {len(frames)}")
            return None
        topic = self._topic_names.get(frames[0])  # type: ignore[call-overload]
        if topic is None:
            return None  # prefix match of a longer topic name: not ours, not a drop
        try:
            msg = codec.decode(topic, frames[1])
        except codec.DecodeError as exc:
            self._count_malformed(topic, str(exc))
            return None
        src = msg["source"]
        self.peer_last_heard[src] = now
        st = self.stats[topic]
        key = (src, topic)
        seq = msg["seq"]
        last = self._last_seen.get(key)
        if last is not None:
            if seq == last + 1:
                pass
            elif seq > last + 1:
                st.dropped += seq - last - 1
            elif seq == 1:
                st.restarts += 1  # the publisher restarted
            else:
                st.duplicates += 1
                return None
        self._last_seen[key] = seq
        st.received += 1
        return topic, msg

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
        ones count as superseded. Queued topics keep every message, in arrival order.

        ``spin_us``: when nothing is waiting yet, check without blocking for up to this many microseconds
        before blocking. An answer that comes within the spin is picked up without a thread wake-up (~50-100
        us when the CPU it sleeps on is idle); a quiet socket costs at most ``spin_us`` of CPU per call.
        Whether to spin is the caller's policy (gambol.node.Spin decides it from measured contention).
        """
        sub = self.sub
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
        have_sub = False
        for sock, _ev in ready:
            if sock is sub:
                have_sub = True
            else:
                self._service_xpub()
        if not have_sub:
            return []
        out: list[tuple[str, dict[str, Any]] | None] = []
        latest_at: dict[tuple[str, str], int] | None = None
        now = time.monotonic()
        latest = self._latest
        recv = sub.recv
        sub_items = self._sub_items
        for n in range(100_000):  # bounded drain
            try:
                first = recv(_NOBLOCK, copy=False)
            except zmq.Again:
                break
            frames = [first.bytes]
            more = first.more
            while more:  # a gambol message has two frames; anything else is counted as malformed
                part = recv(_NOBLOCK, copy=False)
                frames.append(part.bytes)
                more = part.more
            got = self._accept(frames, now)
            if got is not None:
                topic, msg = got
                if topic in latest:
                    key = (msg["source"], topic)
                    if latest_at is None:
                        latest_at = {}
                    idx = latest_at.get(key)
                    if idx is not None:
                        out[idx] = None
                        self.stats[topic].superseded += 1
                    latest_at[key] = len(out)
                out.append(got)
            # the usual batch is one or two messages: asking is cheaper than ending on zmq.Again (~3 us); in a
            # long batch (a flood) the one exception at its end is cheaper than asking after every message
            if n < 4 and not _zmq_poll(sub_items, 0):
                break
        if latest_at is None:
            return out  # type: ignore[return-value]
        return [m for m in out if m is not None]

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
        for s in (self.pub, self.sub):
            if s is not None:
                s.close(linger=200 if s is self.pub else 0)
        if self._auth is not None:
            self._auth.stop()
