"""The iPhoneVIO wire format: pure decoding and encoding, no sockets.

The app emits Socket.IO event ``update`` with one string: base64 (standard alphabet, padded)
of 72 bytes, little-endian:

* bytes 0-63: 16 float32, the ARKit camera transform ``T_arkit_phone`` **column-major**
  (ARKit's ``simd_float4x4`` memory layout): element ``(row r, column c)`` at index ``4 c + r``;
* bytes 64-71: one float64, the frame's timestamp (phone uptime [s]).

ARKit sends an all-zero translation before it tracks; such packets are refused with reason
``not_tracking`` (as the reference code: any translation component exactly 0.0).
"""

from __future__ import annotations

import base64
import binascii
import math
import struct
from dataclasses import dataclass

import numpy as np

from core.errors import MobilizeError
from core.geometry import make_transform, matrix_to_quat, quat_to_matrix

PACKET_BYTES = 72  #: decoded payload size
_TEXT_CHARS = 96  #: base64 length of 72 bytes
MAX_TEXT_CHARS = 128  #: longer payloads are refused unread (``oversized``)
_ROTATION_TOL = 1e-3  #: accepted deviation of R^T R from I and of det R from 1 (float32 input)
_LAST_ROW_TOL = 1e-6
_MATRIX = struct.Struct("<16f")
_STAMP = struct.Struct("<d")


class PacketError(MobilizeError, ValueError):
    """A packet that cannot be used; ``reason`` is a short key for the drop counters."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True)
class ArkitPacket:
    """One decoded pose: ``T_arkit_phone`` (4, 4) float64, rotation re-orthonormalised; ``phone_time`` [s]."""

    T_arkit_phone: np.ndarray
    phone_time: float


def decode_update(payload: object) -> ArkitPacket:
    """Decode one ``update`` payload (str, or ASCII bytes of the base64 text).

    Raises :class:`PacketError` with reason ``bad_type``, ``oversized``, ``not_base64``,
    ``wrong_length``, ``not_finite``, ``bad_time``, ``not_rigid`` or ``not_tracking``; never
    anything else, whatever the input.
    """
    if isinstance(payload, (bytes, bytearray, memoryview)):
        raw_text = bytes(payload)
    elif isinstance(payload, str):
        if len(payload) > MAX_TEXT_CHARS:
            raise PacketError("oversized", f"payload of {len(payload)} characters; expected {_TEXT_CHARS}")
        try:
            raw_text = payload.encode("ascii")
        except UnicodeEncodeError:
            raise PacketError("not_base64", "payload has non-ASCII characters") from None
    else:
        raise PacketError("bad_type", f"payload is a {type(payload).__name__}; expected a base64 string")
    if len(raw_text) > MAX_TEXT_CHARS:
        raise PacketError("oversized", f"payload of {len(raw_text)} bytes; expected {_TEXT_CHARS}")
    if not _is_clean_base64(raw_text):
        raise PacketError("not_base64", "payload has characters outside the base64 alphabet")
    try:
        data = base64.b64decode(raw_text, validate=True)
    except (binascii.Error, ValueError) as exc:
        raise PacketError("not_base64", f"payload is not base64 ({exc})") from None
    if len(data) != PACKET_BYTES:
        raise PacketError("wrong_length", f"decoded {len(data)} bytes; expected {PACKET_BYTES}")
    return decode_bytes(data)


def decode_bytes(data: bytes) -> ArkitPacket:
    """Decode the 72 raw bytes (see the module docstring); :class:`PacketError` on bad content."""
    if len(data) != PACKET_BYTES:
        raise PacketError("wrong_length", f"{len(data)} bytes; expected {PACKET_BYTES}")
    values = np.array(_MATRIX.unpack_from(data, 0), dtype=np.float64)
    (phone_time,) = _STAMP.unpack_from(data, 64)
    T = values.reshape(4, 4).T  # column-major on the wire
    if not np.all(np.isfinite(T)):
        raise PacketError("not_finite", "transform has NaN or infinite entries")
    if not math.isfinite(phone_time) or phone_time < 0.0:
        raise PacketError("bad_time", f"timestamp {phone_time!r} is not a finite phone uptime >= 0")
    if np.any(T[:3, 3] == 0.0):
        raise PacketError("not_tracking", "translation has an exact 0.0 (ARKit is not tracking yet)")
    R = T[:3, :3]
    ortho_err = float(np.abs(R.T @ R - np.eye(3)).max())
    if (
        ortho_err > _ROTATION_TOL
        or abs(float(np.linalg.det(R)) - 1.0) > _ROTATION_TOL
        or float(np.abs(T[3] - np.array([0.0, 0.0, 0.0, 1.0])).max()) > _LAST_ROW_TOL
    ):
        raise PacketError("not_rigid", f"transform is not rigid (|R^T R - I| = {ortho_err:.3g}, last row {T[3]})")
    # project the float32 rotation back onto SO(3) so downstream checks (1e-5) hold
    T_clean = make_transform(quat_to_matrix(matrix_to_quat(R)), T[:3, 3])
    return ArkitPacket(T_arkit_phone=T_clean, phone_time=float(phone_time))


def encode_update(T_arkit_phone: np.ndarray, phone_time: float) -> str:
    """The app's payload for a pose (4, 4) and a phone time [s] (for tests and emulators)."""
    T = np.asarray(T_arkit_phone, dtype=np.float64)
    if T.shape != (4, 4):
        raise PacketError("wrong_length", f"transform must be (4, 4), got {T.shape}")
    raw = _MATRIX.pack(*T.T.reshape(16).astype(np.float32).tolist()) + _STAMP.pack(float(phone_time))
    return base64.b64encode(raw).decode("ascii")


_B64_ALPHABET = frozenset(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/=")


def _is_clean_base64(text: bytes) -> bool:
    """Standard-alphabet base64 only (``b64decode`` alone silently skips stray characters)."""
    return all(c in _B64_ALPHABET for c in text)
