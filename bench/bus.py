"""`gambol bench bus`: round trip and throughput of the real node runtime vs bare pyzmq.

A (this process) publishes a state-sized `Ping` (120 float64: 60 joints' angles and velocities),
B (a separate process running the gambol node runtime) answers on another topic, A receives it.
The same ping-pong with bare pyzmq PUB/SUB sockets and the same payload bytes runs in the same
invocation as the baseline, in alternating blocks of 250 round trips with the runtime's (so both see the
same load on a shared machine). Then A floods B one way and B's counters say how many were lost.
Both runtime sides block while they wait, as the bare baseline does and as nodes outside lockstep do;
GAMBOL_SPIN_US=N measures them with the spin policy instead (`spin` in the output says how often it was on).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import zmq

from gambol.bus import Bus
from gambol.node import QUEUED, Node, Param, Spin, spin_setting

PAYLOAD_FLOATS = 120


class EchoNode(Node):
    """Answers every `ping` with the same payload on `pong` (benchmarks and tests)."""

    PARAMS = {"reply": Param("bool", True, "answer pings (false: only count them)")}
    INPUTS = {"ping": True}
    OUTPUTS = {"pong": QUEUED}
    LOCKSTEP = False

    def on_message(self, topic: str, msg: dict[str, Any]) -> None:
        if self.params["reply"]:
            self.publish("pong", "Ping", stamp=msg["stamp"], n=msg["n"], data=msg["data"])


def _bare_echo(sub_ep: str, pub_ep: str) -> None:
    """Process B of the baseline: plain pyzmq, no decoding."""
    ctx = zmq.Context()
    pub = ctx.socket(zmq.XPUB)
    pub.bind(pub_ep)
    sub = ctx.socket(zmq.SUB)
    sub.connect(sub_ep)
    sub.setsockopt(zmq.SUBSCRIBE, b"ping")
    pub.recv()  # A's subscription arrived: the handshake
    print("ready", flush=True)
    while True:
        frames = sub.recv_multipart()
        if frames[1] == b"stop":
            break
        pub.send_multipart((b"pong", frames[1]))


def _percentiles(us: np.ndarray) -> dict[str, float]:
    return {"p50": float(np.percentile(us, 50)), "p99": float(np.percentile(us, 99)), "max": float(us.max()),
            "mean": float(us.mean())}


def pingpong(send, recv, n: int, warmup: int = 500) -> np.ndarray:
    out = np.empty(n)
    for i in range(-warmup, n):
        t = time.perf_counter_ns()
        send(i)
        recv()
        if i >= 0:
            out[i] = (time.perf_counter_ns() - t) / 1e3
    return out


@contextmanager
def bare_session(tmp: Path, payload: bytes) -> Iterator[tuple[Callable[[int], None], Callable[[], Any]]]:
    """(send, recv) of the baseline: plain pyzmq PUB/SUB to a plain pyzmq echo process, blocking receives."""
    a_ep, b_ep = f"ipc://{tmp}/bare_a", f"ipc://{tmp}/bare_b"
    ctx = zmq.Context()
    pub = ctx.socket(zmq.XPUB)
    pub.bind(a_ep)
    proc = subprocess.Popen([sys.executable, "-P", "-c", "from gambol.benches.bus import _bare_echo; "
                             f"_bare_echo({a_ep!r}, {b_ep!r})"], stdout=subprocess.PIPE, text=True)
    try:
        sub = ctx.socket(zmq.SUB)
        sub.setsockopt(zmq.SUBSCRIBE, b"pong")
        sub.connect(b_ep)  # zmq retries until B binds
        pub.recv()  # B subscribed to us
        assert proc.stdout is not None
        proc.stdout.readline()
        while not sub.poll(10):  # B's XPUB saw our subscription once a probe comes back
            pub.send_multipart((b"ping", payload))
        sub.recv_multipart()
        while sub.poll(50):
            sub.recv_multipart()
        yield (lambda i: pub.send_multipart((b"ping", payload))), sub.recv_multipart
    finally:
        pub.send_multipart((b"ping", b"stop"))
        try:
            proc.wait(5)
        except subprocess.TimeoutExpired:
            proc.kill()
        ctx.destroy(linger=0)


def bare_rtt(tmp: Path, n: int, payload: bytes) -> np.ndarray:
    with bare_session(tmp, payload) as (send, recv):
        return pingpong(send, recv, n)


def _start_echo(tmp: Path, a_ep: str, reply: bool) -> subprocess.Popen:
    cfg = {"id": "echo", "run_dir": str(tmp), "params": {"reply": reply}, "bind": f"ipc://{tmp}/echo.pub",
           "subscribe": {"ping": [a_ep], "_hb": [a_ep]}, "expect": {"pong": 1} if reply else {},
           "heartbeat_s": 0.2}
    path = tmp / "echo.json"
    path.write_text(json.dumps(cfg))
    return subprocess.Popen([sys.executable, "-P", "-m", "gambol.runner", "gambol.benches.bus:EchoNode",
                             "--config", str(path)], stderr=subprocess.DEVNULL)


@contextmanager
def runtime_session(tmp: Path, data: np.ndarray, spin_report: dict[str, Any] | None = None
                    ) -> Iterator[tuple[Callable[[int], None], Callable[[], Any]]]:
    """(send, recv) through the runtime: a Bus here, the EchoNode in a node process. A waits the way a node
    outside lockstep does, like the echo node: blocking, unless GAMBOL_SPIN_US asks for the spin policy."""
    a_ep = f"ipc://{tmp}/a.pub"
    a = Bus("bench", a_ep, {"pong": [f"ipc://{tmp}/echo.pub"]})
    spin = Spin(spin_setting({}, 0.0))
    proc = _start_echo(tmp, a_ep, True)
    try:
        if a.wait_subscribers({"ping": 1}, 30):
            raise RuntimeError("echo node did not subscribe")
        got: list[Any] = []
        while not got:  # the echo waits for our pong subscription before it is active
            a.publish("ping", "Ping", 0.0, {"n": -1, "data": data})
            got = a.poll(20)
        while a.poll(50):
            pass

        def recv() -> None:
            while not a.poll(1000, spin.us(a)):
                raise RuntimeError("no pong within 1 s")

        yield (lambda i: a.publish("ping", "Ping", 0.0, {"n": i, "data": data})), recv
    finally:
        proc.terminate()
        proc.wait(10)
        a.close()
        if spin_report is not None:
            spin_report["bench"] = {**spin.report(), "spins": a.spins, "spin_hits": a.spin_hits}
            stats = tmp / "stats" / "echo.json"
            if stats.exists():
                spin_report["echo"] = json.loads(stats.read_text()).get("spin")


def runtime_rtt(tmp: Path, n: int, data: np.ndarray, spin_report: dict[str, Any] | None = None) -> np.ndarray:
    with runtime_session(tmp, data, spin_report) as (send, recv):
        return pingpong(send, recv, n)


def interleaved_rtt(tmp: Path, n: int, payload: bytes, data: np.ndarray, block: int = 250,
                    spin_report: dict[str, Any] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(bare, runtime) round trips, ``n`` each, measured in alternating blocks of ``block``: the load other
    processes put on a shared machine changes within a second, and both sets should see the same."""
    bare, rt = np.empty(n), np.empty(n)
    with bare_session(tmp, payload) as b, runtime_session(tmp, data, spin_report) as r:
        pingpong(*b, 0, warmup=500)
        pingpong(*r, 0, warmup=500)
        for start in range(0, n, block):
            k = min(block, n - start)
            bare[start:start + k] = pingpong(*b, k, warmup=20)
            rt[start:start + k] = pingpong(*r, k, warmup=20)
    return bare, rt


