"""The actor observation: layout, scales, rot6d rows, -1 before odometry; one implementation for env and controller."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from core import geometry as geo
from core.errors import CheckpointError
from embodiments.go2_arx5.rl_wbc.observation import ObservationLayout, actor_observation, target_block
from embodiments.go2_arx5.rl_wbc.training.config import TrainingConfig
from embodiments.go2_arx5.rl_wbc.training.env import WbcEnv

vec = st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3).map(np.array)
poses = st.tuples(vec, vec).map(lambda pr: geo.make_transform(geo.rotvec_to_matrix(pr[1] * 3.0), pr[0]))


def test_default_layout_has_the_facts_sizes_in_order():
    layout = ObservationLayout()
    assert layout.preview_times == (0.02, 0.04, 0.06, 1.0)
    assert layout.terms() == (("joint_pos", 18), ("joint_vel", 18), ("gravity", 3), ("ang_vel", 3),
                              ("targets", 36), ("last_action", 18))  # fmt: skip
    assert layout.size == 96
    s = layout.slices()
    assert (s["targets"].start, s["targets"].stop, s["last_action"].stop) == (42, 78, 96)


def test_observation_matches_a_hand_computation():
    layout = ObservationLayout(preview_times=(0.02, 1.0))
    rng = np.random.default_rng(3)
    q, qd, q0, act = rng.normal(size=(4, 18))
    g, w = np.array([0.1, -0.2, -0.97]), np.array([0.3, -0.4, 0.5])
    T_tcp = geo.make_transform(geo.rotvec_to_matrix([0.1, 0.2, 0.3]), np.array([1.0, 2.0, 0.5]))
    # target 1: 5 cm along the TCP's own x axis, same rotation; target 2: turned 90 deg about the TCP z
    Rz90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    T1 = T_tcp @ geo.make_transform(np.eye(3), np.array([0.05, 0.0, 0.0]))
    T2 = T_tcp @ geo.make_transform(Rz90, np.zeros(3))
    obs = actor_observation(layout, q=q[None], qd=qd[None], q_default=q0, gravity_base=g[None], angvel_base=w[None],
                            T_task_tcp=T_tcp[None], T_task_targets=np.stack([T1, T2])[None],
                            targets_valid=np.array([True]), last_action=act[None])[0]  # fmt: skip
    expected = np.concatenate([
        q - q0, 0.05 * qd, g, 0.25 * w,
        [0.5, 0.0, 0.0], 1.5 * np.array([1.0, 0.0, 0.0, 0.0, 1.0, 0.0]),  # pos x10, rot6d of identity x1.5
        [0.0, 0.0, 0.0], 1.5 * np.array([0.0, -1.0, 0.0, 1.0, 0.0, 0.0]),  # first two ROWS of Rz90
        act,
    ])  # fmt: skip
    np.testing.assert_allclose(obs, expected, atol=1e-12)


@given(T_tcp=poses, T_target=poses)
def test_targets_are_inv_tcp_times_target_with_rot6d_rows(T_tcp, T_target):
    layout = ObservationLayout(preview_times=(0.0,))
    block = target_block(layout, T_tcp[None], T_target[None, None], np.array([True]))[0]
    rel = np.linalg.inv(T_tcp) @ T_target
    np.testing.assert_allclose(block[:3], 10.0 * rel[:3, 3], atol=1e-9)
    np.testing.assert_allclose(block[3:], 1.5 * np.concatenate([rel[0, :3], rel[1, :3]]), atol=1e-9)
    # decoding the rows gives back the relative rotation (columns would give its transpose)
    np.testing.assert_allclose(geo.rot6d_to_matrix(block[3:] / 1.5), rel[:3, :3], atol=1e-9)


def test_targets_are_minus_one_until_odometry_arrives():
    layout = ObservationLayout()
    T = np.repeat(np.eye(4)[None], 2, 0)
    targets = np.repeat(np.repeat(np.eye(4)[None, None], 4, 1), 2, 0)
    block = target_block(layout, T, targets, np.array([False, True]))
    assert np.all(block[0] == -1.0)
    assert not np.any(block[1] == -1.0)


def test_layout_mismatch_names_the_differing_fields():
    with pytest.raises(CheckpointError, match="preview_times"):
        ObservationLayout().check_matches(ObservationLayout(preview_times=(0.0, 1.0)), "policy.npz")
    ObservationLayout().check_matches(ObservationLayout(), "policy.npz")  # equal layouts pass


def test_layout_rejects_decreasing_preview_times():
    with pytest.raises(ValueError, match="non-decreasing"):
        ObservationLayout(preview_times=(0.04, 0.02))


def _env(**randomization) -> WbcEnv:
    cfg = TrainingConfig.model_validate({
        "env": {"num_envs": 2, "num_threads": 1},
        "randomization": {"pose_jump": {"enabled": False}, **randomization},
        "trajectories": {"random": {"count": 3, "duration_s": 3.0}},
    })  # fmt: skip
    return WbcEnv(cfg, seed=1)


def test_env_observation_is_the_shared_function_of_the_robot_state():
    """Rebuild the env's actor observation from its state as the deployed controller would."""
    env = _env(pose_latency_s={"enabled": False})
    rng = np.random.default_rng(0)
    for _ in range(15):
        obs, *_ = env.step(torch.as_tensor(rng.normal(size=(2, 18)) * 0.3, dtype=torch.float32))
    r = env.robots
    T_wb, T_wt = r.T_world_base(), r.T_world_tcp()
    times = env.ep_steps[:, None] * env.dt + env.preview_times[None]
    targets = env.bank.sample(env.traj_ids, times)
    gravity = np.einsum("nji,j->ni", T_wb[:, :3, :3], [0.0, 0.0, -1.0])
    expected = actor_observation(
        env.layout, q=r.q, qd=r.qd, q_default=env.q_default, gravity_base=gravity, angvel_base=r.angvel_base(),
        T_task_tcp=T_wt, T_task_targets=targets, targets_valid=np.ones(2, bool), last_action=env.last_action,
    )  # fmt: skip
    np.testing.assert_allclose(obs["actor"].numpy(), expected, atol=1e-5)


def test_env_targets_are_minus_one_while_the_pose_latency_has_not_elapsed():
    env = _env(pose_latency_s={"low": 0.06, "high": 0.06})  # 3 policy steps
    block = env.layout.slices()["targets"]
    seen = [bool(np.all(env.get_observations()["actor"][:, block].numpy() == -1.0))]
    for _ in range(4):
        obs, *_ = env.step(torch.zeros(2, 18))
        seen.append(bool(np.all(obs["actor"][:, block].numpy() == -1.0)))
    assert seen == [True, True, True, False, False]


def test_no_preview_switch_keeps_only_the_first_preview_time():
    cfg = TrainingConfig.model_validate({"env": {"preview": False}})
    assert cfg.env.actor_layout().preview_times == (0.02,)
    assert cfg.env.actor_layout().size == 96 - 27
