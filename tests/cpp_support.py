"""Shared by the C++ tests: the build (cpp/tools/build.py, not part of the installed package) and a Python
stand-in for a peer node on the bus."""

from __future__ import annotations

import importlib.util
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
import zmq

from gambol import codec

ROOT = Path(__file__).resolve().parents[1]
WAIT = 10.0  # generous upper bound for things that normally take milliseconds


def build_helper():
    name = "gambol_cpp_build"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, ROOT / "cpp" / "tools" / "build.py")
        mod = importlib.util.module_from_spec(spec)
        sys.modules[name] = mod
        spec.loader.exec_module(mod)
    return sys.modules[name]


# Where build progress goes: conftest.py points it at pytest's terminal (past output capture).
progress: Callable[[str], None] = lambda line: None  # noqa: E731


def _build_progress(line: str) -> None:
    """cmake's lines that say how far it got ([ 42%] Building ..., Linking ...): silent when up to date."""
    if any(w in line for w in ("Building", "Linking", "Generating", "Configuring done", "error:", "Error")):
        progress(f"C++ build: {line}")


def built_bin_dir() -> Path:
    """cpp/build/bin, built (incrementally); skips the test when there is no C++ toolchain. A first build
    takes minutes: its progress is printed as it goes."""
    helper = build_helper()
    why = helper.missing_tools()
    if why:
        pytest.skip(f"C++ toolchain missing: {why}")
    return helper.ensure_built(progress=_build_progress)


def ep(run_dir: Path, node: str) -> str:
    return f"ipc://{run_dir}/{node}.pub"


class Peer:
    """A Python stand-in for another node: one bound XPUB, one SUB, its own seq numbers."""

    def __init__(self, ctx: zmq.Context, node_id: str, bind: str, curve: dict[str, Any] | None = None) -> None:
        """``curve``: the keys of gambol.keys.load_curve_config; the publisher is then a CURVE server (no
        allow-list of its own) and the subscriber a client with the host's client keys."""
        self.id = node_id
        self.pub = ctx.socket(zmq.XPUB)
        self.pub.setsockopt(zmq.XPUB_VERBOSE, 1)
        self.pub.setsockopt(zmq.LINGER, 0)
        self.sub = ctx.socket(zmq.SUB)
        self.sub.setsockopt(zmq.LINGER, 0)
        if curve is not None:
            self.pub.curve_server = True
            self.pub.curve_publickey = curve["server_public"].encode()
            self.pub.curve_secretkey = curve["server_secret"].encode()
            self.sub.curve_serverkey = curve["server_public"].encode()
            self.sub.curve_publickey = curve["client_public"].encode()
            self.sub.curve_secretkey = curve["client_secret"].encode()
        self.pub.bind(bind)
        self.seq: dict[str, int] = {}
        self.subscriptions: dict[str, int] = {}

    def connect(self, endpoint: str, *topics: str) -> None:
        self.sub.connect(endpoint)
        for t in topics:
            self.sub.setsockopt(zmq.SUBSCRIBE, t.encode())

    def subscribe(self, topic: str) -> None:
        self.sub.setsockopt(zmq.SUBSCRIBE, topic.encode())

    def wait_subscription(self, topic: str, count: int = 1, timeout: float = WAIT) -> None:
        deadline = time.monotonic() + timeout
        while self.subscriptions.get(topic, 0) < count:
            left = deadline - time.monotonic()
            assert left > 0, f"{self.id}: no subscription to '{topic}' within {timeout} s ({self.subscriptions})"
            if self.pub.poll(left * 1000, zmq.POLLIN):
                note = self.pub.recv()
                if note[:1] == b"\x01":
                    t = note[1:].decode()
                    self.subscriptions[t] = self.subscriptions.get(t, 0) + 1

    def publish(self, topic: str, kind: str, stamp: float = 0.0, seq: int | None = None, **fields: Any) -> int:
        s = self.seq.get(topic, 0) + 1 if seq is None else seq
        self.seq[topic] = s
        self.pub.send_multipart([topic.encode(), codec.encode(kind, s, stamp, self.id, fields)])
        return s

    def send_raw(self, *frames: bytes) -> None:
        self.pub.send_multipart(list(frames))

    def recv(self, timeout: float = WAIT, topic: str | None = None) -> tuple[str, dict[str, Any]] | None:
        """The next message (on `topic`, skipping others), or None after `timeout` seconds."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not self.sub.poll(left * 1000, zmq.POLLIN):
                return None
            t, payload = self.sub.recv_multipart()
            msg = codec.decode(t.decode(), payload)
            if topic is None or t.decode() == topic:
                return t.decode(), msg

    def expect(self, topic: str, timeout: float = WAIT) -> dict[str, Any]:
        got = self.recv(timeout, topic)
        assert got is not None, f"nothing on '{topic}' within {timeout} s"
        return got[1]
