"""Command-line verbs of the ``rl_wbc`` controller: train, export and evaluate the learned WBC.

    train-wbc CONFIG [--device cpu|cuda] [--resume] [--log-dir DIR]
    export-wbc CHECKPOINT CONFIG OUT
    eval-wbc POLICY CONFIG [--episodes N] [--episode-s S] [--seed K]

:func:`add_subcommands` adds them to the given sub-parsers; each sets ``func`` (``args -> exit
status``). Training and evaluation modules are imported only when a verb runs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def _train(args: argparse.Namespace) -> int:
    from embodiments.go2_arx5.rl_wbc.training.train import train

    out = train(args.config, device=args.device, resume=args.resume, log_dir=args.log_dir)
    print(f"exported policy: {out}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from embodiments.go2_arx5.rl_wbc.training.export import export_checkpoint

    print(f"wrote {export_checkpoint(args.checkpoint, args.config, args.output)}")
    return 0


def _eval(args: argparse.Namespace) -> int:
    import torch

    from embodiments.go2_arx5.rl_wbc.policy_file import load_policy
    from embodiments.go2_arx5.rl_wbc.training.config import load_training_config
    from embodiments.go2_arx5.rl_wbc.training.env import WbcEnv
    from embodiments.go2_arx5.rl_wbc.training.evaluate import evaluate, numpy_policy

    config = load_training_config(args.config)
    env_cfg = config.env.model_copy(update={"episode_length_s": args.episode_s or config.runner.eval_episode_s})
    env = WbcEnv(config.model_copy(update={"env": env_cfg}), num_envs=args.episodes, seed=args.seed)
    policy = load_policy(args.policy)
    env.layout.check_matches(policy.spec.observation, str(args.policy))
    torch.set_num_threads(1)
    print(json.dumps(evaluate(numpy_policy(policy), env), indent=1))
    return 0


def add_subcommands(subparsers: argparse._SubParsersAction) -> None:
    """Add ``train-wbc``, ``export-wbc`` and ``eval-wbc`` to ``subparsers``."""
    p = subparsers.add_parser("train-wbc", help="train the learned whole-body controller (rsl-rl PPO on MuJoCo)")
    p.add_argument("config", type=Path, metavar="CONFIG", help="training config (.toml), e.g. "
                   "embodiments/go2_arx5/rl_wbc/training/configs/cpu_small.toml")  # fmt: skip
    p.add_argument("--device", choices=("cpu", "cuda"), default="cpu", help="torch device of the networks")
    p.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in the log dir")
    p.add_argument("--log-dir", type=Path, default=None, help="output folder (default runs/rl_wbc/<config name>)")
    p.set_defaults(func=_train)
    p = subparsers.add_parser("export-wbc", help="export an rsl-rl checkpoint (model_<it>.pt) to the numpy .npz policy")
    p.add_argument("checkpoint", type=Path)
    p.add_argument("config", type=Path, help="the training config of that run")
    p.add_argument("output", type=Path, metavar="OUT", help="policy file to write (.npz)")
    p.set_defaults(func=_export)
    p = subparsers.add_parser("eval-wbc", help="evaluate an exported policy: tracking error, survival, power")
    p.add_argument("policy", type=Path, help="exported policy (.npz)")
    p.add_argument("config", type=Path, help="training config whose environment and randomisation to use")
    p.add_argument("--episodes", type=int, default=64, help="episodes (one per simulated robot)")
    p.add_argument("--episode-s", type=float, default=None, help="episode length [s] (default: the config's eval length)")
    p.add_argument("--seed", type=int, default=12345)
    p.set_defaults(func=_eval)
