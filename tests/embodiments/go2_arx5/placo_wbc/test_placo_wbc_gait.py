"""The crawl and the trot: planner logic (kinematic) and closed-loop walks on the floor scene."""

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
from embodiments.go2_arx5.placo_wbc.trot import PAIRS, TrotGait
from embodiments.go2_arx5.stance import foot_positions_in_base

DT = 0.02  # s


def _gait(options, gait_class=CrawlGait):
    e = Go2Arx5()
    model = e.pinocchio_model()
    T = e.standing_base_transform()
    feet = geo.transform_points(T, foot_positions_in_base(model, e.default_joint_positions()))
    com = pin.centerOfMass(model, model.createData(), pm.configuration(T, e.default_joint_positions()))
    gait = gait_class(options, T, feet, com)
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


TROT = dict(stepping=True, gait="trot")


def test_trot_swings_the_diagonal_pairs_in_turn_and_stops_on_the_default_stance_at_the_goal():
    options = PlacoWbcOptions(**TROT)
    gait, feet = _gait(options, TrotGait)
    c0, yaw0 = feet_frame(feet)
    goal = (c0[0] + 0.5, c0[1] + 0.1, yaw0 + 0.2)
    swings, t, top_speed = [], 0.0, 0.0
    while t < 10.0:
        anchors = gait.anchors.copy()
        targets, polygon, com = gait.update(DT, goal, np.zeros(2))
        t += DT
        top_speed = max(top_speed, gait.speed)
        assert polygon.shape == (4, 2)  # two stance feet are a line: the four anchors instead
        if t < options.trot_start_s - DT / 2:
            assert gait.phase == "start"
            np.testing.assert_allclose(targets, feet)  # all feet down while the CoM moves
        if gait.phase == "swing":
            np.testing.assert_allclose(com, gait.body[:2])  # the diagonals' crossing
            stance = [leg for leg in range(4) if leg not in PAIRS[gait.pair]]
            np.testing.assert_allclose(targets[stance], anchors[stance])  # stance feet stay put
            if not swings or swings[-1] != gait.pair:
                swings.append(gait.pair)
        if t > 1.0 and not gait.walking:
            break
    assert not gait.walking, "the trot did not stop at its goal"
    assert swings[:4] == [0, 1, 0, 1]  # FL + RR, then FR + RL, alternating
    assert all(a != b for a, b in zip(swings, swings[1:]))
    assert top_speed <= options.trot_max_speed_m_s + 1e-9
    body = gait.body
    assert np.hypot(body[0] - goal[0], body[1] - goal[1]) < options.trot_stop_m
    assert abs(body[2] - goal[2]) < options.trot_stop_yaw_rad
    np.testing.assert_allclose(gait.anchors[:, :2], gait.default_feet()[:, :2], atol=options.trot_settle_m)
    np.testing.assert_allclose(gait.anchors[:, 2], feet[:, 2])  # back on the ground


def test_trot_does_not_start_while_the_goal_is_within_the_trigger():
    options = PlacoWbcOptions(**TROT)
    gait, feet = _gait(options, TrotGait)
    c0, yaw0 = feet_frame(feet)
    for _ in range(50):
        targets, _, _ = gait.update(DT, (c0[0] + 0.8 * options.trot_trigger_m, c0[1], yaw0), np.zeros(2))
    assert not gait.walking and gait.steps_taken == 0
    np.testing.assert_allclose(targets, feet)


def test_trot_reanchors_a_landed_pair_where_it_measures():
    options = PlacoWbcOptions(**TROT)
    gait, feet = _gait(options, TrotGait)
    c0, yaw0 = feet_frame(feet)
    measured = None
    while gait.steps_taken < 2:
        gait.update(DT, (c0[0] + 0.5, c0[1], yaw0), np.zeros(2))
    planned = gait.anchors.copy()
    measured = planned + np.array([0.01, -0.02, 0.005])  # the pair landed a little off
    while gait.phase == "double_support":
        gait.update(DT, (c0[0] + 0.5, c0[1], yaw0), np.zeros(2), measured)
    landed = list(PAIRS[0])
    np.testing.assert_allclose(gait.anchors[landed, :2], measured[landed, :2])
    np.testing.assert_allclose(gait.anchors[landed, 2], planned[landed, 2])  # still on the floor


def test_closed_loop_trot_follows_a_low_push_target_over_the_floor():
    """The kettlebell push's hand pose (6 cm up, pointing 60 deg down) carried 0.6 m forward at
    0.15 m/s: the body trots along without falling and the hand stays on the target."""
    from policies.scripted.poses import tcp_forward

    scene = floor_scene()
    controller = PlacoWbc(PlacoWbcOptions(**TROT), embodiment=scene.embodiment)
    T_start = scene.actuator.T_world_tcp()
    T_push = tcp_forward(0.0, [0.45, 0.0, 0.06], np.radians(60.0))
    speed, distance = 0.15, 0.6

    def target(t):
        T = T_push.copy()
        if t < 3.0:  # reach down first
            T[:3, 3] = T_start[:3, 3] + (t / 3.0) * (T_push[:3, 3] - T_start[:3, 3])
        T[0, 3] += float(np.clip((t - 4.0) * speed, 0.0, distance))
        return T

    base0 = scene.actuator.T_world_base()[0, 3]
    log = run(scene, controller, target, 4.0 + distance / speed + 3.0)
    assert not controller.last_hold_reason.startswith("fallen")
    assert controller.gait.steps_taken >= 12
    assert scene.actuator.T_world_base()[0, 3] - base0 > 0.5
    t = np.array(log.t)
    errors = log.position_errors()
    moving = (t > 4.0) & (t < 4.0 + distance / speed)
    assert errors[moving].mean() < 0.025  # about 1.5 cm measured
    assert not controller.gait.walking  # stopped once the target stopped
    assert errors[-1] < 0.02
