"""C++ nodes loaded into an in-process graph as shared objects (cpp/include/gambol/link.h).

Each C++ node is built twice from the same sources: the executable ``cpp/build/bin/gambol_NAME`` and its twin
``gambol_NAME.so``. ``gambol launch FILE --in-process`` (and batch runs, which run in process) load the twin
into the hub's thread when there is one, instead of starting the executable: the node's whole life then runs on
a greenlet of the hub like a Python node's, and a lockstep tick costs no process switch and no socket hop. The
node keeps all of its own runtime (config, params, handshake, lockstep barrier, the checks of what it receives,
heartbeats, its stats file); only its sockets are replaced, by the calls of the link:

- what it publishes (`send`) goes to its local subscribers' queues, as a Python node's publish does
  (`gambol.inprocess_bus.LocalBus`), and to a real XPUB when a process subscribes to it;
- where it would poll its sockets it calls `wait`: the hub runs the other nodes until this one has mail (or the
  timeout passed), and the mail is handed over frame by frame (`gambol_link_push`), checked by the node itself
  as if it had come from its SUB socket.

A node stays a process (as before) when it has no twin, when its launch entry gives it ``args`` or ``env``, when
it subscribes to a node that is itself a process, or when ``GAMBOL_CPP_IN_PROCESS=0``. Loaded, a crash of the
node's code (a segfault) ends the whole run, as in any component container: run it as a process to isolate it.
"""

from __future__ import annotations

import ctypes
import logging
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import greenlet

from gambol.inprocess_bus import Hub, LocalBus, _Task

__all__ = ["LinkedNode", "twin_of", "IN_PROCESS_ENV"]

IN_PROCESS_ENV = "GAMBOL_CPP_IN_PROCESS"  # "0": C++ nodes stay processes in an in-process graph

LINK_ABI = 1  # link.h's GAMBOL_LINK_ABI: the version of the calls below
# what `wait` answers (link.h)
GO_ON, STOP, KILLED = 0, 1, 2

_SEND = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p, ctypes.c_size_t)
_WAIT = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_double, ctypes.c_int)
_SUBSCRIBERS = ctypes.CFUNCTYPE(ctypes.c_longlong, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_size_t)
_LOG = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_char_p)


class _Link(ctypes.Structure):
    _fields_ = [("ctx", ctypes.c_void_p), ("send", _SEND), ("wait", _WAIT), ("subscribers", _SUBSCRIBERS),
                ("log", _LOG)]


# the loaded twins, by path and file (dev, inode, mtime): a twin rebuilt since is another file, loaded anew
_libraries: dict[tuple[str, tuple[int, int, int]], ctypes.PyDLL] = {}


def _identity(path: Path) -> tuple[int, int, int]:
    st = path.stat()
    return (st.st_dev, st.st_ino, st.st_mtime_ns)


def twin_of(argv: list[str], env: dict[str, str]) -> Path | None:
    """The shared object an executable node can be loaded from (None: it runs as a process)."""
    if os.environ.get(IN_PROCESS_ENV, "1").strip() == "0" or env or len(argv) != 1:
        return None
    so = Path(argv[0] + ".so")
    return so if so.is_file() else None


STALE_S = 60.0  # a twin older than its executable by more than this was not rebuilt with it


def why_not_loadable(so: Path, exe: Path) -> str | None:
    """Why a twin cannot stand in for its executable (None: it can): it does not load, lacks the link's functions,
    or is older than the executable (only the executable was rebuilt: the twin would run the old code)."""
    try:
        if so.stat().st_mtime + STALE_S < exe.stat().st_mtime:
            return (f"{so} is older than {exe} (only the executable was rebuilt?); rebuild both with "
                    "cmake --build cpp/build")
        abi = _library(so).gambol_link_abi()
        if abi != LINK_ABI:
            return (f"{so} was built for link version {abi}, this gambol speaks {LINK_ABI}; rebuild it with "
                    "cmake --build cpp/build")
    except OSError as exc:
        return f"{so} does not load ({exc})"
    except AttributeError as exc:  # a library without gambol_node_run_linked: not built with GAMBOL_NODE_MAIN
        return f"{so} is not a gambol node's twin ({str(exc).split(':')[-1].strip()}; GAMBOL_NODE_MAIN writes it)"
    return None


