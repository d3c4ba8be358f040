"""The iPhoneVIO wire format: layout, round trip, and refusal of every kind of bad input."""

from __future__ import annotations

import base64
import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.geometry import is_rigid, make_transform, rotvec_to_matrix
from odometry.arkit.protocol import PACKET_BYTES, ArkitPacket, PacketError, decode_bytes, decode_update, encode_update

REASONS = {"bad_type", "oversized", "not_base64", "wrong_length", "not_finite", "bad_time", "not_rigid", "not_tracking"}


def app_packet(T: np.ndarray, phone_time: float) -> str:
    """What the app sends, written independently of encode_update: column by column, then the time."""
    floats = [float(T[r, c]) for c in range(4) for r in range(4)]
    return base64.b64encode(struct.pack("<16f", *floats) + struct.pack("<d", phone_time)).decode()


def a_pose(rotvec=(0.3, -0.2, 1.1), p=(0.5, 1.2, -0.7)) -> np.ndarray:
    return make_transform(rotvec_to_matrix(np.array(rotvec)), np.array(p))


def test_column_major_layout_and_timestamp():
    T = a_pose()
    pkt = decode_update(app_packet(T, 1234.5678))
    np.testing.assert_allclose(pkt.T_arkit_phone, T, atol=1e-6)  # float32 on the wire
    assert pkt.phone_time == 1234.5678  # float64 on the wire
    assert len(base64.b64decode(app_packet(T, 1.0))) == PACKET_BYTES == 72
    # a row-major reading would put the translation in the last row: make sure we did not
    assert pkt.T_arkit_phone[3].tolist() == [0.0, 0.0, 0.0, 1.0]
    assert encode_update(T, 1234.5678) == app_packet(T, 1234.5678)


def test_bytes_payload_is_accepted_as_base64_text():
    T = a_pose()
    assert decode_update(app_packet(T, 2.0).encode()).phone_time == 2.0


@pytest.mark.parametrize(
    ("payload", "reason"),
    [
        (None, "bad_type"),
        (42, "bad_type"),
        ({"a": 1}, "bad_type"),
        ([1, 2], "bad_type"),
        ("A" * 10_000, "oversized"),
        (b"A" * 10_000, "oversized"),
        ("not base64 at all!", "not_base64"),
        ("é" * 96, "not_base64"),
        ("AA=A" + "AAAA" * 23, "not_base64"),
        ("A" * 97, "not_base64"),
        ("", "wrong_length"),
        ("AAAA", "wrong_length"),
    ],
)
def test_malformed_payloads_are_refused_by_reason(payload, reason):
    with pytest.raises(PacketError) as info:
        decode_update(payload)
    assert info.value.reason == reason


def test_truncated_and_padded_packets_are_refused():
    good = base64.b64decode(app_packet(a_pose(), 3.0))
    for data in (good[:-1], good[:64], good + b"\0\0\0\0"):
        with pytest.raises(PacketError) as info:
            decode_update(base64.b64encode(data).decode())
        assert info.value.reason == "wrong_length"


def test_zero_translation_means_not_tracking():
    for zero_axis in range(3):
        T = a_pose()
        T[zero_axis, 3] = 0.0
        with pytest.raises(PacketError) as info:
            decode_update(app_packet(T, 1.0))
        assert info.value.reason == "not_tracking"
    with pytest.raises(PacketError, match="not tracking"):
        decode_update(app_packet(np.eye(4), 1.0))  # what ARKit sends before it tracks


def test_nan_inf_and_bad_times_are_refused():
    T = a_pose()
    T[1, 2] = np.nan
    with pytest.raises(PacketError) as info:
        decode_update(app_packet(T, 1.0))
    assert info.value.reason == "not_finite"
    for t in (math.nan, math.inf, -1.0):
        with pytest.raises(PacketError) as info:
            decode_update(app_packet(a_pose(), t))
        assert info.value.reason == "bad_time"


@pytest.mark.parametrize(
    "damage",
    [
        lambda T: T.__setitem__((slice(0, 3), slice(0, 3)), 1.01 * T[:3, :3]),  # scaled
        lambda T: T.__setitem__((0, 1), T[0, 1] + 0.05),  # sheared
        lambda T: T.__setitem__((slice(0, 3), 0), -T[:3, 0]),  # reflected (det -1)
        lambda T: T.__setitem__((3, 0), 0.5),  # projective last row
    ],
)
def test_non_rigid_matrices_are_refused(damage):
    T = a_pose()
    damage(T)
    with pytest.raises(PacketError) as info:
        decode_update(app_packet(T, 1.0))
    assert info.value.reason == "not_rigid"


def test_float32_rotation_is_reorthonormalised():
    pkt = decode_update(app_packet(a_pose((2.0, 1.0, -0.5)), 5.0))
    assert is_rigid(pkt.T_arkit_phone, tol=1e-12)


rotvecs = st.tuples(*[st.floats(-3.0, 3.0)] * 3)
nonzero = st.floats(-50.0, 50.0).filter(lambda x: abs(x) > 1e-3)


@settings(max_examples=200, deadline=None)
@given(rv=rotvecs, p=st.tuples(nonzero, nonzero, nonzero), t=st.floats(0.0, 1e7))
def test_round_trip(rv, p, t):
    T = a_pose(rv, p)
    pkt = decode_update(encode_update(T, t))
    np.testing.assert_allclose(pkt.T_arkit_phone[:3, :3], T[:3, :3], atol=2e-6)
    np.testing.assert_allclose(pkt.T_arkit_phone[:3, 3], T[:3, 3], rtol=1e-6)
    assert pkt.phone_time == t


def _check_total(payload: object) -> None:
    """Decoding either returns a sound packet or raises PacketError with a known reason."""
    try:
        pkt = decode_update(payload)
    except PacketError as exc:
        assert exc.reason in REASONS
        return
    assert isinstance(pkt, ArkitPacket)
    assert is_rigid(pkt.T_arkit_phone) and np.all(pkt.T_arkit_phone[:3, 3] != 0.0)
    assert math.isfinite(pkt.phone_time) and pkt.phone_time >= 0.0


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_random_bytes_never_crash(data):
    _check_total(data)
    _check_total(base64.b64encode(data).decode())  # well-formed base64 of any length
    if len(data) == PACKET_BYTES:
        try:
            decode_bytes(data)
        except PacketError as exc:
            assert exc.reason in REASONS


@settings(max_examples=300, deadline=None)
@given(st.text(max_size=300))
def test_random_strings_never_crash(text):
    _check_total(text)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(width=32, allow_nan=True, allow_infinity=True), min_size=16, max_size=16), st.floats())
def test_random_matrices_and_times_never_crash(values, t):
    _check_total(base64.b64encode(struct.pack("<16f", *values) + struct.pack("<d", t)).decode())


@settings(max_examples=100, deadline=None)
@given(st.one_of(st.none(), st.integers(), st.floats(), st.lists(st.integers()), st.dictionaries(st.text(), st.text())))
def test_random_types_never_crash(obj):
    _check_total(obj)
