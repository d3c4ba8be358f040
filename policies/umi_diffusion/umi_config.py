"""The UMI training config, as an OmegaConf tree with UMI's own interpolations.

:func:`make_umi_cfg` builds the structure UMI's ``train_diffusion_unet_timm_umi_workspace``
+ ``task/umi.yaml`` compose to (the same keys, the same unresolved ``${...}`` references,
including the ``${eval:...}`` latency expressions and the ``${now:...}`` run directory), with
the sizes as arguments. Test fixtures and :mod:`.train` save it inside checkpoints so that
they exercise the loader exactly like a published checkpoint.
"""

from __future__ import annotations

import copy
from typing import Any

from omegaconf import DictConfig, OmegaConf

_LATENCY = "${eval:'(${task.camera_obs_latency} - ${task.%s}) * ${task.dataset_frequeny}'}"


def _low_dim(shape: int, extra: dict | None = None, latency: str = "robot_obs_latency") -> dict:
    d = {
        "shape": [shape],
        "horizon": "${task.low_dim_obs_horizon}",
        "latency_steps": _LATENCY % latency,
        "down_sample_steps": "${task.obs_down_sample_steps}",
        "type": "low_dim",
        "ignore_by_policy": "${task.ignore_proprioception}",
    }
    d.update(extra or {})
    return d


