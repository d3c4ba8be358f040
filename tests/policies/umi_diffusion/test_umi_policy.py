"""The umi_diffusion plugin end to end: load, predict, strictness, clear errors, conversion."""

from __future__ import annotations

import json
import logging

import numpy as np
import pytest
import torch
from omegaconf import OmegaConf

from core.errors import CheckpointError, ConfigError
from core.registry import Registry
from core.values import CameraFrame, Observation
from policies.umi_diffusion.checkpoint import read_checkpoint
from policies.umi_diffusion.checkpoint_writer import write_umi_checkpoint
from policies.umi_diffusion.config import UmiDiffusionOptions
from policies.umi_diffusion.convert import convert, info
from policies.umi_diffusion.fixtures import TINY_VIT, fixture_cfg, write_fixture_checkpoint
from policies.umi_diffusion.interpolation import resolve_config
from policies.umi_diffusion.loader import TENSOR_ALIGNMENT, load_model
from policies.umi_diffusion.policy import UmiDiffusionPolicy
from policies.umi_diffusion.spec import PolicySpec

DT = 3 / 59.94
SHIPPED = "policies/umi_diffusion/assets/cup_compact.ckpt"


def _observations(n: int, seed: int = 0) -> list[Observation]:
    """A TCP moving along x with a changing image, one observation every 50 ms."""
    rng = np.random.default_rng(seed)
    out = []
    for i in range(n):
        T = np.eye(4)
        T[:3, 3] = [0.4 + 0.01 * i, 0.0, 0.3]
        img = rng.integers(0, 256, (224, 224, 3), dtype=np.uint8)
        out.append(Observation(i * DT, T, 0.05, {"wrist_camera": CameraFrame(i * DT, "wrist_camera", img)}))
    return out


def _policy(path, **kw) -> UmiDiffusionPolicy:
    return UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=path, **({"augmentation": "deterministic"} | kw)))


def _run(policy, obs_list, seed=0):
    policy.reset(seed)
    return [policy.predict(o) for o in obs_list]


def test_predict_end_to_end(tiny_ckpt):
    policy = _policy(tiny_ckpt)
    assert policy.observation_spec.cameras == {"wrist_camera": (224, 224)}
    assert policy.rate_hz == 5.0 and policy.action_dt == pytest.approx(0.05005, abs=1e-5)
    obs = _observations(3)
    trajs = _run(policy, obs)
    last = trajs[-1]
    assert last.frame == "task" and len(last) == 16
    np.testing.assert_allclose(last.times, obs[-1].t + DT * np.arange(16))
    assert np.all(np.isfinite(last.positions)) and np.all(np.isfinite(last.gripper))
    # seeded: the same episode gives the same trajectories; another seed does not
    again = _run(policy, obs)
    np.testing.assert_array_equal(again[-1].positions, last.positions)
    other = _run(policy, obs, seed=1)
    assert not np.allclose(other[-1].positions, last.positions)


def test_umi_augmentation_is_random_but_seeded(tiny_ckpt):
    umi = _policy(tiny_ckpt, augmentation="umi", seed=5)
    det = _policy(tiny_ckpt, augmentation="deterministic", seed=5)
    obs = _observations(2)
    a, b, c = _run(umi, obs), _run(umi, obs), _run(det, obs)
    np.testing.assert_array_equal(a[-1].positions, b[-1].positions)
    assert not np.allclose(a[-1].positions, c[-1].positions)


def test_actions_are_composed_onto_the_latest_tcp_pose(tiny_ckpt):
    """Moving the whole scene (poses) by a rigid transform moves the prediction with it."""
    policy = _policy(tiny_ckpt)
    obs = _observations(2)
    M = np.eye(4)
    M[:3, :3] = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1]])
    M[:3, 3] = [1.0, 2.0, 0.0]
    moved = [Observation(o.t, M @ o.T_task_tcp, o.gripper_width, o.images) for o in obs]
    a, b = _run(policy, obs)[-1], _run(policy, moved)[-1]
    np.testing.assert_allclose(b.transforms(), M @ a.transforms(), atol=1e-5)
    np.testing.assert_allclose(b.gripper, a.gripper, atol=1e-6)


