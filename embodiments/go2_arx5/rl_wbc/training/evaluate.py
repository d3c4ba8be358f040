"""Evaluation of a whole-body-controller policy: one episode per robot, deterministic actions.

Reports the paper's table-1 metrics (:mod:`.metrics`) over the first episode of every robot of
an evaluation environment (same randomisation as training, its own seed): mean position error
[cm], mean orientation error [deg], survival [%] (episodes ended by the time limit, not by a
forbidden contact), literal and mechanical power [kW].
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch
from tensordict import TensorDict

from embodiments.go2_arx5.rl_wbc.policy_file import NumpyPolicy
from embodiments.go2_arx5.rl_wbc.training.env import WbcEnv

Policy = Callable[[TensorDict], torch.Tensor]


def numpy_policy(policy: NumpyPolicy) -> Policy:
    """Wrap an exported policy to take the environment's observation TensorDict."""
    return lambda obs: torch.from_numpy(policy(obs["actor"].cpu().numpy()))


def evaluate(policy: Policy, env: WbcEnv) -> dict[str, float]:
    """Run one episode on every robot of ``env`` (reset first) and average the table-1 metrics."""
    obs = env.reset_all()
    with torch.inference_mode():
        for _ in range(env.max_episode_length):
            obs, _, _, _ = env.step(policy(obs))
    first: dict[int, dict[str, float]] = {}
    for rec in env.metrics.records:
        first.setdefault(int(rec["env"]), rec)
    recs = list(first.values())
    mean = lambda key: float(np.mean([r[key] for r in recs]))  # noqa: E731
    return {
        "episodes": float(len(recs)),
        "pos_err_cm": mean("pos_err_cm"),
        "orn_err_deg": mean("orn_err_deg"),
        "survival_pct": 100.0 * mean("survived"),
        "power_kw": mean("power_kw"),
        "mech_power_kw": mean("mech_power_kw"),
    }
