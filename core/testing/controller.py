"""Contract checks for controllers (see :mod:`core.interfaces.controller`)."""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.testing.checks import check
from core.testing.scenes import floor_scene
from core.values import OdometryReading, PreviewTargets


def _setup(subject):
    emb = subject.embodiment
    model, data = floor_scene(emb)
    act = emb.make_actuator(model, data)
    q0 = emb.default_joint_positions()
    act.set_joint_positions(q0, emb.gripper_range[1])
    act.reset(q0, emb.gripper_range[1])
    state = act.read_state(0.0)
    subject.instance.reset(state)
    odometry = OdometryReading(0.0, act.T_world_base(), True)  # task frame = world here
    return model, data, act, state, odometry


def _preview(controller, now: float, T_task_tcp: np.ndarray, width: float) -> PreviewTargets:
    offsets = np.asarray(controller.preview_offsets, float)
    k = offsets.shape[0]
    return PreviewTargets(now, now + offsets, np.repeat(T_task_tcp[None], k, 0), np.full(k, width))


def _assert_valid(command, emb) -> None:
    n = emb.num_joints
    lo, hi = emb.joint_limits()
    for name in ("position", "velocity", "torque"):
        arr = np.asarray(getattr(command, name))
        assert arr.shape == (n,), f"command.{name} has shape {arr.shape}, expected ({n},)"
        assert np.all(np.isfinite(arr)), f"command.{name} is not finite: {arr}"
    assert np.all(command.position >= lo - 1e-9) and np.all(command.position <= hi + 1e-9), (
        f"command.position {command.position} outside joint limits"
    )
    assert np.isfinite(command.gripper_width), "gripper width must be finite"


@check("controllers")
def check_rate_and_preview_offsets(subject) -> None:
    c = subject.instance
    assert c.rate_hz > 0, f"rate_hz must be positive, got {c.rate_hz}"
    offsets = np.asarray(c.preview_offsets, float)
    assert offsets.ndim == 1 and offsets.size >= 1, "preview_offsets must be a non-empty 1-D array [s]"
    assert np.all(np.diff(offsets) >= 0), f"preview_offsets must be non-decreasing, got {offsets}"


@check("controllers")
def check_holds_without_trajectory(subject) -> None:
    _, _, _, state, odometry = _setup(subject)
    _assert_valid(subject.instance.step(state, odometry, None), subject.embodiment)


@check("controllers")
def check_target_at_current_tcp_is_valid(subject) -> None:
    _, _, _, state, odometry = _setup(subject)
    T_task_tcp = odometry.T_task_base @ state.T_base_tcp
    preview = _preview(subject.instance, 0.0, T_task_tcp, state.gripper_width)
    _assert_valid(subject.instance.step(state, odometry, preview), subject.embodiment)


@check("controllers")
def check_unreachable_target_stays_within_limits(subject) -> None:
    """A target 3 m away: finite commands inside the joint limits."""
    _, _, _, state, odometry = _setup(subject)
    T_far = odometry.T_task_base @ state.T_base_tcp @ geo.make_transform(np.eye(3), np.array([3.0, 0.0, 0.0]))
    preview = _preview(subject.instance, 0.0, T_far, state.gripper_width)
    _assert_valid(subject.instance.step(state, odometry, preview), subject.embodiment)


@check("controllers")
def check_tracks_a_small_offset(subject) -> None:
    """Closed loop for 2 s toward a target 3 cm away: the TCP error must shrink below 1.5 cm."""
    model, data, act, state, odometry = _setup(subject)
    c, emb = subject.instance, subject.embodiment
    T_target = odometry.T_task_base @ state.T_base_tcp @ geo.make_transform(np.eye(3), np.array([0.0, 0.03, 0.0]))
    period = 1.0 / c.rate_hz
    next_control = 0.0
    for _ in range(int(2.0 / model.opt.timestep)):
        if data.time + 1e-9 >= next_control:
            state = act.read_state(data.time)
            odometry = OdometryReading(data.time, act.T_world_base(), True)
            act.set_command(c.step(state, odometry, _preview(c, data.time, T_target, emb.gripper_range[1])))
            next_control += period
        act.apply()
        mujoco.mj_step(model, data)
    err = float(np.linalg.norm(act.T_world_tcp()[:3, 3] - T_target[:3, 3]))
    assert err < 0.015, f"TCP is {err * 100:.1f} cm from a target 3 cm away after 2 s"
