"""OptiTrack motion-capture odometry (Motive over NatNet 4.1); see README.md."""

from __future__ import annotations

from core.hookspecs import hookimpl
from odometry.mocap.config import MocapOptions


@hookimpl
def register_odometry(register):
    register(
        name="mocap",
        factory="odometry.mocap.source:build",
        options=MocapOptions,
        summary="OptiTrack Motive rigid body over NatNet 4.1 (multicast or unicast), tracking-valid bit respected",
        capabilities=frozenset(),
        requires=frozenset(),
        example_options={"multicast": False, "server_address": "127.0.0.1", "local_address": "127.0.0.1"},
    )