def test_strict_loading_names_missing_parameters(tmp_path):
    key = "obs_encoder.key_model_map.camera0_rgb.blocks.1.mlp.fc2.bias"
    path = write_fixture_checkpoint(tmp_path / "m.ckpt", drop_keys=(key,))
    with pytest.raises(CheckpointError, match=f"missing 1 parameter\\(s\\): {key}"):
        load_model(path)


def test_missing_normalizer_field_is_named(tmp_path):
    prefix = "normalizer.params_dict.robot0_gripper_width."
    keys = tuple(f"{prefix}{k}" for k in ("scale", "offset", "input_stats.min", "input_stats.max",
                                          "input_stats.mean", "input_stats.std"))  # fmt: skip
    path = write_fixture_checkpoint(tmp_path / "n.ckpt", drop_keys=keys)
    with pytest.raises(CheckpointError, match=r"normalizer has no entry for \['robot0_gripper_width'\].*expected"):
        load_model(path)


def test_wrong_observation_shape_is_named(tiny_ckpt):
    model, spec = load_model(tiny_ckpt)
    obs = {k.name: torch.zeros(1, k.horizon, *k.shape) for k in spec.obs}
    obs["robot0_eef_pos"] = torch.zeros(1, 2, 4)
    with pytest.raises(ConfigError, match=r"'robot0_eef_pos' has shape \(1, 2, 4\); the checkpoint expects \(batch, 2, 3\)"):
        model.predict_action(obs)
    del obs["robot0_eef_pos"]
    with pytest.raises(ConfigError, match="observation 'robot0_eef_pos' is missing"):
        model.predict_action(obs)
    policy = _policy(tiny_ckpt)
    gray = Observation(0.0, np.eye(4), 0.05, {"wrist_camera": CameraFrame(0.0, "wrist_camera", np.zeros((224, 224), np.uint8))})
    with pytest.raises(ConfigError, match=r"image has shape \(224, 224\).*expected \(H, W, 3\) uint8"):
        policy.predict(gray)


def test_config_and_weights_that_disagree_are_refused(tmp_path, tiny_ckpt):
    resolved = resolve_config(OmegaConf.to_container(fixture_cfg(image_size=112), resolve=False))
    with pytest.raises(CheckpointError, match=r"camera0_rgb is \(3, 112, 112\), but the image encoder takes 224x224"):
        PolicySpec.from_config(resolved, TINY_VIT)
    # a config with 3 steps of history around weights trained with 2
    weights = read_checkpoint(tiny_ckpt).state_dicts
    path = write_umi_checkpoint(tmp_path / "h.ckpt", fixture_cfg(low_dim_obs_horizon=3), weights)
    with pytest.raises(CheckpointError, match=r"condition is \d+ wide, but step embedding 8 \+ observations \d+"):
        load_model(path)


def test_unsupported_observation_key_lists_the_supported_ones(tmp_path, tiny_ckpt):
    cfg = fixture_cfg()
    cfg.task.shape_meta.obs["robot0_joint_pos"] = {"shape": [6], "horizon": 2, "type": "low_dim"}
    path = write_umi_checkpoint(tmp_path / "k.ckpt", cfg, read_checkpoint(tiny_ckpt).state_dicts)
    with pytest.raises(CheckpointError, match=r"'robot0_joint_pos' is not supported; this plugin computes \("):
        load_model(path)


def test_auto_augmentation_runs_the_transform_the_u_net_trained_with(tiny_ckpt, tmp_path, caplog):
    """UMI's own files run UMI's transform; a recorded ``training.unet_image_transform`` is
    obeyed, survives conversion, and overriding it is warned about; a bad value is refused."""
    assert _policy(tiny_ckpt, augmentation="auto").augmentation == "umi"
    weights = read_checkpoint(tiny_ckpt).state_dicts
    cfg = fixture_cfg()
    cfg.training.unet_image_transform = "deterministic"
    path = write_umi_checkpoint(tmp_path / "d.ckpt", cfg, weights)
    assert _policy(path, augmentation="auto").augmentation == "deterministic"
    assert _policy(convert(path, tmp_path / "conv"), augmentation="auto").augmentation == "deterministic"
    with caplog.at_level(logging.WARNING, logger="policies.umi_diffusion.image_transform"):
        assert _policy(path, augmentation="umi").augmentation == "umi"
    assert "U-Net trained on 'deterministic' images" in caplog.text and "use augmentation='deterministic'" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="policies.umi_diffusion.image_transform"):
        _policy(tiny_ckpt, augmentation="deterministic")  # nothing recorded: no claim to contradict
    assert caplog.text == ""
    cfg.training.unet_image_transform = "sharpen"
    with pytest.raises(CheckpointError, match=r"training.unet_image_transform is 'sharpen'; expected one of umi, "):
        load_model(write_umi_checkpoint(tmp_path / "s.ckpt", cfg, weights))


