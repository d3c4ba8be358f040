"""Contract checks for tasks (see :mod:`core.interfaces.task`)."""

from __future__ import annotations

import mujoco
import numpy as np

from core import geometry as geo
from core.interfaces.task import Task
from core.sim.scene import compile_scene
from core.testing.checks import check


@check("tasks")
def check_scene_names_are_prefixed(subject) -> None:
    task = subject.instance
    model = task.build_scene().compile()
    for objtype, count in ((mujoco.mjtObj.mjOBJ_BODY, model.nbody), (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom),
                           (mujoco.mjtObj.mjOBJ_SITE, model.nsite), (mujoco.mjtObj.mjOBJ_JOINT, model.njnt)):
        for i in range(count):
            name = mujoco.mj_id2name(model, objtype, i) or ""
            assert name in ("", "world", "floor") or name.startswith(task.name), (
                f"scene name {name!r} must start with the task name {task.name!r} (or be 'floor')"
            )


@check("tasks")
def check_frames_and_length(subject) -> None:
    task = subject.instance
    assert geo.is_rigid(task.T_world_task), "T_world_task must be rigid"
    assert task.episode_length_s > 0, "episode_length_s must be positive"
    assert geo.is_rigid(task.robot_placement(subject.embodiment)), "robot_placement must be rigid"


@check("tasks")
def check_reset_is_reproducible(subject) -> None:
    """Same seed -> same object state; success() is a bool, and unmet_conditions() is empty exactly then."""
    task, emb = subject.instance, subject.embodiment
    states = []
    for _ in range(2):
        model, data = compile_scene(task, emb)
        task.reset(model, data, np.random.default_rng(7))
        mujoco.mj_forward(model, data)
        states.append(data.qpos.copy())
        assert isinstance(task.success(model, data), bool), "success() must return a bool"
        unmet = task.unmet_conditions(model, data)
        assert all(isinstance(u, str) and u for u in unmet), "unmet_conditions() must be a list of reasons (str)"
        assert (not unmet) == task.success(model, data), "unmet_conditions() must be empty exactly when success()"
    np.testing.assert_allclose(states[0], states[1], err_msg="reset with the same seed must give the same state")


@check("tasks")
def check_set_object_pose_round_trips(subject) -> None:
    """Where a task places its objects, each ``(4, 4)`` privileged pose reads back as set."""
    task, emb = subject.instance, subject.embodiment
    if type(task).set_object_pose is Task.set_object_pose:
        return  # optional: the task does not stage scenes
    model, data = compile_scene(task, emb)
    task.reset(model, data, np.random.default_rng(3))
    mujoco.mj_forward(model, data)
    poses = {k: v for k, v in task.privileged_state(model, data).items() if np.shape(v) == (4, 4)}
    for k, (name, T) in enumerate(sorted(poses.items())):
        moved = geo.make_transform(geo.yaw_rotation(0.3 + k) @ T[:3, :3], T[:3, 3] + np.array([0.01, -0.02, 0.005]))
        task.set_object_pose(model, data, name, moved)
        mujoco.mj_forward(model, data)
        np.testing.assert_allclose(task.privileged_state(model, data)[name], moved, atol=1e-9,
                                   err_msg=f"set_object_pose({name!r}) must read back from privileged_state")  # fmt: skip
