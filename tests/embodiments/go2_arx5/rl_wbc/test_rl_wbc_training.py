"""Training end to end on a tiny config: 2 iterations, export, resume, refusals before anything runs."""

from __future__ import annotations

import csv
import re
from pathlib import Path

import numpy as np
import pytest
import torch

from core.errors import CheckpointError, ConfigError
from embodiments.go2_arx5.rl_wbc.commands import add_subcommands
from embodiments.go2_arx5.rl_wbc.policy_file import load_policy
from embodiments.go2_arx5.rl_wbc.training.config import load_training_config
from embodiments.go2_arx5.rl_wbc.training.export import export_checkpoint
from embodiments.go2_arx5.rl_wbc.training.train import train

CONFIGS = Path(__file__).resolve().parents[4] / "embodiments" / "go2_arx5" / "rl_wbc" / "training" / "configs"
SMOKE = CONFIGS / "smoke.toml"


def test_shipped_configs_are_valid():
    for path in CONFIGS.glob("*.toml"):
        load_training_config(path)
    small = load_training_config(CONFIGS / "cpu_small.toml")
    assert small.ppo.actor_hidden_dims == (128, 64, 32) and small.env.observation.preview_times == (0.02, 0.04, 0.06, 1.0)


def test_two_iterations_train_export_and_resume(tmp_path):
    log = tmp_path / "run"
    out = train(SMOKE, log_dir=log)
    assert sorted(p.name for p in log.glob("model_*.pt")) == ["model_0.pt", "model_1.pt"]
    assert list(log.glob("events.out.tfevents.*")), "TensorBoard events expected"
    rows = list(csv.DictReader((log / "curve.csv").open()))
    assert [r["iteration"] for r in rows] == ["0", "1"]
    assert all(np.isfinite(float(r["Eval/pos_err_cm"])) for r in rows)
    policy = load_policy(out)
    assert policy.spec.trained["iteration"] == 1 and policy.spec.trained["config"] == "smoke"
    # the checkpoint exports to the same policy
    again = load_policy(export_checkpoint(log / "model_1.pt", SMOKE, tmp_path / "again.npz"))
    obs = np.random.default_rng(0).normal(size=(5, policy.obs_dim)).astype(np.float32)
    np.testing.assert_allclose(again(obs), policy(obs), atol=1e-6)
    # a second run into the same folder needs --resume
    with pytest.raises(ConfigError, match="--resume"):
        train(SMOKE, log_dir=log)
    longer = tmp_path / "longer.toml"
    longer.write_text(re.sub(r"max_iterations = 2", "max_iterations = 3", SMOKE.read_text()))
    train(longer, log_dir=log, resume=True)
    assert (log / "model_2.pt").is_file()
    state = torch.load(log / "model_2.pt", weights_only=True)
    assert state["iter"] == 2 and "pos_ema" in state["infos"]["curriculum"]
    assert [r["iteration"] for r in csv.DictReader((log / "curve.csv").open())] == ["0", "1", "2"]


def test_unknown_term_is_refused_before_anything_is_built(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text(SMOKE.read_text() + "\n[rewards.weights]\nfeet_under_knees = -1.0\n")
    with pytest.raises(ConfigError, match="feet_under_knees"):
        train(bad, log_dir=tmp_path / "never")
    assert not (tmp_path / "never").exists()


def test_resume_without_a_checkpoint_is_refused(tmp_path):
    with pytest.raises(CheckpointError, match="no model_"):
        train(SMOKE, log_dir=tmp_path / "empty", resume=True)


def test_command_line_verbs_parse():
    import argparse

    parser = argparse.ArgumentParser()
    add_subcommands(parser.add_subparsers(dest="command"))
    args = parser.parse_args(["train-wbc", str(SMOKE), "--device", "cpu", "--resume", "--log-dir", "x"])
    assert (args.config, args.device, args.resume, args.log_dir) == (SMOKE, "cpu", True, Path("x"))
    assert parser.parse_args(["eval-wbc", "p.npz", str(SMOKE), "--episodes", "8"]).episodes == 8


def test_extends_starts_from_the_parent_and_overrides_table_by_table(tmp_path):
    child = tmp_path / "child.toml"
    child.write_text(f'extends = "{SMOKE}"\nname = "child"\n[env]\npreview = false\n[runner]\nmax_iterations = 3\n')
    base, config = load_training_config(SMOKE), load_training_config(child)
    assert config.name == "child" and not config.env.preview and config.runner.max_iterations == 3
    # the rest of each overridden table, and the tables not mentioned, are the parent's
    assert config.env.num_envs == base.env.num_envs == 8 and config.runner.eval_envs == base.runner.eval_envs
    assert config.ppo == base.ppo and config.trajectories == base.trajectories


def test_extends_refuses_cycles_and_non_strings(tmp_path):
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text('extends = "b.toml"\nname = "a"\n')
    b.write_text('extends = "a.toml"\nname = "b"\n')
    with pytest.raises(ConfigError, match="cycle: a.toml -> b.toml -> a.toml"):
        load_training_config(a)
    a.write_text("extends = 3\n")
    with pytest.raises(ConfigError, match="extends must be a file name"):
        load_training_config(a)
    a.write_text('extends = "missing.toml"\n')
    with pytest.raises(ConfigError, match="missing.toml does not exist"):
        load_training_config(a)


def test_ablation_configs_change_only_their_switch():
    umi = load_training_config(CONFIGS / "cpu_small_umi.toml")
    for file, change in (
        ("cpu_small_umi_no_preview.toml", {"preview": False}),
        ("cpu_small_umi_body_frame.toml", {"target_frame": "body"}),
    ):
        config = load_training_config(CONFIGS / file)
        assert config.env == umi.env.model_copy(update=change)
        assert config.model_copy(update={"name": umi.name, "env": umi.env, "runner": umi.runner}) == umi
        assert config.runner == umi.runner.model_copy(update={"max_iterations": 1000})


def test_the_cup_continuation_adds_the_cup_recordings_and_longer_episodes_only():
    umi = load_training_config(CONFIGS / "cpu_small_umi.toml")
    cup = load_training_config(CONFIGS / "cpu_small_umi_cup.toml")
    assert [p.name for p in cup.trajectories.umi.files] == ["toss_train.npz", "cup_train.npz"]
    assert cup.trajectories.umi.files[0] == umi.trajectories.umi.path
    assert cup.env == umi.env.model_copy(update={"episode_length_s": 17.0})
    assert cup.runner.eval_episode_s == 17.0 and cup.runner.max_iterations > umi.runner.max_iterations
    same = cup.model_copy(update={"name": umi.name, "env": umi.env, "runner": umi.runner, "trajectories": umi.trajectories})
    assert same == umi
    assert cup.trajectories.random == umi.trajectories.random and cup.trajectories.pushing == umi.trajectories.pushing


def test_a_run_from_an_extending_config_keeps_the_resolved_config(tmp_path):
    child = tmp_path / "child.toml"
    child.write_text(f'extends = "{SMOKE}"\nname = "child"\n[env]\npreview = false\n')
    log = tmp_path / "run"
    train(child, log_dir=log)
    kept = (log / "config.toml").read_text()
    assert "extends" not in kept.replace("extends chain", "")
    assert load_training_config(log / "config.toml") == load_training_config(child)
