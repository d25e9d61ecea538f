"""The studio's local web server: static files and one WebSocket, on 127.0.0.1 with a per-run token.

aiohttp runs on its own thread with its own asyncio loop. Requests from the page are handled there by the
studio's `handle(message) -> reply` (edits of the pose session, sequence files); the node thread pushes the
live state with `broadcast`, which is safe from any thread. Every WebSocket and the page itself need the token
(as Jupyter does): another local user or a web page in the browser cannot drive the character.
"""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from aiohttp import WSMsgType, web

STATIC = Path(__file__).with_name("static")
log = logging.getLogger("gambol.studio.server")


class WebServer:
    def __init__(self, handle: Callable[[dict[str, Any]], dict[str, Any]], *, host: str = "127.0.0.1",
                 port: int = 0, token: str | None = None, on_connect: Callable[[], dict[str, Any]] | None = None):
        self.handle, self.host, self.port = handle, host, int(port)
        self.token = token or secrets.token_urlsafe(16)
        self.on_connect = on_connect
        self.loop: asyncio.AbstractEventLoop | None = None
        self.clients: dict[web.WebSocketResponse, Any] = {}   # open pages -> their transport
        self.ready = threading.Event()
        self.error: BaseException | None = None
        self.dropped = 0          # frames not sent because a client was still busy with the last one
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
        app = web.Application()
        app.router.add_get("/", self._index)
        app.router.add_get("/ws", self._ws)
        app.router.add_static("/static/", STATIC)
        self._runner = web.AppRunner(app, access_log=None)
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
                await ws.send_str(json.dumps({"type": "hello", **self.on_connect()}))
            async for msg in ws:
                if msg.type != WSMsgType.TEXT:
                    continue
                try:
                    req = json.loads(msg.data)
                    if not isinstance(req, dict):
                        raise ValueError("a request is a JSON object")
                except ValueError as exc:
                    await ws.send_str(json.dumps({"re": None, "ok": False, "error": f"bad request: {exc}"}))
                    continue
                # off the event loop: an IK solve or a balance check must not hold up the frames of the view
                reply = await asyncio.get_running_loop().run_in_executor(None, self.handle, req)
                reply["re"] = req.get("id")
                await ws.send_str(json.dumps(reply, default=_jsonable))
        finally:
            self.clients.pop(ws, None)
        return ws

    # ---- pushing ---------------------------------------------------------------------------------------
    def broadcast(self, message: dict[str, Any]) -> None:
        """Send to every open page (from any thread). A page still sending the last frame skips this one
        (counted in `dropped`): a slow browser never backs up the node."""
        loop = self.loop
        if loop is None or not self.clients:
            return
        text = json.dumps(message, default=_jsonable)
        loop.call_soon_threadsafe(self._send_all, text)

    def _send_all(self, text: str) -> None:
        for ws, transport in list(self.clients.items()):
            if ws.closed:
                continue
            if transport is not None and transport.get_write_buffer_size() > 256 * 1024:
                self.dropped += 1
                continue
            asyncio.ensure_future(ws.send_str(text))


def _jsonable(o: Any) -> Any:
    if hasattr(o, "tolist"):
        return o.tolist()
    return str(o)
