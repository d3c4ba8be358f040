"""Trajectory samplers: the random and pushing recipes, recorded .npz files and the bank lookup."""

from __future__ import annotations

import pickle

import numpy as np
import pytest

from core import geometry as geo
from core.errors import TrajectoryError
from embodiments.go2_arx5.rl_wbc.training.config import PushingRecipe, RandomRecipe, TrajectoryConfig
from embodiments.go2_arx5.rl_wbc.training.samplers import (
    anchor_recorded,
    build_bank,
    load_recorded,
    pushing_trajectory,
    random_trajectory,
    recorded_stance,
    save_recorded,
)
from embodiments.go2_arx5.rl_wbc.training.trajectory_bank import TrajectoryBank

T_START = geo.make_transform(geo.rotvec_to_matrix([0.0, -1.35, 0.0]), np.array([0.38, 0.0, 0.76]))
T_FLOOR = np.eye(4)  # the floor frame under the robot that starts at T_START


def test_random_recipe_stays_in_its_box_and_speed_range():
    r = RandomRecipe(duration_s=15.0)
    pos, quat = random_trajectory(np.random.default_rng(0), r, T_START)
    assert pos.shape == (3001, 3) and quat.shape == (3001, 4)
    np.testing.assert_allclose(pos[0], T_START[:3, 3])
    np.testing.assert_allclose(geo.quat_to_matrix(quat[0]), T_START[:3, :3], atol=1e-12)
    later = pos[200:]  # after the first segment has left the start pose
    assert np.all(np.abs(later[:, :2] - T_START[:2, 3]) <= 0.5 + 1e-9)
    assert later[:, 2].min() >= 0.02 - 1e-9 and pos[:, 2].max() <= 0.76 + 1e-9
    speed = np.linalg.norm(np.diff(pos, axis=0), axis=1) * 200.0
    assert speed.max() <= 2.0 * 1.875 + 1e-6  # minimum-jerk peak speed is 1.875x the mean
    tilt = geo.geodesic_angle(geo.quat_to_matrix(quat), T_START[:3, :3])
    assert tilt.max() <= 0.5 + 1e-6


def test_pushing_recipe_descends_then_moves_along_x():
    r = PushingRecipe(count=1)
    pos, quat = pushing_trajectory(np.random.default_rng(1), r, T_START)
    assert pos.shape == (2001, 3)
    pushing = pos[int(r.descend_s * 200) :]
    np.testing.assert_allclose(pushing[:, 2], 0.05, atol=1e-12)
    np.testing.assert_allclose(pushing[:, 1], T_START[1, 3], atol=1e-12)
    distance = pos[-1, 0] - T_START[0, 3]
    assert 1.0 <= distance <= 15.0
    assert np.all(np.diff(pushing[:, 0]) > 0)


def _write(path, **arrays):
    with open(path, "wb") as f:
        np.savez(f, **arrays)
    return path


def test_recorded_file_is_loaded_split_and_anchored(tmp_path):
    t = np.arange(300) / 200.0
    pos = np.stack([0.1 * t, np.zeros_like(t), 0.5 + 0.0 * t], axis=1)
    rotvec = np.stack([np.zeros_like(t), 0.2 * t, np.zeros_like(t)], axis=1)
    path = _write(tmp_path / "umi.npz", ee_pos=pos, ee_axis_angle=rotvec, episode_ends=np.array([100, 300]),
                  frequency_hz=np.array(200.0))  # fmt: skip
    trajs = load_recorded(path)
    assert [p.shape[0] for p, _ in trajs] == [100, 200]
    np.testing.assert_allclose(geo.quat_to_rotvec(trajs[1][1]), rotvec[100:], atol=1e-12)
    p, q = anchor_recorded(*trajs[1], T_START, lead_in_s=0.5)
    assert p.shape[0] == 100 + 200
    np.testing.assert_allclose(p[0], T_START[:3, 3])
    np.testing.assert_allclose(p[100], T_START[:3, 3])  # the recording starts at the start TCP
    np.testing.assert_allclose(p[-1] - p[100], pos[-1] - pos[100])


