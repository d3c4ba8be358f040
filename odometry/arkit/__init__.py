"""iPhone ARKit odometry (the iPhoneVIO app over Socket.IO); see README.md."""

from __future__ import annotations

from core.hookspecs import hookimpl
from odometry.arkit.config import ArkitOptions


@hookimpl
def register_odometry(register):
    register(
        name="arkit",
        factory="odometry.arkit.source:build",
        options=ArkitOptions,
        summary="iPhone ARKit visual-inertial odometry from the iPhoneVIO app (Socket.IO server, port 5555)",
        capabilities=frozenset(),
        requires=frozenset(),
        example_options={"host": "127.0.0.1", "port": 0},
    )
