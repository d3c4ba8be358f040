"""The mocap source: frames, the tracking-valid bit, timing, and end to end with the emulator."""

from __future__ import annotations

import os
import socket
import time

import numpy as np
import pytest

import odometry.mocap as mocap_plugin
from core.errors import ConfigError
from core.geometry import invert_transform, is_rigid, make_transform, matrix_to_quat, rotvec_to_matrix, yaw_rotation
from odometry.mocap.config import MocapOptions
from odometry.mocap.emulator import CLOCK_HZ, NatNetEmulator
from odometry.mocap.frames import R_WORLD_MOTIVE_Y_UP
from odometry.mocap.protocol import (
    Frame,
    RigidBody,
    ServerInfo,
    encode_frame,
    encode_model_def,
    encode_server_info,
)
from odometry.mocap.source import MocapOdometry

DEADLINE_S = 5.0
R_MOTIVE_WORLD = R_WORLD_MOTIVE_Y_UP.T


def base_pose(t: float) -> np.ndarray:
    """True base pose in the z-up world: walking and turning, slightly pitched."""
    R = yaw_rotation(0.3 * t) @ rotvec_to_matrix(np.array([0.0, 0.05, 0.0]))
    return make_transform(R, np.array([0.5 * t, 1.0, 0.3]))


def motive_body(T_world_base: np.ndarray) -> np.ndarray:
    """What y-up Motive streams for a body created with the robot upright facing world +x."""
    return make_transform(R_MOTIVE_WORLD) @ T_world_base @ make_transform(R_MOTIVE_WORLD.T)


def frame(n: int, T_motive_body: np.ndarray, valid: bool = True, body_id: int = 1, stamps=(0, 0, 0)) -> bytes:
    body = RigidBody(body_id, T_motive_body[:3, 3], matrix_to_quat(T_motive_body[:3, :3]), 0.0003, valid)
    return encode_frame(Frame(n, (body,), 0.01 * n, *stamps))


def source(**kw) -> MocapOdometry:
    kw.setdefault("multicast", False)
    kw.setdefault("local_address", "127.0.0.1")
    return MocapOdometry(MocapOptions(**kw), clock=lambda: 0.0)


def test_y_up_body_gives_the_true_base_pose():
    src = source(latency_s=0.008)
    for n in range(1, 4):
        assert src.ingest(frame(n, motive_body(base_pose(n))), receive_time=100.0 + n)
    r = src.read(103.0)
    assert r.valid and is_rigid(r.T_task_base)
    np.testing.assert_allclose(r.T_task_base, base_pose(3), atol=1e-6)
    assert r.stamp == pytest.approx(103.0 - 0.008) and r.age == pytest.approx(0.008)


def test_z_up_fixed_anchor_and_mount():
    T_body_base = make_transform(yaw_rotation(np.pi / 2), np.array([0.1, 0.0, -0.05]))
    src = source(
        up_axis="z",
        mount_translation_m=(0.1, 0.0, -0.05),
        mount_rotation_rows=tuple(map(tuple, T_body_base[:3, :3])),
        task_world_translation_m=(1.0, 0.0, 0.0),
        task_world_yaw_rad=0.5,
    )
    T_world_body = base_pose(2.0) @ invert_transform(T_body_base)
    src.ingest(frame(1, T_world_body), receive_time=1.0)
    expected = make_transform(yaw_rotation(0.5), np.array([1.0, 0.0, 0.0])) @ base_pose(2.0)
    np.testing.assert_allclose(src.read(1.0).T_task_base, expected, atol=1e-6)


def test_tracking_valid_bit_is_respected():
    src = source(timeout_s=10.0)
    src.ingest(frame(1, motive_body(base_pose(1.0))), receive_time=1.0)
    good = src.read(1.0).T_task_base
    src.ingest(frame(2, motive_body(base_pose(50.0)), valid=False), receive_time=1.1)  # pose must not be used
    r = src.read(1.1)
    assert (r.valid, r.reason) == (False, "not tracked")
    np.testing.assert_array_equal(r.T_task_base, good)
    src.ingest(frame(3, motive_body(base_pose(1.2))), receive_time=1.2)
    assert src.read(1.2).valid
    assert src.stats["not_tracked"] == 1 and src.stats["accepted"] == 2


def test_hires_stamps_give_the_latency():
    src = source(network_latency_s=0.001)
    info = ServerInfo("Motive", (3, 1, 0, 0), (4, 1, 0, 0), CLOCK_HZ, 1511, False, "")
    src.ingest(encode_server_info(info), receive_time=0.0)
    exposure, transmit = 5 * CLOCK_HZ, 5 * CLOCK_HZ + int(0.0042 * CLOCK_HZ)
    src.ingest(frame(1, np.eye(4), stamps=(exposure, transmit, transmit)), receive_time=50.0)
    assert src.read(50.0).age == pytest.approx(0.0052, abs=1e-9)
    src.ingest(frame(2, np.eye(4), stamps=(transmit, exposure, exposure)), receive_time=51.0)  # backwards stamps
    assert src.read(51.0).age == pytest.approx(src.options.latency_s)
    assert src.stats["bad_hires_stamps"] == 1


