"""A minimal world for the UR5e's own tests and benchmarks: a floor and a pedestal.

:class:`PedestalScene` is a plain :class:`core.interfaces.Task` (no objects, never succeeds),
so the arm is composed with :func:`core.sim.scene.compile_scene` exactly as in a real task.
The task frame is the world frame; the arm's base sits on top of the pedestal.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.capabilities import Capability
from core.interfaces.embodiment import Embodiment
from core.interfaces.task import Task

PEDESTAL_HEIGHT = 0.7  # m, floor to the arm's mounting plane
PEDESTAL_RADIUS = 0.1  # m


class PedestalScene(Task):
    """Floor + a cylindrical pedestal of ``height`` [m]; the robot base on its top face."""

    name = "ur5e_pedestal"
    required_capabilities = frozenset({Capability.FIXED_BASE})
    episode_length_s = 10.0

    def __init__(self, height: float = PEDESTAL_HEIGHT) -> None:
        self.height = float(height)
        self.T_world_task = np.eye(4)

    def build_scene(self) -> mujoco.MjSpec:
        spec = mujoco.MjSpec()
        spec.modelname = self.name
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[3.0, 3.0, 0.1])
        spec.worldbody.add_geom(
            name=f"{self.name}_column", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
            size=[PEDESTAL_RADIUS, self.height / 2, 0.0], pos=[0.0, 0.0, self.height / 2], rgba=[0.3, 0.3, 0.3, 1],
        )
        spec.worldbody.add_light(name=f"{self.name}_light", pos=[0.0, 0.0, 3.0], dir=[0.0, 0.0, -1.0])
        return spec

    def robot_placement(self, embodiment: Embodiment) -> np.ndarray:
        return geo.make_transform(np.eye(3), np.array([0.0, 0.0, self.height]))

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        """Nothing to randomise."""

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        return False
