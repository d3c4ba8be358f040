"""The kettlebell task's success predicate on hand-set states, its seeded reset and sizes."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from core import geometry as geo
from core.testing.scenes import settle, task_scene
from embodiments.umi_gripper.embodiment import UmiGripper
from tasks.kettlebell_push import scene as sc
from tasks.kettlebell_push.config import KettlebellPushOptions
from tasks.kettlebell_push.task import KettlebellPushTask


def make(**options):
    task = KettlebellPushTask(KettlebellPushOptions(**options))
    return (task, *task_scene(task, UmiGripper()))


def put(task, model, data, xy, tilt_deg=0.0, yaw=0.3):
    R = geo.rotvec_to_matrix(np.array([0.0, np.radians(tilt_deg), 0.0])) @ geo.yaw_rotation(yaw)
    task.set_kettlebell(model, data, geo.make_transform(R, np.array([*xy, 1e-4])))
    mujoco.mj_forward(model, data)


@pytest.mark.parametrize(
    ("offset", "tilt_deg", "unmet"),
    [
        ((0.0, 0.0), 0.0, []),
        ((0.14, 0.0), 0.0, []),
        ((0.0, -0.16), 0.0, ["kettlebell outside the goal region"]),
        ((0.11, 0.11), 0.0, ["kettlebell outside the goal region"]),  # 0.156 m away
        ((0.05, 0.0), 20.0, ["kettlebell not upright"]),
    ],
)
def test_success_predicate(offset, tilt_deg, unmet):
    task, model, data, actuator = make()
    goal = task.goal_position(model)
    put(task, model, data, goal[:2] + np.array(offset), tilt_deg)
    if tilt_deg == 0.0:
        settle(model, data, actuator, 0.3)
    assert task.unmet_conditions(model, data) == unmet
    assert task.success(model, data) is (not unmet)


def test_tipped_over_is_a_failure():
    task, model, data, _ = make()
    put(task, model, data, (0.0, 0.0), tilt_deg=70.0)
    assert task.failure(model, data) == "kettlebell tipped over"
    put(task, model, data, (0.0, 0.0), tilt_deg=10.0)
    assert task.failure(model, data) == ""


def test_reset_goal_distance_bearing_and_seeding():
    task, model, data, _ = make()
    seen = set()
    for seed in range(40):
        task.reset(model, data, np.random.default_rng(seed))
        kb = task._pose(model, data)
        goal = task.goal_position(model)
        d = goal[:2] - kb[:2, 3]
        assert 0.8 <= np.linalg.norm(d) <= 1.2
        assert abs(np.degrees(np.arctan2(d[1], d[0]))) <= 15.0 + 1e-9
        assert np.all(np.abs(kb[:2, 3]) <= 0.05)
        seen.add(round(float(goal[0]), 6))
        task.reset(model, data, np.random.default_rng(seed))
        np.testing.assert_array_equal(task.goal_position(model), goal)
        np.testing.assert_array_equal(task._pose(model, data), kb)
    assert len(seen) == 40


@pytest.mark.parametrize(("weight_lb", "mass_kg"), [(10, 4.54), (20, 9.07)])
def test_kettlebell_mass(weight_lb, mass_kg):
    task, model, _, _ = make(weight_lb=weight_lb)
    assert model.body_mass[model.body(sc.BODY).id] == pytest.approx(mass_kg, abs=0.005)
    assert model.body_subtreemass[model.body(sc.BODY).id] == pytest.approx(mass_kg, abs=0.005)


def test_kettlebell_stands_still():
    task, model, data, actuator = make()
    settle(model, data, actuator, 0.3)
    before = task._pose(model, data)
    settle(model, data, actuator, 1.0)
    after = task._pose(model, data)
    assert np.linalg.norm(after[:3, 3] - before[:3, 3]) < 1e-5
