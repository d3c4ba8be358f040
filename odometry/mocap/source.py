"""The ``mocap`` odometry source: the robot's rigid body from OptiTrack Motive, in the task frame.

Per datagram (receiving thread): :func:`~odometry.mocap.protocol.split_message` -> server info
/ model definitions / frame. For a frame: pick the rigid body (by id, or by name through the
model definitions), respect its **tracking-valid bit** (an untracked body makes the reading
invalid, reason ``not tracked``; the reference code ignores the bit, we do not), drop frames
out of order, convert the pose (xyzw -> wxyz at the decoder, frames in :mod:`.frames`), stamp
it: ``receive time - Motive's own latency (hi-res stamps) - network latency``, or ``receive
time - latency_s`` when the frame has no usable hi-res stamps. ``read(now)`` only copies a
reference under a lock; it never blocks or raises.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from core.geometry import pose_to_transform
from core.interfaces.odometry import OdometrySource
from core.values import OdometryReading
from odometry._dropcounter import DropCounter
from odometry._frames import first_pose_anchor, fixed_anchor, mount_transform
from odometry.mocap.client import NatNetClient
from odometry.mocap.config import MocapOptions
from odometry.mocap.frames import default_mount_rows, world_from_motive
from odometry.mocap.protocol import (
    NAT_FRAMEOFDATA,
    NAT_MODELDEF,
    NAT_SERVERINFO,
    PROTOCOL_VERSION,
    Frame,
    PacketError,
    decode_frame,
    decode_rigid_body_names,
    decode_server_info,
    split_message,
)

log = logging.getLogger("odometry.mocap")

NOMINAL_RATE_HZ = 120.0  #: Motive's usual frame rate [Hz] (120-240)
_MAX_SOFTWARE_LATENCY_S = 1.0  #: hi-res stamps claiming more than this are not trusted


@dataclass(frozen=True)
class _Pose:
    stamp: float
    T_world_base: np.ndarray
    T_task_base: np.ndarray
    valid: bool
    reason: str


class MocapOdometry(OdometrySource):
    """Receive NatNet frames and keep the newest pose of one rigid body. ``clock``: host clock [s]."""

    rate_hz = NOMINAL_RATE_HZ

    def __init__(self, options: MocapOptions, clock: Callable[[], float] = time.monotonic) -> None:
        self.options = options
        self.latency_s = float(options.latency_s)
        self._clock = clock
        self._drops = DropCounter(log, options.log_interval_s)
        self._T_world_motive = world_from_motive(options.up_axis)
        rows = options.mount_rotation_rows if options.mount_rotation_rows is not None else default_mount_rows(options.up_axis)
        self._T_body_base = mount_transform(options.mount_translation_m, rows)
        self._lock = threading.Lock()
        self._latest: _Pose | None = None
        self._last_valid_world: np.ndarray | None = None
        self._last_stamp = -np.inf
        self._T_task_base_reset = np.eye(4)
        self._T_task_world: np.ndarray | None = (
            fixed_anchor(options.task_world_translation_m, options.task_world_yaw_rad) if options.anchor == "fixed" else None
        )
        self._body_id: int | None = options.rigid_body if isinstance(options.rigid_body, int) else None
        self._clock_hz = 0
        self._last_frame: int | None = None
        self._out_of_order_in_a_row = 0
        self.server_info = None  #: the server's :class:`~odometry.mocap.protocol.ServerInfo` once known
        self._client = NatNetClient(options, self.ingest, clock=clock, logger=log)
        if self._body_id is None:
            self._client.request_models()

    # --- lifecycle ------------------------------------------------------------------------

    def start(self) -> None:
        """Open the sockets and start receiving (idempotent)."""
        if not self._client.running:
            self._client.start()
            mode = f"multicast {self.options.multicast_group}:{self.options.data_port}" if self.options.multicast else ("unicast")
            log.info(
                "mocap odometry: NatNet %s from %s:%d, rigid body %r",
                mode,
                self.options.server_address,
                self.options.command_port,
                self.options.rigid_body,
            )

    @property
    def receiving(self) -> bool:
        """True while the receiving thread runs."""
        return self._client.running

    @property
    def command_address(self) -> tuple[str, int] | None:
        """Our command socket's (host, port), once started."""
        return self._client.command_address

    def close(self) -> None:
        self._client.stop()

    def __enter__(self) -> MocapOdometry:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --- interface ------------------------------------------------------------------------

    def reset(self, t: float, T_task_base: np.ndarray, rng: np.random.Generator) -> None:
        """Start an episode; with the ``first_pose`` anchor the current pose reads as ``T_task_base``."""
        with self._lock:
            self._T_task_base_reset = np.array(T_task_base, dtype=np.float64)
            if self.options.anchor == "first_pose":
                self._T_task_world = None
                if self._last_valid_world is not None:
                    self._T_task_world = first_pose_anchor(self._T_task_base_reset, self._last_valid_world)
                    latest = self._latest
                    if latest is not None:
                        T = self._T_task_world @ latest.T_world_base
                        self._latest = _Pose(latest.stamp, latest.T_world_base, T, latest.valid, latest.reason)
        self.start()

    def read(self, now: float) -> OdometryReading:
        """The newest pose; invalid before the first, when not tracked, or older than ``timeout_s``."""
        with self._lock:
            latest = self._latest
        if latest is None:
            return OdometryReading(stamp=now, T_task_base=np.eye(4), valid=False, age=0.0, reason="no pose yet")
        stamp = min(latest.stamp, now)
        age = now - stamp
        valid, reason = latest.valid, latest.reason
        if valid and age > self.options.timeout_s:
            valid, reason = False, "timeout"
        return OdometryReading(stamp=stamp, T_task_base=latest.T_task_base.copy(), valid=valid, age=age, reason=reason)

    @property
    def stats(self) -> dict[str, int]:
        """Counters by reason: ``frames``, ``accepted``, ``not_tracked``, each drop reason, ..."""
        return self._drops.snapshot()

    # --- datagrams (receiving thread) -----------------------------------------------------

    def ingest(self, data: bytes, receive_time: float | None = None) -> bool:
        """Process one datagram received at ``receive_time``; True if it gave a pose of our body."""
        if receive_time is None:
            receive_time = self._clock()
        try:
            message = split_message(data)
            if message.message_id == NAT_FRAMEOFDATA:
                return self._on_frame(decode_frame(message.payload), receive_time)
            if message.message_id == NAT_SERVERINFO:
                self._on_server_info(message.payload)
            elif message.message_id == NAT_MODELDEF:
                self._on_models(message.payload)
            else:
                self._drops.count("other_messages")
        except PacketError as exc:
            self._drops.drop(exc.reason, str(exc))
        return False

    def _on_server_info(self, payload: bytes) -> None:
        info = decode_server_info(payload)
        if info.natnet_version[:2] != PROTOCOL_VERSION[:2]:
            self._drops.drop("version", f"server speaks NatNet {info.natnet_version}; this decoder reads 4.1 (set Motive to 4.1)")
        self.server_info = info
        self._clock_hz = info.clock_frequency_hz
        self._client.mark_connected()
        self._drops.count("server_info")

    def _on_models(self, payload: bytes) -> None:
        names = decode_rigid_body_names(payload)
        self._drops.count("model_definitions")
        if isinstance(self.options.rigid_body, str):
            if self.options.rigid_body in names:
                self._body_id = names[self.options.rigid_body]
                self._client.models_received()
            else:
                self._drops.drop("unknown_body", f"no rigid body named {self.options.rigid_body!r}; Motive has {names}")

    def _on_frame(self, frame: Frame, receive_time: float) -> bool:
        self._drops.count("frames")
        if frame.models_changed and isinstance(self.options.rigid_body, str):
            self._client.request_models()
        if self._last_frame is not None and frame.frame_number <= self._last_frame:
            self._out_of_order_in_a_row += 1
            if self._out_of_order_in_a_row < self.options.resync_after:
                self._drops.drop("out_of_order", f"frame {frame.frame_number} after {self._last_frame}")
                return False
            self._drops.count("frame_restart")  # Motive restarted its numbering (new take, restart)
        self._out_of_order_in_a_row = 0
        self._last_frame = frame.frame_number
        if self._body_id is None:
            self._drops.drop("unknown_body", f"rigid body {self.options.rigid_body!r} not resolved to an id yet")
            return False
        body = next((b for b in frame.rigid_bodies if b.id == self._body_id), None)
        if body is None:
            self._drops.drop("body_missing", f"rigid body {self._body_id} not in frame {frame.frame_number}")
            return False
        stamp = receive_time - self._latency(frame)
        with self._lock:
            stamp = max(stamp, self._last_stamp)
            self._last_stamp = stamp
            if not body.tracking_valid:
                self._drops.count("not_tracked")
                last = self._latest
                T_world = last.T_world_base if last is not None else np.eye(4)
                T_task = last.T_task_base if last is not None else np.eye(4)
                self._latest = _Pose(stamp, T_world, T_task, False, "not tracked")
                return True
            T_world_base = self._T_world_motive @ pose_to_transform(body.position, body.quat_wxyz) @ self._T_body_base
            if self._T_task_world is None:
                self._T_task_world = first_pose_anchor(self._T_task_base_reset, T_world_base)
            self._last_valid_world = T_world_base
            self._latest = _Pose(stamp, T_world_base, self._T_task_world @ T_world_base, True, "")
        self._drops.count("accepted")
        return True

    def _latency(self, frame: Frame) -> float:
        """Capture-to-arrival latency [s] of a frame."""
        if self._clock_hz > 0 and frame.stamp_camera_mid_exposure > 0 and frame.stamp_transmit > 0:
            software = (frame.stamp_transmit - frame.stamp_camera_mid_exposure) / self._clock_hz
            if 0.0 <= software < _MAX_SOFTWARE_LATENCY_S:
                return software + self.options.network_latency_s
            self._drops.count("bad_hires_stamps")
        return self.latency_s


def build(options: MocapOptions, context: object) -> MocapOdometry:
    """Plugin factory: build and start receiving (on the host's monotonic clock)."""
    source = MocapOdometry(options)
    source.start()
    return source