def test_the_shipped_checkpoint_runs_deterministic_by_default():
    policy = UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=SHIPPED))
    assert policy.spec.unet_image_transform == "deterministic" and policy.augmentation == "deterministic"


def test_a_frozen_encoder_file_written_before_the_key_is_recognised_by_its_feature_statistics(tmp_path):
    """Files written before ``training.unet_image_transform`` existed (the checkpoints shipped
    before, for one): their encoder's feature statistics, which only training on cached
    (centre-crop) features sets, tell."""
    raw = read_checkpoint(SHIPPED)
    cfg = OmegaConf.create(raw.cfg_raw)
    del cfg.training["unet_image_transform"]
    old = write_umi_checkpoint(tmp_path / "old.ckpt", cfg, raw.state_dicts)
    policy = UmiDiffusionPolicy(UmiDiffusionOptions(checkpoint=str(old)))
    assert policy.spec.unet_image_transform is None and policy.augmentation == "deterministic"


def test_convert_round_trip_gives_identical_outputs(tiny_ckpt, tmp_path):
    out = convert(tiny_ckpt, tmp_path / "conv")
    assert sorted(p.name for p in out.iterdir()) == ["spec.json", "weights.safetensors"]
    doc = json.loads((out / "spec.json").read_text())
    assert doc["spec"]["weights"] == "ema_model"
    assert doc["spec"]["dt_obs_s"] == pytest.approx(DT)
    assert doc["summary"]["observations"]["camera0_rgb"] == {"type": "rgb", "shape": [3, 224, 224], "horizon": 2,
                                                             "dt_s": pytest.approx(DT), "used": True}  # fmt: skip
    obs = _observations(3)
    a = _run(_policy(tiny_ckpt), obs)
    b = _run(_policy(out), obs)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.positions, y.positions)
        np.testing.assert_array_equal(x.gripper, y.gripper)
    assert info(out)["spec"] == info(tiny_ckpt)["spec"]
    assert info(tiny_ckpt)["source"]["pickles_ignored"] == ["epoch", "global_step"]


def test_converted_weights_sit_on_aligned_memory(tiny_ckpt, tmp_path):
    """safetensors maps tensors at 8-byte offsets; vectorised kernels on such memory compute a few
    1e-7 off the same weights elsewhere, so the loader moves them to 64-byte boundaries."""
    model, _ = load_model(convert(tiny_ckpt, tmp_path / "conv"))
    offsets = {k: v.data_ptr() % TENSOR_ALIGNMENT for k, v in model.state_dict().items()}
    assert not {k: o for k, o in offsets.items() if o}


def test_dt_override_is_used_and_warned_about(tiny_ckpt, caplog):
    with caplog.at_level(logging.WARNING):
        policy = _policy(tiny_ckpt, action_dt_s=0.1, latency_s=0.0)
    assert "action_dt_s=0.1000 s overrides the checkpoint's 0.0501 s (3 frames at 59.94 fps)" in caplog.text
    traj = _run(policy, _observations(1))[-1]
    np.testing.assert_allclose(np.diff(traj.times), 0.1)


@pytest.mark.parametrize("steps, warned", [(16, False), (8, False), (32, True), (1, True)])
def test_a_ddim_that_starts_at_a_low_timestep_is_warned_about(tiny_ckpt, caplog, steps, warned):
    with caplog.at_level(logging.WARNING, logger="policies.umi_diffusion.policy"):
        _policy(tiny_ckpt, num_inference_steps=steps)
    assert ("starts DDIM at timestep" in caplog.text) == warned
    if steps == 32:
        assert "num_inference_steps=32 starts DDIM at timestep 31 of 50" in caplog.text
        assert "keeps 0.53 of the signal" in caplog.text and "7, 8, 10, 12, 15, 16," in caplog.text


