"""Noise injection for demonstration collection: a seeded, smooth offset of the expert's commands."""

from __future__ import annotations

import numpy as np
import pytest

from core import geometry as geo
from core.errors import ConfigError
from core.interfaces.policy import TrajectoryPolicy
from core.trajectory import Trajectory
from core.values import Observation
from policies.umi_diffusion.perturb import OrnsteinUhlenbeck, PerturbedPolicy


def test_ou_offsets_start_at_zero_have_the_set_spread_and_are_smooth():
    ou = OrnsteinUhlenbeck(3, std=0.01, time_constant_s=0.5, seed=0)
    t = np.arange(0.0, 400.0, 0.05)
    x = ou(t)
    np.testing.assert_array_equal(x[0], np.zeros(3))
    assert np.std(x[200:], axis=0) == pytest.approx([0.01] * 3, rel=0.15)
    lag = int(0.5 / 0.05)  # one correlation time: autocorrelation e^-1
    corr = np.mean([np.corrcoef(x[200:-lag, d], x[200 + lag :, d])[0, 1] for d in range(3)])
    assert corr == pytest.approx(np.exp(-1.0), abs=0.08)
    np.testing.assert_array_equal(OrnsteinUhlenbeck(3, 0.01, 0.5, seed=0)(t), x)  # seeded
    np.testing.assert_array_equal(ou(t[:10]), x[:10])  # sampling again gives the same offsets
    with pytest.raises(ConfigError, match="time constant"):
        OrnsteinUhlenbeck(3, 0.01, 0.0, seed=0)


class _Straight(TrajectoryPolicy):
    def predict(self, obs):
        times = obs.t + np.arange(5) * 0.1
        return Trajectory(times, np.tile([0.3, 0.0, 0.2], (5, 1)), np.tile([1.0, 0, 0, 0], (5, 1)), np.full(5, 0.08))


def test_perturbed_policy_moves_the_experts_trajectory_by_the_seeded_offset():
    policy = PerturbedPolicy(_Straight(), std_m=0.01, std_rad=0.05, time_constant_s=0.5)
    policy.reset(7)
    obs = Observation(2.0, np.eye(4), 0.08, {})
    traj = policy.predict(obs)
    clean = _Straight().predict(obs)
    np.testing.assert_allclose(traj.positions - clean.positions, policy.position_noise(clean.times))
    angles = geo.quat_angle(traj.quats, clean.quats)
    np.testing.assert_allclose(angles, np.linalg.norm(policy.rotation_noise(clean.times), axis=-1), atol=1e-9)
    np.testing.assert_array_equal(traj.gripper, clean.gripper)
    assert 0.0 < np.abs(traj.positions - clean.positions).max() < 0.05
    policy.reset(7)
    np.testing.assert_array_equal(policy.predict(obs).positions, traj.positions)
    policy.reset(8)
    assert not np.allclose(policy.predict(obs).positions, traj.positions)
