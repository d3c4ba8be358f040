"""Several diffusion samples per prediction (``consensus_samples``) and the one that runs: their
medoid, or the one that continues the previous plan (``sample_selection``)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from pydantic import ValidationError

from core import geometry as geo
from core.errors import ConfigError
from core.trajectory import Trajectory
from policies.umi_diffusion.action import decode_actions
from policies.umi_diffusion.config import UmiDiffusionOptions
from policies.umi_diffusion.consensus import ROTATION_SCALE_M, coherent_index, medoid_index
from policies.umi_diffusion.loader import load_model
from policies.umi_diffusion.policy import UmiDiffusionPolicy
from tests.policies.umi_diffusion.test_umi_policy import _observations

chunks_strategy = st.integers(1, 7).flatmap(
    lambda k: arrays(np.float64, (k, 3, 2), elements=st.floats(-10, 10, allow_nan=False, width=32))
)


@settings(max_examples=60, deadline=None)
@given(chunks_strategy)
def test_the_medoid_has_the_smallest_summed_distance(chunks):
    x = torch.from_numpy(chunks)
    i = medoid_index(x)
    flat = chunks.reshape(len(chunks), -1)
    sums = np.linalg.norm(flat[:, None] - flat[None], axis=-1).sum(1)
    assert sums[i] <= sums.min() + 1e-9 * max(1.0, sums.min())


@settings(max_examples=40, deadline=None)
@given(chunks_strategy, st.randoms(use_true_random=False))
def test_the_medoid_does_not_depend_on_the_order_of_the_samples(chunks, rnd):
    order = list(range(len(chunks)))
    rnd.shuffle(order)
    flat = chunks.reshape(len(chunks), -1)
    sums = np.linalg.norm(flat[:, None] - flat[None], axis=-1).sum(1)
    if np.sum(np.isclose(sums, sums.min(), rtol=1e-9, atol=1e-9)) > 1:
        return  # a tie: either is a medoid
    picked = chunks[medoid_index(torch.from_numpy(chunks))]
    np.testing.assert_array_equal(chunks[order][medoid_index(torch.from_numpy(chunks[order]))], picked)


def test_the_medoid_lies_in_the_larger_mode_and_not_between_modes():
    rng = np.random.default_rng(0)
    down = np.array([0.0, 0.0, -1.0]) + 0.05 * rng.standard_normal((5, 4, 3))  # five samples go down
    up = np.array([0.0, 0.0, 1.0]) + 0.05 * rng.standard_normal((3, 4, 3))  # three go up
    chunks = torch.from_numpy(np.concatenate([up, down]))
    assert medoid_index(chunks) >= 3, "a chunk of the larger mode"
    assert chunks.mean(0)[..., 2].abs().max() < 0.5, "(their mean would stand still between the two)"
    with pytest.raises(ValueError, match=r"\(K >= 1, horizon, action_dim\)"):
        medoid_index(torch.zeros(0, 4, 3))


def test_several_samples_per_observation_encode_it_once_and_equal_repeating_it(tiny_ckpt):
    model, spec = load_model(tiny_ckpt)
    gen = torch.Generator().manual_seed(2)
    obs = {k.name: torch.rand(2, k.horizon, *k.shape, generator=gen) for k in spec.obs}
    start = torch.randn(6, spec.action_horizon, spec.action_dim, generator=gen)
    calls = []
    encode = model.encode
    model.encode = lambda o, *a, **kw: calls.append(next(iter(o.values())).shape[0]) or encode(o, *a, **kw)
    three_each = model.predict_action(obs, initial_sample=start, samples_per_observation=3)
    repeated = model.predict_action({k: v.repeat_interleave(3, 0) for k, v in obs.items()}, initial_sample=start)
    assert calls == [2, 6], "the observations are encoded once, not once per sample"
    torch.testing.assert_close(three_each, repeated, rtol=1e-5, atol=1e-6)
    drawn = model.predict_action(obs, torch.Generator().manual_seed(0), samples_per_observation=3)
    assert drawn.shape == (6, spec.action_horizon, spec.action_dim)
    assert not torch.allclose(drawn[0], drawn[1]), "each sample starts from its own noise"
    with pytest.raises(ConfigError, match="samples_per_observation must be >= 1"):
        model.predict_action(obs, samples_per_observation=0)


def test_the_policy_runs_the_medoid_of_its_samples(tiny_ckpt):
    policy = UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=tiny_ckpt, augmentation="deterministic",
                                                    consensus_samples=5))  # fmt: skip
    drawn = []
    predict = policy.model.predict_action
    policy.model.predict_action = lambda *a, **kw: drawn.append(predict(*a, **kw)) or drawn[-1]
    policy.reset(0)
    obs = _observations(2)
    for o in obs[:-1]:
        policy.predict(o)
    anchor = policy.anchor_pose(obs[-1])
    plan = policy.predict(obs[-1])
    samples = drawn[-1]
    assert samples.shape[0] == 5
    i = medoid_index(policy.model.normalizer.field("action").normalize(samples))
    want = decode_actions(samples[i].double().numpy(), anchor, obs[-1].t, policy.action_dt, 0.0, 0.0, policy.open_width)
    np.testing.assert_array_equal(plan.positions, want.positions)
    others = [decode_actions(samples[j].double().numpy(), anchor, obs[-1].t, policy.action_dt, 0.0, 0.0,
                             policy.open_width).positions for j in range(5) if j != i]  # fmt: skip
    assert all(not np.allclose(plan.positions, p) for p in others)


def test_consensus_needs_fresh_noise_and_a_positive_count(tiny_ckpt):
    with pytest.raises(ValidationError, match="needs initial_noise = 'fresh'"):
        UmiDiffusionOptions(checkpoint=tiny_ckpt, consensus_samples=4, initial_noise="episode")
    with pytest.raises(ValidationError, match="greater than or equal to 1"):
        UmiDiffusionOptions(checkpoint=tiny_ckpt, consensus_samples=0)
    assert UmiDiffusionOptions(checkpoint=tiny_ckpt, initial_noise="zero").consensus_samples == 1


def _line(t0, start, velocity, yaw_rate=0.0, n=16, dt=0.05):
    """A straight task-frame trajectory from ``start`` [m] at ``velocity`` [m/s], turning at
    ``yaw_rate`` [rad/s] about z, ``n`` waypoints ``dt`` [s] apart from ``t0``."""
    times = t0 + dt * np.arange(n)
    s = (times - t0)[:, None]
    T = np.repeat(np.eye(4)[None], n, axis=0)
    T[:, :3, 3] = np.asarray(start) + s * np.asarray(velocity)
    T[:, :3, :3] = [geo.yaw_rotation(yaw_rate * (ti - t0)) for ti in times]
    return Trajectory.from_transforms(times, T, np.full(n, 0.08))


def test_the_coherent_sample_continues_the_previous_plan_not_the_mode_the_others_share():
    previous = _line(0.0, [0.0, 0.0, 0.1], [0.1, 0.0, 0.0])  # heading +x at 10 cm/s
    t = 0.4
    here = previous.sample(t)[0]
    onwards = _line(t, here, [0.1, 0.0, 0.0])
    back = [_line(t, here, [-0.1, 0.01 * k, 0.0]) for k in range(3)]  # the majority turns back
    assert coherent_index([*back, onwards], previous, t) == 3
    # a sample whose widths close does not count against it: the width takes no part
    closing = Trajectory(onwards.times, onwards.positions, onwards.quats, np.zeros(len(onwards)))
    assert coherent_index([back[0], closing], previous, t) == 1


def _rotated(trajectory, R):
    """``trajectory`` turned by ``R`` ``(3, 3)`` about the task frame's origin."""
    return trajectory.in_frame(geo.make_transform(R, np.zeros(3)), "task")