@pytest.mark.parametrize(
    ("arrays", "message"),
    [
        (dict(ee_pos=np.zeros((10, 3)), ee_axis_angle=np.zeros((10, 3)), frequency_hz=np.array(60.0)), "200 Hz"),
        (dict(ee_pos=np.zeros((10, 4)), ee_axis_angle=np.zeros((10, 3)), frequency_hz=np.array(200.0)), r"\(T, 3\)"),
        (dict(ee_pos=np.zeros((10, 3)), ee_axis_angle=np.zeros((9, 3)), frequency_hz=np.array(200.0)), "differ"),
        (dict(ee_pos=np.zeros((10, 3)), ee_axis_angle=np.zeros((10, 3))), "frequency_hz"),
        (
            dict(
                ee_pos=np.zeros((10, 3)),
                ee_axis_angle=np.zeros((10, 3)),
                frequency_hz=np.array(200.0),
                episode_ends=np.array([4, 9]),
            ),
            "episode_ends",
        ),  # fmt: skip
    ],
)
def test_malformed_recorded_files_are_refused(tmp_path, arrays, message):
    with pytest.raises(TrajectoryError, match=message):
        load_recorded(_write(tmp_path / "bad.npz", **arrays))


def test_pickled_trajectories_are_refused(tmp_path):
    path = tmp_path / "trajs.pkl"
    path.write_bytes(pickle.dumps([{"ee_pos": np.zeros((5, 3)), "ee_axis_angle": np.zeros((5, 3))}]))
    with pytest.raises(TrajectoryError, match="not a readable .npz"):
        load_recorded(path)
    obj = _write(tmp_path / "obj.npz", ee_pos=np.array([{"a": 1}], dtype=object), ee_axis_angle=np.zeros((1, 3)),
                 frequency_hz=np.array(200.0))  # fmt: skip
    with pytest.raises(TrajectoryError, match="pickles are refused"):
        load_recorded(obj)


