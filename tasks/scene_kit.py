"""Building blocks every task scene shares: floor, lights, scene camera, robot placement.

Names: the floor is ``floor``; the scene camera is ``<task>_scene_camera``.
"""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.capabilities import Capability
from core.interfaces.embodiment import Embodiment


def base_scene(task_name: str, camera_pos=(1.6, -1.6, 1.4), camera_target=(0.3, 0.0, 0.3)) -> mujoco.MjSpec:
    """Floor (friction 1), lights, a sky and a scene camera looking at ``camera_target``."""
    spec = mujoco.MjSpec()
    spec.modelname = task_name
    spec.visual.global_.offwidth = 640
    spec.visual.global_.offheight = 480
    spec.worldbody.add_geom(
        name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[6.0, 6.0, 0.1], rgba=[0.55, 0.6, 0.55, 1.0],
        friction=[1.0, 0.005, 0.0001],
    )
    spec.worldbody.add_light(name=f"{task_name}_sun", pos=[0.0, 0.0, 4.0], dir=[0.0, 0.0, -1.0], diffuse=[0.8, 0.8, 0.8])
    spec.worldbody.add_light(name=f"{task_name}_fill", pos=[2.0, -2.0, 3.0], dir=[-0.5, 0.5, -0.7], diffuse=[0.3, 0.3, 0.3])
    add_look_at_camera(spec, f"{task_name}_scene_camera", np.array(camera_pos, float), np.array(camera_target, float))
    return spec


def add_look_at_camera(spec: mujoco.MjSpec, name: str, pos: np.ndarray, target: np.ndarray) -> None:
    """A MuJoCo camera at ``pos`` looking at ``target`` (world frame, z up)."""
    forward = target - pos
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    R = np.stack([right, up, -forward], axis=1)  # MuJoCo camera looks along -z, y up
    spec.worldbody.add_camera(name=name, pos=pos, quat=geo.matrix_to_quat(R), fovy=50.0)


def default_placement(embodiment: Embodiment, T_task_tcp_start: np.ndarray, arm_base_xy=(0.0, 0.0)) -> np.ndarray:
    """Where a generic task puts an embodiment's base (``T_task_base``).

    Floating gripper: the base is the TCP start pose. Legged robot: standing at
    ``arm_base_xy`` at its nominal height. Fixed arm: on the floor at ``arm_base_xy``.
    """
    x, y = arm_base_xy
    if embodiment.has(Capability.FLOATING):
        return np.asarray(T_task_tcp_start, float)
    return geo.make_transform(np.eye(3), np.array([x, y, embodiment.nominal_base_height()]))
