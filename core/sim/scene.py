"""Compose a task's world and an embodiment into one MuJoCo model.

The task's scene is the parent spec; the embodiment's spec is attached at
``T_world_base = task.T_world_task @ task.robot_placement(embodiment)`` without a name prefix
(task names start with the task name, so they cannot collide with the robot's). Physics runs
at :data:`PHYSICS_DT` (facts: 200 Hz).
"""

from __future__ import annotations

import contextlib
import warnings

import mujoco
import numpy as np

from core import geometry as geo
from core.interfaces.embodiment import Embodiment
from core.interfaces.task import Task

PHYSICS_DT = 0.005  # s (200 Hz)
#: shadow-map size [px]; 0 disables shadows: on CPU (EGL/llvmpipe) a 4096 px map costs ~130 ms
#: per frame, without shadows a 96-224 px wrist-camera frame takes ~3 ms
SHADOW_MAP_PX = 0


def compose_spec(task: Task, embodiment: Embodiment) -> mujoco.MjSpec:
    """The task's world with the embodiment attached at its placement."""
    world = task.build_scene()
    world.option.timestep = PHYSICS_DT
    world.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST  # joint damping integrated implicitly
    world.visual.quality.shadowsize = SHADOW_MAP_PX
    robot = embodiment.build_spec()
    T_world_base = task.T_world_task @ task.robot_placement(embodiment)
    p, q = geo.transform_to_pose(T_world_base)
    frame = world.worldbody.add_frame(pos=p, quat=q)
    with _quiet_empty_prefix():  # an empty prefix only matters for saving XML, which we never do
        frame.attach_body(robot.body(embodiment.base_body), "", "")
    return world


_EMPTY_PREFIX_WARNING = "Attaching a spec with an empty prefix"


def _forward_warning(message: str) -> None:
    if _EMPTY_PREFIX_WARNING not in message:
        warnings.warn(f"MuJoCo: {message}", RuntimeWarning, stacklevel=2)


def compile_scene(task: Task, embodiment: Embodiment) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Compiled model and data of the composed scene (MuJoCo warnings become Python warnings)."""
    spec = compose_spec(task, embodiment)
    with _quiet_empty_prefix():
        model = spec.compile()
    return model, mujoco.MjData(model)


@contextlib.contextmanager
def _quiet_empty_prefix():
    """Silence MuJoCo's empty-prefix warning (C and Python); forward any other warning."""
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(_forward_warning)
    try:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=_EMPTY_PREFIX_WARNING)
            yield
    finally:
        mujoco.set_mju_user_warning(previous)


def body_transform(data: mujoco.MjData, body_id: int) -> np.ndarray:
    """``T_world_body`` ``(4, 4)`` of a body in the current state."""
    return geo.make_transform(data.xmat[body_id].reshape(3, 3), data.xpos[body_id])