def test_timeout_no_pose_and_out_of_order():
    src = source(timeout_s=0.1, resync_after=3)
    r = src.read(5.0)
    assert (r.valid, r.reason, r.stamp, r.age) == (False, "no pose yet", 5.0, 0.0)
    src.ingest(frame(10, np.eye(4)), receive_time=5.0)
    assert not src.read(5.2).valid and src.read(5.2).reason == "timeout"
    assert not src.ingest(frame(9, np.eye(4)), receive_time=5.3)
    assert not src.ingest(frame(10, np.eye(4)), receive_time=5.31)
    assert src.ingest(frame(2, np.eye(4)), receive_time=5.32)  # third in a row: Motive restarted its count
    assert src.stats["out_of_order"] == 2 and src.stats["frame_restart"] == 1


def test_garbage_is_counted_and_never_raises():
    src = source()
    src.ingest(frame(1, np.eye(4)), receive_time=1.0)
    for junk in (b"", b"\x07\x00", b"\x07\x00\x04\x00abcd", bytes(range(256)), b"\x00" * 70000, "text"):
        assert not src.ingest(junk, receive_time=1.0)
    assert not src.ingest(frame(2, np.eye(4), body_id=99), receive_time=1.0)
    s = src.stats
    assert s["truncated"] >= 2 and s["wrong_length"] >= 1 and s["bad_type"] == 1 and s["body_missing"] == 1
    assert s["oversized"] == 1
    assert src.read(1.0).valid


def test_rigid_body_by_name_waits_for_the_model_definitions():
    src = source(rigid_body="go2")
    assert not src.ingest(frame(1, np.eye(4), body_id=7), receive_time=1.0)
    assert src.stats["unknown_body"] == 1
    src.ingest(encode_model_def({"table": 2, "go2": 7}), receive_time=1.0)
    assert src.ingest(frame(2, np.eye(4), body_id=7), receive_time=1.1)


def test_options_and_registration():
    with pytest.raises(ValueError):
        MocapOptions(mount_rotation_rows=((1, 0, 0), (0, 1, 0), (0, 0, -1)))
    with pytest.raises(ValueError):
        MocapOptions(extra_field=1)
    o = MocapOptions()
    assert (o.command_port, o.data_port, o.multicast_group, o.multicast) == (1510, 1511, "239.255.42.99", True)
    calls = []
    mocap_plugin.register_odometry(register=lambda **kw: calls.append(kw))
    assert [c["name"] for c in calls] == ["mocap"] and calls[0]["options"] is MocapOptions


def wait_until(predicate) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        time.sleep(0.002)


def test_end_to_end_unicast_with_the_emulator():
    with NatNetEmulator(rigid_bodies={"go2": 3, "table": 4}) as emu:
        src = MocapOdometry(
            MocapOptions(
                rigid_body="go2",
                server_address="127.0.0.1",
                local_address="127.0.0.1",
                multicast=False,
                command_port=emu.port,
                keepalive_interval_s=0.02,
            )
        )
        try:
            src.start()
            wait_until(lambda: src.stats.get("model_definitions", 0) >= 1)
            assert src.server_info is not None and src.server_info.natnet_version == (4, 1, 0, 0)
            emu.send_raw(b"\xde\xad\xbe\xef")  # garbage on the wire
            for k in range(50):
                emu.send_frame(emu.make_frame({3: (motive_body(base_pose(k / 120)), True), 4: (np.eye(4), True)}))
            wait_until(lambda: src.stats.get("accepted", 0) == 50)
            r = src.read(time.monotonic())
            assert r.valid
            np.testing.assert_allclose(r.T_task_base, base_pose(49 / 120), atol=1e-5)
            assert r.age >= emu.software_latency_s  # the hi-res stamps were used
            wait_until(lambda: emu.requests.count(10) >= 2)  # unicast keep-alives
            assert src.stats["wrong_length"] == 1
        finally:
            src.close()
    assert not src.receiving


def test_end_to_end_tracking_lost_and_regained():
    with NatNetEmulator(rigid_bodies={"go2": 1}) as emu:
        opt = MocapOptions(server_address="127.0.0.1", local_address="127.0.0.1", multicast=False, command_port=emu.port)
        with MocapOdometry(opt) as src:
            assert emu.wait_for_clients(1, DEADLINE_S)
            emu.send_pose(1, np.eye(4))
            wait_until(lambda: src.stats.get("accepted", 0) == 1)
            emu.send_pose(1, np.eye(4), tracking_valid=False)
            wait_until(lambda: src.stats.get("not_tracked", 0) == 1)
            assert src.read(time.monotonic()).reason == "not tracked"


def test_a_socket_that_cannot_open_is_a_clear_error():
    src = MocapOdometry(MocapOptions(multicast=False, local_address="203.0.113.1"))  # not an address of ours
    with pytest.raises(ConfigError, match="local_address"):
        src.start()


@pytest.mark.skipif(os.environ.get("MOBILIZE_TEST_MULTICAST") != "1", reason="set MOBILIZE_TEST_MULTICAST=1")
def test_end_to_end_multicast_on_loopback():
    """Opt-in: binds the multicast group address (membership on 127.0.0.1 only, TTL 1)."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    with NatNetEmulator(rigid_bodies={"go2": 1}, multicast_group="239.255.42.99", data_port=port) as emu:
        opt = MocapOptions(local_address="127.0.0.1", data_port=port, command_port=emu.port)
        with MocapOdometry(opt) as src:
            wait_until(lambda: src.server_info is not None)
            with emu._lock:
                emu.clients.clear()  # frames now reach the client only through the group
            for _ in range(5):
                emu.send_pose(1, np.eye(4))
            wait_until(lambda: src.stats.get("accepted", 0) == 5)
