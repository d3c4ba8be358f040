"""End to end over loopback: python-socketio's own client speaking the app's format to the source."""

from __future__ import annotations

import asyncio
import socket
import time

import numpy as np
import pytest
import socketio

from core.errors import ConfigError
from core.geometry import invert_transform, make_transform, yaw_rotation
from odometry.arkit.config import ArkitOptions
from odometry.arkit.frames import T_WORLD_ARKIT, mount_transform
from odometry.arkit.protocol import encode_update
from odometry.arkit.source import ArkitOdometry

HOST_TIME = 5000.0  # the injected host clock (the run clock) [s]
DEADLINE_S = 5.0  # every wait below is bounded by this


def base_at(t: float) -> np.ndarray:
    return make_transform(yaw_rotation(0.3 * t), np.array([1.0 + t, 0.5, 0.3]))


def phone_packet(t_phone: float) -> str:
    opt = ArkitOptions()
    T_phone_base = mount_transform(opt.mount_translation_m, opt.mount_rotation_rows)
    T_arkit_phone = invert_transform(T_WORLD_ARKIT) @ base_at(t_phone) @ invert_transform(T_phone_base)
    return encode_update(T_arkit_phone, t_phone)


@pytest.fixture
def arkit():
    src = ArkitOdometry(ArkitOptions(host="127.0.0.1", port=0, anchor="fixed", latency_s=0.0), clock=lambda: HOST_TIME)
    src.start()
    yield src
    src.close()


async def wait_for(predicate) -> None:
    deadline = time.monotonic() + DEADLINE_S
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError("condition not met in time")
        await asyncio.sleep(0.005)


async def connect(port: int, transports=("websocket",)) -> socketio.AsyncClient:
    client = socketio.AsyncClient(reconnection=False)
    await client.connect(f"http://127.0.0.1:{port}", transports=list(transports), wait_timeout=DEADLINE_S)
    return client


@pytest.mark.parametrize("transports", [("websocket",), ("polling",), ("polling", "websocket")])
def test_stream_from_a_socketio_client(arkit, transports):
    n = 30
    reads = []

    async def phone():
        client = await connect(arkit.port, transports)
        for k in range(n):
            await client.emit("update", phone_packet(100.0 + k / 60.0))
            await asyncio.sleep(1.0 / 240.0)  # paced like the phone (engine.io polling caps a batch at 16)
        await wait_for(lambda: arkit.stats.get("accepted", 0) == n)
        reads.append(arkit.read(HOST_TIME))
        # the server ends the session (a polling client's own disconnect waits for its long poll)
        await asyncio.to_thread(arkit.close)
        await wait_for(lambda: not client.connected)

    asyncio.run(phone())
    r = reads[0]
    assert r.valid and r.reason == ""
    np.testing.assert_allclose(r.T_task_base, base_at(100.0 + (n - 1) / 60.0), atol=2e-5)
    # the stamp is on the injected host clock: offset = HOST_TIME - phone time, so stamp = HOST_TIME
    assert r.stamp == pytest.approx(HOST_TIME) and r.age == pytest.approx(0.0, abs=1e-9)
    assert arkit.stats["connects"] == 1


def test_garbage_is_counted_and_the_stream_goes_on(arkit):
    async def phone():
        client = await connect(arkit.port)
        await client.emit("update", phone_packet(10.0))
        for junk in ("%%%", "QUFBQQ==", 12, [1, 2], {"x": 1}, b"\x00\xff" * 10, None):
            await client.emit("update", junk)
        await client.emit("update", (phone_packet(10.1), "extra"))  # two arguments
        await client.emit("pose", phone_packet(10.2))  # wrong event name
        await client.emit("update", encode_update(np.eye(4), 10.3))  # not tracking yet
        await client.emit("update", phone_packet(9.95))  # out of order
        await client.emit("update", phone_packet(10.4))
        await wait_for(lambda: arkit.stats.get("accepted", 0) == 2)
        await client.disconnect()

    asyncio.run(phone())
    s = arkit.stats
    assert s["not_base64"] == 2  # "%%%" and the raw binary
    assert s["wrong_length"] == 1 and s["bad_type"] == 5 and s["unknown_event"] == 1
    assert s["not_tracking"] == 1 and s["out_of_order"] == 1
    np.testing.assert_allclose(arkit.read(HOST_TIME).T_task_base, base_at(10.4), atol=2e-5)


def test_an_oversized_message_drops_that_client_only(arkit):
    async def phones():
        big = await connect(arkit.port)
        await big.emit("update", "A" * 100_000)  # beyond max_http_buffer_bytes
        await wait_for(lambda: arkit.stats.get("disconnects", 0) == 1)
        good = await connect(arkit.port)
        await good.emit("update", phone_packet(3.0))
        await wait_for(lambda: arkit.stats.get("accepted", 0) == 1)
        await good.disconnect()
        if big.connected:
            await big.disconnect()

    asyncio.run(phones())
    assert arkit.read(HOST_TIME).valid and arkit.stats["connects"] == 2


def test_port_in_use_is_a_clear_error_and_close_frees_the_port():
    first = ArkitOdometry(ArkitOptions(host="127.0.0.1", port=0))
    port = first.start()
    clash = ArkitOdometry(ArkitOptions(host="127.0.0.1", port=port))
    with pytest.raises(ConfigError, match=f"127.0.0.1:{port}"):
        clash.start()
    assert first.start() == port  # idempotent
    first.close()
    first.close()  # idempotent
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        probe.bind(("127.0.0.1", port))  # free again
    again = ArkitOdometry(ArkitOptions(host="127.0.0.1", port=port))
    try:
        assert again.start() == port
    finally:
        again.close()


def test_read_returns_while_the_server_is_busy(arkit):
    """The control loop's read only copies a reference: it works while packets pour in."""
    reads = []

    async def phone():
        client = await connect(arkit.port)
        for k in range(200):
            await client.emit("update", phone_packet(1.0 + k / 60.0))
            reads.append(arkit.read(HOST_TIME))
        await wait_for(lambda: arkit.stats.get("accepted", 0) == 200)
        await client.disconnect()

    asyncio.run(phone())
    assert len(reads) == 200 and all(r.stamp <= HOST_TIME for r in reads)
