"""``ball_toss``: grasp a tennis ball and toss it into a bin 0.9 m away.

Task frame = world frame: on the floor below the ball's nominal position, z up, x towards the
bin. Reset (from the reset ``rng`` only): the ball on the stand, uniform within
``ball_jitter_m`` of the origin in x and y.

Success (a function of the final state, checked when the episode ends): the ball's centre
within ``success_radius_m`` (paper: 40 cm) of the bin's centre horizontally, below the bin
walls' top (it has landed, on the floor or in the bin) and touching nothing outside the task
(no finger holds it). The final position is used rather than the first touchdown because the
predicate must be a pure function of the state; the ball is dead (no bounce) and rolls
little, and inside the bin it stays, so the two rarely differ.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.capabilities import Capability
from core.interfaces.embodiment import Embodiment
from core.interfaces.task import Task
from core.registry import BuildContext
from core.umi import R_TCP_DOWN
from tasks.ball_toss import scene as sc
from tasks.ball_toss.config import BallTossOptions
from tasks.objects import body_geoms, free_pose, free_velocity, geoms_in_contact, geoms_with_prefix, set_free_pose
from tasks.placement import context_capabilities, place_embodiment

#: the hand-held gripper starts behind and above the ball [m]
FLOATING_TCP_OFFSET = np.array([-0.2, 0.0, 0.25])
#: a fixed-base arm stands on a pedestal (as high as the stand) this far behind the ball [m]
FIXED_MOUNT_X = -0.5
#: a standing robot's base origin this far behind the stand's near edge [m]
LEGGED_STANDOFF = 0.22


class BallTossTask(Task):
    name = sc.NAME
    required_capabilities = frozenset({Capability.GRIPPER})

    def __init__(self, options: BallTossOptions | None = None, context: BuildContext | None = None) -> None:
        self.options = options or BallTossOptions()
        self.episode_length_s = self.options.episode_length_s
        self.T_world_task = np.eye(4)
        self._fixed_mount = Capability.FIXED_BASE in context_capabilities(context)
        self._ids: dict[str, object] | None = None

    @property
    def bin_centre(self) -> np.ndarray:
        """Centre of the bin's floor, task frame ``(3,)`` [m] (on the floor)."""
        return np.array([self.options.bin_distance_m, 0.0, 0.0])

    def build_scene(self) -> mujoco.MjSpec:
        mount = (FIXED_MOUNT_X, 0.0) if self._fixed_mount else None
        return sc.build_scene(self.options.stand_height_m, self.options.bin_distance_m, mount)

    def robot_placement(self, embodiment: Embodiment) -> np.ndarray:
        h = self.options.stand_height_m
        return place_embodiment(
            embodiment,
            T_task_tcp_start=geo.make_transform(R_TCP_DOWN, FLOATING_TCP_OFFSET + [0.0, 0.0, h]),
            T_task_fixed_mount=geo.make_transform(np.eye(3), np.array([FIXED_MOUNT_X, 0.0, h])),
            floor_xy_yaw=(-sc.STAND_HALF_SIZE[0] - LEGGED_STANDOFF, 0.0, 0.0),
            floor_z_task=0.0,
        )

    def _cache(self, model: mujoco.MjModel) -> dict[str, object]:
        if self._ids is None or self._ids["model"] is not model:
            self._ids = {
                "model": model,
                "ball": body_geoms(model, sc.BALL_BODY),
                "task": geoms_with_prefix(model, sc.NAME) | {model.geom("floor").id},
            }
        return self._ids

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        j = self.options.ball_jitter_m
        xy = rng.uniform(-j, j, size=2)
        self.set_ball(model, data, np.array([*xy, self.options.stand_height_m + sc.BALL_RADIUS + 1e-4]))
        self._cache(model)

    def set_ball(self, model: mujoco.MjModel, data: mujoco.MjData, p_task: np.ndarray) -> None:
        """Teleport the ball's centre to ``p_task`` [m] (task frame, at rest)."""
        set_free_pose(model, data, sc.BALL_JOINT, self.T_world_task @ geo.make_transform(np.eye(3), p_task))

    def _ball(self, model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
        return geo.transform_points(geo.invert_transform(self.T_world_task), free_pose(model, data, sc.BALL_JOINT)[:3, 3])

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        return not self.unmet_conditions(model, data)

    def unmet_conditions(self, model: mujoco.MjModel, data: mujoco.MjData) -> list[str]:
        """The success conditions that do not hold (empty = success)."""
        ids = self._cache(model)
        p = self._ball(model, data)
        unmet = []
        if np.linalg.norm(p[:2] - self.bin_centre[:2]) > self.options.success_radius_m:
            unmet.append("ball not within the radius of the bin")
        if p[2] > sc.BIN_HEIGHT:
            unmet.append("ball has not landed")
        if geoms_in_contact(model, data, ids["ball"], set(range(model.ngeom)) - ids["task"]):
            unmet.append("ball held by the robot")
        return unmet

    def privileged_state(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """Ground truth in the task frame: ``ball_position`` / ``ball_velocity`` ``(3,)`` [m, m/s],
        ``bin_position`` ``(3,)`` (centre of its floor) [m], ``ball_radius`` / ``bin_half_size`` /
        ``bin_height`` ``()`` [m]."""
        R_task_world = geo.invert_transform(self.T_world_task)[:3, :3]
        return {
            "ball_position": self._ball(model, data),
            "ball_velocity": R_task_world @ free_velocity(model, data, sc.BALL_JOINT)[:3],
            "bin_position": self.bin_centre,
            "ball_radius": np.array(sc.BALL_RADIUS),
            "bin_half_size": np.array(sc.BIN_HALF_SIZE),
            "bin_height": np.array(sc.BIN_HEIGHT),
        }
