"""A NatNet client: UDP sockets and one receiving thread (no asyncio, no busy waiting).

* A **command socket** (bound to ``local_address``, any port) sends ``NAT_CONNECT`` to the
  server's command port until the server answers with its server info, requests the model
  definitions (rigid body names) when asked to, and in unicast mode sends a keep-alive every
  ``keepalive_interval_s``. The server answers to this socket; in **unicast** it also streams
  the frames to it.
* In **multicast** a **data socket** joins ``multicast_group`` on ``local_address`` and receives
  the frames on ``data_port``.

Every datagram goes to ``on_datagram(data, receive_time)`` in the receiving thread, with the
receive time taken on the injected clock. Request timers use the host's monotonic clock.
"""

from __future__ import annotations

import logging
import select
import socket
import sys
import threading
import time
from collections.abc import Callable

from core.errors import ConfigError
from odometry.mocap.config import MocapOptions
from odometry.mocap.protocol import NAT_CONNECT, NAT_KEEPALIVE, NAT_REQUEST_MODELDEF, encode_request

_RECV_BYTES = 65_536 + 4  #: larger than any NatNet datagram
_SELECT_TIMEOUT_S = 0.05  #: the thread notices stop() within this
_SOCKET_BUFFER_BYTES = 1 << 20  #: room for bursts of frames


class NatNetClient:
    """Sockets and the receiving thread; the owner decodes (see the module docstring)."""

    def __init__(
        self,
        options: MocapOptions,
        on_datagram: Callable[[bytes, float], None],
        clock: Callable[[], float] = time.monotonic,
        logger: logging.Logger | None = None,
    ) -> None:
        self.options = options
        self._on_datagram = on_datagram
        self._clock = clock
        self._log = logger or logging.getLogger(__name__)
        self._command: socket.socket | None = None
        self._data: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._connected = threading.Event()  #: set by the owner once server info arrived
        self._want_models = threading.Event()  #: set by the owner to (re)request model definitions
        self.command_address: tuple[str, int] | None = None  #: our command socket's address

    # --- owner's requests -----------------------------------------------------------------

    def mark_connected(self) -> None:
        self._connected.set()

    def request_models(self) -> None:
        self._want_models.set()

    def models_received(self) -> None:
        self._want_models.clear()

    # --- lifecycle ------------------------------------------------------------------------

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        """Open the sockets and start receiving (idempotent); ConfigError if a socket cannot open."""
        if self.running:
            return
        opt = self.options
        try:
            self._command = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
            self._command.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _SOCKET_BUFFER_BYTES)
            self._command.bind((opt.local_address, 0))
            self.command_address = self._command.getsockname()
            if opt.multicast:
                self._data = _multicast_socket(opt.multicast_group, opt.data_port, opt.local_address)
        except OSError as exc:
            self._close_sockets()
            where = (
                f"multicast {opt.multicast_group}:{opt.data_port} on {opt.local_address}"
                if opt.multicast
                else (f"{opt.local_address}")
            )
            raise ConfigError(
                f"cannot open the NatNet sockets ({where}): {exc}; check local_address (this computer's IP on "
                "the mocap network) and that no other program holds the data port"
            ) from exc
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="natnet", daemon=True)
        self._thread.start()

    def stop(self, timeout_s: float = 2.0) -> None:
        """End the thread and close the sockets (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            if self._thread.is_alive():
                self._log.warning("NatNet receiver thread did not stop within %.1f s", timeout_s)
            self._thread = None
        self._close_sockets()
        self._connected.clear()

    def _close_sockets(self) -> None:
        for sock in (self._command, self._data):
            if sock is not None:
                sock.close()
        self._command = self._data = None

    # --- the thread -----------------------------------------------------------------------

    def _run(self) -> None:
        opt = self.options
        server = (opt.server_address, opt.command_port)
        sockets = [s for s in (self._command, self._data) if s is not None]
        last_connect = last_keepalive = last_models = -float("inf")
        while not self._stop.is_set():
            now = time.monotonic()
            if not self._connected.is_set() and now - last_connect >= opt.request_interval_s:
                self._send(encode_request(NAT_CONNECT), server)
                last_connect = now
            if not opt.multicast and now - last_keepalive >= opt.keepalive_interval_s:
                self._send(encode_request(NAT_KEEPALIVE), server)
                last_keepalive = now
            if self._want_models.is_set() and now - last_models >= opt.request_interval_s:
                self._send(encode_request(NAT_REQUEST_MODELDEF), server)
                last_models = now
            try:
                readable, _, _ = select.select(sockets, [], [], _SELECT_TIMEOUT_S)
            except (OSError, ValueError):  # a socket closed under us: we are stopping
                break
            for sock in readable:
                try:
                    data, _addr = sock.recvfrom(_RECV_BYTES)
                except OSError:
                    continue
                try:
                    self._on_datagram(data, self._clock())
                except Exception:  # noqa: BLE001 - a decoding bug must not end the stream
                    self._log.exception("NatNet datagram handler failed")

    def _send(self, data: bytes, address: tuple[str, int]) -> None:
        try:
            assert self._command is not None
            self._command.sendto(data, address)
        except OSError as exc:  # unreachable server: keep trying at the next interval
            self._log.debug("NatNet request to %s failed: %s", address, exc)


def _multicast_socket(group: str, port: int, interface: str) -> socket.socket:
    """A UDP socket receiving ``group:port`` on ``interface`` (shared with other clients)."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    if sys.platform != "win32":  # Linux and macOS: several clients may share the port
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, _SOCKET_BUFFER_BYTES)
    # binding to the group filters out other traffic on the port; Windows only binds interfaces
    sock.bind(("" if sys.platform == "win32" else group, port))
    membership = socket.inet_aton(group) + socket.inet_aton(interface)
    sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, membership)
    return sock
