"""A flat-floor scene with the Go2 + ARX5 standing in it (tests, benchmarks, examples).

The world is a plane ``floor`` at ``z = 0`` and the robot, attached at its standing pose
(:meth:`Go2Arx5.standing_base_transform`), so the world frame doubles as the task frame.
Physics at :data:`core.sim.scene.PHYSICS_DT` (200 Hz).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import mujoco

from core import geometry as geo
from core.sim.scene import PHYSICS_DT
from embodiments.go2_arx5.actuator import Go2Arx5Actuator
from embodiments.go2_arx5.embodiment import Go2Arx5

FLOOR_HALF_SIZE = 20.0  # m


@dataclass
class FloorScene:
    """Compiled floor scene: ``model``, ``data`` and the robot's ``actuator``."""

    embodiment: Go2Arx5
    model: mujoco.MjModel
    data: mujoco.MjData
    actuator: Go2Arx5Actuator

    def step(self) -> None:
        """One physics step: actuator, then ``mj_step``."""
        self.actuator.apply()
        mujoco.mj_step(self.model, self.data)


def floor_scene(embodiment: Go2Arx5 | None = None, gripper_width: float = 0.05) -> FloorScene:
    """The robot standing in its default pose on a floor, at rest, hold targets set."""
    embodiment = embodiment if embodiment is not None else Go2Arx5()
    world = mujoco.MjSpec()
    world.option.timestep = PHYSICS_DT
    world.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[FLOOR_HALF_SIZE, FLOOR_HALF_SIZE, 0.1])
    p, q = geo.transform_to_pose(embodiment.standing_base_transform())
    frame = world.worldbody.add_frame(pos=p, quat=q)
    with warnings.catch_warnings():  # empty prefix only matters when saving XML
        warnings.filterwarnings("ignore", message="Attaching a spec with an empty prefix")
        frame.attach_body(embodiment.build_spec().body(embodiment.base_body), "", "")
        model = world.compile()
    data = mujoco.MjData(model)
    actuator = embodiment.make_actuator(model, data)
    q0 = embodiment.default_joint_positions()
    actuator.set_joint_positions(q0, gripper_width)
    actuator.reset(q0, gripper_width)
    return FloorScene(embodiment, model, data, actuator)


def base_tilt(data: mujoco.MjData, base_id: int) -> float:
    """Angle [rad] between the base z axis and the world vertical."""
    return geo.tilt_angle(data.xmat[base_id].reshape(3, 3))