def _library(path: Path) -> ctypes.PyDLL:
    """The loaded twin (once per process and file). PyDLL: the node runs holding the GIL, as the greenlets around it
    do. Loaded from a private copy (removed once mapped): a twin rebuilt or overwritten in place (`cp` onto it)
    while a run uses it does not change the code under that run, and the next run in this process (a batch
    worker's) loads the new file instead of getting the old one back from the loader."""
    real = path.resolve()
    key = (str(real), _identity(real))
    lib = _libraries.get(key)
    if lib is None:
        with tempfile.TemporaryDirectory(prefix="gambol-twin-") as tmp:
            private = Path(tmp) / real.name
            shutil.copyfile(real, private)
            try:
                lib = ctypes.PyDLL(str(private), mode=os.RTLD_LOCAL | os.RTLD_NOW)
            except OSError:  # e.g. a temp dir mounted noexec: the file itself (its error, if it has one, is its own)
                lib = ctypes.PyDLL(str(real), mode=os.RTLD_LOCAL | os.RTLD_NOW)
        lib.gambol_link_abi.argtypes = []
        lib.gambol_link_abi.restype = ctypes.c_int
        lib.gambol_node_run_linked.argtypes = [ctypes.c_int, ctypes.POINTER(ctypes.c_char_p), ctypes.POINTER(_Link)]
        lib.gambol_node_run_linked.restype = ctypes.c_int
        lib.gambol_link_push.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p,
                                         ctypes.c_size_t, ctypes.c_int, ctypes.c_char_p, ctypes.c_size_t]
        lib.gambol_link_push.restype = None
        _libraries[key] = lib
    return lib


HELD_S = 1.0  # the node's own code ran this long between two waits: every other node waited for it; said


