"""``cup_rearrangement``: put an espresso cup upright on its saucer, handle to the robot's left.

Task frame: on the table top at its centre, z up, x away from the robot (+y = the robot's
left). Reset: cup and saucer centres uniform in a disc of ``placement_radius_m`` (at least
``min_separation_m`` apart, by rejection sampling), cup handle yaw uniform in [-pi, pi), saucer
yaw uniform; all drawn from the reset ``rng`` only.

Success (see :meth:`CupRearrangementTask.success`), all of:

* the cup's axis within ``tilt_tolerance_deg`` of vertical;
* horizontal distance of cup and saucer centres within ``centre_tolerance_m``;
* resting on the saucer: in contact with it, its bottom within ``rest_height_tolerance_m``
  of the saucer's top face, touching nothing outside the task (no finger holds it), slower
  than ``max_rest_speed_m_s``;
* the handle direction within ``handle_tolerance_deg`` of the task's +y.

With ``decoys`` > 0 the reset then draws that many decoys (:mod:`tasks.decoys`) in
:func:`~tasks.cup_rearrangement.scene.decoy_region`, after the objects, so the objects'
placement of a seed is the same with and without them.

Failure (ends the episode early): the cup or the saucer falls off the table.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.capabilities import Capability
from core.errors import ConfigError
from core.interfaces.embodiment import Embodiment
from core.interfaces.task import Task
from core.registry import BuildContext
from core.umi import R_TCP_DOWN
from tasks.cup_rearrangement import scene as sc
from tasks.cup_rearrangement.config import CupRearrangementOptions
from tasks.cup_rearrangement.outcome import is_centred, is_handle_left, is_upright
from tasks.decoys import draw_decoys
from tasks.objects import (
    body_geoms,
    free_pose,
    free_velocity,
    geoms_in_contact,
    geoms_with_prefix,
    set_free_pose,
)
from tasks.placement import context_capabilities, place_embodiment

#: the hand-held gripper starts above the near half of the table [m, task frame]
FLOATING_TCP_START = np.array([-0.2, 0.0, 0.22])
#: a fixed-base arm stands on a pedestal this far behind the table centre [m]
FIXED_MOUNT_X = -0.5
#: a standing robot's base origin this far behind the table's near edge [m]: the front feet
#: and shins stand under the table top (its underside is 0.19 m up at the default height),
#: the body and thighs stay above it. The Go2 + ARX5 holding the cup over the saucer reaches
#: from about 0.24 m to 0.60 m ahead of its base; 0.13 m puts the placement disc's centres
#: (0.23-0.63 m ahead) in that band but for its very edges (scripted cup: 92 % over 50
#: seeds; 88 % at 0.10 m, where saucers near the robot are out of reach, 90 % at 0.14 m)
LEGGED_STANDOFF = 0.13
#: an object lower than this below the table top has fallen off [m]
FALLEN_Z = -0.05


class CupRearrangementTask(Task):
    name = sc.NAME
    required_capabilities = frozenset({Capability.GRIPPER})

    def __init__(self, options: CupRearrangementOptions | None = None, context: BuildContext | None = None) -> None:
        self.options = options or CupRearrangementOptions()
        self.episode_length_s = self.options.episode_length_s
        self.T_world_task = geo.make_transform(np.eye(3), np.array([0.0, 0.0, self.options.table_height_m]))
        self._fixed_mount = Capability.FIXED_BASE in context_capabilities(context)
        self._ids: dict[str, object] | None = None

    # --- scene ---------------------------------------------------------------------------

    def build_scene(self) -> mujoco.MjSpec:
        mount = (FIXED_MOUNT_X, 0.0) if self._fixed_mount else None
        return sc.build_scene(self.options.table_height_m, mount, self.options.decoys)

    def robot_placement(self, embodiment: Embodiment) -> np.ndarray:
        return place_embodiment(
            embodiment,
            T_task_tcp_start=self.ready_tcp_pose(),
            T_task_fixed_mount=geo.make_transform(np.eye(3), np.array([FIXED_MOUNT_X, 0.0, 0.0])),
            floor_xy_yaw=(-sc.TABLE_HALF_SIZE[0] - LEGGED_STANDOFF, 0.0, 0.0),
            floor_z_task=-self.options.table_height_m,
        )

    def ready_tcp_pose(self) -> np.ndarray:
        """Where the hand-held gripper starts: pointing down above the near half of the table."""
        return geo.make_transform(R_TCP_DOWN, FLOATING_TCP_START)

    def _cache(self, model: mujoco.MjModel) -> dict[str, object]:
        if self._ids is None or self._ids["model"] is not model:
            self._ids = {
                "model": model,
                "cup": body_geoms(model, sc.CUP_BODY),
                "saucer": body_geoms(model, sc.SAUCER_BODY),
                "task": geoms_with_prefix(model, sc.NAME) | {model.geom("floor").id},
            }
        return self._ids

    # --- episode -------------------------------------------------------------------------

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        o = self.options
        for _ in range(1000):
            cup_xy, saucer_xy = (self._sample_disc(rng, o.placement_radius_m) for _ in range(2))
            if np.linalg.norm(cup_xy - saucer_xy) >= o.min_separation_m:
                break
        else:  # pragma: no cover - the options validator keeps this unreachable
            raise ConfigError(
                f"could not place cup and saucer {o.min_separation_m} m apart within {o.placement_radius_m} m; "
                "lower min_separation_m or raise placement_radius_m"
            )
        handle = rng.uniform(-np.pi, np.pi)
        saucer_yaw = rng.uniform(-np.pi, np.pi)
        lift = 1e-4  # m, start just above the table (no initial penetration)
        self.set_object_pose(model, data, "cup_pose", sc.cup_transform(*cup_xy, handle, lift))
        T_saucer = geo.make_transform(geo.yaw_rotation(saucer_yaw), np.array([*saucer_xy, lift]))
        self.set_object_pose(model, data, "saucer_pose", T_saucer)
        if o.decoys:
            region = sc.decoy_region(o.table_height_m)
            draw_decoys(model, sc.NAME, o.decoys, region, self.T_world_task, rng)
        self._cache(model)

    @staticmethod
    def _sample_disc(rng: np.random.Generator, radius: float) -> np.ndarray:
        r = radius * np.sqrt(rng.uniform())
        a = rng.uniform(-np.pi, np.pi)
        return np.array([r * np.cos(a), r * np.sin(a)])

    def set_object_pose(self, model: mujoco.MjModel, data: mujoco.MjData, name: str, T_task_object: np.ndarray) -> None:
        """``name``: ``cup_pose`` or ``saucer_pose`` (tests and ``collect-views`` stage states with it)."""
        joints = {"cup_pose": sc.CUP_JOINT, "saucer_pose": sc.SAUCER_JOINT}
        if name not in joints:
            raise ConfigError(f"cup_rearrangement has no object pose {name!r}; it has {', '.join(joints)}")
        set_free_pose(model, data, joints[name], self.T_world_task @ T_task_object)

    def _poses(self, model: mujoco.MjModel, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        T_task_world = geo.invert_transform(self.T_world_task)
        return (
            T_task_world @ free_pose(model, data, sc.CUP_JOINT),
            T_task_world @ free_pose(model, data, sc.SAUCER_JOINT),
        )

    def success(self, model: mujoco.MjModel, data: mujoco.MjData) -> bool:
        return not self.unmet_conditions(model, data)

    def unmet_conditions(self, model: mujoco.MjModel, data: mujoco.MjData) -> list[str]:
        """The success conditions that do not hold (empty = success), in the order checked."""
        o = self.options
        ids = self._cache(model)
        T_cup, T_saucer = self._poses(model, data)
        unmet = []
        if not is_upright(T_cup, o):
            unmet.append("cup not upright")
        if not is_centred(T_cup, T_saucer, o):
            unmet.append("cup not centred on the saucer")
        saucer_top = geo.transform_points(T_saucer, np.array([0.0, 0.0, sc.SAUCER_THICKNESS]))
        if abs(T_cup[2, 3] - saucer_top[2]) > o.rest_height_tolerance_m:
            unmet.append("cup bottom not at the saucer's top face")
        if not geoms_in_contact(model, data, ids["cup"], ids["saucer"]):
            unmet.append("cup not touching the saucer")
        outside = set(range(model.ngeom)) - ids["task"]
        if geoms_in_contact(model, data, ids["cup"], outside):
            unmet.append("cup held by the robot")
        if np.linalg.norm(free_velocity(model, data, sc.CUP_JOINT)[:3]) > o.max_rest_speed_m_s:
            unmet.append("cup moving")
        if not is_handle_left(T_cup, o):
            unmet.append("handle not to the left")
        return unmet

    def failure(self, model: mujoco.MjModel, data: mujoco.MjData) -> str:
        T_cup, T_saucer = self._poses(model, data)
        if T_cup[2, 3] < FALLEN_Z:
            return "cup fell off the table"
        if T_saucer[2, 3] < FALLEN_Z:
            return "saucer fell off the table"
        return ""

    def privileged_state(self, model: mujoco.MjModel, data: mujoco.MjData) -> dict[str, np.ndarray]:
        """Ground truth in the task frame.

        ``cup_pose`` / ``saucer_pose`` ``(4, 4)`` (frames in :mod:`tasks.cup_rearrangement.scene`),
        ``cup_velocity`` ``(3,)`` [m/s], ``cup_radius`` / ``cup_height`` / ``saucer_thickness``
        ``()`` [m].
        """
        T_cup, T_saucer = self._poses(model, data)
        R_task_world = geo.invert_transform(self.T_world_task)[:3, :3]
        return {
            "cup_pose": T_cup,
            "saucer_pose": T_saucer,
            "cup_velocity": R_task_world @ free_velocity(model, data, sc.CUP_JOINT)[:3],
            "cup_radius": np.array(sc.CUP_RADIUS),
            "cup_height": np.array(sc.CUP_HEIGHT),
            "saucer_thickness": np.array(sc.SAUCER_THICKNESS),
        }
