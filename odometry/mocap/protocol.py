"""NatNet 4.1 wire format (OptiTrack Motive): pure decoding and encoding, no sockets.

Every NatNet message is ``message id (uint16) | payload size (uint16) | payload``, little-endian.
The messages used here:

* ``NAT_CONNECT`` (0, client -> server command port): payload "Ping\\0" (+ optional version bytes).
* ``NAT_SERVERINFO`` (1): application name char[256], server version uint8[4], NatNet version
  uint8[4]; since 3.0 also the high-resolution clock frequency uint64 [ticks/s], the data port
  uint16, is-multicast uint8 and the multicast group uint8[4].
* ``NAT_REQUEST_MODELDEF`` (4) / ``NAT_MODELDEF`` (5): data descriptions; we read the rigid
  body ones (type 1: name, id, parent id, offset...) to map names to ids. Since 4.1 every
  description carries its size in bytes, so the others are skipped.
* ``NAT_FRAMEOFDATA`` (7): frame number int32, then the sections marker sets, legacy markers,
  **rigid bodies**, skeletons, assets, labeled markers, force plates, devices (since 4.1 each
  begins with count int32 and size int32), then the suffix: timecode uint32 x2, timestamp
  float64 [s], camera mid-exposure / data received / transmit stamps uint64 [ticks], precision
  timestamp uint32 x2 (4.1), params int16.
* ``NAT_KEEPALIVE`` (10, client -> server, unicast).

Rigid body (38 bytes): id int32, position float32 x3 [m], quaternion **xyzw** float32 x4, mean
marker error float32 [m], params int16 with bit 0 = tracking valid. Quaternions are converted
to the project's wxyz here, at the edge.

Decoding parses every section with bounds checks instead of trusting the section sizes (the
sizes are used only to skip model descriptions of other kinds). Any defect raises
:class:`PacketError` with a short reason; nothing else escapes.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field

import numpy as np

from core.errors import MobilizeError
from core.geometry import quat_from_xyzw, quat_to_xyzw

NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_REQUEST_FRAMEOFDATA = 6
NAT_FRAMEOFDATA = 7
NAT_MESSAGESTRING = 8
NAT_DISCONNECT = 9
NAT_KEEPALIVE = 10
NAT_UNRECOGNIZED_REQUEST = 100

PROTOCOL_VERSION = (4, 1, 0, 0)
MAX_PACKET_BYTES = 4 + 0xFFFF  #: the payload size field is 16 bits
_HEADER = struct.Struct("<HH")
_RIGID_BODY = struct.Struct("<i3f4ffh")  # 38 bytes
_LABELED_MARKER = struct.Struct("<i3ffhf")  # 26 bytes
_SUFFIX = struct.Struct("<IIdQQQIIh")  # 50 bytes (4.1)
_I32 = struct.Struct("<i")
_SERVER_INFO_TAIL = struct.Struct("<QHB4B")
_QUAT_NORM_TOL = 1e-3  #: accepted | |q| - 1 | of a tracked body's float32 quaternion
RIGID_BODY_DESCRIPTION = 1  #: data description type of a rigid body


class PacketError(MobilizeError, ValueError):
    """A packet that cannot be used; ``reason`` is a short key for the drop counters."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class RigidBody:
    """One rigid body of a frame: ``position`` (3,) [m], ``quat_wxyz`` (4,), ``error`` [m]."""

    id: int
    position: np.ndarray
    quat_wxyz: np.ndarray
    error: float
    tracking_valid: bool


@dataclass(frozen=True)
class Frame:
    """A frame of data: the rigid bodies and the suffix's clock fields.

    ``timestamp`` [s] since Motive started; ``stamp_*`` in high-resolution clock ticks (see
    :attr:`ServerInfo.clock_frequency_hz`); ``models_changed`` asks clients to re-read the
    model descriptions.
    """

    frame_number: int
    rigid_bodies: tuple[RigidBody, ...]
    timestamp: float = 0.0
    stamp_camera_mid_exposure: int = 0
    stamp_data_received: int = 0
    stamp_transmit: int = 0
    models_changed: bool = False
    recording: bool = False


@dataclass(frozen=True)
class ServerInfo:
    """The server's answer to ``NAT_CONNECT``."""

    application: str
    server_version: tuple[int, int, int, int]
    natnet_version: tuple[int, int, int, int]
    clock_frequency_hz: int = 0  #: 0 when not sent
    data_port: int = 0
    multicast: bool = False
    multicast_group: str = ""


@dataclass(frozen=True)
class Message:
    """Any message: its id and raw payload (bytes after the 4-byte header)."""

    message_id: int
    payload: bytes = field(repr=False)