def flood(tmp: Path, n: int, data: np.ndarray) -> dict[str, Any]:
    """A publishes ``n`` Pings as fast as it can; B only counts. A drop shows up as a sequence gap at the
    next message B gets, so once B has drained, A sends one more (the marker): drops at the very end of
    the flood are counted then too. ``drops_counted``: every lost message was counted as dropped."""
    a_ep = f"ipc://{tmp}/flood.pub"
    a = Bus("bench", a_ep)
    proc = _start_echo(tmp, a_ep, False)
    stats_path = tmp / "stats" / "echo.json"
    try:
        if a.wait_subscribers({"ping": 1}, 30):
            raise RuntimeError("echo node did not subscribe")
        hb_bus = Bus("bench_hb", None, {"_hb": [f"ipc://{tmp}/echo.pub"]})
        t = time.perf_counter()
        for i in range(n):
            a.publish("ping", "Ping", 0.0, {"n": i, "data": data})
        elapsed = time.perf_counter() - t

        def seen() -> int:
            """B's received + dropped count on ping, from its heartbeats (-1 until one comes)."""
            got = -1
            for _t, msg in hb_bus.poll(200):
                st = msg["topics"].get("ping", {})
                got = st.get("received", 0) + st.get("dropped", 0)
            return got

        # Let B drain (until its count stops moving for a second), then send the marker and wait for it.
        deadline = time.monotonic() + 60
        last, still_since = -1, time.monotonic()
        while time.monotonic() < deadline:
            now_seen = seen()
            if now_seen < 0:
                continue
            if now_seen >= n or (now_seen == last and time.monotonic() - still_since > 1.0):
                break
            if now_seen != last:
                last, still_since = now_seen, time.monotonic()
        a.publish("ping", "Ping", 0.0, {"n": -1, "data": data})
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and seen() < n + 1:
            pass
        hb_bus.close()
    finally:
        proc.terminate()
        proc.wait(10)
        a.close()
    st = json.loads(stats_path.read_text())["topics"]["ping"]
    received = st["received"] - 1 if st["received"] + st["dropped"] >= n + 1 else st["received"]  # minus the marker
    lost = n - received
    return {"sent": n, "received": received, "lost": lost, "gaps_counted": st["dropped"],
            "drops_counted": st["dropped"] == lost, "throughput_msgs_s": n / elapsed}


def run(quick: bool = False, progress: bool = True) -> dict[str, Any]:
    n = 2000 if quick else 20000
    n_flood = 20000 if quick else 200000
    data = np.linspace(-1.0, 1.0, PAYLOAD_FLOATS)
    from gambol import codec

    payload = codec.encode("Ping", 1, 0.0, "bench", {"n": 1, "data": data})
    with tempfile.TemporaryDirectory(prefix="gb", dir="/tmp") as d:
        tmp = Path(d)
        os.makedirs(tmp / "stats", exist_ok=True)
        if progress:
            print(f"bare pyzmq and gambol runtime ping-pong x{n} each, in alternating blocks ...", file=sys.stderr)
        spin: dict[str, Any] = {}
        bare, rt = interleaved_rtt(tmp, n, payload, data, spin_report=spin)
        if progress:
            print(f"one-way flood x{n_flood} ...", file=sys.stderr)
        fl = flood(tmp, n_flood, data)
    r, b = _percentiles(rt), _percentiles(bare)
    return {
        "bench": "bus", "messages": n, "payload_bytes": len(payload),
        "rtt_us": r, "bare_rtt_us": b,
        "ratio_p50": r["p50"] / b["p50"], "ratio_p99": r["p99"] / b["p99"],
        "throughput_msgs_s": fl["throughput_msgs_s"], "lost": fl["lost"], "flood": fl, "spin": spin,
    }


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv)))
