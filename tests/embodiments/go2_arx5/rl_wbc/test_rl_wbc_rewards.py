"""Reward terms on hand-set states, the clipped total, and the sigma curriculum."""

from __future__ import annotations

import numpy as np
import pytest

from embodiments.go2_arx5.rl_wbc.training import rewards as rw
from embodiments.go2_arx5.rl_wbc.training.config import CurriculumConfig, RewardConfig, RewardWeights
from embodiments.go2_arx5.rl_wbc.training.curriculum import SigmaCurriculum, select_sigma

N = 3


def state(**overrides) -> rw.StepState:
    """A robot standing perfectly: every penalty zero, the TCP on its target."""
    feet = np.array([[0.2, 0.14], [0.2, -0.14], [-0.2, 0.14], [-0.2, -0.14]])
    base = dict(
        pos_err=np.zeros(N), orn_err=np.zeros(N), sigma_p=2.0, sigma_o=8.0, action=np.zeros((N, 18)),
        last_action=np.zeros((N, 18)), qd=np.zeros((N, 18)), last_qd=np.zeros((N, 18)), dt=0.02, q=np.zeros((N, 18)),
        soft_lower=np.full(18, -1.0), soft_upper=np.full(18, 1.0), tau_sq=np.zeros((N, 18)), collisions=np.zeros(N),
        foot_forces=np.full((N, 4), 46.0), robot_weight=184.0, feet_xy=np.repeat(feet[None], N, 0),
        hips_xy=np.repeat(feet[None], N, 0), arm_yaw_roll=np.zeros((N, 2)), base_height=np.full(N, 0.35),
        height_target=0.35, gravity_base=np.repeat([[0.0, 0.0, -1.0]], N, 0),
    )  # fmt: skip
    base.update(overrides)
    return rw.StepState(**base)


def test_every_weight_has_a_term():
    assert set(rw.TERMS) == set(RewardWeights.model_fields)


def test_pose_reward_is_4_at_zero_error_and_the_total_is_scaled():
    cfg = RewardConfig()
    total, parts = rw.total_reward(cfg, state())
    np.testing.assert_allclose(parts["pose"], 4.0 * 0.02)
    for name, value in parts.items():
        if name != "pose":
            np.testing.assert_allclose(value, 0.0, atol=1e-15, err_msg=name)
    np.testing.assert_allclose(total, 4.0 * 0.02)


def test_pose_reward_formula():
    s = state(pos_err=np.array([0.1, 0.0, 0.2]), orn_err=np.array([0.0, 0.5, 0.3]), sigma_p=0.05, sigma_o=1.0)
    expected = np.exp(-np.array([0.01, 0.0, 0.04]) / 0.05) * np.exp(-np.array([0.0, 0.5, 0.3]) / 1.0)
    np.testing.assert_allclose(rw.pose(s), expected)


def test_total_is_clipped_at_zero():
    s = state(pos_err=np.full(N, 3.0), sigma_p=0.005, collisions=np.array([0.0, 5.0, 50.0]))
    total, parts = rw.total_reward(RewardConfig(), s)
    assert np.all(total >= 0.0)
    assert total[2] == 0.0 and parts["collision"][2] == pytest.approx(-50 * 0.02)
    unclipped, _ = rw.total_reward(RewardConfig(clip_at_zero=False), s)
    assert unclipped[2] < 0.0


def test_penalties_on_hand_set_states():
    s = state(
        action=np.full((N, 18), 0.5), qd=np.full((N, 18), 0.2), q=np.full((N, 18), 1.1),
        tau_sq=np.full((N, 18), 4.0), collisions=np.full(N, 2.0),
        foot_forces=np.tile([92.0, 92.0, 0.0, 0.0], (N, 1)), arm_yaw_roll=np.full((N, 2), 0.3),
        base_height=np.full(N, 0.30), gravity_base=np.repeat([[0.6, 0.0, -0.8]], N, 0),
    )  # fmt: skip
    s.feet_xy = s.feet_xy + np.array([0.03, 0.04])
    np.testing.assert_allclose(rw.action_rate(s), 18 * 0.25)
    np.testing.assert_allclose(rw.joint_acc(s), 18 * (0.2 / 0.02) ** 2)
    np.testing.assert_allclose(rw.joint_limit(s), 18 * 0.1)
    np.testing.assert_allclose(rw.torque(s), 72.0)
    np.testing.assert_allclose(rw.collision(s), 2.0)
    np.testing.assert_allclose(rw.foot_load_std(s), 0.25)  # forces / weight = (0.5, 0.5, 0, 0)
    np.testing.assert_allclose(rw.feet_under_hips(s), 4 * 0.05)
    np.testing.assert_allclose(rw.arm_alignment(s), 0.18)
    np.testing.assert_allclose(rw.base_height(s), 0.0025)
    np.testing.assert_allclose(rw.base_tilt(s), 0.36)


def test_a_zero_weight_switches_a_term_off():
    cfg = RewardConfig(weights=RewardWeights(collision=0.0))
    _, parts = rw.total_reward(cfg, state(collisions=np.ones(N)))
    assert "collision" not in parts


def test_soft_limits_are_the_central_90_percent():
    lo, hi = rw.soft_limits(np.array([-1.0, 0.0]), np.array([1.0, 2.0]), 0.9)
    np.testing.assert_allclose(lo, [-0.9, 0.1])
    np.testing.assert_allclose(hi, [0.9, 1.9])


def test_select_sigma_uses_the_last_threshold_above_the_error():
    c = CurriculumConfig()
    assert select_sigma(150.0, c.pos_sigmas_m2, c.pos_thresholds_m) == 2.0
    assert select_sigma(0.9, c.pos_sigmas_m2, c.pos_thresholds_m) == 1.0
    assert select_sigma(0.3, c.pos_sigmas_m2, c.pos_thresholds_m) == 0.05
    assert select_sigma(0.05, c.pos_sigmas_m2, c.pos_thresholds_m) == 0.005
    assert select_sigma(0.7, c.orn_sigmas_rad, c.orn_thresholds_rad) == 2.0
    assert select_sigma(0.1, c.orn_sigmas_rad, c.orn_thresholds_rad) == 0.5


def test_curriculum_steps_sigma_down_as_the_ema_error_crosses_thresholds():
    cur = SigmaCurriculum(CurriculumConfig(ema_rate=0.1))
    assert (cur.sigma_p, cur.sigma_o) == (2.0, 8.0)  # starts broad (EMA 1 m, 1 rad)
    sigmas = []
    for _ in range(200):
        cur.update(np.full(4, 0.05), np.full(4, 0.1))
        sigmas.append(cur.sigma_p)
    assert sigmas == sorted(sigmas, reverse=True)  # never up while the error falls
    assert set(sigmas) == {1.0, 0.5, 0.1, 0.05, 0.01, 0.005}  # passes through every step
    assert cur.sigma_p == 0.005 and cur.sigma_o == 0.5
    assert cur.pos_ema == pytest.approx(0.05, rel=1e-6)
    cur.load_state_dict({"pos_ema": 0.45, "orn_ema": 0.7})
    assert (cur.sigma_p, cur.sigma_o) == (0.1, 2.0)


def test_disabled_curriculum_keeps_the_first_sigmas():
    cur = SigmaCurriculum(CurriculumConfig(enabled=False))
    cur.update(np.zeros(2), np.zeros(2))
    assert (cur.sigma_p, cur.sigma_o) == (2.0, 8.0)
