"""Simulated odometry plugins: ground truth and tracker models (see README.md)."""

from __future__ import annotations

from core.hookspecs import hookimpl
from odometry.sim.config import SimArkitOptions, SimMocapOptions, SimOdometryOptions


@hookimpl
def register_odometry(register):
    register(
        name="sim",
        factory="odometry.sim.source:build",
        options=SimOdometryOptions,
        summary="Ground-truth base pose from the simulator, with optional latency (default 0)",
        capabilities=frozenset(),
        requires=frozenset(),
    )
    register(
        name="sim_arkit",
        factory="odometry.sim.source:build",
        options=SimArkitOptions,
        summary="Simulated iPhone ARKit: 60 Hz, 140 ms latency, noise, drift, stalls, relocalisation jumps",
        capabilities=frozenset(),
        requires=frozenset(),
    )
    register(
        name="sim_mocap",
        factory="odometry.sim.source:build",
        options=SimMocapOptions,
        summary="Simulated OptiTrack mocap: 120 Hz, 8 ms latency, sub-millimetre noise, occlusions",
        capabilities=frozenset(),
        requires=frozenset(),
    )
