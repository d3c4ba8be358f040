"""Throughput of the whole-body-controller training environment against bare batched MuJoCo.

Figure: policy (controller) steps per second of :class:`~embodiments.go2_arx5.rl_wbc.training.env.WbcEnv`
(``--envs`` robots, ``--threads`` mujoco.batch threads, all randomisation on, random actions of
0.5 std): one step is 4 physics steps plus the numpy PD loop, observations, rewards,
terminations and resets. Baseline, in the same run and from the same states: the env's own
``mujoco.batch.Batch`` advanced by ``batch.step(nstep=4)`` with the controls held (no Python
between physics steps). Rounds alternate env and bare stepping, restoring the snapshot in
between, so both start from the same robots. Ratio = env / bare (target >= 0.7).

For the choice of backend it also times the alternative, a pool of one ``MjData`` per robot
stepped with ``mujoco.mj_step`` in one Python thread (bare, from the same states).

Run: ``python benchmarks/wbc_env_throughput.py [--envs 256] [--threads 2] [--steps 50] [--rounds 5]``.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
import torch

from embodiments.go2_arx5.rl_wbc.training.config import TrainingConfig
from embodiments.go2_arx5.rl_wbc.training.env import WbcEnv

TARGET_RATIO = 0.7


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--envs", type=int, default=256)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--steps", type=int, default=50, help="policy steps per round")
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    torch.set_num_threads(1)
    cfg = TrainingConfig.model_validate({
        "env": {"num_envs": args.envs, "num_threads": args.threads},
        "trajectories": {"random": {"count": 64, "duration_s": 8.0}},
    })  # fmt: skip
    env = WbcEnv(cfg, seed=0)
    r = env.robots
    rng = np.random.default_rng(0)
    actions = [torch.as_tensor(rng.normal(scale=0.5, size=(args.envs, 18)), dtype=torch.float32) for _ in range(args.steps)]
    for a in actions[:20]:  # leave the start pose behind
        env.step(a)
    t_env = t_bare = 0.0
    for _ in range(args.rounds):
        snapshot = (r.qpos.copy(), r.qvel.copy(), r.ctrl.copy())
        t0 = time.perf_counter()
        for a in actions:
            env.step(a)
        t_env += time.perf_counter() - t0
        after = (r.qpos.copy(), r.qvel.copy(), r.ctrl.copy())
        r.qpos[:], r.qvel[:], r.ctrl[:] = snapshot
        t0 = time.perf_counter()
        for _ in actions:
            r.batch.step(nstep=env.config.env.decimation)
        t_bare += time.perf_counter() - t0
        r.qpos[:], r.qvel[:], r.ctrl[:] = after  # carry on from where the env was
    n = args.envs * args.steps * args.rounds
    pool = [r.batch.get_data(i) for i in range(args.envs)]
    t0 = time.perf_counter()
    for _ in range(max(1, args.steps // 5)):
        for d in pool:
            for _ in range(env.config.env.decimation):
                mujoco.mj_step(r.model, d)
    pool_sps = args.envs * max(1, args.steps // 5) / (time.perf_counter() - t0)
    env_sps, bare_sps = n / t_env, n / t_bare
    print(f"{args.envs} robots, {args.threads} threads, {n} policy steps each way")
    print(f"env:  {env_sps:9.0f} controller steps/s ({env_sps * env.config.env.decimation:9.0f} physics steps/s)")
    print(f"bare: {bare_sps:9.0f} controller steps/s ({bare_sps * env.config.env.decimation:9.0f} physics steps/s), "
          "mujoco.batch.step(nstep=4)")  # fmt: skip
    print(f"pool: {pool_sps:9.0f} controller steps/s ({pool_sps * env.config.env.decimation:9.0f} physics steps/s), "
          "one MjData per robot, mj_step in one thread")  # fmt: skip
    print(f"ratio env / bare: {env_sps / bare_sps:.2f} (target >= {TARGET_RATIO})")


if __name__ == "__main__":
    main()
