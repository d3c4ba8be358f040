"""Motion plans of the scripted experts: timing, speed limits, turns, sampling."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from core import geometry as geo
from policies.scripted.plan import PEAK_TO_MEAN_SPEED, Plan

T0 = geo.make_transform(np.diag([1.0, -1.0, -1.0]), np.array([0.1, 0.0, 0.3]))


def finite_difference_speed(plan: Plan, n: int = 2001) -> tuple[np.ndarray, np.ndarray]:
    times = np.linspace(plan.start, plan.end, n)
    T, _ = plan.sample(times)
    return times, np.linalg.norm(np.diff(T[:, :3, 3], axis=0), axis=1) / np.diff(times)


@given(st.floats(0.01, 1.0), st.floats(0.05, 1.0))
def test_move_keeps_the_peak_speed_and_arrives_at_rest(dist, speed):
    target = T0.copy()
    target[:3, 3] += dist * np.array([0.6, 0.0, 0.8])
    plan = Plan(0.0, T0, 0.08).move(target, speed=speed, angular_speed=1.0)
    _, v = finite_difference_speed(plan)
    assert v.max() <= speed * 1.001
    assert v.max() >= speed * 0.99  # the speed limit sets the duration
    assert plan.end == pytest.approx(PEAK_TO_MEAN_SPEED * dist / speed)
    np.testing.assert_allclose(plan.pose_at(plan.end + 1.0)[0], target, atol=1e-12)  # holds the end
    np.testing.assert_allclose(plan.pose_at(-1.0)[0], T0, atol=1e-12)  # and the start before it


@pytest.mark.parametrize("angle", [np.pi, -np.pi, 1.5 * np.pi])
def test_turn_goes_the_planned_way(angle):
    plan = Plan(0.0, T0, 0.08).turn_and_move(T0[:3, 3], np.array([0.0, 0.0, angle]), speed=0.2, angular_speed=2.0)
    T_mid = plan.pose_at(0.5 * plan.end)[0]  # the smoothstep is symmetric: half the turn
    np.testing.assert_allclose(T_mid[:3, :3], geo.yaw_rotation(angle / 2) @ T0[:3, :3], atol=1e-9)
    np.testing.assert_allclose(plan.last.T[:3, :3], geo.yaw_rotation(angle) @ T0[:3, :3], atol=1e-9)
    assert plan.end == pytest.approx(PEAK_TO_MEAN_SPEED * abs(angle) / 2.0)


def test_segments_with_matching_velocities_are_straight_and_uniform():
    v = np.array([1.0, 0.0, 1.0])
    plan = Plan(0.0, T0, 0.0, v0=v).move_in(T0[:3, 3] + 0.2 * v, 0.2, v=v)
    times = np.linspace(0.0, 0.2, 11)
    T, _ = plan.sample(times)
    np.testing.assert_allclose(T[:, :3, 3], T0[:3, 3] + times[:, None] * v, atol=1e-12)


def test_stop_from_speed_is_monotone():
    """From speed v to rest over 1.5 x (distance / v): no overshoot (used by the push)."""
    v = np.array([0.2, 0.0, 0.0])
    plan = Plan(0.0, T0, 0.0, v0=v).move_in(T0[:3, 3] + [0.1, 0.0, 0.0], 1.5 * 0.1 / 0.2)
    T, _ = plan.sample(np.linspace(0.0, plan.end, 200))
    assert np.all(np.diff(T[:, 0, 3]) >= -1e-12)
    assert T[-1, 0, 3] == pytest.approx(T0[0, 3] + 0.1)


def test_hold_ramps_the_gripper_and_trajectory_sampling():
    plan = Plan(1.0, T0, 0.085).hold(0.5, 0.0).mark("closed").hold(0.5)
    assert plan.marks["closed"] == pytest.approx(1.5)
    traj = plan.trajectory(1.0, 16, 0.05)
    assert traj.frame == "task" and len(traj) == 16
    np.testing.assert_allclose(np.diff(traj.times), 0.05)
    assert traj.start == 1.0
    np.testing.assert_allclose(traj.gripper[:11], np.linspace(0.085, 0.0, 11), atol=1e-12)
    np.testing.assert_allclose(traj.transforms(), np.repeat(T0[None], 16, 0), atol=1e-12)