def make_umi_cfg(
    *,
    model_name: str = "vit_base_patch16_clip_224.openai",
    image_size: int = 224,
    img_obs_horizon: int = 2,
    low_dim_obs_horizon: int = 2,
    action_horizon: int = 16,
    obs_down_sample_steps: int = 3,
    down_dims: tuple[int, ...] = (256, 512, 1024),
    diffusion_step_embed_dim: int = 128,
    kernel_size: int = 5,
    n_groups: int = 8,
    global_cond_mlp_dim: int = 0,
    num_inference_steps: int = 16,
    use_ema: bool = True,
    transforms: list[dict] | None | str = "umi",
    dataset_path: str = "data/dataset.zarr.zip",
    n_action_steps: int = 8,
    prediction_type: str = "epsilon",
    **overrides: Any,
) -> DictConfig:
    """A UMI-structured config (see the module docstring); ``overrides`` replace top-level keys.
    ``global_cond_mlp_dim > 0`` adds ``policy.global_cond_mlp_dim``, this project's condition MLP
    (:mod:`.unet`); UMI's configs have no such key, and 0 leaves it out."""
    if transforms == "umi":
        transforms = [
            {"type": "RandomCrop", "ratio": 0.95},
            {"_target_": "torchvision.transforms.ColorJitter", "brightness": 0.3, "contrast": 0.4,
             "saturation": 0.5, "hue": 0.08},
        ]  # fmt: skip
    shape_meta = {
        "obs": {
            "camera0_rgb": {
                "shape": [3, image_size, image_size],
                "horizon": "${task.img_obs_horizon}",
                "latency_steps": 0,
                "down_sample_steps": "${task.obs_down_sample_steps}",
                "type": "rgb",
                "ignore_by_policy": False,
            },
            "robot0_eef_pos": _low_dim(3),
            "robot0_eef_rot_axis_angle": _low_dim(6, {"raw_shape": [3], "rotation_rep": "rotation_6d"}),
            "robot0_gripper_width": _low_dim(1, latency="gripper_obs_latency"),
            "robot0_eef_rot_axis_angle_wrt_start": _low_dim(6, {"raw_shape": [3]}),
        },
        "action": {
            "shape": [10],
            "horizon": "${task.action_horizon}",
            "latency_steps": 0,
            "down_sample_steps": "${task.obs_down_sample_steps}",
            "rotation_rep": "rotation_6d",
        },
    }
    cfg = {
        "name": "train_diffusion_unet_timm",
        "_target_": "diffusion_policy.workspace.train_diffusion_unet_image_workspace.TrainDiffusionUnetImageWorkspace",
        "task_name": "${task.name}",
        "shape_meta": "${task.shape_meta}",
        "exp_name": "default",
        "n_action_steps": n_action_steps,
        "policy": {
            "_target_": "diffusion_policy.policy.diffusion_unet_timm_policy.DiffusionUnetTimmPolicy",
            "shape_meta": "${shape_meta}",
            "noise_scheduler": {
                "_target_": "diffusers.DDIMScheduler",
                "num_train_timesteps": 50,
                "beta_start": 0.0001,
                "beta_end": 0.02,
                "beta_schedule": "squaredcos_cap_v2",
                "clip_sample": True,
                "set_alpha_to_one": True,
                "steps_offset": 0,
                "prediction_type": prediction_type,
            },
            "obs_encoder": {
                "_target_": "diffusion_policy.model.vision.timm_obs_encoder.TimmObsEncoder",
                "shape_meta": "${shape_meta}",
                "model_name": model_name,
                "pretrained": True,
                "frozen": False,
                "global_pool": "",
                "feature_aggregation": "attention_pool_2d",
                "position_encording": "sinusoidal",
                "downsample_ratio": 32,
                "transforms": transforms,
                "use_group_norm": True,
                "share_rgb_model": False,
                "imagenet_norm": True,
            },
            "num_inference_steps": num_inference_steps,
            "obs_as_global_cond": True,
            "diffusion_step_embed_dim": diffusion_step_embed_dim,
            "down_dims": list(down_dims),
            "kernel_size": kernel_size,
            "n_groups": n_groups,
            "cond_predict_scale": True,
            "input_pertub": 0.1,
            "train_diffusion_n_samples": 1,
        },
        "ema": {
            "_target_": "diffusion_policy.model.diffusion.ema_model.EMAModel",
            "update_after_step": 0,
            "inv_gamma": 1.0,
            "power": 0.75,
            "min_value": 0.0,
            "max_value": 0.9999,
        },
        "dataloader": {"batch_size": 32, "num_workers": 8, "shuffle": True, "pin_memory": True,
                       "persistent_workers": True},  # fmt: skip
        "val_dataloader": {"batch_size": 32, "num_workers": 8, "shuffle": False, "pin_memory": True,
                           "persistent_workers": True},  # fmt: skip
        "optimizer": {"_target_": "torch.optim.AdamW", "lr": 3.0e-4, "betas": [0.95, 0.999], "eps": 1.0e-8,
                      "weight_decay": 1.0e-6},  # fmt: skip
        "training": {
            "device": "cuda:0",
            "seed": 42,
            "debug": False,
            "resume": False,
            "lr_scheduler": "cosine",
            "lr_warmup_steps": 2000,
            "num_epochs": 120,
            "gradient_accumulate_every": 1,
            "use_ema": use_ema,
            "freeze_encoder": False,
            "rollout_every": 10,
            "checkpoint_every": 10,
            "val_every": 1,
            "sample_every": 5,
            "max_train_steps": None,
            "max_val_steps": None,
            "tqdm_interval_sec": 1.0,
        },
        "logging": {"project": "umi", "resume": False, "mode": "online",
                    "name": "${now:%Y.%m.%d-%H.%M.%S}_${name}_${task_name}", "tags": ["${name}", "${task_name}",
                    "${exp_name}"], "id": None, "group": None},  # fmt: skip
        "checkpoint": {"topk": {"monitor_key": "train_loss", "mode": "min", "k": 20,
                                "format_str": "epoch={epoch:04d}-train_loss={train_loss:.3f}.ckpt"},
                       "save_last_ckpt": True, "save_last_snapshot": False},  # fmt: skip
        "multi_run": {"run_dir": "data/outputs/${now:%Y.%m.%d}/${now:%H.%M.%S}_${name}_${task_name}",
                      "wandb_name_base": "${now:%Y.%m.%d-%H.%M.%S}_${name}_${task_name}"},  # fmt: skip
        "task": {
            "name": "umi",
            "camera_obs_latency": 0.125,
            "robot_obs_latency": 0.0001,
            "gripper_obs_latency": 0.02,
            "dataset_frequeny": 0,
            "obs_down_sample_steps": obs_down_sample_steps,
            "low_dim_obs_horizon": low_dim_obs_horizon,
            "img_obs_horizon": img_obs_horizon,
            "action_horizon": action_horizon,
            "ignore_proprioception": False,
            "shape_meta": shape_meta,
            "task_name": "umi",
            "dataset_path": dataset_path,
            "pose_repr": {"obs_pose_repr": "relative", "action_pose_repr": "relative"},
            "env_runner": {"_target_": "diffusion_policy.env_runner.real_pusht_image_runner.RealPushTImageRunner"},
            "dataset": {
                "_target_": "diffusion_policy.dataset.umi_dataset.UmiDataset",
                "shape_meta": copy.deepcopy(shape_meta),  # a YAML anchor in UMI: a copy once composed
                "dataset_path": "${task.dataset_path}",
                "cache_dir": None,
                "pose_repr": {"obs_pose_repr": "relative", "action_pose_repr": "relative"},
                "action_padding": False,
                "temporally_independent_normalization": False,
                "repeat_frame_prob": 0.0,
                "max_duration": None,
                "seed": 42,
                "val_ratio": 0.05,
            },
        },
    }
    if global_cond_mlp_dim:
        cfg["policy"]["global_cond_mlp_dim"] = global_cond_mlp_dim
    cfg.update(overrides)
    return OmegaConf.create(cfg)
