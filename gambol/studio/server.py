"""The studio's local web server: static files and one WebSocket, on 127.0.0.1 with a per-run token.

aiohttp runs on its own thread with its own asyncio loop. Requests from the page are handled there by the
studio's `handle(message) -> reply` (edits of the pose session, sequence files); the node thread pushes the
live state with `broadcast`, which is safe from any thread. Every WebSocket and the page itself (`/` and
`/static/index.html`) need the token (as Jupyter does): another local user or a web page in the browser cannot
drive the character. The scripts and style sheet under `/static/` hold no data and are served to anyone.

Bad input never shows a traceback (only with GAMBOL_DEBUG=1): a malformed HTTP request is one log line (aiohttp's
own error logging goes through `_OneLine`); a bad WebSocket request gets `{"ok": false, "error": "<op>: ..."}`
and the socket stays open; every reply and frame is strict JSON (a non-finite number is sent as null).
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import os
import secrets
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from aiohttp import WSMsgType, web

STATIC = Path(__file__).with_name("static")
log = logging.getLogger("gambol.studio.server")
MAX_LOGGED = 200          # bad requests logged one line each; past this, every 1000th (all are counted)


def _debugging() -> bool:
    return os.environ.get("GAMBOL_DEBUG", "") not in ("", "0")


def _one_line(text: str, limit: int = 200) -> str:
    text = " ".join(str(text).split())
    return text if len(text) <= limit else text[:limit] + "..."


class _OneLine(logging.Filter):
    """aiohttp's request errors (a 100 KB header: LineTooLong, a handler's exception) as one line each, with no
    traceback unless GAMBOL_DEBUG=1; counted in the server's `http_errors`."""

    def __init__(self, server: WebServer) -> None:
        super().__init__()
        self.server = server

    def filter(self, record: logging.LogRecord) -> bool:
        if record.levelno < logging.WARNING:
            return True
        self.server.http_errors += 1
        if record.exc_info and not _debugging():
            exc = record.exc_info[1]
            record.msg = f"{record.getMessage()}: {type(exc).__name__}: {_one_line(str(exc))}"
            record.args = None
            record.exc_info = None
            record.exc_text = None
        n = self.server.http_errors
        return n <= MAX_LOGGED or n % 1000 == 0


