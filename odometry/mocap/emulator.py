"""A NatNet 4.1 server emulator: Motive's streaming side, for tests and for trying a setup.

It answers on its command port (UDP) like Motive: ``NAT_CONNECT`` -> server info,
``NAT_REQUEST_MODELDEF`` -> the rigid body descriptions, ``NAT_KEEPALIVE`` -> nothing; every
client that connected or sent a keep-alive is a unicast destination. Frames go out from the
command socket to those clients (unicast) and, with ``multicast_group`` set, to
``multicast_group:data_port`` as well.

Use::

    with NatNetEmulator(rigid_bodies={"go2": 1}) as server:     # 127.0.0.1, a free port
        server.send_pose(1, T_motive_body)                      # one frame, now
    python -m odometry.mocap.emulator --port 1510 --rate 120    # stream a body on a circle
"""

from __future__ import annotations

import argparse
import math
import select
import socket
import threading
import time

import numpy as np

from core.geometry import make_transform, matrix_to_quat, yaw_rotation
from odometry.mocap.protocol import (
    NAT_CONNECT,
    NAT_KEEPALIVE,
    NAT_REQUEST_MODELDEF,
    PROTOCOL_VERSION,
    Frame,
    PacketError,
    RigidBody,
    ServerInfo,
    encode_frame,
    encode_model_def,
    encode_server_info,
    split_message,
)

CLOCK_HZ = 10_000_000  #: the emulator's high-resolution clock [ticks/s]


class NatNetEmulator:
    """See the module docstring. ``software_latency_s`` is what the hi-res stamps report."""

    def __init__(
        self,
        host: str = "127.0.0.1",
        command_port: int = 0,
        rigid_bodies: dict[str, int] | None = None,
        multicast_group: str | None = None,
        data_port: int = 1511,
        software_latency_s: float = 0.004,
        natnet_version: tuple[int, int, int, int] = PROTOCOL_VERSION,
    ) -> None:
        self.host = host
        self.requested_port = command_port
        self.rigid_bodies = dict(rigid_bodies or {})
        self.multicast_group = multicast_group
        self.data_port = data_port
        self.software_latency_s = software_latency_s
        self.natnet_version = natnet_version
        self.clients: set[tuple[str, int]] = set()
        self.requests: list[int] = []  #: message ids received, in order
        self.frame_number = 0
        self._sock: socket.socket | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._t0 = time.monotonic()

    @property
    def port(self) -> int:
        assert self._sock is not None, "start() first"
        return self._sock.getsockname()[1]

    def start(self) -> int:
        """Bind the command port and answer requests in a thread; returns the port."""
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        self._sock.bind((self.host, self.requested_port))
        if self.multicast_group is not None:
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton(self.host))
        self._stop.clear()
        self._thread = threading.Thread(target=self._serve, name="natnet-emulator", daemon=True)
        self._thread.start()
        return self.port

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
            self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self) -> NatNetEmulator:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def wait_for_clients(self, n: int = 1, timeout_s: float = 5.0) -> bool:
        """Wait (bounded) until ``n`` clients have connected."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self._lock:
                if len(self.clients) >= n:
                    return True
            time.sleep(0.002)
        return False

    # --- sending --------------------------------------------------------------------------

    def send_raw(self, data: bytes) -> int:
        """Send a datagram to every client (and the multicast group); returns the destinations."""
        assert self._sock is not None, "start() first"
        with self._lock:
            destinations = list(self.clients)
        if self.multicast_group is not None:
            destinations.append((self.multicast_group, self.data_port))
        for address in destinations:
            self._sock.sendto(data, address)
        return len(destinations)

    def send_frame(self, frame: Frame) -> int:
        return self.send_raw(encode_frame(frame))

    def make_frame(self, bodies: dict[int, tuple[np.ndarray, bool]], frame_number: int | None = None) -> Frame:
        """A frame from ``{id: (T_motive_body (4, 4), tracking_valid)}`` with consistent stamps."""
        if frame_number is None:
            self.frame_number += 1
            frame_number = self.frame_number
        now = time.monotonic() - self._t0
        ticks = int(now * CLOCK_HZ)
        rigid = tuple(
            RigidBody(body_id, T[:3, 3].copy(), matrix_to_quat(T[:3, :3]), 0.0002, valid)
            for body_id, (T, valid) in bodies.items()
        )
        exposure = max(ticks - int(self.software_latency_s * CLOCK_HZ), 1)
        return Frame(frame_number, rigid, now, exposure, ticks, ticks)

    def send_pose(self, body_id: int, T_motive_body: np.ndarray, tracking_valid: bool = True) -> int:
        """Send one frame holding one rigid body."""
        return self.send_frame(self.make_frame({body_id: (np.asarray(T_motive_body, dtype=np.float64), tracking_valid)}))

    # --- the command thread ---------------------------------------------------------------

    def _serve(self) -> None:
        assert self._sock is not None
        sock = self._sock
        while not self._stop.is_set():
            try:
                readable, _, _ = select.select([sock], [], [], 0.05)
                if not readable:
                    continue
                data, address = sock.recvfrom(65_540)
            except (OSError, ValueError):
                return
            try:
                message = split_message(data)
            except PacketError:
                continue
            self.requests.append(message.message_id)
            if message.message_id in (NAT_CONNECT, NAT_KEEPALIVE):
                with self._lock:
                    self.clients.add(address)
            if message.message_id == NAT_CONNECT:
                info = ServerInfo(
                    "mobilize NatNet emulator",
                    (3, 1, 0, 0),
                    self.natnet_version,
                    CLOCK_HZ,
                    self.data_port,
                    self.multicast_group is not None,
                    self.multicast_group or "",
                )
                sock.sendto(encode_server_info(info), address)
            elif message.message_id == NAT_REQUEST_MODELDEF:
                sock.sendto(encode_model_def(self.rigid_bodies), address)


def main(argv: list[str] | None = None) -> None:
    """Stream one rigid body walking a circle (radius 1 m, 0.2 rad/s), as Motive would."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--host", default="127.0.0.1", help="address to bind the command port to")
    parser.add_argument("--port", type=int, default=1510, help="command port")
    parser.add_argument("--multicast", default=None, help="also send to this multicast group (e.g. 239.255.42.99)")
    parser.add_argument("--data-port", type=int, default=1511)
    parser.add_argument("--rate", type=float, default=120.0, help="frames per second")
    parser.add_argument("--id", type=int, default=1, help="rigid body streaming id")
    parser.add_argument("--name", default="robot", help="rigid body name")
    parser.add_argument("--seconds", type=float, default=60.0)
    args = parser.parse_args(argv)
    with NatNetEmulator(args.host, args.port, {args.name: args.id}, args.multicast, args.data_port) as server:
        print(f"NatNet emulator on {args.host}:{server.port}, body {args.name!r} id {args.id}, {args.rate} Hz")
        period = 1.0 / args.rate
        t_start = time.monotonic()
        k = 0
        while (t := time.monotonic() - t_start) < args.seconds:
            yaw = 0.2 * t
            # y-up Motive world: the circle lies in the x-z plane, the body turns about y
            T_world = make_transform(yaw_rotation(yaw), np.array([math.cos(yaw), math.sin(yaw), 0.3]))
            y_up = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])  # R_motive_world
            T_motive_body = make_transform(y_up) @ T_world @ make_transform(y_up.T)
            server.send_pose(args.id, T_motive_body)
            k += 1
            time.sleep(max(0.0, t_start + k * period - time.monotonic()))


if __name__ == "__main__":
    main()