class _Reader:
    """Bounds-checked little-endian reader over a payload."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.pos = 0

    @property
    def remaining(self) -> int:
        return len(self.data) - self.pos

    def unpack(self, fmt: struct.Struct) -> tuple:
        if fmt.size > self.remaining:
            raise PacketError("truncated", f"needed {fmt.size} bytes at offset {self.pos}, {self.remaining} left")
        values = fmt.unpack_from(self.data, self.pos)
        self.pos += fmt.size
        return values

    def i32(self) -> int:
        return self.unpack(_I32)[0]

    def skip(self, n: int) -> None:
        if n < 0 or n > self.remaining:
            raise PacketError("truncated", f"cannot skip {n} bytes at offset {self.pos}, {self.remaining} left")
        self.pos += n

    def count(self, item_bytes: int, what: str) -> int:
        """A non-negative element count that fits in the remaining bytes."""
        n = self.i32()
        if n < 0 or n * item_bytes > self.remaining:
            raise PacketError("malformed", f"{what} count {n} does not fit in {self.remaining} bytes")
        return n

    def cstring(self, max_bytes: int = 256) -> str:
        end = self.data.find(b"\0", self.pos, self.pos + max_bytes + 1)
        if end < 0:
            raise PacketError("malformed", f"unterminated string at offset {self.pos}")
        raw = self.data[self.pos : end]
        self.pos = end + 1
        return raw.decode("utf-8", errors="replace")


# --- framing ------------------------------------------------------------------------------


def split_message(data: bytes) -> Message:
    """Check the header of one datagram; :class:`PacketError` if its size does not match."""
    if not isinstance(data, (bytes, bytearray, memoryview)):
        raise PacketError("bad_type", f"datagram is a {type(data).__name__}, expected bytes")
    data = bytes(data)
    if len(data) < _HEADER.size:
        raise PacketError("truncated", f"datagram of {len(data)} bytes has no header")
    if len(data) > MAX_PACKET_BYTES:
        raise PacketError("oversized", f"datagram of {len(data)} bytes exceeds {MAX_PACKET_BYTES}")
    message_id, size = _HEADER.unpack_from(data, 0)
    if size != len(data) - _HEADER.size:
        raise PacketError("wrong_length", f"header says {size} payload bytes, datagram has {len(data) - 4}")
    return Message(message_id, data[_HEADER.size :])


def pack_message(message_id: int, payload: bytes = b"") -> bytes:
    """A datagram: header + payload."""
    if len(payload) > 0xFFFF:
        raise PacketError("oversized", f"payload of {len(payload)} bytes exceeds 65535")
    return _HEADER.pack(message_id, len(payload)) + payload


def encode_request(message_id: int, text: str = "") -> bytes:
    """A client request (connect, keep-alive, model definitions, commands)."""
    if message_id == NAT_CONNECT:
        text = text or "Ping"
    return pack_message(message_id, text.encode("utf-8") + b"\0")


# --- frame of data ------------------------------------------------------------------------


def decode_frame(payload: bytes) -> Frame:
    """Decode a NAT_FRAMEOFDATA payload (NatNet 4.1). Rigid bodies with a bad pose are refused
    only if they claim to be tracked (an untracked body's pose is not used)."""
    r = _Reader(payload)
    (frame_number,) = r.unpack(_I32)
    n, _size = r.count(5, "marker set"), r.i32()  # marker sets: name, markers
    for _ in range(n):
        r.cstring()
        r.skip(12 * r.count(12, "marker"))
    n, _size = r.count(12, "legacy marker"), r.i32()
    r.skip(12 * n)
    n, _size = r.count(_RIGID_BODY.size, "rigid body"), r.i32()
    bodies = tuple(_rigid_body(r.unpack(_RIGID_BODY)) for _ in range(n))
    n, _size = r.count(8, "skeleton"), r.i32()  # skeletons: id, rigid bodies
    for _ in range(n):
        r.i32()
        r.skip(_RIGID_BODY.size * r.count(_RIGID_BODY.size, "skeleton rigid body"))
    n, _size = r.count(12, "asset"), r.i32()  # assets: id, rigid bodies, markers
    for _ in range(n):
        r.i32()
        r.skip(_RIGID_BODY.size * r.count(_RIGID_BODY.size, "asset rigid body"))
        r.skip(_LABELED_MARKER.size * r.count(_LABELED_MARKER.size, "asset marker"))
    n, _size = r.count(_LABELED_MARKER.size, "labeled marker"), r.i32()
    r.skip(_LABELED_MARKER.size * n)
    for what in ("force plate", "device"):
        n, _size = r.count(8, what), r.i32()
        for _ in range(n):
            r.i32()
            for _ in range(r.count(4, f"{what} channel")):
                r.skip(4 * r.count(4, f"{what} frame"))
    timecode, timecode_sub, timestamp, mid, received, transmit, _psec, _pfrac, params = r.unpack(_SUFFIX)
    if not math.isfinite(timestamp):
        raise PacketError("not_finite", f"frame timestamp {timestamp!r}")
    return Frame(
        frame_number=frame_number,
        rigid_bodies=bodies,
        timestamp=timestamp,
        stamp_camera_mid_exposure=mid,
        stamp_data_received=received,
        stamp_transmit=transmit,
        models_changed=bool(params & 0x02),
        recording=bool(params & 0x01),
    )


def _rigid_body(values: tuple) -> RigidBody:
    body_id, px, py, pz, qx, qy, qz, qw, error, params = values
    valid = bool(params & 0x01)
    position = np.array([px, py, pz], dtype=np.float64)
    q_xyzw = np.array([qx, qy, qz, qw], dtype=np.float64)
    if valid:
        if not (np.all(np.isfinite(position)) and np.all(np.isfinite(q_xyzw))):
            raise PacketError("not_finite", f"rigid body {body_id} is tracked but has NaN/inf in its pose")
        norm = float(np.linalg.norm(q_xyzw))
        if abs(norm - 1.0) > _QUAT_NORM_TOL:
            raise PacketError("not_rigid", f"rigid body {body_id} quaternion has norm {norm:.6g}")
        q_wxyz = quat_from_xyzw(q_xyzw / norm)
    else:
        q_wxyz = np.array([1.0, 0.0, 0.0, 0.0])
    return RigidBody(int(body_id), position, q_wxyz, float(error), valid)


def encode_frame(frame: Frame) -> bytes:
    """A NAT_FRAMEOFDATA datagram (NatNet 4.1) with only rigid bodies (other sections empty)."""
    body_bytes = b"".join(
        _RIGID_BODY.pack(
            b.id,
            *np.asarray(b.position, dtype=np.float64).tolist(),
            *quat_to_xyzw(np.asarray(b.quat_wxyz, dtype=np.float64)).tolist(),
            b.error,
            0x01 if b.tracking_valid else 0x00,
        )
        for b in frame.rigid_bodies
    )
    empty = struct.pack("<ii", 0, 0)
    params = (0x01 if frame.recording else 0) | (0x02 if frame.models_changed else 0)
    payload = b"".join(
        [
            _I32.pack(frame.frame_number),
            empty,  # marker sets
            empty,  # legacy markers
            struct.pack("<ii", len(frame.rigid_bodies), len(body_bytes)),
            body_bytes,
            empty,  # skeletons
            empty,  # assets
            empty,  # labeled markers
            empty,  # force plates
            empty,  # devices
            _SUFFIX.pack(
                0,
                0,
                frame.timestamp,
                frame.stamp_camera_mid_exposure,
                frame.stamp_data_received,
                frame.stamp_transmit,
                0,
                0,
                params,
            ),
        ]
    )
    return pack_message(NAT_FRAMEOFDATA, payload)


# --- server info and model definitions ----------------------------------------------------


def decode_server_info(payload: bytes) -> ServerInfo:
    """Decode a NAT_SERVERINFO payload (the connection fields are optional)."""
    r = _Reader(payload)
    if r.remaining < 264:
        raise PacketError("truncated", f"server info of {r.remaining} bytes; expected at least 264")
    name = payload[:256].split(b"\0", 1)[0].decode("utf-8", errors="replace")
    r.skip(256)
    server_version = tuple(r.unpack(struct.Struct("<4B")))
    natnet_version = tuple(r.unpack(struct.Struct("<4B")))
    if r.remaining >= _SERVER_INFO_TAIL.size:
        freq, port, multicast, *group = r.unpack(_SERVER_INFO_TAIL)
        return ServerInfo(name, server_version, natnet_version, freq, port, bool(multicast), ".".join(map(str, group)))
    return ServerInfo(name, server_version, natnet_version)


def encode_server_info(info: ServerInfo) -> bytes:
    """A NAT_SERVERINFO datagram with the connection fields."""
    name = info.application.encode("utf-8")[:255].ljust(256, b"\0")
    group = [int(x) for x in info.multicast_group.split(".")] if info.multicast_group else [0, 0, 0, 0]
    payload = (
        name
        + struct.pack("<4B", *info.server_version)
        + struct.pack("<4B", *info.natnet_version)
        + _SERVER_INFO_TAIL.pack(info.clock_frequency_hz, info.data_port, int(info.multicast), *group)
    )
    return pack_message(NAT_SERVERINFO, payload)


def decode_rigid_body_names(payload: bytes) -> dict[str, int]:
    """Rigid body name -> id from a NAT_MODELDEF payload (4.1: every description sized)."""
    r = _Reader(payload)
    names: dict[str, int] = {}
    for _ in range(r.count(8, "data description")):
        kind, size = r.i32(), r.i32()
        if size < 0 or size > r.remaining:
            raise PacketError("malformed", f"description size {size} does not fit in {r.remaining} bytes")
        start = r.pos
        if kind == RIGID_BODY_DESCRIPTION:
            name = r.cstring()
            body_id = r.i32()
            if r.pos - start > size:
                raise PacketError("malformed", "rigid body description overruns its size")
            names[name] = body_id
        r.pos = start + size
    return names


def encode_model_def(rigid_bodies: dict[str, int]) -> bytes:
    """A NAT_MODELDEF datagram describing rigid bodies (name -> id) with no markers."""
    parts = [_I32.pack(len(rigid_bodies))]
    for name, body_id in rigid_bodies.items():
        body = name.encode("utf-8") + b"\0" + struct.pack("<ii3fi", body_id, -1, 0.0, 0.0, 0.0, 0)
        parts.append(struct.pack("<ii", RIGID_BODY_DESCRIPTION, len(body)) + body)
    return pack_message(NAT_MODELDEF, b"".join(parts))
