"""The ``arkit`` odometry source: poses from the iPhoneVIO app, in the task frame.

Pipeline per packet (in the server thread): :func:`~odometry.arkit.protocol.decode_update`
-> :class:`~odometry.arkit.clock.ClockOffset` (phone time -> host clock, minus the known
latency) -> frames (:mod:`odometry.arkit.frames`) -> the newest pose, stored under a lock.
``read(now)`` takes the lock only to copy a reference; it never blocks on the network and
never raises. Bad packets are dropped, counted by reason in :attr:`ArkitOdometry.stats` and
logged at most once per second per reason.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from core.interfaces.odometry import OdometrySource
from core.values import OdometryReading
from odometry._dropcounter import DropCounter
from odometry.arkit.clock import ClockOffset
from odometry.arkit.config import ArkitOptions
from odometry.arkit.frames import T_WORLD_ARKIT, first_pose_anchor, fixed_anchor, mount_transform
from odometry.arkit.protocol import PacketError, decode_update
from odometry.arkit.server import SocketIOServerThread

log = logging.getLogger("odometry.arkit")

#: nominal ARKit frame rate [Hz]
ARKIT_RATE_HZ = 60.0


@dataclass(frozen=True)
class _Pose:
    stamp: float  #: measurement time on the host clock [s]
    T_world_base: np.ndarray  #: (4, 4), z-up ARKit world
    T_task_base: np.ndarray  #: (4, 4)


class ArkitOdometry(OdometrySource):
    """Receive, validate and transform ARKit poses. ``clock``: the host clock [s] (the run clock)."""

    rate_hz = ARKIT_RATE_HZ

    def __init__(self, options: ArkitOptions, clock: Callable[[], float] = time.monotonic) -> None:
        self.options = options
        self.latency_s = float(options.latency_s)
        self._clock = clock
        self._drops = DropCounter(log, options.log_interval_s)
        self._clock_filter = ClockOffset(options.clock_window, options.clock_jump_s, options.resync_after)
        self._T_phone_base = mount_transform(options.mount_translation_m, options.mount_rotation_rows)
        self._lock = threading.Lock()
        self._latest: _Pose | None = None
        self._last_stamp = -np.inf
        self._T_task_base_reset = np.eye(4)
        self._T_task_world: np.ndarray | None = (
            fixed_anchor(options.task_world_translation_m, options.task_world_yaw_rad) if options.anchor == "fixed" else None
        )
        self._server = SocketIOServerThread(
            options.host,
            options.port,
            on_event=self._on_event,
            on_connect=lambda sid: self._drops.count("connects"),
            on_disconnect=lambda sid: self._drops.count("disconnects"),
            max_http_buffer_bytes=options.max_http_buffer_bytes,
            logger=log,
        )

    # --- lifecycle ------------------------------------------------------------------------

    def start(self) -> int:
        """Start listening (idempotent); returns the bound TCP port."""
        port = self._server.start()
        log.info("ARKit odometry listening on %s:%d (Socket.IO event 'update')", self.options.host, port)
        return port

    @property
    def port(self) -> int | None:
        """The bound port, None before :meth:`start`."""
        return self._server.port

    def close(self) -> None:
        """Stop the server and its thread (idempotent)."""
        self._server.stop()

    def __enter__(self) -> ArkitOdometry:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- interface ------------------------------------------------------------------------

    def reset(self, t: float, T_task_base: np.ndarray, rng: np.random.Generator) -> None:
        """Start an episode; with the ``first_pose`` anchor, the current pose reads as ``T_task_base``.

        If a pose is already being received, the anchor is set from it at once; otherwise from
        the first good packet. Starts the server if it is not running.
        """
        with self._lock:
            self._T_task_base_reset = np.array(T_task_base, dtype=np.float64)
            if self.options.anchor == "first_pose":
                self._T_task_world = None
                latest = self._latest
                if latest is not None:
                    self._T_task_world = first_pose_anchor(self._T_task_base_reset, latest.T_world_base)
                    self._latest = _Pose(latest.stamp, latest.T_world_base, self._T_task_world @ latest.T_world_base)
        self.start()

    def read(self, now: float) -> OdometryReading:
        """The newest good pose; invalid before the first one or when older than ``timeout_s``."""
        with self._lock:
            latest = self._latest
        if latest is None:
            return OdometryReading(stamp=now, T_task_base=np.eye(4), valid=False, age=0.0, reason="no pose yet")
        stamp = min(latest.stamp, now)  # a read "before" the arrival reports age 0, never a future stamp
        age = now - stamp
        valid, reason = True, ""
        if age > self.options.timeout_s:
            valid, reason = False, "timeout"
        return OdometryReading(stamp=stamp, T_task_base=latest.T_task_base.copy(), valid=valid, age=age, reason=reason)

    @property
    def stats(self) -> dict[str, int]:
        """Counters by reason: ``accepted``, each drop reason, ``resync``, ``connects``, ``disconnects``."""
        out = self._drops.snapshot()
        out["resync"] = self._clock_filter.resyncs
        return out

    # --- packets (server thread) ----------------------------------------------------------

    def _on_event(self, event: str, sid: str, args: tuple) -> None:
        if event != "update":
            self._drops.drop("unknown_event", f"event {event!r} from {sid}")
            return
        if len(args) != 1:
            self._drops.drop("bad_type", f"'update' with {len(args)} arguments; expected 1")
            return
        self.ingest(args[0])

    def ingest(self, payload: object, receive_time: float | None = None) -> bool:
        """Process one ``update`` payload received at ``receive_time`` (default: now on the clock).

        Returns True if the pose was accepted. Never raises on bad input.
        """
        if receive_time is None:
            receive_time = self._clock()
        try:
            packet = decode_update(payload)
        except PacketError as exc:
            self._drops.drop(exc.reason, str(exc))
            return False
        host_time, reason = self._clock_filter.update(packet.phone_time, receive_time)
        if host_time is None:
            self._drops.drop(reason, f"phone time {packet.phone_time:.6f} s at host time {receive_time:.6f} s")
            return False
        # the measurement is older than its mapping by the unseen latency, and never after its arrival
        stamp = min(host_time - self.latency_s, receive_time)
        T_world_base = T_WORLD_ARKIT @ packet.T_arkit_phone @ self._T_phone_base
        with self._lock:
            stamp = max(stamp, self._last_stamp)  # the median can move back a little; stamps do not
            self._last_stamp = stamp
            if self._T_task_world is None:
                self._T_task_world = first_pose_anchor(self._T_task_base_reset, T_world_base)
            self._latest = _Pose(stamp, T_world_base, self._T_task_world @ T_world_base)
        self._drops.count("accepted")
        return True


def build(options: ArkitOptions, context: object) -> ArkitOdometry:
    """Plugin factory: build and start listening (on the host's monotonic clock)."""
    source = ArkitOdometry(options)
    source.start()
    return source
