r"""The lab's web server: the page, its assets, one WebSocket per page, the run's CSV.

Routes (a `Starlette <https://www.starlette.io/>`_ application, served by uvicorn):

``/``
    the page (``static/index.html``);
``/static/...``
    its script, style and the vendored three.js and uPlot (``static/vendor/VENDORED.md``):
    every asset comes from the package, nothing from the network;
``/ws``
    the page's WebSocket: messages in (:mod:`furuta.lab.protocol`), frames out at the display
    rate; each connection is its own :class:`~furuta.lab.session.Client` with its own run;
``/run/TOKEN.csv``
    the finished run's log; ``TOKEN`` is the connection's own unguessable name.

Protection: the ``Host`` header must name the address the lab serves (no DNS rebinding); a
WebSocket whose ``Origin`` is another site is refused (a page elsewhere cannot drive the
QUBE); every response forbids loading anything from elsewhere (``Content-Security-Policy``); at
most ``max_clients`` pages at once; a QUBE run belongs to one page at a time and stops when that
page goes away or the server shuts down.
"""

from __future__ import annotations

import asyncio
import contextlib
import threading
from contextlib import asynccontextmanager
from importlib.resources import files

from starlette.applications import Starlette
from starlette.middleware import Middleware
from starlette.middleware.trustedhost import TrustedHostMiddleware
from starlette.requests import Request
from starlette.responses import FileResponse, PlainTextResponse, Response
from starlette.routing import Mount, Route, WebSocketRoute
from starlette.staticfiles import StaticFiles
from starlette.websockets import WebSocket, WebSocketDisconnect

from furuta.lab.protocol import DEFAULT_SETTINGS, schema
from furuta.lab.session import Client, LabConfig
from furuta.lab.simrun import SimRun

STATIC = files("furuta.lab") / "static"
#: nothing but this server: scripts, styles, images, connections
CSP = ("default-src 'self'; script-src 'self'; style-src 'self' 'unsafe-inline'; "
       "img-src 'self' data: blob:; connect-src 'self'; object-src 'none'; "
       "base-uri 'none'; frame-ancestors 'none'")
#: how long the server waits for a QUBE run to stop when it shuts down [s]
STOP_WAIT = 3.0


