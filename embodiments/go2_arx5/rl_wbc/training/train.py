"""Train the whole-body controller with rsl-rl's ``OnPolicyRunner`` (PPO) on :class:`~.env.WbcEnv`.

:func:`train` validates the config first (nothing is built before it passes), then loops:
``eval_interval`` PPO iterations (rsl-rl prints its progress table after each), an evaluation of
the deterministic policy on a separate environment (``Eval/*`` scalars), an export of the
current actor to ``<log_dir>/policy.npz`` and a flush of ``<log_dir>/curve.csv``. TensorBoard
events, ``model_<it>.pt`` checkpoints (every ``save_interval`` and at each evaluation) and a
copy of the config land in ``log_dir``. ``resume=True`` continues from the newest checkpoint
there (network, optimiser, iteration and the curriculum's EMA).

Checkpoints are read with ``torch.load(weights_only=True)`` (rsl-rl's own loader unpickles
freely, which the project does not allow for files).
"""

from __future__ import annotations

import re
import shutil
import time
from pathlib import Path
from typing import Any

import torch
from rsl_rl.runners import OnPolicyRunner
from rsl_rl.utils.logger import Logger

from core.errors import CheckpointError, ConfigError
from core.toml_file import read_toml, toml_text
from embodiments.go2_arx5.rl_wbc.policy_file import save_policy
from embodiments.go2_arx5.rl_wbc.training.config import TrainingConfig, load_training_config, resolved_training_table
from embodiments.go2_arx5.rl_wbc.training.env import WbcEnv
from embodiments.go2_arx5.rl_wbc.training.evaluate import evaluate
from embodiments.go2_arx5.rl_wbc.training.export import numpy_from_actor, policy_spec

DEFAULT_LOG_ROOT = Path("runs") / "rl_wbc"
_CHECKPOINT = re.compile(r"model_(\d+)\.pt$")


def runner_config(c: TrainingConfig) -> dict[str, Any]:
    """The rsl-rl ``OnPolicyRunner`` configuration of a training config."""
    p = c.ppo
    return {
        "num_steps_per_env": p.num_steps_per_env,
        "save_interval": c.runner.save_interval,
        "obs_groups": {"actor": ["actor"], "critic": ["critic"]},
        "algorithm": {
            "class_name": "PPO", "num_learning_epochs": p.num_learning_epochs, "num_mini_batches": p.num_mini_batches,
            "clip_param": p.clip_param, "gamma": p.gamma, "lam": p.lam, "value_loss_coef": p.value_loss_coef,
            "entropy_coef": p.entropy_coef, "learning_rate": p.learning_rate, "max_grad_norm": p.max_grad_norm,
            "schedule": p.schedule, "desired_kl": p.desired_kl, "use_clipped_value_loss": True,
        },
        "actor": {
            "class_name": "MLPModel", "hidden_dims": list(p.actor_hidden_dims), "activation": p.activation,
            "obs_normalization": p.obs_normalization,
            "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": p.init_noise_std},
        },
        "critic": {"class_name": "MLPModel", "hidden_dims": list(p.critic_hidden_dims), "activation": p.activation,
                   "obs_normalization": p.obs_normalization},
        "logger": {"class_name": "embodiments.go2_arx5.rl_wbc.training.logwriter:CurveWriter"},
        "check_for_nan": True,
        "run_name": c.name,
    }  # fmt: skip


class _PersistentLogger(Logger):
    """rsl-rl's logger, but one writer for the whole run (``learn`` is called once per evaluation)."""

    def init_logging_writer(self) -> None:
        if self.writer is None:
            super().init_logging_writer()


