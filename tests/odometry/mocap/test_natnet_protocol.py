"""NatNet 4.1 decoding: layout, the tracking-valid bit, xyzw at the edge, and bad input."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core.geometry import quat_angle, quat_from_xyzw, rotvec_to_quat
from odometry.mocap.protocol import (
    NAT_FRAMEOFDATA,
    NAT_MODELDEF,
    Frame,
    PacketError,
    RigidBody,
    ServerInfo,
    decode_frame,
    decode_rigid_body_names,
    decode_server_info,
    encode_frame,
    encode_model_def,
    encode_server_info,
    pack_message,
    split_message,
)

REASONS = {"bad_type", "truncated", "oversized", "wrong_length", "malformed", "not_finite", "not_rigid"}


def rb_bytes(body_id, pos, q_xyzw, err=0.0005, params=1):
    return struct.pack("<i3f4ffh", body_id, *pos, *q_xyzw, err, params)


def full_frame(bodies: list[bytes], frame_number=42, timestamp=12.25, stamps=(1000, 2000, 3000), params=0) -> bytes:
    """A 4.1 frame with every section populated, written field by field from the NatNet layout."""
    marker_sets = [("go2", [(0.1, 0.2, 0.3), (0.4, 0.5, 0.6)]), ("all", [(1.0, 1.0, 1.0)])]
    ms = b"".join(
        n.encode() + b"\0" + struct.pack("<i", len(m)) + b"".join(struct.pack("<3f", *p) for p in m) for n, m in marker_sets
    )
    legacy = b"".join(struct.pack("<3f", *p) for p in [(9.0, 9.0, 9.0)])
    rbs = b"".join(bodies)
    skel = struct.pack("<ii", 7, 2) + rb_bytes(70, (1, 1, 1), (0, 0, 0, 1)) + rb_bytes(71, (2, 2, 2), (0, 0, 0, 1))
    asset = struct.pack("<ii", 9, 1) + rb_bytes(90, (3, 3, 3), (0, 0, 0, 1)) + struct.pack("<i", 1)
    asset += struct.pack("<i3ffhf", 91, 0.0, 0.0, 0.0, 0.01, 0, 0.0)
    labeled = b"".join(struct.pack("<i3ffhf", 100 + k, 0.1 * k, 0.0, 0.0, 0.014, 0x08, 0.0001) for k in range(3))
    plate = struct.pack("<ii", 1, 2) + struct.pack("<i2f", 2, 1.0, 2.0) + struct.pack("<i1f", 1, 3.0)
    device = struct.pack("<ii", 2, 1) + struct.pack("<i3f", 3, 0.1, 0.2, 0.3)

    def section(count, data):
        return struct.pack("<ii", count, len(data)) + data

    payload = (
        struct.pack("<i", frame_number)
        + section(len(marker_sets), ms)
        + section(1, legacy)
        + section(len(bodies), rbs)
        + section(1, skel)
        + section(1, asset)
        + section(3, labeled)
        + section(1, plate)
        + section(1, device)
        + struct.pack("<IIdQQQIIh", 1, 2, timestamp, *stamps, 5, 6, params)
    )
    return pack_message(NAT_FRAMEOFDATA, payload)


def test_full_frame_rigid_bodies_and_suffix():
    s = math.sqrt(0.5)
    data = full_frame(
        [rb_bytes(3, (1.0, 2.0, 3.0), (0.0, 0.0, s, s)), rb_bytes(4, (0.0, 0.0, 0.0), (0, 0, 0, 0), params=0)],
        params=0x02,
    )
    msg = split_message(data)
    assert msg.message_id == NAT_FRAMEOFDATA
    f = decode_frame(msg.payload)
    assert f.frame_number == 42 and f.timestamp == 12.25 and f.models_changed and not f.recording
    assert (f.stamp_camera_mid_exposure, f.stamp_data_received, f.stamp_transmit) == (1000, 2000, 3000)
    assert [b.id for b in f.rigid_bodies] == [3, 4]
    tracked, lost = f.rigid_bodies
    np.testing.assert_allclose(tracked.position, [1.0, 2.0, 3.0], atol=1e-6)
    np.testing.assert_allclose(tracked.quat_wxyz, [s, 0.0, 0.0, s], atol=1e-7)  # xyzw on the wire -> wxyz
    assert tracked.tracking_valid and not lost.tracking_valid
    assert tracked.error == pytest.approx(0.0005)


def test_natnet_package_decodes_our_frames_identically():
    """Independent cross-check: the `natnet` package's decoder reads what our encoder writes."""
    natnet = pytest.importorskip("natnet")
    from natnet.packet_buffer import PacketBuffer

    rng = np.random.default_rng(0)
    bodies = tuple(
        RigidBody(i, rng.normal(size=3), rotvec_to_quat(rng.normal(size=3)), 0.001 * i, bool(i % 2)) for i in range(1, 6)
    )
    frame = Frame(77, bodies, 3.5, 11, 22, 33)
    data = encode_frame(frame)
    theirs = natnet.DataFrame.read_from_buffer(PacketBuffer(data[4:]), natnet.Version(4, 1))
    ours = decode_frame(split_message(data).payload)
    assert theirs.prefix.frame_number == ours.frame_number == 77
    assert theirs.suffix.timestamp == ours.timestamp == 3.5
    assert theirs.suffix.stamp_transmit == ours.stamp_transmit == 33
    for t, o, src in zip(theirs.rigid_bodies, ours.rigid_bodies, bodies):
        assert t.id_num == o.id == src.id
        assert t.tracking_valid == o.tracking_valid == src.tracking_valid
        np.testing.assert_allclose(t.pos, o.position, atol=0)
        assert t.marker_error == pytest.approx(o.error)
        if o.tracking_valid:
            assert float(quat_angle(quat_from_xyzw(np.array(t.rot)), o.quat_wxyz)) < 1e-6
            assert float(quat_angle(o.quat_wxyz, src.quat_wxyz)) < 1e-6
    # and on a frame with every section populated, both agree on the rigid bodies
    data = full_frame([rb_bytes(5, (0.5, -0.5, 1.5), (0.0, 0.0, 0.0, 1.0))])
    theirs = natnet.DataFrame.read_from_buffer(PacketBuffer(data[4:]), natnet.Version(4, 1))
    ours = decode_frame(split_message(data).payload)
    assert len(theirs.labeled_markers) == 3 and len(theirs.skeletons) == 1  # it parsed every section
    assert [b.id_num for b in theirs.rigid_bodies] == [b.id for b in ours.rigid_bodies] == [5]
    assert theirs.suffix.timestamp == ours.timestamp