class _Headers:
    """Security headers on every HTTP response (a pure ASGI middleware)."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return

        path = scope.get("path", "")
        # the vendored libraries are kept a day, the lab's own files are checked each time
        # (a 304 when unchanged), the page and the CSV files are not kept
        cache = (b"max-age=86400" if path.startswith("/static/vendor/") else
                 b"no-cache" if path.startswith("/static/") else b"no-store")

        async def send_with_headers(message):
            if message["type"] == "http.response.start":
                message["headers"] = [*message.get("headers", []),
                                      (b"content-security-policy", CSP.encode()),
                                      (b"x-content-type-options", b"nosniff"),
                                      (b"referrer-policy", b"no-referrer"),
                                      (b"cache-control", cache)]
            await send(message)

        await self.app(scope, receive, send_with_headers)


class Lab:
    """The server's state: the pages connected, and which one holds the QUBE."""

    def __init__(self, config: LabConfig):
        self.config = config
        self.clients: dict[str, Client] = {}
        self.qube_owner: Client | None = None
        self._lock = threading.Lock()
        self.schema = schema(config.reads, config.hardware, config.presets, config.defaults)

    def claim(self, client: Client, take: bool) -> bool:
        """``take``: give the QUBE to ``client`` if free (True if it has it); else release."""
        with self._lock:
            if take:
                if self.qube_owner is None or self.qube_owner is client:
                    self.qube_owner = client
                    return True
                return False
            if self.qube_owner is client:
                self.qube_owner = None
            return True

    def runs(self):
        return [c.hw for c in self.clients.values() if c.hw is not None]

    def shutdown(self) -> None:
        """Stop every QUBE run and wait for its safe stop."""
        for run in self.runs():
            run.stop()
        for run in self.runs():
            run.join(STOP_WAIT)

    # -- endpoints ----------------------------------------------------------------------------
    async def index(self, request: Request) -> Response:
        return FileResponse(str(STATIC / "index.html"), media_type="text/html")

    async def csv(self, request: Request) -> Response:
        client = self.clients.get(request.path_params["token"])
        if client is None:
            return PlainTextResponse("no such run (the page that ran it is closed)", 404)
        data = await asyncio.to_thread(client.csv)
        if data is None:
            return PlainTextResponse("the run has not ended yet", 409)
        return Response(data, media_type="text/csv", headers={
            "content-disposition": 'attachment; filename="furuta-lab.csv"'})

    def _origin_ok(self, ws: WebSocket) -> bool:
        origin = ws.headers.get("origin")
        host = ws.headers.get("host", "")
        return origin is None or origin in (f"http://{host}", f"https://{host}")

    async def websocket(self, ws: WebSocket) -> None:
        if not self._origin_ok(ws):
            await ws.close(code=1008)  # policy violation: another site's page
            return
        await ws.accept()
        lock = asyncio.Lock()

        async def send(text: str) -> None:
            async with lock:
                await ws.send_text(text)

        client = Client(self.config, send, self.claim)
        if len(self.clients) >= self.config.max_clients:
            await client.error(f"the lab is full ({self.config.max_clients} pages at once): "
                               "close another page and reload")
            await ws.close(code=1013)
            return
        self.clients[client.token] = client
        ticker = asyncio.create_task(self._tick(client))
        try:
            await client.send("hello", schema=self.schema, token=client.token)
            while True:
                message = await ws.receive()
                if message["type"] == "websocket.disconnect":
                    break
                text = message.get("text")
                await client.handle(text if text is not None else message.get("bytes"))
        except (WebSocketDisconnect, RuntimeError):  # the page closed, or the server stops
            pass
        finally:
            ticker.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await ticker
            client.close()
            self.clients.pop(client.token, None)

    async def _tick(self, client: Client) -> None:
        period = 1.0 / self.config.fps
        loop = asyncio.get_running_loop()
        next_t = loop.time()
        while True:
            next_t += period
            await asyncio.sleep(max(0.0, next_t - loop.time()))
            next_t = max(next_t, loop.time() - period)  # a late frame is not caught up
            try:
                await client.tick()
            except Exception as exc:  # a failed send: the page is gone; a bug: say so
                with contextlib.suppress(Exception):
                    await client.error(f"internal error: {type(exc).__name__}: {exc}")
                return


def warm(config: LabConfig) -> None:
    """Load the compiled functions a page's first run calls (numba loads each from its cache
    at its first call: seconds that the first page would otherwise wait)."""
    run = SimRun(config.plan_sim(config.defaults or DEFAULT_SETTINGS))
    run.poke(0.1)
    run.advance(1.0, 20)
    run.new_points()


def create_app(config: LabConfig) -> Starlette:
    """The lab as an ASGI application (``app.state.lab`` is its :class:`Lab`)."""
    lab = Lab(config)

    @asynccontextmanager
    async def lifespan(app):
        try:
            yield
        finally:
            await asyncio.to_thread(lab.shutdown)

    hosts = ["*"] if any(h in ("0.0.0.0", "::") for h in config.hosts) else [
        h if ":" not in h else f"[{h}]" for h in config.hosts]
    app = Starlette(
        routes=[Route("/", lab.index), Route("/run/{token}.csv", lab.csv),
                WebSocketRoute("/ws", lab.websocket),
                Mount("/static", StaticFiles(packages=[("furuta.lab", "static")]),
                      name="static")],
        middleware=[Middleware(TrustedHostMiddleware, allowed_hosts=hosts),
                    Middleware(_Headers)],
        lifespan=lifespan)
    app.state.lab = lab
    return app
