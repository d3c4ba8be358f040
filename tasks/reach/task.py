"""``reach``: follow given target poses; success = the TCP ends within tolerance of the goal.

Task frame: the world origin on the floor, z up. The goal is the last waypoint of the
``targets`` trajectory file (see :mod:`core.trajectory_io`), due at that waypoint's time: before
it, the TCP near the goal is not a success (a path that starts where it ends is not done at
its start). The gripper starts at the file's first waypoint; robots start in their default
pose at the origin.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.interfaces.embodiment import Embodiment
from core.interfaces.task import Task
from core.trajectory_io import load_trajectory
from tasks.reach.config import ReachOptions
from tasks.scene_kit import base_scene, default_placement


class ReachTask(Task):
    name = "reach"

    def __init__(self, options: ReachOptions, context: object = None) -> None:
        self.options = options
        self.targets = load_trajectory(options.targets)
        self.goal = self.targets.transforms()[-1]
        self.episode_length_s = options.episode_length_s or (self.targets.end - self.targets.start + 3.0)
        self._tcp_site = -1

    def build_scene(self) -> mujoco.MjSpec:
        spec = base_scene(self.name, camera_target=tuple(self.goal[:3, 3]))
        for i, p in enumerate(self.targets.positions[:: max(1, len(self.targets) // 20)]):
            spec.worldbody.add_site(
                name=f"reach_marker_{i}", pos=p, size=[0.008, 0.008, 0.008], rgba=[0.1, 0.4, 1.0, 0.6]
            )
        return spec

    def robot_placement(self, embodiment: Embodiment) -> np.ndarray:
        return default_placement(embodiment, self.targets.transforms()[0])

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        self._tcp_site = model.site("tcp").id

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        if data.time < self.targets.end - 1e-9:  # the goal is not due yet
            return False
        T_tcp = geo.make_transform(data.site_xmat[self._tcp_site].reshape(3, 3), data.site_xpos[self._tcp_site])
        T_tcp = geo.invert_transform(self.T_world_task) @ T_tcp
        dp = np.linalg.norm(T_tcp[:3, 3] - self.goal[:3, 3])
        da = geo.geodesic_angle(T_tcp[:3, :3], self.goal[:3, :3])
        return bool(dp <= self.options.tolerance_m and da <= self.options.tolerance_rad)