def test_plugin_registers_and_builds_from_its_example_options(tmp_path):
    toml = tmp_path / "plugins.toml"
    toml.write_text('[policies]\numi_diffusion = "policies.umi_diffusion"\n')
    registry = Registry(plugins_toml=toml, entry_points=False)
    entry = registry.get("policies", "umi_diffusion")
    with pytest.raises(ConfigError, match="checkpoint"):
        entry.build({})
    policy = entry.build(entry.example_options)
    traj = policy.predict(_observations(1)[0])
    assert len(traj) == 16 and traj.frame == "task"


def test_policy_contract_suite_passes(tmp_path):
    from core.testing import check_policy

    toml = tmp_path / "plugins.toml"
    toml.write_text('[policies]\numi_diffusion = "policies.umi_diffusion"\n')
    check_policy("umi_diffusion", registry=Registry(plugins_toml=toml, entry_points=False))


def test_observe_gives_the_trained_history_spacing_without_warnings(tiny_ckpt, caplog):
    policy = _policy(tiny_ckpt, rate_hz=5.0)
    obs = _observations(6)
    policy.reset(0)
    with caplog.at_level(logging.WARNING):
        for o in obs[:-1]:
            policy.observe(o)  # camera frames between two predictions
        traj = policy.predict(obs[-1])
    assert "gap" not in caplog.text
    assert traj.start == pytest.approx(obs[-1].t)


def test_weights_option_picks_the_state_dict(tiny_ckpt):
    obs = _observations(2)
    ema = _run(_policy(tiny_ckpt), obs)[-1]
    plain = _run(_policy(tiny_ckpt, weights="model"), obs)[-1]
    assert _policy(tiny_ckpt, weights="model").spec.weights == "model"
    assert not np.allclose(ema.positions, plain.positions)


def test_cli_verbs_convert_and_info(tiny_ckpt, tmp_path, capsys):
    import argparse

    from policies.umi_diffusion.commands import add_subcommands

    parser = argparse.ArgumentParser(prog="mobilize policy")
    add_subcommands(parser.add_subparsers(required=True))
    args = parser.parse_args(["convert", str(tiny_ckpt), str(tmp_path / "out")])
    assert args.func(args) == 0
    assert (tmp_path / "out" / "weights.safetensors").is_file()
    capsys.readouterr()
    args = parser.parse_args(["info", str(tmp_path / "out")])
    assert args.func(args) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["kind"] == "converted" and doc["summary"]["action"]["horizon"] == 16


def test_planned_anchor_composes_onto_the_previous_plan_unless_it_has_drifted(tiny_ckpt):
    """The 'planned' anchor: the next chunk starts from the previous plan at the observation time
    (a lagging controller's tracking error is not lost), not from the measured pose; a plan that
    has drifted further than the limits is dropped for the measured pose."""
    policy = _policy(tiny_ckpt, anchor="planned", anchor_max_deviation_m=0.03)
    first, second = _observations(2)
    policy.reset(0)
    assert np.array_equal(policy.anchor_pose(first), first.T_task_tcp), "no plan yet: the observed pose"
    plan = policy.predict(first)
    planned = plan.sample_transforms(second.t)[0]
    lagging = planned.copy()
    lagging[:3, 3] -= [0.02, 0.0, 0.0]  # the controller is 2 cm behind its target
    obs = Observation(second.t, lagging, second.gripper_width, second.images)
    np.testing.assert_allclose(policy.anchor_pose(obs), planned)
    blocked = planned.copy()
    blocked[:3, 3] -= [0.05, 0.0, 0.0]  # 5 cm: the motion is blocked, re-anchor on what is measured
    obs = Observation(second.t, blocked, second.gripper_width, second.images)
    np.testing.assert_array_equal(policy.anchor_pose(obs), blocked)
    late = Observation(plan.end + 0.5, lagging, second.gripper_width, second.images)  # the plan has ended
    np.testing.assert_array_equal(policy.anchor_pose(late), lagging)
    observed = _policy(tiny_ckpt)
    observed.reset(0)
    observed.predict(first)
    np.testing.assert_array_equal(observed.anchor_pose(Observation(second.t, lagging, 0.05, second.images)), lagging)