@pytest.mark.parametrize(("params", "valid"), [(0x0001, True), (0x0000, False), (0x7FFE, False), (-1, True)])
def test_tracking_valid_is_bit_zero_only(params, valid):
    data = full_frame([rb_bytes(1, (1, 2, 3), (0, 0, 0, 1), params=params)])
    assert decode_frame(split_message(data).payload).rigid_bodies[0].tracking_valid is valid


def test_untracked_garbage_pose_is_kept_as_untracked_but_tracked_garbage_is_refused():
    nan = float("nan")
    f = decode_frame(split_message(full_frame([rb_bytes(1, (nan, 0, 0), (0, 0, 0, 0), params=0)])).payload)
    assert not f.rigid_bodies[0].tracking_valid
    for pos, q, reason in [
        ((nan, 0, 0), (0, 0, 0, 1), "not_finite"),
        ((0, 0, 0), (0, 0, 0, 0), "not_rigid"),
        ((0, 0, 0), (0, 0, 0, 2), "not_rigid"),
    ]:
        with pytest.raises(PacketError) as info:
            decode_frame(split_message(full_frame([rb_bytes(1, pos, q, params=1)])).payload)
        assert info.value.reason == reason


def test_framing_errors():
    good = full_frame([rb_bytes(1, (1, 2, 3), (0, 0, 0, 1))])
    cases = [
        (b"", "truncated"),
        (b"\x07", "truncated"),
        (good[:-1], "wrong_length"),
        (good + b"\0", "wrong_length"),
        (b"\x07\x00" + b"\xff\xff" + bytes(70000), "oversized"),
        ("text", "bad_type"),
    ]
    for data, reason in cases:
        with pytest.raises(PacketError) as info:
            split_message(data)
        assert info.value.reason == reason
    payload = split_message(good).payload
    for cut in (3, 10, 60, len(payload) - 1):
        with pytest.raises(PacketError) as info:
            decode_frame(payload[:cut])
        assert info.value.reason in {"truncated", "malformed"}
    huge_count = struct.pack("<i", 1) + struct.pack("<ii", 0, 0) * 2 + struct.pack("<ii", 10**6, 0)
    with pytest.raises(PacketError, match="rigid body count"):
        decode_frame(huge_count)


