"""The bare input path of `gambol bench input` (issue 20): a virtual SDL pad press through pygame, one pyzmq
PUB/SUB hop to a plain echo process that answers at its next control tick, and the hop back. No gambol code
runs here (this file is started by path, so not even the package is imported); it mirrors the clocks of the
gambol graph so that the ratio between the two shows what gambol adds, not what the machine does:

- pad process (``pad``): a thread presses a virtual pad button at random moments (as the input node's bench
  presser does, time.monotonic just before the press), the main loop pumps pygame at ``poll_hz`` and sends
  each button-down on a PUB socket; between pumps it waits for answers in select() on the SUB socket's fd;
- echo process (``echo``): ticks at ``rate`` Hz on the wall clock, like the realtime sim: it collects what
  comes in and, at its next tick, stamps the time of "applying" it and publishes it back.

latency = the answer back in the pad process - press time: a poll wait, a hop, a tick wait and a hop, as the
gambol figure (the sim's apply time - press time) has a poll wait, the hop to the director, the director, the
hop to the sim and the sim's tick wait. Presses happen only in the phase blocks the bench gives
(``--t0``, ``--block``, ``--phase``): the gambol presser uses the other phase, so the two paths alternate.

    python bench/_input_bare.py pad  SUB_EP PUB_EP --presses N --poll-hz H --t0 T --block B --phase P
    python bench/_input_bare.py echo SUB_EP PUB_EP --rate R
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import random
import select
import struct
import sys
import threading
import time

import zmq

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_JOYSTICK_ALLOW_BACKGROUND_EVENTS", "1")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")


def _wait_readable(sock: zmq.Socket, timeout_s: float) -> bool:
    """Wait up to timeout_s (microsecond resolution) until sock has a message (its fd is edge-triggered:
    ZMQ_EVENTS is checked before and after the select)."""
    if sock.getsockopt(zmq.EVENTS) & zmq.POLLIN:
        return True
    if timeout_s > 0:
        select.select([sock.getsockopt(zmq.FD)], [], [], timeout_s)
    return bool(sock.getsockopt(zmq.EVENTS) & zmq.POLLIN)


def _drain(sock: zmq.Socket) -> list[list[bytes]]:
    out = []
    while True:
        try:
            out.append(sock.recv_multipart(zmq.NOBLOCK))
        except zmq.Again:
            return out


def _sockets(sub_ep: str, pub_ep: str, topic: bytes) -> tuple[zmq.Context, zmq.Socket, zmq.Socket]:
    ctx = zmq.Context()
    pub = ctx.socket(zmq.PUB)
    pub.bind(pub_ep)
    sub = ctx.socket(zmq.SUB)
    sub.setsockopt(zmq.SUBSCRIBE, topic)
    sub.connect(sub_ep)
    return ctx, pub, sub


def echo(sub_ep: str, pub_ep: str, rate: float) -> None:
    ctx, pub, sub = _sockets(sub_ep, pub_ep, b"")
    dt = 1.0 / rate
    t0 = time.monotonic()
    k = 0
    inbox: list[list[bytes]] = []
    late = 0
    while True:
        deadline = t0 + (k + 1) * dt
        while True:
            left = deadline - time.monotonic()
            if _wait_readable(sub, max(0.0, left)):
                inbox.extend(_drain(sub))
            if left <= 0:
                break
        k += 1
        lateness = time.monotonic() - deadline
        if lateness > 0.5 * dt:  # counted as the sim counts its late ticks
            late += 1
        if lateness > 20 * dt:  # far behind: resynchronise, as the sim does
            t0 = time.monotonic() - k * dt
        if inbox:
            applied = time.monotonic()
            for frames in inbox:
                if frames[0] == b"stop":
                    pub.send_multipart((b"stop", struct.pack("<qq", late, k)))
                    ctx.destroy(linger=200)
                    return
                if frames[0] == b"press":
                    pub.send_multipart((b"applied", frames[1] + struct.pack("<d", applied)))
                else:  # hello: the pad process checks the path is up
                    pub.send_multipart((b"hello", b""))
            inbox.clear()


class _Pad:
    """A virtual game controller in pygame's own libSDL2 (plain ctypes)."""

    def __init__(self) -> None:
        import pygame

        pygame.display.init()
        pygame.joystick.init()
        libdir = os.path.join(os.path.dirname(os.path.dirname(pygame.__file__)), "pygame.libs")
        path = None
        with open("/proc/self/maps") as maps:
            for line in maps:
                name = os.path.basename(line.split()[-1]) if line.strip() else ""
                if name.startswith("libSDL2-2") or name.startswith("libSDL2.so"):
                    path = line.split()[-1]
                    break
        if path is None:
            path = os.path.join(libdir, sorted(f for f in os.listdir(libdir) if f.startswith("libSDL2-2"))[0])
        lib = ctypes.CDLL(path)
        lib.SDL_JoystickAttachVirtual.argtypes = [ctypes.c_int] * 4
        lib.SDL_JoystickOpen.argtypes = [ctypes.c_int]
        lib.SDL_JoystickOpen.restype = ctypes.c_void_p
        lib.SDL_JoystickSetVirtualButton.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint8]
        lib.SDL_JoystickClose.argtypes = [ctypes.c_void_p]
        lib.SDL_JoystickDetachVirtual.argtypes = [ctypes.c_int]
        self.lib = lib
        self.index = lib.SDL_JoystickAttachVirtual(1, 6, 21, 1)
        if self.index < 0:
            raise OSError("SDL_JoystickAttachVirtual failed")
        self.handle = lib.SDL_JoystickOpen(self.index)
        self.joy = pygame.joystick.Joystick(self.index)  # pygame's view: JOYBUTTON events for it

    def set_button(self, button: int, pressed: int) -> None:
        self.lib.SDL_JoystickSetVirtualButton(self.handle, button, pressed)

    def close(self) -> None:
        self.lib.SDL_JoystickClose(self.handle)
        self.lib.SDL_JoystickDetachVirtual(self.index)


