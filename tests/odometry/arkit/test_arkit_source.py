"""The ARKit source without sockets: clock mapping, anchors, timeouts, drop counters."""

from __future__ import annotations

import math

import numpy as np
import pytest

import odometry.arkit as arkit_plugin
from core.geometry import invert_transform, is_rigid, make_transform, yaw_rotation
from odometry.arkit.clock import ClockOffset
from odometry.arkit.config import ArkitOptions
from odometry.arkit.frames import T_WORLD_ARKIT, mount_transform
from odometry.arkit.protocol import encode_update
from odometry.arkit.source import ArkitOdometry

OFFSET = 1000.0  # host clock minus phone clock [s]
T_PHONE_BASE = mount_transform(ArkitOptions().mount_translation_m, ArkitOptions().mount_rotation_rows)


def phone_pose_for(T_world_base: np.ndarray) -> np.ndarray:
    """T_arkit_phone that a phone on the mount reports when the base is at T_world_base (z-up world)."""
    return invert_transform(T_WORLD_ARKIT) @ T_world_base @ invert_transform(T_PHONE_BASE)


def base_at(t: float) -> np.ndarray:
    return make_transform(yaw_rotation(0.2 * t + 0.4), np.array([2.0 + 0.5 * t, -1.0, 0.32]))


def source(**kw) -> ArkitOdometry:
    return ArkitOdometry(ArkitOptions(host="127.0.0.1", port=0, **kw), clock=lambda: 0.0)


def feed(src: ArkitOdometry, t_phone: float, delay: float = 0.03, T_world_base=None) -> bool:
    T = base_at(t_phone) if T_world_base is None else T_world_base
    return src.ingest(encode_update(phone_pose_for(T), t_phone), receive_time=t_phone + OFFSET + delay)


def test_clock_offset_is_the_median_of_the_last_window():
    c = ClockOffset(window=15, jump_s=0.5)
    delays = [0.02, 0.03, 0.025, 0.2, 0.021, 0.35, 0.028, 0.03, 0.022, 0.027, 0.4, 0.024, 0.026, 0.029, 0.023]
    for k, d in enumerate(delays):
        host, reason = c.update(k / 60.0, k / 60.0 + OFFSET + d)
        assert reason == ""
    assert c.offset == pytest.approx(OFFSET + float(np.median(delays)))
    assert host == pytest.approx(14 / 60.0 + OFFSET + float(np.median(delays)))
    for k in range(15, 40):  # the window forgets old samples
        c.update(k / 60.0, k / 60.0 + OFFSET + 0.1)
    assert c.offset == pytest.approx(OFFSET + 0.1)


def test_clock_refuses_out_of_order_and_jumps_then_resyncs():
    c = ClockOffset(window=15, jump_s=0.5, resync_after=5)
    for k in range(10):
        c.update(k * 0.1, k * 0.1 + OFFSET)
    assert c.update(0.5, 0.95 + OFFSET) == (None, "out_of_order")
    assert c.update(0.95, 0.95 + OFFSET + 3.0) == (None, "clock_jump")
    assert c.update(1.0, 1.0 + OFFSET)[1] == ""  # a good packet clears the refusal streak
    # the phone clock steps back by 100 s for good: 4 refusals, then the filter re-learns
    results = [c.update(1.1 + k * 0.1 - 100.0, 1.1 + k * 0.1 + OFFSET)[1] for k in range(6)]
    assert results == ["out_of_order"] * 4 + ["", ""]
    assert c.resyncs == 1 and c.offset == pytest.approx(OFFSET + 100.0)


def test_first_pose_anchor_and_tracking():
    src = source(latency_s=0.1)
    T_reset = make_transform(yaw_rotation(-1.0), np.array([0.5, 0.5, 0.3]))
    try:
        src.reset(0.0, T_reset, np.random.default_rng(0))  # starts a real server on 127.0.0.1
    finally:
        src.close()
    assert feed(src, 10.0)
    r = src.read(10.0 + OFFSET + 0.03)
    assert r.valid
    np.testing.assert_allclose(r.T_task_base[:3, 3], T_reset[:3, 3], atol=1e-5)
    np.testing.assert_allclose(r.T_task_base[:3, :3], T_reset[:3, :3], atol=1e-5)
    # later poses are expressed in the anchored frame: the motion between them is preserved
    feed(src, 11.0)
    r2 = src.read(11.0 + OFFSET + 0.05)
    moved = invert_transform(base_at(10.0)) @ base_at(11.0)
    np.testing.assert_allclose(invert_transform(r.T_task_base) @ r2.T_task_base, moved, atol=2e-5)
    assert is_rigid(r2.T_task_base)
    # the stamp is the phone time on the host clock minus the unseen latency
    assert r2.stamp == pytest.approx(11.0 + OFFSET + 0.03 - 0.1)
    assert r2.age == pytest.approx(0.05 - 0.03 + 0.1)


