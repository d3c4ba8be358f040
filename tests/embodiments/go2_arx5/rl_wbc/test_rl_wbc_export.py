"""Export -> load -> the controller's numpy action equals the torch actor's; bad files and layouts are refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from tensordict import TensorDict

from core import geometry as geo
from core.errors import CheckpointError, CompatibilityError
from core.values import OdometryReading, PreviewTargets
from embodiments.go2_arx5.embodiment import Go2Arx5
from embodiments.go2_arx5.floor import floor_scene
from embodiments.go2_arx5.rl_wbc.config import SHIPPED_POLICY, RlWbcOptions
from embodiments.go2_arx5.rl_wbc.controller import RlWbc
from embodiments.go2_arx5.rl_wbc.observation import ObservationLayout
from embodiments.go2_arx5.rl_wbc.policy_file import PolicySpec, load_policy, save_policy
from embodiments.go2_arx5.rl_wbc.training.config import TrainingConfig, load_training_config
from embodiments.go2_arx5.rl_wbc.training.export import actor_model, numpy_from_actor
from embodiments.umi_gripper.embodiment import UmiGripper

EMB = Go2Arx5()
LAYOUT = ObservationLayout()


def trained_like_actor(seed: int = 0):
    """An rsl-rl actor with random weights and non-trivial normaliser statistics."""
    torch.manual_seed(seed)
    actor = actor_model(TrainingConfig(), LAYOUT.size, LAYOUT.size + 17, 18)
    for layer in actor.mlp:
        if isinstance(layer, torch.nn.Linear):  # outputs of order 1, as a trained actor's
            torch.nn.init.normal_(layer.weight, std=layer.in_features**-0.5)
            torch.nn.init.normal_(layer.bias, std=0.1)
    actor.train()
    data = torch.randn(512, LAYOUT.size) * torch.linspace(0.1, 3.0, LAYOUT.size) + torch.linspace(-1, 1, LAYOUT.size)
    actor.update_normalization(TensorDict({"actor": data}, batch_size=[512]))
    actor.eval()
    return actor


def spec(**overrides) -> PolicySpec:
    fields = dict(observation=LAYOUT, action_scale=0.25, action_clip=100.0, joint_names=EMB.joint_names,
                  default_joint_positions=tuple(EMB.default_joint_positions()), control_rate_hz=50.0,
                  hidden_dims=(128, 64, 32))  # fmt: skip
    fields.update(overrides)
    return PolicySpec(**fields)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    actor = trained_like_actor()
    path = save_policy(tmp_path_factory.mktemp("policy") / "policy.npz", numpy_from_actor(actor, spec()))
    return actor, path


def test_numpy_policy_equals_the_torch_actor(exported):
    actor, path = exported
    policy = load_policy(path)
    assert policy.spec.terms == LAYOUT.terms()
    obs = np.random.default_rng(1).normal(size=(64, LAYOUT.size)).astype(np.float32) * 2.0
    with torch.no_grad():
        expected = actor(TensorDict({"actor": torch.from_numpy(obs)}, batch_size=[64])).numpy()
    np.testing.assert_allclose(policy(obs), expected, atol=1e-5)


def _state_and_odometry():
    scene = floor_scene(EMB)
    state = scene.actuator.read_state(0.0)
    return state, OdometryReading(0.0, scene.actuator.T_world_base(), True)


def test_controller_action_equals_the_torch_actor_on_its_observation(exported):
    actor, path = exported
    c = RlWbc(RlWbcOptions(policy=path), embodiment=EMB)
    state, odom = _state_and_odometry()
    c.reset(state)
    rng = np.random.default_rng(2)
    T_tcp = odom.T_task_base @ state.T_base_tcp
    for _ in range(3):
        targets = np.repeat(T_tcp[None], 4, 0)
        targets[:, :3, 3] += rng.normal(scale=0.05, size=(4, 3))
        previous = c.last_action[0].copy()
        cmd = c.step(state, odom, PreviewTargets(0.0, c.preview_offsets, targets, np.full(4, 0.04)))
        # the previous action is fed back
        np.testing.assert_allclose(c.last_observation[0, LAYOUT.slices()["last_action"]], previous, atol=1e-6)
        with torch.no_grad():
            a = actor(TensorDict({"actor": torch.from_numpy(c.last_observation.astype(np.float32))}, batch_size=[1]))
        np.testing.assert_allclose(c.last_action[0], a[0].numpy(), atol=1e-5)
        lo, hi = EMB.joint_limits()
        expected = np.clip(EMB.default_joint_positions() + 0.25 * a[0].numpy(), lo, hi)
        np.testing.assert_allclose(cmd.position, expected, atol=1e-5)
        assert cmd.gripper_width == 0.04 and not cmd.hold


def test_controller_holds_without_trajectory_and_blanks_targets_without_odometry(exported):
    _, path = exported
    c = RlWbc(RlWbcOptions(policy=path), embodiment=EMB)
    state, odom = _state_and_odometry()
    c.reset(state)
    cmd = c.step(state, odom, None)
    assert cmd.hold
    targets = c.last_observation[0, LAYOUT.slices()["targets"]].reshape(4, 9)
    np.testing.assert_allclose(targets, np.tile([0, 0, 0, 1.5, 0, 0, 0, 1.5, 0], (4, 1)), atol=1e-9)
    c.step(state, OdometryReading(0.0, np.eye(4), False), None)
    assert np.all(c.last_observation[0, LAYOUT.slices()["targets"]] == -1.0)


def test_a_body_frame_policy_sees_its_targets_carried_with_the_base(exported, tmp_path):
    """As in training: targets move with the base's motion since the first odometry pose."""
    actor, task_path = exported
    body_path = save_policy(tmp_path / "body.npz", numpy_from_actor(actor, spec(target_frame="body")))
    task, body = (RlWbc(RlWbcOptions(policy=p), embodiment=EMB) for p in (task_path, body_path))
    state, odom = _state_and_odometry()
    targets = np.repeat((odom.T_task_base @ state.T_base_tcp)[None], 4, 0)
    targets[:, 0, 3] += 0.1
    T_moved = geo.make_transform(geo.yaw_rotation(0.2), [0.05, -0.03, 0.0]) @ odom.T_task_base
    moved = OdometryReading(0.02, T_moved, True)
    for c in (task, body):
        c.reset(state)
        c.step(state, odom, PreviewTargets(0.0, c.preview_offsets, targets, np.full(4, 0.04)))
    # at the first pose both see the same targets; once the base has moved, the body-frame one
    # sees them carried along (the task-frame one fed those carried targets sees the same)
    np.testing.assert_allclose(body.last_observation, task.last_observation, atol=1e-6)
    body.step(state, moved, PreviewTargets(0.02, body.preview_offsets, targets, np.full(4, 0.04)))
    carried = (T_moved @ geo.invert_transform(odom.T_task_base)) @ targets
    task.step(state, moved, PreviewTargets(0.02, task.preview_offsets, carried, np.full(4, 0.04)))
    sl = LAYOUT.slices()["targets"]
    np.testing.assert_allclose(body.last_observation[0, sl], task.last_observation[0, sl], atol=1e-6)
    task.step(state, moved, PreviewTargets(0.04, task.preview_offsets, targets, np.full(4, 0.04)))
    assert np.abs(body.last_observation[0, sl] - task.last_observation[0, sl]).max() > 0.1