def test_the_coherent_sample_keeps_the_turn_under_way():
    previous = _line(0.0, [0.0, 0.0, 0.1], [0.0, 0.0, 0.0], yaw_rate=1.0)  # turning on the spot
    t = 0.4
    R_now = previous.sample_transforms(t)[0][:3, :3]
    turning = [_rotated(_line(t, [0.0, 0.0, 0.1], [0.0, 0.0, 0.0], yaw_rate=rate), R_now) for rate in (-1.0, 1.0)]
    assert coherent_index(turning, previous, t) == 1
    # 1 cm of position weighs like 0.1 rad of rotation (ROTATION_SCALE_M)
    still = _line(0.0, [0.0, 0.0, 0.1], [0.0, 0.0, 0.0])
    shifted = _line(t, [0.01, 0.0, 0.1], [0.0, 0.0, 0.0])
    for angle, coherent in ((0.12, 0), (0.08, 1)):
        turned = _rotated(_line(t, [0.0, 0.0, 0.1], [0.0, 0.0, 0.0]), geo.yaw_rotation(angle))
        assert coherent_index([shifted, turned], still, t) == coherent, angle
    assert ROTATION_SCALE_M == 0.1


def test_a_candidate_that_does_not_overlap_the_previous_plan_has_no_coherent_choice():
    previous = _line(0.0, [0.0, 0.0, 0.1], [0.1, 0.0, 0.0], n=4)  # ends at 0.15 s
    assert coherent_index([_line(0.4, [0.0, 0.0, 0.1], [0.1, 0.0, 0.0])], previous, 0.4) is None
    with pytest.raises(ValueError, match="at least one candidate"):
        coherent_index([], previous, 0.0)


def test_the_policy_runs_the_sample_that_continues_its_previous_plan(tiny_ckpt):
    policy = UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=tiny_ckpt, augmentation="deterministic",
                                                    consensus_samples=5, sample_selection="coherent"))  # fmt: skip
    drawn = []
    predict = policy.model.predict_action
    policy.model.predict_action = lambda *a, **kw: drawn.append(predict(*a, **kw)) or drawn[-1]
    policy.reset(0)
    obs = _observations(3)
    first = policy.predict(obs[0])
    medoid = medoid_index(policy.model.normalizer.field("action").normalize(drawn[0]))
    np.testing.assert_array_equal(first.positions, _decoded(policy, drawn[0][medoid], obs[0]).positions)
    for o in obs[1:]:
        previous = policy._plan
        plan = policy.predict(o)
        candidates = [_decoded(policy, s, o) for s in drawn[-1]]
        i = coherent_index(candidates, previous, o.t)
        assert i is not None
        np.testing.assert_array_equal(plan.positions, candidates[i].positions)


def _decoded(policy, sample, obs):
    return decode_actions(sample.double().numpy(), policy.anchor_pose(obs), obs.t, policy.action_dt, 0.0, 0.0,
                          policy.open_width)  # fmt: skip


def test_coherent_selection_needs_several_samples(tiny_ckpt):
    with pytest.raises(ValidationError, match="set consensus_samples to 2 or more"):
        UmiDiffusionOptions(checkpoint=tiny_ckpt, sample_selection="coherent")
    assert UmiDiffusionOptions(checkpoint=tiny_ckpt, consensus_samples=2, sample_selection="coherent")