class WebServer:
    def __init__(self, handle: Callable[[dict[str, Any]], dict[str, Any]], *, host: str = "127.0.0.1",
                 port: int = 0, token: str | None = None, on_connect: Callable[[str], dict[str, Any]] | None = None):
        self.handle, self.host, self.port = handle, host, int(port)
        self.token = token or secrets.token_urlsafe(16)
        self.on_connect = on_connect
        self.loop: asyncio.AbstractEventLoop | None = None
        self.clients: dict[web.WebSocketResponse, Any] = {}   # open pages -> their transport
        self.ready = threading.Event()
        self.error: BaseException | None = None
        self.dropped = 0          # frames not sent because a client was still busy with the last one
        self.bad_requests = 0     # WebSocket requests refused as malformed, or that failed unexpectedly
        self.http_errors = 0      # HTTP requests aiohttp could not handle (logged one line each)
        self.http_log = logging.getLogger("gambol.studio.http")
        for f in [f for f in self.http_log.filters if isinstance(f, _OneLine)]:
            self.http_log.removeFilter(f)   # one server per process: the latest counts
        self.http_log.addFilter(_OneLine(self))
        self._runner: web.AppRunner | None = None
        self._thread: threading.Thread | None = None

    @property
    def url(self) -> str:
        return f"http://{self.host}:{self.port}/?token={self.token}"

    # ---- lifecycle -----------------------------------------------------------------------------------
    def start(self, timeout: float = 20.0) -> str:
        self._thread = threading.Thread(target=self._run, name="studio-web", daemon=True)
        self._thread.start()
        if not self.ready.wait(timeout):
            raise RuntimeError("the studio's web server did not start")
        if self.error is not None:
            raise RuntimeError(f"the studio's web server did not start: {self.error}")
        return self.url

    def stop(self) -> None:
        loop = self.loop
        if loop is None or not loop.is_running():
            return
        fut = asyncio.run_coroutine_threadsafe(self._shutdown(), loop)
        try:
            fut.result(5.0)
        except Exception:  # noqa: BLE001 - shutting down: nothing left to tell
            pass
        loop.call_soon_threadsafe(loop.stop)
        if self._thread is not None:
            self._thread.join(5.0)

    async def _shutdown(self) -> None:
        for ws in list(self.clients):
            await ws.close()
        if self._runner is not None:
            await self._runner.cleanup()

    def _run(self) -> None:
        self.loop = asyncio.new_event_loop()
        asyncio.set_event_loop(self.loop)
        try:
            self.loop.run_until_complete(self._serve())
        except BaseException as exc:  # noqa: BLE001 - reported by start()
            self.error = exc
            self.ready.set()
            return
        self.ready.set()
        self.loop.run_forever()

    async def _serve(self) -> None:
        app = web.Application(logger=self.http_log)
        app.router.add_get("/", self._index)
        app.router.add_get("/static/index.html", self._index)   # the page opens the socket: token needed here too
        app.router.add_get("/ws", self._ws)
        app.router.add_static("/static/", STATIC)
        self._runner = web.AppRunner(app, access_log=None, logger=self.http_log)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port)
        await site.start()
        for addr in self._runner.addresses:  # port 0: the port the OS chose
            if isinstance(addr, tuple) and len(addr) >= 2:
                self.port = int(addr[1])
                break

    # ---- handlers ------------------------------------------------------------------------------------
    def _authorised(self, request: web.Request) -> bool:
        return secrets.compare_digest(request.query.get("token", ""), self.token)

    async def _index(self, request: web.Request) -> web.StreamResponse:
        if not self._authorised(request):
            return web.Response(status=403, text="gambol studio: open the URL the studio printed (it has the "
                                                 "token of this run)")
        return web.FileResponse(STATIC / "index.html", headers={"Cache-Control": "no-store"})

    async def _ws(self, request: web.Request) -> web.StreamResponse:
        if not self._authorised(request):
            return web.Response(status=403, text="bad token")
        ws = web.WebSocketResponse(heartbeat=20.0, max_msg_size=8 * 1024 * 1024)
        await ws.prepare(request)
        self.clients[ws] = request.transport
        try:
            if self.on_connect is not None:
                # the page's tab id (its own undo history) comes in the socket's URL
                tab = request.query.get("tab", "")
                await ws.send_str(json.dumps({"type": "hello", **self.on_connect(tab)}))
            async for msg in ws:
                if msg.type == WSMsgType.ERROR:  # e.g. a message over max_msg_size: aiohttp closes it (1009)
                    self._bad(None, f"the page's socket closed: {_one_line(str(ws.exception()))}")
                    continue
                if msg.type != WSMsgType.TEXT:
                    continue
                try:
                    req = json.loads(msg.data, parse_constant=_not_json)
                    if not isinstance(req, dict):
                        raise ValueError(f"a request is a JSON object, got {type(req).__name__}")
                except (ValueError, RecursionError) as exc:
                    why = "nested too deeply" if isinstance(exc, RecursionError) else _one_line(str(exc))
                    self._bad(None, f"bad request: {why}")
                    await ws.send_str(json.dumps({"re": None, "ok": False, "error": f"bad request: {why}"}))
                    continue
                await ws.send_str(await self._answer(req))
        finally:
            self.clients.pop(ws, None)
        return ws

    async def _answer(self, req: dict[str, Any]) -> str:
        """The reply to one request, as strict JSON text; whatever goes wrong is a reply naming the op."""
        rid = req.get("id")
        if not isinstance(rid, str | int | float | type(None)) or isinstance(rid, bool):
            rid = None
        op = req.get("op")
        op = op[:60] if isinstance(op, str) else repr(op)[:60]
        try:
            # off the event loop: an IK solve or a balance check must not hold up the frames of the view
            reply = await asyncio.get_running_loop().run_in_executor(None, self.handle, req)
            reply = dict(reply)
            reply["re"] = rid
            return _dumps(reply)
        except Exception as exc:  # noqa: BLE001 - the socket stays open; the page is told, the log has a line
            if _debugging():
                log.exception("studio request %s failed", op)
            why = "nested too deeply" if isinstance(exc, RecursionError) else \
                f"{type(exc).__name__}: {_one_line(str(exc))}"
            self._bad(op, why)
            return json.dumps({"re": rid, "ok": False, "error": f"{op}: {why}"})

    def _bad(self, op: str | None, why: str) -> None:
        self.bad_requests += 1
        if self.bad_requests <= MAX_LOGGED or self.bad_requests % 1000 == 0:
            log.warning("studio request %s refused (%d so far): %s", op or "?", self.bad_requests, why)

    # ---- pushing ---------------------------------------------------------------------------------------
    def broadcast(self, message: dict[str, Any]) -> None:
        """Send to every open page (from any thread). A page still sending the last frame skips this one
        (counted in `dropped`): a slow browser never backs up the node."""
        loop = self.loop
        if loop is None or not self.clients:
            return
        text = _dumps(message)
        loop.call_soon_threadsafe(self._send_all, text)

    def _send_all(self, text: str) -> None:
        for ws, transport in list(self.clients.items()):
            if ws.closed:
                continue
            if transport is not None and transport.get_write_buffer_size() > 256 * 1024:
                self.dropped += 1
                continue
            asyncio.ensure_future(ws.send_str(text)).add_done_callback(_quiet)


def _not_json(word: str) -> Any:
    raise ValueError(f"{word} is not JSON (a number must be finite)")


def _quiet(fut: asyncio.Future) -> None:
    """A frame to a page that closed meanwhile: nothing to tell (no 'exception never retrieved' traceback)."""
    if not fut.cancelled():
        fut.exception()


def _jsonable(o: Any) -> Any:
    if hasattr(o, "tolist"):
        return o.tolist()
    return str(o)


def _finite(x: Any) -> Any:
    """``x`` with every non-finite float as None (what strict JSON can carry)."""
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, dict):
        return {k: _finite(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_finite(v) for v in x]
    if hasattr(x, "tolist"):
        return _finite(x.tolist())
    return x


def _dumps(message: dict[str, Any]) -> str:
    """Strict JSON (JSON.parse rejects a bare NaN): a non-finite number is sent as null."""
    try:
        return json.dumps(message, default=_jsonable, allow_nan=False)
    except ValueError:
        return json.dumps(_finite(message), default=_jsonable, allow_nan=False)