def test_mismatched_layout_is_refused(exported):
    _, path = exported
    with pytest.raises(CheckpointError, match="preview_times"):
        RlWbc(RlWbcOptions(policy=path, observation=ObservationLayout(preview_times=(-0.02, 0.0, 0.02, 1.0))),
              embodiment=EMB)  # fmt: skip
    with pytest.raises(CheckpointError, match="target_pos_scale"):
        RlWbc(RlWbcOptions(policy=path, observation=ObservationLayout(target_pos_scale=1.0)), embodiment=EMB)


def test_zero_preview_offsets_quirk_is_an_option(exported):
    _, path = exported
    assert np.all(RlWbc(RlWbcOptions(policy=path), embodiment=EMB).preview_offsets == LAYOUT.preview_times)
    assert np.all(RlWbc(RlWbcOptions(policy=path, zero_preview_offsets=True), embodiment=EMB).preview_offsets == 0.0)


def test_other_embodiments_are_refused(exported):
    _, path = exported
    with pytest.raises(CompatibilityError, match="go2_arx5"):
        RlWbc(RlWbcOptions(policy=path), embodiment=UmiGripper())


def test_broken_policy_files_are_refused(tmp_path, exported):
    actor, _ = exported
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(CheckpointError, match="not a readable"):
        load_policy(tmp_path / "junk.npz")
    with pytest.raises(CheckpointError, match="does not exist"):
        load_policy(tmp_path / "missing.npz")
    wrong = save_policy(tmp_path / "wrong.npz", numpy_from_actor(actor, spec(hidden_dims=(256, 64, 32))))
    with pytest.raises(CheckpointError, match="layer 0"):
        load_policy(wrong)
    other = save_policy(tmp_path / "other.npz", numpy_from_actor(actor, spec()))
    with np.load(other) as data:
        arrays = dict(data)
    arrays["obs_mean"] = arrays["obs_mean"][:10]
    with open(tmp_path / "short.npz", "wb") as f:
        np.savez(f, **arrays)
    with pytest.raises(CheckpointError, match="obs_mean"):
        load_policy(tmp_path / "short.npz")


def test_shipped_policy_loads_with_the_default_options():
    c = RlWbc(RlWbcOptions(), embodiment=EMB)
    assert c.policy.spec.trained["config"] == "cpu_small"
    assert c.rate_hz == 50.0 and c.layout == ObservationLayout()
    assert SHIPPED_POLICY.stat().st_size < 200_000


@pytest.mark.parametrize("name", ["cpu_small_umi", "cpu_small_umi_cup"])
def test_the_policies_trained_with_umi_trajectories_ship_beside_their_configs(name):
    assets = SHIPPED_POLICY.parent
    path = assets / f"{name}_policy.npz"
    c = RlWbc(RlWbcOptions(policy=path), embodiment=EMB)
    assert c.policy.spec.trained["config"] == name
    assert c.layout == ObservationLayout() and path.stat().st_size < 200_000
    training_config = assets.parent / "training" / "configs" / f"{name}.toml"
    assert (assets / f"{name}.toml").read_text() == training_config.read_text()
    # the shipped actor is the config's last iteration, and its curve runs to it
    last = load_training_config(training_config).runner.max_iterations - 1
    assert c.policy.spec.trained["iteration"] == last
    curve = (assets / f"{name}_curve.csv").read_text().splitlines()
    assert curve[0].startswith("iteration,") and int(curve[-1].split(",")[0]) == last