def test_bank_pads_with_the_last_pose_and_samples_on_the_5ms_grid():
    a = (np.array([[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]), np.tile([1.0, 0, 0, 0], (3, 1)))
    b = (np.array([[0.0, 0, 0], [0.0, 1.0, 0]]), np.tile([1.0, 0, 0, 0], (2, 1)))
    bank = TrajectoryBank.from_list([a, b], ["random", "umi"])
    T = bank.sample(np.array([0, 1]), np.array([[0.0, 0.005, 0.0102], [0.0, 0.005, 0.5]]))
    np.testing.assert_allclose(T[0, :, 0, 3], [0.0, 1.0, 2.0])
    np.testing.assert_allclose(T[1, :, 1, 3], [0.0, 1.0, 1.0])  # held after the end


def test_empty_bank_is_refused_with_the_fix():
    with pytest.raises(TrajectoryError, match="enable at least one source"):
        build_bank(TrajectoryConfig(random=RandomRecipe(count=0)), T_START, T_FLOOR)


def test_bank_mixes_sources_reproducibly(tmp_path):
    rec = save_recorded(tmp_path / "rec.npz", [(np.zeros((50, 3)), np.zeros((50, 3)))] * 2)
    cfg = TrajectoryConfig(random=RandomRecipe(count=2, duration_s=2.0), pushing=PushingRecipe(count=1, duration_s=3.0),
                           umi={"path": rec, "lead_in_s": 0.0})  # fmt: skip
    a, b = build_bank(cfg, T_START, T_FLOOR), build_bank(cfg, T_START, T_FLOOR)
    assert a.sources.tolist() == ["random", "random", "pushing", "umi", "umi"]
    assert a.lengths.tolist() == [401, 401, 601, 50, 50]
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_allclose(a.positions[3, :50], np.repeat(T_START[None, :3, 3], 50, 0), atol=1e-6)


def test_placed_recordings_keep_where_the_task_has_them_relative_to_the_robot(tmp_path):
    """A file with the task's ``T_task_stance``: every pose is moved by
    ``T_world_stance @ inv(T_task_stance)``, so poses relative to the robot (and heights above
    the floor) are the task's; the lead-in blends from the start TCP to the first recorded pose."""
    rng = np.random.default_rng(3)
    pos = rng.uniform(-0.5, 0.5, size=(120, 3)) + [0.0, 0.0, 0.6]
    rotvec = rng.normal(size=(120, 3)) * 0.5
    T_task_stance = geo.make_transform(geo.yaw_rotation(0.7), np.array([-0.4, 0.2, -0.7]))
    T_world_stance = geo.make_transform(geo.yaw_rotation(-0.2), np.array([1.0, 0.5, 0.0]))
    path = save_recorded(tmp_path / "placed.npz", [(pos, rotvec)], T_task_stance)
    np.testing.assert_allclose(recorded_stance(path), T_task_stance)
    ((p_rec, q_rec),) = load_recorded(path)
    p, q = anchor_recorded(p_rec, q_rec, T_START, 0.25, T_task_stance=T_task_stance, T_world_stance=T_world_stance)
    lead = 50  # 0.25 s at 200 Hz
    np.testing.assert_allclose(p[0], T_START[:3, 3])
    T_stance_rec = geo.relative_transform(T_task_stance, geo.pose_to_transform(p_rec, q_rec))
    T_stance_placed = geo.relative_transform(T_world_stance, geo.pose_to_transform(p[lead:], q[lead:]))
    np.testing.assert_allclose(T_stance_placed, T_stance_rec, atol=1e-9)
    with pytest.raises(ValueError, match="both"):
        anchor_recorded(p_rec, q_rec, T_START, 0.0, T_task_stance=T_task_stance)


def test_a_file_without_a_stance_has_none_and_a_bad_stance_is_refused(tmp_path):
    plain = save_recorded(tmp_path / "plain.npz", [(np.zeros((5, 3)), np.zeros((5, 3)))])
    assert recorded_stance(plain) is None
    tilted = save_recorded(tmp_path / "tilted.npz", [(np.zeros((5, 3)), np.zeros((5, 3)))],
                           geo.make_transform(geo.rotvec_to_matrix([0.3, 0.0, 0.0])))  # fmt: skip
    with pytest.raises(TrajectoryError, match="level"):
        recorded_stance(tilted)
    wrong = _write(tmp_path / "wrong.npz", ee_pos=np.zeros((5, 3)), ee_axis_angle=np.zeros((5, 3)),
                   frequency_hz=np.array(200.0), T_task_stance=np.eye(3))  # fmt: skip
    with pytest.raises(TrajectoryError, match=r"\(4, 4\)"):
        recorded_stance(wrong)


def test_a_placed_umi_source_enters_the_bank_placed(tmp_path):
    T_task_stance = geo.make_transform(np.eye(3), np.array([-0.5, 0.0, -0.2]))  # task frame on a table top
    pos = np.tile([0.0, 0.0, 0.5], (40, 1))
    rec = save_recorded(tmp_path / "rec.npz", [(pos, np.zeros((40, 3)))], T_task_stance)
    cfg = TrajectoryConfig(random=RandomRecipe(count=0), pushing=PushingRecipe(count=0),
                           umi={"path": rec, "lead_in_s": 0.0})  # fmt: skip
    bank = build_bank(cfg, T_START, T_FLOOR)
    np.testing.assert_allclose(bank.positions[0, :40], np.tile([0.5, 0.0, 0.7], (40, 1)), atol=1e-6)


def test_several_umi_files_enter_the_bank_each_placed_by_its_own_stance(tmp_path):
    pos = np.tile([0.0, 0.0, 0.5], (40, 1))
    table = save_recorded(tmp_path / "table.npz", [(pos, np.zeros((40, 3)))],
                          geo.make_transform(np.eye(3), np.array([-0.5, 0.0, -0.2])))  # fmt: skip
    floor = save_recorded(tmp_path / "floor.npz", [(pos, np.zeros((40, 3)))] * 2,
                          geo.make_transform(np.eye(3), np.array([-0.3, 0.1, 0.0])))  # fmt: skip
    cfg = TrajectoryConfig(random=RandomRecipe(count=0), pushing=PushingRecipe(count=0),
                           umi={"path": [table, floor], "lead_in_s": 0.0})  # fmt: skip
    assert cfg.umi.files == [table, floor]
    bank = build_bank(cfg, T_START, T_FLOOR)
    assert bank.sources.tolist() == ["umi"] * 3
    np.testing.assert_allclose(bank.positions[0, :40], np.tile([0.5, 0.0, 0.7], (40, 1)), atol=1e-6)
    np.testing.assert_allclose(bank.positions[1, :40], np.tile([0.3, -0.1, 0.5], (40, 1)), atol=1e-6)
    np.testing.assert_array_equal(bank.positions[1], bank.positions[2])
    single = TrajectoryConfig(random=RandomRecipe(count=0), pushing=PushingRecipe(count=0), umi={"path": table})
    assert single.umi.files == [table]