class LinkedNode:
    """One C++ node's life in the hub (its greenlet runs :meth:`life`). Seen by the supervisor as a node object:
    ``stop()`` is its SIGTERM."""

    _status = "running"  # gambol.inprocess._TaskProc: a stop is asked of it at any phase (the node handles it)

    def __init__(self, hub: Hub, so: Path, config_path: Path, cfg: dict[str, Any], policies: dict[str, str],
                 external_subscribers: bool, say: Any = None) -> None:
        self.hub = hub
        self.say = say  # the supervisor's terminal line (None: the log's warning only)
        self._back = 0.0  # when the last wait returned to the node's code
        self.so = so
        self.config_path = config_path
        self.cfg = cfg
        self.policies = policies
        self.external_subscribers = external_subscribers
        self.task: _Task | None = None
        self.bus: LocalBus | None = None
        self.stop_asked = False
        self.killed = False
        self._lib: ctypes.PyDLL | None = None
        self._error: BaseException | None = None

    def stop(self) -> None:
        self.stop_asked = True
        if self.task is not None:
            self.task.deadline = 0.0  # wake it now: its wait answers STOP

    # -- the node's life -------------------------------------------------------------------------------
    def life(self) -> int:
        cfg = self.cfg
        self._lib = lib = _library(self.so)
        self.bus = LocalBus(self.hub, cfg["id"], cfg.get("bind"), cfg.get("subscribe") or {},
                            policies=self.policies, peers=cfg.get("peers") or {},
                            external_subscribers=self.external_subscribers,
                            namespace=str(cfg.get("character") or ""))
        self._eps = {ep: ep.encode() for ep in self.bus._lconns}
        for conn in self.bus._lconns.values():  # the node decodes the bytes itself: senders need not decode for it
            conn.raw_only = True
        # the callbacks live as long as the node: the C side holds their addresses
        self._callbacks = (_SEND(self._send), _WAIT(self._wait), _SUBSCRIBERS(self._subscribers), _LOG(_log))
        link = _Link(None, *self._callbacks)
        args = [self.so.stem.encode(), b"--config", str(self.config_path).encode()]
        argv = (ctypes.c_char_p * len(args))(*args)
        self._back = time.monotonic()
        try:
            rc = lib.gambol_node_run_linked(len(args), argv, ctypes.byref(link))
        finally:
            self.bus.close()
        if self._error is not None:  # a bug of ours in a callback: the node was stopped; say what it was
            raise self._error
        if self.killed:
            raise greenlet.GreenletExit  # the task ends as a process killed by the hub's signal does
        return int(rc)

    # -- the link's callbacks (they must not raise: ctypes would print and go on) ---------------------------
    def _send(self, _ctx: Any, topic: int, topic_len: int, payload: int, payload_len: int) -> None:
        try:
            assert self.bus is not None
            self.bus._send(ctypes.string_at(topic, topic_len).decode(errors="replace"),
                           ctypes.string_at(payload, payload_len), None)
        except BaseException as exc:  # noqa: BLE001 - reported by life() once the node has stopped
            self._fail(exc)

    def _wait(self, _ctx: Any, node: int, timeout_s: float, deliver: int) -> int:
        try:
            held = time.monotonic() - self._back
            if held > HELD_S:  # one thread: the graph stood still meanwhile (the heartbeats said late are its)
                self._held(held)
            return self._wait_and_deliver(node, timeout_s, bool(deliver))
        except greenlet.GreenletExit:  # the hub killed the task (grace over): end the node at once
            self.killed = True
            return KILLED
        except BaseException as exc:  # noqa: BLE001
            self._fail(exc)
            return STOP
        finally:
            self._back = time.monotonic()

    def _held(self, held: float) -> None:
        line = (f"node '{self.cfg['id']}' held the graph's one thread for {held:.1f} s in its own code (loaded in "
                "process, every node waits for it: heartbeats are late, lockstep stalls; run it as a process "
                f"with {IN_PROCESS_ENV}=0 to isolate it)")
        logging.getLogger(self.cfg["id"]).warning("%s", line)
        if self.say is not None:
            self.say(f"[supervisor] {line}")

    def _wait_and_deliver(self, node: int, timeout_s: float, deliver: bool) -> int:
        bus, task = self.bus, self.task
        assert bus is not None and task is not None
        if task.kill_requested is not None:
            self.killed = True
            return KILLED
        if not self.stop_asked and not (deliver and bus.has_mail()):
            self.hub.wait(bus if deliver else None, timeout_s)
            if task.kill_requested is not None:
                self.killed = True
                return KILLED
        if bus._xpub is not None:
            bus._service_xpub()  # a process's subscriptions (the handshake counts them; latest values re-sent)
        if deliver:
            push = self._lib.gambol_link_push  # type: ignore[union-attr]
            for ep, conn in bus._lconns.items():
                q = conn.queue
                epb = self._eps[ep]
                while q:
                    frames, _ = q.popleft()
                    topic, payload = frames[0], frames[-1]
                    push(node, epb, len(epb), topic, len(topic), len(frames), payload, len(payload))
        return STOP if self.stop_asked else GO_ON

    def _subscribers(self, _ctx: Any, topic: int, topic_len: int) -> int:
        try:
            assert self.bus is not None
            return int(self.bus.subscriptions.get(ctypes.string_at(topic, topic_len).decode(errors="replace"), 0))
        except BaseException as exc:  # noqa: BLE001
            self._fail(exc)
            return 0

    def _fail(self, exc: BaseException) -> None:
        if self._error is None:
            self._error = exc
        self.stop_asked = True


def _log(_ctx: Any, level: int, who: bytes, text: bytes) -> None:
    """The node's log lines, into `logging` under its id (the in-process run's logs, its report's last error)."""
    try:
        logging.getLogger(who.decode(errors="replace")).log(level, "%s", text.decode(errors="replace"))
    except Exception:  # noqa: BLE001 - a log line must not break the node
        pass