class WbcRunner(OnPolicyRunner):
    """``OnPolicyRunner`` that saves the curriculum with each checkpoint and loads safely."""

    def __init__(self, env: WbcEnv, train_cfg: dict, log_dir: str | None, device: str) -> None:
        super().__init__(env, train_cfg, log_dir, device)
        self.logger = _PersistentLogger(
            log_dir=log_dir, cfg=self.cfg, env_cfg=env.cfg, num_envs=env.num_envs, is_distributed=self.is_distributed,
            gpu_world_size=self.gpu_world_size, gpu_global_rank=self.gpu_global_rank, device=self.device,
        )  # fmt: skip

    def save(self, path: str, infos: dict | None = None) -> None:
        super().save(path, {"curriculum": self.env.curriculum.state_dict(), **(infos or {})})

    def load(self, path: str, load_cfg: dict | None = None, strict: bool = True, map_location: str | None = None) -> dict:
        loaded = torch.load(path, weights_only=True, map_location=map_location or self.device)
        self.alg.load(loaded, load_cfg, strict)
        self.current_learning_iteration = int(loaded["iter"]) + 1  # rsl-rl stores the last finished one
        infos = loaded.get("infos") or {}
        if "curriculum" in infos:
            self.env.curriculum.load_state_dict(infos["curriculum"])
        return infos


def latest_checkpoint(log_dir: Path) -> Path | None:
    found = [(int(m.group(1)), p) for p in log_dir.glob("model_*.pt") if (m := _CHECKPOINT.search(p.name))]
    return max(found)[1] if found else None


def write_resolved_config(config_path: str | Path, out: Path) -> None:
    """Keep the run's config beside its checkpoints: the file itself, or, when it ``extends``
    another, the resolved table (so the log dir alone reproduces the run)."""
    if "extends" not in read_toml(config_path, "training config"):
        shutil.copyfile(config_path, out)  # with its comments
        return
    table = resolved_training_table(config_path)
    out.write_text(toml_text(table, header=f"{Path(config_path).name} with its extends chain resolved"))


def train(config_path: str | Path, device: str = "cpu", resume: bool = False, log_dir: str | Path | None = None) -> Path:
    """Train (or resume) with ``config_path``; returns the exported ``policy.npz``."""
    config = load_training_config(config_path)
    log_dir = Path(log_dir) if log_dir is not None else DEFAULT_LOG_ROOT / config.name
    previous = latest_checkpoint(log_dir) if log_dir.is_dir() else None
    if resume and previous is None:
        raise CheckpointError(f"--resume: no model_<it>.pt in {log_dir}; train without --resume first")
    if previous is not None and not resume:
        raise ConfigError(f"{log_dir} already holds a run ({previous.name}); pass --resume or another --log-dir")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError("--device cuda: this torch build has no CUDA device; use --device cpu")
    torch.set_num_threads(config.runner.torch_threads)
    torch.manual_seed(config.runner.seed)
    log_dir.mkdir(parents=True, exist_ok=True)
    write_resolved_config(config_path, log_dir / "config.toml")

    env = WbcEnv(config, device=device)
    eval_cfg = config.model_copy(update={"env": config.env.model_copy(update={"episode_length_s": config.runner.eval_episode_s})})
    eval_env = WbcEnv(eval_cfg, device=device, num_envs=config.runner.eval_envs, seed=config.runner.seed + 1, bank=env.bank)
    runner = WbcRunner(env, runner_config(config), str(log_dir), device)
    if resume:
        runner.load(str(previous))
        print(f"resumed from {previous} at iteration {runner.current_learning_iteration}")
    out = log_dir / "policy.npz"
    total, interval = config.runner.max_iterations, config.runner.eval_interval
    first, start = True, time.perf_counter()
    while runner.current_learning_iteration < total:
        it = runner.current_learning_iteration
        runner.learn(min(interval - it % interval, total - it), init_at_random_ep_len=first and not resume)
        first = False
        done_it = runner.current_learning_iteration  # rsl-rl leaves it at the last finished iteration
        runner.current_learning_iteration += 1
        policy = runner.get_inference_policy(device=device)
        metrics = evaluate(policy, eval_env)
        runner.alg.train_mode()
        writer = runner.logger.writer
        for k, v in metrics.items():
            writer.add_scalar(f"Eval/{k}", v, done_it)
        writer.add_scalar("Eval/wall_s", time.perf_counter() - start, done_it)
        steps = (done_it + 1) * config.ppo.num_steps_per_env * env.num_envs
        trained = {"iteration": done_it, "env_steps": steps, "eval": metrics}
        save_policy(out, numpy_from_actor(policy, policy_spec(env.policy_spec_fields(), config, trained)))
        writer.flush()
        print(f"[eval @ {done_it}] " + ", ".join(f"{k} {v:.3g}" for k, v in metrics.items()) + f" -> {out}")
    return out
