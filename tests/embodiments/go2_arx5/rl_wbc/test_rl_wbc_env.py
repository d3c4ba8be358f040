"""The training environment: VecEnv API, stepping, termination, time-outs, targets, motor delay."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest
import torch
from rsl_rl.env import VecEnv
from tensordict import TensorDict

from core import geometry as geo
from core.errors import ConfigError
from core.values import JointCommand
from embodiments.go2_arx5.embodiment import Go2Arx5
from embodiments.go2_arx5.rl_wbc.training.config import TrainingConfig, parse_training_config
from embodiments.go2_arx5.rl_wbc.training.env import WbcEnv
from embodiments.go2_arx5.rl_wbc.training.physics import BatchedRobots
from embodiments.go2_arx5.rl_wbc.training.scene import build_training_model

QUIET = {name: {"enabled": False} for name in ("push", "pose_jump", "pose_latency_s", "control_jitter", "init_pose")}


def make_env(n: int = 4, env: dict | None = None, randomization: dict | None = None, **sections) -> WbcEnv:
    raw = {"env": {"num_envs": n, "num_threads": 1, **(env or {})}, "randomization": randomization or {},
           "trajectories": {"random": {"count": 4, "duration_s": 3.0}}, **sections}  # fmt: skip
    return WbcEnv(TrainingConfig.model_validate(raw), seed=0)


def test_env_implements_the_vecenv_api_and_steps_without_nan():
    env = make_env(4)
    assert isinstance(env, VecEnv)
    assert (env.num_envs, env.num_actions, env.max_episode_length) == (4, 18, 350)
    assert env.episode_length_buf.shape == (4,) and env.device == torch.device("cpu")
    obs = env.get_observations()
    assert isinstance(obs, TensorDict) and set(obs.keys()) == {"actor", "critic"}
    assert obs["actor"].shape == (4, 96) and obs["critic"].shape == (4, 96 + 17)
    rng = np.random.default_rng(0)
    for _ in range(10):
        obs, rew, dones, extras = env.step(torch.as_tensor(rng.normal(size=(4, 18)), dtype=torch.float32))
        for t in (obs["actor"], obs["critic"], rew):
            assert torch.all(torch.isfinite(t))
        assert rew.shape == (4,) and dones.shape == (4,) and extras["time_outs"].shape == (4,)
        assert torch.all(rew >= 0.0)
    assert torch.all(env.episode_length_buf == 10)


def test_time_out_resets_the_robot_and_is_reported():
    env = make_env(2, env={"episode_length_s": 0.1}, randomization=QUIET)
    for _ in range(5):
        obs, rew, dones, extras = env.step(torch.zeros(2, 18))
    assert dones.tolist() == [1, 1] and extras["time_outs"].tolist() == [True, True]
    assert env.episode_length_buf.tolist() == [0, 0] and env.ep_steps.tolist() == [0, 0]
    assert extras["log"]["Episode/survived"] == 1.0


def test_forbidden_contact_terminates_without_time_out():
    env = make_env(2, randomization=QUIET)
    # robot 0 lies on its side: base, hips and thighs touch the floor
    T = env.T_base_nominal.copy()
    T[:3, :3] = geo.rotvec_to_matrix([np.pi / 2, 0.0, 0.0])
    T[2, 3] = 0.12
    env.robots.reset(np.array([0]), env.q_default[None], T[None])
    _, _, dones, extras = env.step(torch.zeros(2, 18))
    assert dones.tolist() == [1, 0]
    assert extras["time_outs"].tolist() == [False, False]
    assert extras["log"]["Episode/survived"] == 0.0


def test_unknown_body_names_are_refused_before_training():
    with pytest.raises(ConfigError, match="unknown body 'head'"):
        make_env(1, termination={"bodies": ["base", "head"]})


def test_unknown_config_term_is_refused_with_the_valid_names():
    with pytest.raises(ConfigError, match=r"randomization\.frictoin.*valid: friction"):
        parse_training_config({"randomization": {"frictoin": {"low": 0.2, "high": 1.0}}})
    with pytest.raises(ConfigError, match=r"rewards\.weights\.pose_reward.*valid: pose, action_rate"):
        parse_training_config({"rewards": {"weights": {"pose_reward": 4.0}}})


def test_task_frame_targets_stay_put_and_body_frame_targets_ride_with_the_base():
    task = make_env(1, randomization=QUIET)
    body = make_env(1, env={"target_frame": "body"}, randomization=QUIET)
    for env in (task, body):
        env.traj_ids[:] = 0
    T_moved = task.T_base_nominal.copy()
    T_moved[:2, 3] += [0.3, -0.2]
    offsets = np.zeros((1, 1))
    np.testing.assert_allclose(task._targets(offsets, T_moved[None]), task._targets(offsets, task.T_base_nominal[None]))
    moved = body._targets(offsets, T_moved[None])[0, 0]
    still = body._targets(offsets, body.T_base_nominal[None])[0, 0]
    np.testing.assert_allclose(moved[:3, 3] - still[:3, 3], [0.3, -0.2, 0.0], atol=1e-12)
    np.testing.assert_allclose(still, task._targets(offsets, task.T_base_nominal[None])[0, 0], atol=1e-12)


def test_batched_pd_with_motor_delay_matches_the_embodiments_actuator():
    """1 robot, no randomisation: the batched PD loop reproduces Go2Arx5Actuator (20 ms delay) exactly."""
    emb = Go2Arx5()
    robots = BatchedRobots(emb, 1, num_threads=1)
    model, _ = build_training_model(emb)
    data = mujoco.MjData(model)
    act = emb.make_actuator(model, data)
    q0 = emb.default_joint_positions()
    T0 = emb.standing_base_transform()
    robots.reset(np.array([0]), q0[None], T0[None])
    act.set_base_pose(T0)
    act.set_joint_positions(q0, robots.gripper_width)
    act.reset(q0, robots.gripper_width)
    data.ctrl[model.actuator("gripper").id] = robots.gripper_width
    rng = np.random.default_rng(2)
    for _ in range(6):
        target = q0 + 0.2 * rng.normal(size=18)
        robots.push_targets(target[None], 4)
        act.set_command(JointCommand(data.time, target, np.zeros(18), np.zeros(18), robots.gripper_width))
        robots.step()
        for _ in range(4):
            act.apply()
            mujoco.mj_step(model, data)
    np.testing.assert_allclose(robots.qpos[0], data.qpos, atol=1e-9)


def test_a_target_takes_effect_after_the_motor_delay():
    robots = BatchedRobots(Go2Arx5(), 1, num_threads=1)
    q0 = robots.q_default
    robots.reset(np.array([0]), q0[None], Go2Arx5().standing_base_transform()[None])
    robots.push_targets((q0 + 0.3)[None], 4)
    robots.step()  # the previous (hold) target is in force for the whole period
    q_after_hold = robots.q[0].copy()
    robots.push_targets((q0 + 0.3)[None], 4)
    robots.step()
    assert np.abs(q_after_hold - q0).max() < 0.05  # barely moved: still holding q0
    assert np.mean(robots.q[0] - q_after_hold) > 0.02  # now pulled towards q0 + 0.3


def test_optional_fall_termination_on_base_height_and_tilt():
    low = make_env(2, randomization=QUIET, termination={"min_base_height_m": 0.33})
    T = low.T_base_nominal.copy()  # base at about 0.32 m: under the limit from the first step
    T[2, 3] = 0.6
    low.robots.reset(np.array([1]), low.q_default[None], T[None])  # robot 1 starts in the air, above it
    _, _, dones, extras = low.step(torch.zeros(2, 18))
    assert dones.tolist() == [1, 0] and extras["time_outs"].tolist() == [False, False]
    tilt = make_env(1, randomization=QUIET, termination={"max_base_tilt_rad": 0.2})
    T = tilt.T_base_nominal.copy()
    T[:3, :3] = geo.rotvec_to_matrix([0.3, 0.0, 0.0])
    T[2, 3] = 0.45
    tilt.robots.reset(np.array([0]), tilt.q_default[None], T[None])
    assert tilt.step(torch.zeros(1, 18))[2].tolist() == [1]
    assert make_env(1, randomization=QUIET).step(torch.zeros(1, 18))[2].tolist() == [0]
