"""Export a trained rsl-rl actor to the numpy ``.npz`` policy format (:mod:`..policy_file`).

The actor is rsl-rl's ``MLPModel``: ``obs_normalizer`` (``EmpiricalNormalization`` or identity),
then ``mlp`` (``Linear``/``ELU`` pairs, a final ``Linear``), whose output is the Gaussian's mean.
Checkpoints (``model_<it>.pt``) are read with ``torch.load(weights_only=True)``: tensors and
plain containers only, never arbitrary objects.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.models import MLPModel
from rsl_rl.modules import EmpiricalNormalization
from tensordict import TensorDict

from core.errors import CheckpointError
from embodiments.go2_arx5.rl_wbc.policy_file import NumpyPolicy, PolicySpec, save_policy
from embodiments.go2_arx5.rl_wbc.training.config import TrainingConfig, load_training_config


def numpy_from_actor(actor: MLPModel, spec: PolicySpec) -> NumpyPolicy:
    """The deterministic part of ``actor`` as a :class:`NumpyPolicy` (float32)."""
    linears = [m for m in actor.mlp if isinstance(m, torch.nn.Linear)]
    others = {type(m).__name__ for m in actor.mlp if not isinstance(m, torch.nn.Linear)}
    if others - {"ELU"}:
        raise CheckpointError(f"actor MLP has layers {sorted(others)}; the numpy runtime supports Linear + ELU only")
    norm = actor.obs_normalizer
    d = linears[0].in_features
    if isinstance(norm, EmpiricalNormalization):
        mean, std, eps = norm.mean.cpu().numpy(), norm.std.cpu().numpy(), float(norm.eps)
    else:
        mean, std, eps = np.zeros(d, np.float32), np.ones(d, np.float32), 0.0
    weights = [m.weight.detach().cpu().numpy() for m in linears]
    biases = [m.bias.detach().cpu().numpy() for m in linears]
    return NumpyPolicy(spec, mean, std, eps, weights, biases)


def policy_spec(env_fields: dict[str, Any], config: TrainingConfig, trained: dict[str, Any]) -> PolicySpec:
    """The spec of a policy trained with ``config`` (``env_fields``: :meth:`WbcEnv.policy_spec_fields`)."""
    return PolicySpec(**env_fields, hidden_dims=config.ppo.actor_hidden_dims, activation=config.ppo.activation,
                      trained={"config": config.name, **trained})  # fmt: skip


def actor_model(config: TrainingConfig, obs_dim: int, critic_dim: int, num_actions: int) -> MLPModel:
    """An untrained actor shaped as training builds it (for loading checkpoints)."""
    obs = TensorDict({"actor": torch.zeros(1, obs_dim), "critic": torch.zeros(1, critic_dim)}, batch_size=[1])
    p = config.ppo
    return MLPModel(
        obs, {"actor": ["actor"], "critic": ["critic"]}, "actor", num_actions, hidden_dims=p.actor_hidden_dims,
        activation=p.activation, obs_normalization=p.obs_normalization,
        distribution_cfg={"class_name": "GaussianDistribution", "init_std": p.init_noise_std},
    )  # fmt: skip


def export_checkpoint(checkpoint: str | Path, config_path: str | Path, out: str | Path) -> Path:
    """Read an rsl-rl checkpoint of a run trained with ``config_path`` and write ``out`` (.npz)."""
    from embodiments.go2_arx5.rl_wbc.training.env import WbcEnv  # the env fixes the layout

    config = load_training_config(config_path)
    try:
        state = torch.load(checkpoint, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for unreadable or unsafe files
        raise CheckpointError(f"{checkpoint}: not a readable rsl-rl checkpoint ({exc})") from None
    if "actor_state_dict" not in state:
        raise CheckpointError(f"{checkpoint}: no actor_state_dict; not an rsl-rl PPO checkpoint")
    env = WbcEnv(config, num_envs=1)
    obs = env.get_observations()
    actor = actor_model(config, obs["actor"].shape[1], obs["critic"].shape[1], env.num_actions)
    try:
        actor.load_state_dict(state["actor_state_dict"], strict=True)
    except RuntimeError as exc:
        raise CheckpointError(f"{checkpoint}: does not fit config {config_path}: {exc}") from None
    spec = policy_spec(env.policy_spec_fields(), config, {"iteration": int(state.get("iter", -1))})
    return save_policy(out, numpy_from_actor(actor, spec))
