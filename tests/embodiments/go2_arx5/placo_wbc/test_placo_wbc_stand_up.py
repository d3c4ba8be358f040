"""placo_wbc stands the robot up from a crouch before it starts tracking."""

from __future__ import annotations

import numpy as np

from embodiments.go2_arx5.floor import floor_scene
from embodiments.go2_arx5.placo_wbc.controller import PlacoWbc
from embodiments.go2_arx5.placo_wbc.floor_run import run

CROUCH_THIGH, CROUCH_CALF = 1.3, -2.6  # rad


def test_stands_up_from_a_crouch_then_tracks():
    scene = floor_scene()
    e = scene.embodiment
    q = e.default_joint_positions().copy()
    q[[1, 4, 7, 10]] = CROUCH_THIGH
    q[[2, 5, 8, 11]] = CROUCH_CALF
    scene.actuator.set_base_pose(e.standing_base_transform(q))
    scene.actuator.set_joint_positions(q, 0.05)
    scene.actuator.reset(q, 0.05)
    assert scene.actuator.read_state(0.0).base_height < 0.15
    controller = PlacoWbc(embodiment=e)
    log = run(scene, controller, None, 2.5)
    assert not controller.last_hold_reason.startswith("fallen")
    assert abs(log.base_height[-1] - e.nominal_base_height()) < 0.01
    T0 = scene.actuator.T_world_tcp()
    T1 = T0.copy()
    T1[0, 3] += 0.05
    log = run(scene, controller, lambda t: T1, 2.0)
    assert log.position_errors()[-1] < 0.01 and not log.commands[-1].hold
    assert np.all(np.isfinite(log.commands[-1].position))
