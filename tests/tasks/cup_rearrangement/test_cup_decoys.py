"""Decoys in the cup scene: where they go, that the camera sees them, that nothing else changes."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from core import geometry as geo
from core.registry import BuildContext
from core.testing.scenes import task_scene
from embodiments.umi_gripper.embodiment import UmiGripper, pose_to_q
from tasks.cup_rearrangement import scene as sc
from tasks.cup_rearrangement.config import CupRearrangementOptions
from tasks.cup_rearrangement.task import CupRearrangementTask
from tasks.decoys import decoy_names, draw_decoys

COUNT = 8


def cup_scene(decoys: int):
    task = CupRearrangementTask(CupRearrangementOptions(decoys=decoys), BuildContext(embodiment=UmiGripper()))
    model, data, actuator = task_scene(task, UmiGripper())
    return task, model, data, actuator


@pytest.fixture(scope="module")
def decoy_scene():
    return cup_scene(COUNT)


def test_objects_are_placed_as_without_decoys(decoy_scene):
    """The decoys are drawn after the objects: a seed's cup and saucer do not move."""
    task, model, data, _ = decoy_scene
    plain_task, plain_model, plain_data, _ = cup_scene(0)
    for seed in range(5):
        task.reset(model, data, np.random.default_rng(seed))
        plain_task.reset(plain_model, plain_data, np.random.default_rng(seed))
        ours, theirs = task.privileged_state(model, data), plain_task.privileged_state(plain_model, plain_data)
        np.testing.assert_array_equal(ours["cup_pose"], theirs["cup_pose"])
        np.testing.assert_array_equal(ours["saucer_pose"], theirs["saucer_pose"])


def test_decoys_are_drawn_only_and_change_with_the_seed():
    task, model, data, _ = cup_scene(COUNT)
    ids = [model.geom(name).id for name in decoy_names(sc.NAME, COUNT)]
    assert all(model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0 for g in ids)
    built = sc.build_scene(task.options.table_height_m, None, COUNT).compile()
    assert built.geom_rgba[[built.geom(n).id for n in decoy_names(sc.NAME, COUNT)], 3].max() == 0.0  # until a reset
    positions = []
    for seed in (0, 1):
        task.reset(model, data, np.random.default_rng(seed))
        mujoco.mj_forward(model, data)
        positions.append(data.geom_xpos[ids].copy())
        assert (model.geom_rgba[ids, 3] == 1.0).all()
    assert np.linalg.norm(positions[0] - positions[1], axis=1).min() > 1e-3


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_decoys_stay_in_their_region_clear_of_the_objects(decoy_scene, seed):
    """Every corner of every drawn box (in the task frame, after the forward pass) is in the
    region, and no box reaches the placement disc of the cup and saucer."""
    task, model, data, _ = decoy_scene
    region = sc.decoy_region(task.options.table_height_m)
    bounds = draw_decoys(model, sc.NAME, COUNT, region, task.T_world_task, np.random.default_rng(seed))
    mujoco.mj_forward(model, data)
    T_task_world = geo.invert_transform(task.T_world_task)
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
    for i, name in enumerate(decoy_names(sc.NAME, COUNT)):
        g = model.geom(name).id
        R, half = data.geom_xmat[g].reshape(3, 3), model.geom_size[g]
        corners = geo.transform_points(T_task_world, data.geom_xpos[g] + (signs * half) @ R.T)
        assert (corners.min(axis=0) >= bounds[i, 0] - 1e-9).all() and (corners.max(axis=0) <= bounds[i, 1] + 1e-9).all()
        assert corners[:, 0].max() <= region.x_max + 1e-9
        assert (half >= np.array(region.half_size_lo) - 1e-12).all() and (half <= np.array(region.half_size_hi) + 1e-12).all()
    assert region.x_max < -task.options.placement_radius_m - sc.CUP_RADIUS + 0.01


def test_the_wrist_camera_sees_decoys_at_the_start(decoy_scene):
    """Past the table's near edge is where a robot's pedestal or body shows in the wrist view:
    over 20 resets the decoys fill some of the first view in most of them."""
    task, model, data, actuator = decoy_scene
    T_base_task = geo.invert_transform(actuator.T_world_base()) @ task.T_world_task
    ids = {model.geom(name).id for name in decoy_names(sc.NAME, COUNT)}
    renderer = mujoco.Renderer(model, 96, 96)
    renderer.enable_segmentation_rendering()
    seen = []
    try:
        for seed in range(20):
            task.reset(model, data, np.random.default_rng(seed))
            actuator.set_joint_positions(pose_to_q(T_base_task @ task.ready_tcp_pose()), 0.08)
            renderer.update_scene(data, camera="wrist_camera")
            seg = renderer.render()
            geom = seg[..., 0][seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM]
            seen.append(int(np.isin(geom, list(ids)).sum()))
    finally:
        renderer.close()
    assert sum(n > 50 for n in seen) >= 15, seen
    assert max(seen) < 0.25 * 96 * 96, seen  # they do not hide the table


def test_decoys_never_touch_the_cup(decoy_scene):
    """Drawn only: a cup put inside a decoy's box has no contact with it."""
    task, model, data, _ = decoy_scene
    task.reset(model, data, np.random.default_rng(3))
    mujoco.mj_forward(model, data)
    g = model.geom(decoy_names(sc.NAME, COUNT)[0]).id
    T_task_decoy = geo.invert_transform(task.T_world_task) @ geo.make_transform(
        data.geom_xmat[g].reshape(3, 3), data.geom_xpos[g]
    )
    task.set_object_pose(model, data, "cup_pose", sc.cup_transform(*T_task_decoy[:2, 3], 0.0, T_task_decoy[2, 3]))
    mujoco.mj_forward(model, data)
    decoys = {model.geom(name).id for name in decoy_names(sc.NAME, COUNT)}
    assert not any({data.contact[k].geom1, data.contact[k].geom2} & decoys for k in range(data.ncon))


def test_decoy_count_is_bounded():
    with pytest.raises(ValueError, match="decoys"):
        CupRearrangementOptions(decoys=-1)
    with pytest.raises(ValueError, match="decoys"):
        CupRearrangementOptions(decoys=13)