def test_fixed_anchor_gives_the_world_pose():
    src = source(anchor="fixed", task_world_translation_m=(1.0, 2.0, 0.0), task_world_yaw_rad=math.pi / 2)
    feed(src, 5.0)
    r = src.read(5.0 + OFFSET + 0.1)
    expected = make_transform(yaw_rotation(math.pi / 2), np.array([1.0, 2.0, 0.0])) @ base_at(5.0)
    np.testing.assert_allclose(r.T_task_base, expected, atol=2e-5)


def test_reset_reanchors_on_the_current_pose():
    src = source()
    feed(src, 1.0)
    T_reset = make_transform(yaw_rotation(2.0), np.array([-3.0, 1.0, 0.3]))
    try:
        src.reset(0.0, T_reset, np.random.default_rng(0))
    finally:
        src.close()
    r = src.read(1.0 + OFFSET + 0.05)
    assert r.valid
    np.testing.assert_allclose(r.T_task_base, T_reset, atol=2e-5)


def test_no_pose_timeout_and_stamp_never_in_the_future():
    src = source(timeout_s=0.5, latency_s=0.0)
    r = src.read(7.0)
    assert (r.valid, r.reason, r.stamp, r.age) == (False, "no pose yet", 7.0, 0.0)
    feed(src, 2.0, delay=0.0)
    t_arrival = 2.0 + OFFSET
    assert src.read(t_arrival + 0.4).valid
    late = src.read(t_arrival + 0.6)
    assert (late.valid, late.reason) == (False, "timeout") and late.age == pytest.approx(0.6)
    early = src.read(t_arrival - 1.0)  # a read "before" the arrival
    assert early.stamp <= t_arrival - 1.0 and early.age == 0.0


def test_bad_packets_are_counted_by_reason_and_do_not_disturb_the_pose():
    src = source()
    feed(src, 1.0)
    good = src.read(1.0 + OFFSET).T_task_base
    bad = [
        "garbage!",
        "QUFB",
        None,
        "A" * 5000,
        encode_update(np.eye(4), 1.1),  # not tracking
        encode_update(np.full((4, 4), np.nan), 1.2),
        encode_update(2.0 * phone_pose_for(base_at(1.3)), 1.3),  # not rigid
    ]
    for payload in bad:
        assert not src.ingest(payload, receive_time=1.5 + OFFSET)
    assert not feed(src, 0.5)  # out of order
    assert not feed(src, 1.6, delay=5.0)  # clock jump
    stats = src.stats
    for reason in ("not_base64", "wrong_length", "bad_type", "oversized", "not_tracking", "not_finite", "not_rigid"):
        assert stats[reason] == 1, reason
    assert stats["out_of_order"] == 1 and stats["clock_jump"] == 1 and stats["accepted"] == 1
    np.testing.assert_array_equal(src.read(1.0 + OFFSET).T_task_base, good)


def test_stamps_never_go_backwards_when_the_median_moves():
    src = source(latency_s=0.0)
    stamps = []
    for k in range(60):
        feed(src, k / 60.0, delay=0.5 if k % 3 == 0 else 0.01)
        stamps.append(src.read(1e9).stamp)
    assert np.all(np.diff(stamps) >= 0.0)
    assert all(s <= k / 60.0 + OFFSET + 0.5 + 1e-9 for k, s in enumerate(stamps))


def test_mount_option_validation_and_registration():
    with pytest.raises(ValueError):
        ArkitOptions(mount_rotation_rows=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, -1.0)))  # det -1
    with pytest.raises(ValueError):
        ArkitOptions(mount_rotation_rows=((2.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))
    with pytest.raises(ValueError):
        ArkitOptions(bogus=1)
    assert (ArkitOptions().host, ArkitOptions().port) == ("0.0.0.0", 5555)
    calls = []
    arkit_plugin.register_odometry(register=lambda **kw: calls.append(kw))
    assert [c["name"] for c in calls] == ["arkit"] and calls[0]["options"] is ArkitOptions
