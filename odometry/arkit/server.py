"""A Socket.IO server (python-socketio + aiohttp) running its asyncio loop in a background thread.

The control loop never waits on it: handlers run in the server's own thread and hand their
results over through the owner's lock. ``start`` returns once the port is bound (or raises
:class:`~core.errors.ConfigError` naming the address); ``stop`` disconnects every client,
closes the port and joins the thread.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import Callable

import socketio
from aiohttp import web

from core.errors import ConfigError

#: how long [s] aiohttp waits for open connections when stopping, then cancels their handlers
_SHUTDOWN_TIMEOUT_S = 0.25
#: the bound [s] on each stopping step (longer than the above)
_STEP_TIMEOUT_S = 1.0


class SocketIOServerThread:
    """Serve Socket.IO on ``host:port``; call ``on_event(event, sid, args)`` for every event.

    ``on_event`` runs in the server thread and must be quick and must not raise (an exception
    is logged and the server goes on). ``on_connect(sid)`` / ``on_disconnect(sid)`` likewise.
    """

    def __init__(
        self,
        host: str,
        port: int,
        on_event: Callable[[str, str, tuple], None],
        on_connect: Callable[[str], None] | None = None,
        on_disconnect: Callable[[str], None] | None = None,
        max_http_buffer_bytes: int = 4096,
        logger: logging.Logger | None = None,
    ) -> None:
        self.host = host
        self.requested_port = port
        self._on_event = on_event
        self._on_connect = on_connect
        self._on_disconnect = on_disconnect
        self._max_buffer = max_http_buffer_bytes
        self._log = logger or logging.getLogger(__name__)
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._ready = threading.Event()
        self._start_error: BaseException | None = None
        self._sio: socketio.AsyncServer | None = None
        self._runner: web.AppRunner | None = None
        self.port: int | None = None  #: the bound port once started

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self, timeout_s: float = 5.0) -> int:
        """Bind and serve; returns the bound port. Idempotent."""
        if self.running:
            assert self.port is not None
            return self.port
        self._ready.clear()
        self._start_error = None
        self._thread = threading.Thread(target=self._main, name=f"socketio:{self.requested_port}", daemon=True)
        self._thread.start()
        if not self._ready.wait(timeout_s):
            raise ConfigError(f"Socket.IO server on {self.host}:{self.requested_port} did not start in {timeout_s} s")
        if self._start_error is not None:
            self._thread.join(timeout_s)
            self._thread = None
            raise ConfigError(
                f"cannot listen on {self.host}:{self.requested_port} ({self._start_error}); "
                "choose another port (0 = any free port) or stop the program using it"
            ) from self._start_error
        assert self.port is not None
        return self.port

    def stop(self, timeout_s: float = 5.0) -> None:
        """Disconnect clients, close the port, end the thread. Idempotent."""
        thread, loop = self._thread, self._loop
        if thread is None or loop is None:
            return
        if thread.is_alive() and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(loop.stop)
            except RuntimeError:  # the loop closed in between
                pass
        thread.join(timeout_s)
        if thread.is_alive():
            self._log.warning("Socket.IO server thread did not stop within %.1f s", timeout_s)
        self._thread = None

    # --- the server thread ----------------------------------------------------------------

    def _main(self) -> None:
        loop = asyncio.new_event_loop()
        self._loop = loop
        asyncio.set_event_loop(loop)
        try:
            loop.run_until_complete(self._startup())
        except BaseException as exc:  # report any bind failure to start()
            self._start_error = exc
            self._ready.set()
            loop.run_until_complete(self._shutdown())
            loop.close()
            return
        self._ready.set()
        try:
            loop.run_forever()
        finally:
            loop.run_until_complete(self._shutdown())
            loop.close()

    async def _startup(self) -> None:
        sio = socketio.AsyncServer(
            async_mode="aiohttp",
            cors_allowed_origins="*",
            max_http_buffer_size=self._max_buffer,
            logger=False,
            engineio_logger=False,
        )
        sio.on("connect", self._handle_connect)
        sio.on("disconnect", self._handle_disconnect)
        sio.on("*", self._handle_event)
        app = web.Application()
        sio.attach(app)
        self._sio = sio
        self._runner = web.AppRunner(app, shutdown_timeout=_SHUTDOWN_TIMEOUT_S, access_log=None)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.requested_port)
        await site.start()
        self.port = int(self._runner.addresses[0][1])

    async def _shutdown(self) -> None:
        """Disconnect clients, stop engine.io, close the site; every step bounded in time."""
        sio, runner = self._sio, self._runner
        self._sio = self._runner = None
        steps = []
        if sio is not None:
            # close(wait=False): engine.io's own disconnect waits for a send queue that a
            # client which already left never drains
            for client in list(sio.eio.sockets.values()):
                steps.append(("disconnect a client", client.close(wait=False)))
            steps.append(("stop engine.io", sio.shutdown()))
        if runner is not None:
            steps.append(("close the port", runner.cleanup()))
        for what, step in steps:
            try:
                await asyncio.wait_for(step, _STEP_TIMEOUT_S)
            except Exception:  # noqa: BLE001 - stopping must not raise (timeouts included)
                self._log.warning("Socket.IO server: could not %s cleanly", what, exc_info=True)
        # engineio leaves ping and service tasks behind: cancel them, wait a bounded time
        current = asyncio.current_task()
        leftovers = [task for task in asyncio.all_tasks() if task is not current]
        for task in leftovers:
            task.cancel()
        if leftovers:
            _, pending = await asyncio.wait(leftovers, timeout=_SHUTDOWN_TIMEOUT_S)
            if pending:
                self._log.warning("Socket.IO server: %d tasks did not stop: %s", len(pending), pending)

    async def _handle_connect(self, sid: str, environ: dict, auth: object = None) -> None:
        self._call(self._on_connect, sid)

    async def _handle_disconnect(self, sid: str, reason: object = None) -> None:
        self._call(self._on_disconnect, sid)

    async def _handle_event(self, event: str, sid: str, *args: object) -> None:
        self._call(self._on_event, event, sid, args)

    def _call(self, fn: Callable | None, *args: object) -> None:
        if fn is None:
            return
        try:
            fn(*args)
        except Exception:  # noqa: BLE001 - a handler bug must not take the server down
            self._log.exception("Socket.IO handler %s failed", getattr(fn, "__name__", fn))
