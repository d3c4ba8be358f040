"""The crawl gait: planner logic (kinematic) and one closed-loop cycle on the floor scene."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from core import geometry as geo
from embodiments.go2_arx5 import pinocchio_model as pm
from embodiments.go2_arx5.embodiment import Go2Arx5
from embodiments.go2_arx5.floor import floor_scene
from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions
from embodiments.go2_arx5.placo_wbc.controller import PlacoWbc
from embodiments.go2_arx5.placo_wbc.floor_run import run
from embodiments.go2_arx5.placo_wbc.gait import CrawlGait, feet_frame, inside
from embodiments.go2_arx5.stance import foot_positions_in_base

DT = 0.02  # s


def _gait(options):
    e = Go2Arx5()
    model = e.pinocchio_model()
    T = e.standing_base_transform()
    feet = geo.transform_points(T, foot_positions_in_base(model, e.default_joint_positions()))
    com = pin.centerOfMass(model, model.createData(), pm.configuration(T, e.default_joint_positions()))
    gait = CrawlGait(options, T, feet, com)
    gait.reset(feet)
    return gait, feet


def test_inside_polygon_with_margin():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert inside(np.array([0.5, 0.5]), square, 0.4)
    assert not inside(np.array([0.5, 0.5]), square, 0.6)
    assert not inside(np.array([1.2, 0.5]), square, 0.0)


def test_a_cycle_moves_each_foot_once_in_crawl_order_towards_the_goal():
    options = PlacoWbcOptions(stepping=True)
    gait, feet = _gait(options)
    c0, yaw0 = feet_frame(feet)
    goal = (c0[0] + 0.5, c0[1], yaw0)
    lifted, max_height = [], 0.0
    for _ in range(400):
        com = gait.com_reference()  # an ideal CoM that is where the gait wants it
        targets, polygon, _ = gait.update(DT, goal if gait.steps_taken < 4 else None, com)
        if gait.phase == "swing" and (not lifted or lifted[-1] != gait.leg):
            lifted.append(gait.leg)
            assert len(polygon) == 3  # the swing foot is out of the support polygon
        max_height = max(max_height, targets[:, 2].max() - feet[:, 2].max())
        if gait.steps_taken == 4 and not gait.walking:
            break
    assert lifted == [2, 0, 3, 1]  # RL, FL, RR, FR
    np.testing.assert_allclose(max_height, options.step_height_m, atol=2e-3)
    c1, yaw1 = feet_frame(gait.anchors)
    np.testing.assert_allclose(c1 - c0, [options.max_step_m, 0.0], atol=1e-9)  # one step, clipped
    assert abs(yaw1 - yaw0) < 1e-9
    np.testing.assert_allclose(gait.anchors[:, 2], feet[:, 2])  # back on the ground
    np.testing.assert_allclose(gait.anchors - feet, np.tile([options.max_step_m, 0.0, 0.0], (4, 1)), atol=1e-9)


def test_no_step_while_the_target_is_within_reach():
    gait, feet = _gait(PlacoWbcOptions(stepping=True))
    c0, yaw0 = feet_frame(feet)
    for _ in range(50):
        gait.update(DT, (c0[0] + 0.1, c0[1], yaw0), gait.com_reference())
    assert not gait.walking and gait.steps_taken == 0


def test_closed_loop_cycle_walks_forward_without_falling():
    scene = floor_scene()
    controller = PlacoWbc(PlacoWbcOptions(stepping=True), embodiment=scene.embodiment)
    T_target = scene.actuator.T_world_tcp()
    T_target[0, 3] += 0.35  # beyond the comfortable reach: one crawl cycle
    base0 = scene.actuator.T_world_base()[:3, 3].copy()
    log = run(scene, controller, lambda t: T_target, 4.0)
    assert controller.gait.steps_taken >= 4
    assert not controller.last_hold_reason.startswith("fallen")
    assert min(log.base_height) > 0.25
    tilt = np.degrees(np.arccos(scene.actuator.T_world_base()[2, 2]))
    assert tilt < 10.0
    assert scene.actuator.T_world_base()[0, 3] - base0[0] > 0.05  # moved forward
    assert log.position_errors()[-1] < 0.05