def test_server_info_and_model_definitions():
    info = ServerInfo("Motive", (3, 1, 2, 0), (4, 1, 0, 0), 10_000_000, 1511, True, "239.255.42.99")
    assert decode_server_info(split_message(encode_server_info(info)).payload) == info
    short = split_message(encode_server_info(info)).payload[:264]  # without the connection fields
    assert decode_server_info(short).natnet_version == (4, 1, 0, 0)
    with pytest.raises(PacketError):
        decode_server_info(short[:100])
    msg = split_message(encode_model_def({"go2": 3, "table": 12}))
    assert msg.message_id == NAT_MODELDEF
    assert decode_rigid_body_names(msg.payload) == {"go2": 3, "table": 12}
    # a marker set description (type 0) first is skipped by its size
    ms = b"go2\0" + struct.pack("<i", 2) + b"m1\0m2\0"
    rb = b"robot\0" + struct.pack("<ii3fi", 5, -1, 0.0, 0.0, 0.0, 0)
    payload = struct.pack("<i", 2) + struct.pack("<ii", 0, len(ms)) + ms + struct.pack("<ii", 1, len(rb)) + rb
    assert decode_rigid_body_names(payload) == {"robot": 5}


ids = st.integers(-(2**31), 2**31 - 1)
coords = st.floats(-100.0, 100.0, width=32)
rotvecs = st.tuples(*[st.floats(-3.0, 3.0)] * 3)


@settings(max_examples=150, deadline=None)
@given(
    bodies=st.lists(st.tuples(ids, st.tuples(coords, coords, coords), rotvecs, st.booleans()), max_size=8),
    frame_number=ids,
    timestamp=st.floats(0.0, 1e6),
)
def test_round_trip(bodies, frame_number, timestamp):
    frame = Frame(
        frame_number,
        tuple(RigidBody(i, np.array(p), rotvec_to_quat(np.array(rv)), 0.0, v) for i, p, rv, v in bodies),
        timestamp,
    )
    out = decode_frame(split_message(encode_frame(frame)).payload)
    assert out.frame_number == frame_number and out.timestamp == timestamp
    for a, b in zip(frame.rigid_bodies, out.rigid_bodies):
        assert (a.id, a.tracking_valid) == (b.id, b.tracking_valid)
        np.testing.assert_allclose(b.position, a.position, rtol=1e-6, atol=1e-6)
        if a.tracking_valid:
            assert float(quat_angle(a.quat_wxyz, b.quat_wxyz)) < 1e-3


def _total(data: bytes) -> None:
    """Decoding returns or raises PacketError with a known reason; nothing else."""
    try:
        msg = split_message(data)
        decode_frame(msg.payload)
    except PacketError as exc:
        assert exc.reason in REASONS
    for fn in (decode_frame, decode_rigid_body_names, decode_server_info):
        try:
            fn(data)
        except PacketError as exc:
            assert exc.reason in REASONS


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600))
def test_random_bytes_never_crash(data):
    _total(data)
    _total(pack_message(NAT_FRAMEOFDATA, data))  # a correct header over garbage


@settings(max_examples=300, deadline=None)
@given(st.data())
def test_mutated_frames_never_crash(data):
    good = bytearray(full_frame([rb_bytes(1, (1, 2, 3), (0, 0, 0, 1)), rb_bytes(2, (4, 5, 6), (0, 0, 1, 0))]))
    for _ in range(data.draw(st.integers(1, 8))):
        i = data.draw(st.integers(4, len(good) - 1))
        good[i] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(4, len(good)))
    _total(bytes(good))
    _total(pack_message(NAT_FRAMEOFDATA, bytes(good[4:cut])))