def pad(sub_ep: str, pub_ep: str, presses: int, poll_hz: float, t0: float, block: float, phase: int,
        period: float, hold: float, seed: int, start_after: float) -> dict:
    import pygame

    ctx, pub, sub = _sockets(sub_ep, pub_ep, b"")
    dev = _Pad()
    # the path is up when a hello comes back (the slow joiner: PUB drops until the SUB is connected)
    deadline = time.monotonic() + 30
    while True:
        pub.send_multipart((b"hello", b""))
        if _wait_readable(sub, 0.02) and any(f[0] == b"hello" for f in _drain(sub)):
            break
        if time.monotonic() > deadline:
            raise SystemExit("bare input: echo process never answered")
    _drain(sub)
    pending: list[float] = []
    lock = threading.Lock()
    consumed = threading.Event()
    stop = threading.Event()
    sent = [0]

    def in_phase(now: float) -> bool:
        return int((now - t0) // block) % 2 == phase

    def presser() -> None:
        rng = random.Random(seed)
        if stop.wait(start_after):
            return
        for k in range(presses):
            while not in_phase(time.monotonic()):
                if stop.wait(0.005):
                    return
            button = k % 2  # a, b
            consumed.clear()
            with lock:
                pending.append(time.monotonic())
            dev.set_button(button, 1)
            sent[0] += 1
            consumed.wait(1.0)
            if stop.wait(hold):
                return
            dev.set_button(button, 0)
            if stop.wait(period * rng.uniform(0.5, 1.5)):
                return

    thread = threading.Thread(target=presser, daemon=True)
    thread.start()
    latencies: list[float] = []
    polled: list[float] = []  # press -> seen in the pump (the input node's `sdl` stage)
    poll_dt = 1.0 / poll_hz
    next_poll = time.monotonic()
    cpu0, wall0 = time.process_time(), next_poll
    end_after: float | None = None
    try:
        while True:
            now = time.monotonic()
            if now >= next_poll:
                for ev in pygame.event.get():
                    if ev.type == pygame.JOYBUTTONDOWN:
                        with lock:
                            t_press = pending.pop(0) if pending else None
                        if t_press is not None:
                            polled.append(time.monotonic() - t_press)
                            pub.send_multipart((b"press", struct.pack("<d", t_press)))
                            consumed.set()
                next_poll = max(next_poll + poll_dt, now)
            if _wait_readable(sub, max(0.0, next_poll - time.monotonic())):
                for frames in _drain(sub):
                    if frames[0] == b"applied":
                        t_press, _applied = struct.unpack("<dd", frames[1])
                        latencies.append(time.monotonic() - t_press)
            if not thread.is_alive() and end_after is None:
                # the last answers are on their way: wait for every press sent (a loaded machine can hold
                # one back for a while), up to a bound; one still missing then shows as n below presses
                end_after = time.monotonic() + 10.0
            if end_after is not None and (len(latencies) >= sent[0] or time.monotonic() > end_after):
                break
    finally:
        cpu_share = (time.process_time() - cpu0) / max(1e-9, time.monotonic() - wall0)
        stop.set()
        thread.join(2.0)
        pub.send_multipart((b"stop", b""))
        echo_late: float | None = None
        until = time.monotonic() + 2.0
        while echo_late is None and time.monotonic() < until:
            if _wait_readable(sub, 0.05):
                for frames in _drain(sub):
                    if frames[0] == b"stop" and len(frames[1]) == 16:
                        late, ticks = struct.unpack("<qq", frames[1])
                        echo_late = late / max(1, ticks)
        dev.close()
        ctx.destroy(linger=200)
    return {"presses": sent[0], "latency_s": latencies, "poll_s": polled, "echo_late_fraction": echo_late,
            "cpu_share": round(cpu_share, 4)}


def _realtime(priority: int = 10) -> str:
    """SCHED_RR for this process's threads, as the graph's live-path nodes ask for (gambol.node's
    set_realtime_priority, written out here so this path keeps no gambol code): the same scheduling class on
    both sides of the comparison."""
    try:
        os.sched_setscheduler(0, os.SCHED_RR, os.sched_param(priority))
    except (OSError, AttributeError) as exc:
        return f"normal ({exc})"
    for tid in os.listdir("/proc/self/task"):
        try:
            os.sched_setscheduler(int(tid), os.SCHED_RR, os.sched_param(priority))
        except OSError:
            pass
    return "realtime"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("role", choices=("pad", "echo"))
    ap.add_argument("sub_ep")
    ap.add_argument("pub_ep")
    ap.add_argument("--rate", type=float, default=500.0)
    ap.add_argument("--presses", type=int, default=200)
    ap.add_argument("--poll-hz", type=float, default=1000.0)
    ap.add_argument("--t0", type=float, default=0.0)
    ap.add_argument("--block", type=float, default=0.5)
    ap.add_argument("--phase", type=int, default=1)
    ap.add_argument("--period", type=float, default=0.02)
    ap.add_argument("--hold", type=float, default=0.004)
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--start-after", type=float, default=0.5)
    ap.add_argument("--priority", choices=("normal", "realtime"), default="normal")
    a = ap.parse_args(argv)
    priority = _realtime() if a.priority == "realtime" else "normal"
    if a.role == "echo":
        echo(a.sub_ep, a.pub_ep, a.rate)
        return 0
    out = pad(a.sub_ep, a.pub_ep, a.presses, a.poll_hz, a.t0, a.block, a.phase, a.period, a.hold, a.seed,
              a.start_after)
    out["priority"] = priority
    sys.stdout.write(json.dumps(out) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
