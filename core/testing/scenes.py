"""Minimal scenes the contract checks run plugins in (a floor, lights, 200 Hz physics)."""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.interfaces.embodiment import Embodiment
from core.interfaces.task import Task
from core.sim.scene import compile_scene


class FloorTask(Task):
    """A floor and nothing else; the embodiment stands (or hovers) at the origin."""

    name = "contract_floor"
    episode_length_s = 1.0

    def build_scene(self) -> mujoco.MjSpec:
        spec = mujoco.MjSpec()
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3, 3, 0.1])
        spec.worldbody.add_light(name="contract_floor_light", pos=[0, 0, 3], dir=[0, 0, -1])
        return spec

    def robot_placement(self, embodiment: Embodiment) -> np.ndarray:
        height = embodiment.nominal_base_height() or 0.5
        return geo.make_transform(np.eye(3), np.array([0.0, 0.0, height]))

    def reset(self, model, data, rng) -> None:
        pass

    def success(self, model, data) -> bool:
        return False


def floor_scene(embodiment: Embodiment) -> tuple[mujoco.MjModel, mujoco.MjData]:
    return compile_scene(FloorTask(), embodiment)


def task_scene(task: Task, embodiment: Embodiment, seed: int = 0):
    """``(model, data, actuator)``: ``task``'s scene with ``embodiment`` at its default joint
    positions, the gripper open and holding there, the task reset with ``seed``, kinematics
    computed -- the starting point of a task's own tests."""
    model, data = compile_scene(task, embodiment)
    actuator = embodiment.make_actuator(model, data)
    q0 = embodiment.default_joint_positions()
    width = embodiment.gripper_range[1]
    actuator.set_joint_positions(q0, width)
    actuator.reset(q0, width)
    task.reset(model, data, np.random.default_rng(seed))
    mujoco.mj_forward(model, data)
    return model, data, actuator


def settle(model: mujoco.MjModel, data: mujoco.MjData, actuator, seconds: float) -> None:
    """Step physics for ``seconds`` [s] with the actuator applying its current command."""
    for _ in range(int(seconds / model.opt.timestep)):
        actuator.apply()
        mujoco.mj_step(model, data)
