"""``kettlebell_push``: push a kettlebell over the floor into a goal region, keeping it upright.

Task frame = world frame: on the floor at the kettlebell's nominal start, z up, x towards the
goal. Reset (from the reset ``rng`` only): the kettlebell uniform within ``start_jitter_m``
of the origin, yaw uniform in [-pi, pi); the goal centre ``goal_distance_m`` (uniform) from
the kettlebell, bearing uniform within ``goal_bearing_deg`` of +x. The goal lives in the model
(site ``kettlebell_push_goal``), so :meth:`KettlebellPushTask.success` is a function of the
simulation state alone.

Success: the kettlebell's centre within ``goal_radius_m`` of the goal centre (horizontally)
and its axis within ``tilt_tolerance_deg`` of vertical. Failure (ends the episode early): it
tipped over (axis more than 60 deg from vertical).
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.capabilities import Capability
from core.interfaces.embodiment import Embodiment
from core.interfaces.task import Task
from core.registry import BuildContext
from core.umi import R_TCP_FORWARD
from tasks.kettlebell_push import scene as sc
from tasks.kettlebell_push.config import KettlebellPushOptions
from tasks.objects import free_pose, free_velocity, set_free_pose
from tasks.placement import place_embodiment

#: the hand-held gripper starts behind the kettlebell [m]
FLOATING_TCP_START = np.array([-0.35, 0.0, 0.25])
#: a standing (or fixed) base starts this far behind the kettlebell [m]
BASE_START_X = -0.6
TIPPED_RAD = np.radians(60.0)


class KettlebellPushTask(Task):
    name = sc.NAME
    required_capabilities = frozenset({Capability.MOBILE_BASE})

    def __init__(self, options: KettlebellPushOptions | None = None, context: BuildContext | None = None) -> None:
        self.options = options or KettlebellPushOptions()
        self.size = sc.KettlebellSize.for_weight(self.options.weight_lb)
        self.episode_length_s = self.options.episode_length_s
        self.T_world_task = np.eye(4)

    def build_scene(self) -> mujoco.MjSpec:
        return sc.build_scene(self.size, self.options.floor_friction, self.options.goal_radius_m)

    def robot_placement(self, embodiment: Embodiment) -> np.ndarray:
        return place_embodiment(
            embodiment,
            T_task_tcp_start=geo.make_transform(R_TCP_FORWARD, FLOATING_TCP_START),
            T_task_fixed_mount=geo.make_transform(np.eye(3), np.array([BASE_START_X, 0.0, 0.0])),
            floor_xy_yaw=(BASE_START_X, 0.0, 0.0),
            floor_z_task=0.0,
        )

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        o = self.options
        xy = rng.uniform(-o.start_jitter_m, o.start_jitter_m, size=2)
        yaw = rng.uniform(-np.pi, np.pi)
        distance = rng.uniform(*o.goal_distance_m)
        bearing = np.radians(rng.uniform(-o.goal_bearing_deg, o.goal_bearing_deg))
        self.set_kettlebell(model, data, geo.make_transform(geo.yaw_rotation(yaw), np.array([*xy, 1e-4])))
        self.set_goal(model, xy + distance * np.array([np.cos(bearing), np.sin(bearing)]))

    def set_kettlebell(self, model: mujoco.MjModel, data: mujoco.MjData, T_task_kettlebell: np.ndarray) -> None:
        """Teleport the kettlebell (task frame, at rest)."""
        set_free_pose(model, data, sc.JOINT, self.T_world_task @ T_task_kettlebell)

    def set_goal(self, model: mujoco.MjModel, goal_xy: np.ndarray) -> None:
        """Move the goal region's centre to ``goal_xy`` (task frame) [m]."""
        p = geo.transform_points(self.T_world_task, np.array([goal_xy[0], goal_xy[1], 0.001]))
        model.site_pos[model.site(sc.GOAL_SITE).id] = p

    def goal_position(self, model: mujoco.MjModel) -> np.ndarray:
        """Goal centre on the floor, task frame ``(3,)`` [m]."""
        p = model.site_pos[model.site(sc.GOAL_SITE).id]
        return geo.transform_points(geo.invert_transform(self.T_world_task), p) - np.array([0.0, 0.0, 0.001])

    def _pose(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        return geo.invert_transform(self.T_world_task) @ free_pose(model, data, sc.JOINT)

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        return not self.unmet_conditions(model, data)

    def unmet_conditions(self, model: mujoco.MjModel, data: mujoco.MjData) -> list[str]:
        """The success conditions that do not hold (empty = success)."""
        T = self._pose(model, data)
        unmet = []
        if np.linalg.norm(T[:2, 3] - self.goal_position(model)[:2]) > self.options.goal_radius_m:
            unmet.append("kettlebell outside the goal region")
        if geo.tilt_angle(T[:3, :3]) > np.radians(self.options.tilt_tolerance_deg):
            unmet.append("kettlebell not upright")
        return unmet

    def failure(self, model: mujoco.MjModel, data: mujoco.MjData) -> str:
        return "kettlebell tipped over" if geo.tilt_angle(self._pose(model, data)[:3, :3]) > TIPPED_RAD else ""

    def privileged_state(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """Ground truth in the task frame: ``kettlebell_pose`` ``(4, 4)`` (bottom centre),
        ``kettlebell_velocity`` ``(3,)`` [m/s], ``goal_position`` ``(3,)`` [m] (on the floor),
        ``kettlebell_radius`` / ``kettlebell_height`` / ``goal_radius`` ``()`` [m]."""
        R_task_world = geo.invert_transform(self.T_world_task)[:3, :3]
        return {
            "kettlebell_pose": self._pose(model, data),
            "kettlebell_velocity": R_task_world @ free_velocity(model, data, sc.JOINT)[:3],
            "goal_position": self.goal_position(model),
            "kettlebell_radius": np.array(self.size.radius),
            "kettlebell_height": np.array(self.size.height),
            "goal_radius": np.array(self.options.goal_radius_m),
        }