@pytest.mark.parametrize("mode", ["episode", "zero"])
def test_a_reused_initial_sample_makes_a_prediction_independent_of_the_ones_before(tiny_ckpt, mode):
    """With fresh noise a prediction depends on how many draws came before it; with the
    episode's (or the zero) sample it is a function of the observations alone."""
    obs = _observations(3)

    def last_after(policy, predict_all: bool):
        policy.reset(0)
        for o in obs[:-1]:
            policy.predict(o) if predict_all else policy.observe(o)
        return policy.predict(obs[-1]).positions

    fresh = _policy(tiny_ckpt)
    assert not np.allclose(last_after(fresh, True), last_after(fresh, False))
    reused = _policy(tiny_ckpt, initial_noise=mode)
    np.testing.assert_array_equal(last_after(reused, True), last_after(reused, False))
    # the episode's sample comes from the episode seed; the zero sample from none
    seeds_differ = not np.allclose(_run(reused, obs, seed=0)[-1].positions, _run(reused, obs, seed=1)[-1].positions)
    assert seeds_differ == (mode == "episode")


def test_initial_sample_replaces_the_noise_and_a_wrong_shape_is_named(tiny_ckpt):
    model, spec = load_model(tiny_ckpt)
    obs = {k.name: torch.rand(1, k.horizon, *k.shape, generator=torch.Generator().manual_seed(2)) for k in spec.obs}
    start = torch.randn(spec.action_horizon, spec.action_dim, generator=torch.Generator().manual_seed(3))
    a = model.predict_action(obs, torch.Generator().manual_seed(0), start)
    b = model.predict_action(obs, torch.Generator().manual_seed(1), start[None])
    torch.testing.assert_close(a, b, rtol=0, atol=0)
    assert not torch.allclose(a, model.predict_action(obs, torch.Generator().manual_seed(0)))
    with pytest.raises(ConfigError, match=r"initial_sample has shape \(3, 4\).*action_horizon, action_dim"):
        model.predict_action(obs, initial_sample=torch.zeros(3, 4))


def test_a_condition_mlp_the_config_and_weights_disagree_on_is_refused(tmp_path, tiny_ckpt):
    with_mlp = write_fixture_checkpoint(tmp_path / "mlp.ckpt", global_cond_mlp_dim=8)
    model, spec = load_model(with_mlp)
    assert spec.unet.global_cond_mlp_dim == 8 and model.model.global_cond_encoder is not None
    converted, _ = load_model(convert(with_mlp, tmp_path / "conv"))  # the JSON spec keeps the width
    assert converted.spec.unet.global_cond_mlp_dim == 8
    for key, value in model.state_dict().items():
        torch.testing.assert_close(converted.state_dict()[key], value)
    mlp_weights = read_checkpoint(with_mlp).state_dicts
    path = write_umi_checkpoint(tmp_path / "no_key.ckpt", fixture_cfg(), mlp_weights)
    with pytest.raises(CheckpointError, match=r"condition MLP .*8 wide.*no policy.global_cond_mlp_dim: set it to that width"):
        load_model(path)
    path = write_umi_checkpoint(tmp_path / "no_mlp.ckpt", fixture_cfg(global_cond_mlp_dim=8),
                                read_checkpoint(tiny_ckpt).state_dicts)  # fmt: skip
    with pytest.raises(CheckpointError, match=r"global_cond_mlp_dim = 8, but the weights have no"):
        load_model(path)
    path = write_umi_checkpoint(tmp_path / "wide.ckpt", fixture_cfg(global_cond_mlp_dim=8, low_dim_obs_horizon=3),
                                mlp_weights)  # fmt: skip
    with pytest.raises(CheckpointError, match=r"condition MLP's first layer is \(8, \d+\).*need \(8, \d+\)"):
        load_model(path)
