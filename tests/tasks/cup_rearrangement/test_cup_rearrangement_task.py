"""The cup task's success predicate on hand-set states, its seeded reset, its placements."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from core import geometry as geo
from core.capabilities import Capability
from core.registry import BuildContext, default_registry
from core.sim.scene import compile_scene
from core.testing.scenes import settle, task_scene
from core.umi import R_TCP_DOWN
from core.values import JointCommand
from embodiments.umi_gripper.embodiment import UmiGripper, pose_to_q
from tasks.cup_rearrangement import scene as sc
from tasks.cup_rearrangement.config import CupRearrangementOptions
from tasks.cup_rearrangement.task import CupRearrangementTask

SAUCER_XY = np.array([0.1, 0.05])


class Scene:
    """The task with the hand-held gripper parked above the table; ``settle`` steps physics."""

    def __init__(self) -> None:
        self.embodiment = UmiGripper()
        self.task = CupRearrangementTask(CupRearrangementOptions(), BuildContext(embodiment=self.embodiment))
        self.model, self.data, self.actuator = task_scene(self.task, self.embodiment)
        T_saucer = geo.make_transform(np.eye(3), np.array([*SAUCER_XY, 1e-4]))
        self.task.set_object_pose(self.model, self.data, "saucer_pose", T_saucer)

    def put_cup(self, x: float, y: float, handle_deg: float, z: float | None = None, tilt_deg: float = 0.0) -> None:
        z = sc.SAUCER_THICKNESS + 1e-4 if z is None else z
        T = sc.cup_transform(x, y, np.radians(handle_deg), z)
        T[:3, :3] = geo.rotvec_to_matrix(np.array([np.radians(tilt_deg), 0.0, 0.0])) @ T[:3, :3]
        self.task.set_object_pose(self.model, self.data, "cup_pose", T)
        mujoco.mj_forward(self.model, self.data)

    def command_tcp(self, T_task_tcp: np.ndarray, width: float) -> None:
        T_task_base = geo.invert_transform(self.task.T_world_task) @ self.actuator.T_world_base()
        q = pose_to_q(geo.relative_transform(T_task_base, T_task_tcp))
        self.actuator.set_command(JointCommand(self.data.time, q, np.zeros(7), np.zeros(7), width))

    def settle(self, seconds: float = 0.4) -> None:
        settle(self.model, self.data, self.actuator, seconds)

    def unmet(self) -> list[str]:
        return self.task.unmet_conditions(self.model, self.data)


@pytest.fixture
def scene():
    return Scene()


def test_cup_on_saucer_with_handle_left_succeeds(scene):
    scene.put_cup(*SAUCER_XY + [0.01, -0.005], handle_deg=95.0)
    scene.settle()
    assert scene.unmet() == []
    assert scene.task.success(scene.model, scene.data) is True


@pytest.mark.parametrize(
    ("dx", "handle_deg", "reason"),
    [
        (0.0, 90.0 + 20.0, "handle not to the left"),
        (0.0, 90.0 - 20.0, "handle not to the left"),
        (0.0, -90.0, "handle not to the left"),
        (0.035, 90.0, "cup not centred on the saucer"),
    ],
)
def test_cup_on_saucer_fails_for(scene, dx, handle_deg, reason):
    scene.put_cup(SAUCER_XY[0] + dx, SAUCER_XY[1], handle_deg)
    scene.settle()
    assert scene.unmet() == [reason]
    assert scene.task.success(scene.model, scene.data) is False


def test_handle_tolerance_is_fifteen_degrees(scene):
    for handle_deg, ok in ((90.0 + 14.0, True), (90.0 + 16.0, False)):
        scene.put_cup(*SAUCER_XY, handle_deg)
        scene.settle(0.2)
        assert scene.task.success(scene.model, scene.data) is ok, handle_deg


def test_cup_on_table_or_tilted_fails(scene):
    scene.put_cup(-0.1, -0.1, 90.0, z=1e-4)
    scene.settle()
    assert set(scene.unmet()) == {"cup not centred on the saucer", "cup bottom not at the saucer's top face",
                                  "cup not touching the saucer"}
    scene.put_cup(*SAUCER_XY, 90.0, z=0.03, tilt_deg=30.0)  # hand-set, not simulated
    assert "cup not upright" in scene.unmet()


def test_cup_held_by_the_fingers_is_not_resting(scene):
    scene.put_cup(*SAUCER_XY, 90.0)
    grasp = geo.make_transform(geo.yaw_rotation(np.pi / 2) @ R_TCP_DOWN, np.array([*SAUCER_XY, sc.SAUCER_THICKNESS + 0.012]))
    scene.actuator.set_joint_positions(pose_to_q(geo.relative_transform(
        geo.invert_transform(scene.task.T_world_task) @ scene.actuator.T_world_base(), grasp)), 0.085)
    scene.command_tcp(grasp, 0.0)
    scene.settle(0.6)
    assert scene.unmet() == ["cup held by the robot"]
    scene.command_tcp(grasp, 0.085)  # let go: now it rests on the saucer
    scene.settle(0.4)
    assert scene.unmet() == []


def test_objects_rest_without_jitter(scene):
    scene.put_cup(-0.1, -0.1, 0.0, z=1e-4)
    scene.settle(0.3)
    cup0 = scene.task._poses(scene.model, scene.data)[0]
    scene.settle(1.0)
    cup1 = scene.task._poses(scene.model, scene.data)[0]
    assert np.linalg.norm(cup1[:3, 3] - cup0[:3, 3]) < 1e-5  # m over 1 s
    assert geo.geodesic_angle(cup1[:3, :3], cup0[:3, :3]) < 1e-4


def test_reset_is_seeded_and_respects_the_layout():
    emb = UmiGripper()
    task = CupRearrangementTask()
    model, data = compile_scene(task, emb)
    states, handles = {}, []
    for seed in list(range(40)) + [3]:
        task.reset(model, data, np.random.default_rng(seed))
        cup, saucer = task._poses(model, data)
        handles.append(sc.handle_yaw(cup[:3, :3]))
        assert np.linalg.norm(cup[:2, 3]) <= 0.2 + 1e-9 and np.linalg.norm(saucer[:2, 3]) <= 0.2 + 1e-9
        assert np.linalg.norm(cup[:2, 3] - saucer[:2, 3]) >= 0.14
        assert cup[2, 2] == pytest.approx(1.0)
        if seed in states:
            np.testing.assert_array_equal(states[seed], data.qpos)
        states[seed] = data.qpos.copy()
    assert len({tuple(np.round(q[-14:], 6)) for q in states.values()}) == 40  # every seed differs
    assert np.ptp(handles) > np.pi  # the handle yaw covers the circle


def test_placement_follows_capabilities():
    registry = default_registry()
    floating = UmiGripper()
    task = CupRearrangementTask(None, BuildContext(embodiment=floating))
    T = task.robot_placement(floating)
    np.testing.assert_allclose(T[:3, :3], R_TCP_DOWN)
    assert T[2, 3] > 0.1  # above the table top
    for entry in registry.entries("embodiments"):
        emb = entry.build(entry.example_options, BuildContext())
        task = CupRearrangementTask(None, BuildContext(embodiment=emb))
        model = task.build_scene().compile()
        names = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, i) for i in range(model.ngeom)}
        T = task.robot_placement(emb)
        if emb.has(Capability.FIXED_BASE):
            assert "cup_rearrangement_pedestal" in names
            assert T[2, 3] == pytest.approx(0.0)  # on the pedestal, level with the table top
        else:
            assert "cup_rearrangement_pedestal" not in names
        if emb.has(Capability.LEGGED):
            assert T[2, 3] == pytest.approx(emb.nominal_base_height() - 0.22)  # standing on the floor
            assert T[0, 3] < -sc.TABLE_HALF_SIZE[0]  # in front of the table
