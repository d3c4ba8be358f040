"""The ball-toss task's success predicate on hand-set states and its seeded reset."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from core import geometry as geo
from core.testing.scenes import settle, task_scene
from core.umi import R_TCP_DOWN
from core.values import JointCommand
from embodiments.umi_gripper.embodiment import UmiGripper, pose_to_q
from tasks.ball_toss import scene as sc
from tasks.ball_toss.task import BallTossTask


@pytest.fixture
def world():
    task = BallTossTask()
    return (task, *task_scene(task, UmiGripper()))


def test_ball_dropped_into_the_bin_succeeds(world):
    task, model, data, actuator = world
    task.set_ball(model, data, np.array([0.95, 0.08, 0.5]))
    settle(model, data, actuator, 1.5)
    p = task._ball(model, data)
    assert abs(p[0] - 0.9) < sc.BIN_HALF_SIZE and abs(p[1]) < sc.BIN_HALF_SIZE  # stayed inside
    assert task.unmet_conditions(model, data) == []


@pytest.mark.parametrize(
    ("p", "unmet"),
    [
        ((0.9 + 0.39, 0.0, sc.BALL_RADIUS), []),  # on the floor beside the bin, 39 cm away
        ((0.9 - 0.41, 0.0, sc.BALL_RADIUS), ["ball not within the radius of the bin"]),
        ((0.9, 0.3, 0.5), ["ball has not landed"]),
        ((0.0, 0.0, 0.22 + sc.BALL_RADIUS), ["ball not within the radius of the bin", "ball has not landed"]),  # on the stand
    ],
)
def test_success_predicate(world, p, unmet):
    task, model, data, _ = world
    task.set_ball(model, data, np.array(p))
    mujoco.mj_forward(model, data)
    assert task.unmet_conditions(model, data) == unmet
    assert task.success(model, data) is (not unmet)


def test_ball_held_near_the_bin_fails(world):
    task, model, data, actuator = world
    p = np.array([0.8, -0.25, sc.BALL_RADIUS + 0.002])
    task.set_ball(model, data, p)
    grasp = geo.make_transform(R_TCP_DOWN, p - [0.0, 0.0, 0.015])
    T_task_base = actuator.T_world_base()
    q = pose_to_q(geo.relative_transform(T_task_base, grasp))
    actuator.set_joint_positions(q, 0.085)
    actuator.set_command(JointCommand(data.time, q, np.zeros(7), np.zeros(7), 0.0))
    settle(model, data, actuator, 0.6)
    assert task.unmet_conditions(model, data) == ["ball held by the robot"]


def test_ball_rests_on_the_stand(world):
    task, model, data, actuator = world
    p0 = task._ball(model, data)
    settle(model, data, actuator, 1.0)
    assert np.linalg.norm(task._ball(model, data) - p0) < 2e-4  # m: settles, does not roll away


def test_reset_is_seeded(world):
    task, model, data, _ = world
    positions = []
    for seed in (0, 1, 2, 1):
        task.reset(model, data, np.random.default_rng(seed))
        positions.append(task._ball(model, data))
    np.testing.assert_array_equal(positions[1], positions[3])
    assert not np.allclose(positions[0], positions[1])
    for p in positions:
        assert np.all(np.abs(p[:2]) <= 0.03) and p[2] == pytest.approx(0.22 + sc.BALL_RADIUS, abs=1e-3)
