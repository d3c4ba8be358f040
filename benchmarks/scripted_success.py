"""Benchmark: success rate of the scripted experts over seeded episodes.

For each task, ``N`` episodes (seeds ``seed .. seed + N - 1``) run through
:func:`core.runtime.run.run_episodes` with the ``scripted`` policy on the embodiment (and
odometry, controller, run settings) of a run config. Prints the success and survival rates,
the mean tracking errors (paper metric: |p_tcp - p_target|, geodesic angle), the ratio of the
success rate to the paper's real-world result with motion capture (facts §6: cup 85 %, push
95 %, toss 75 %), and the real-time factor measured in the same run.

Run::

    python benchmarks/scripted_success.py                      # all three tasks, 10 episodes each
    python benchmarks/scripted_success.py --task cup_rearrangement --config configs/cup_umi_gripper.toml --episodes 50

``--config`` defaults to the task's ``configs/<short>_umi_gripper.toml``; its ``[task]`` is
replaced by ``--task`` (with the config's task options when the names match) and its
``[policy]`` by ``scripted``. No MCAP logs are written.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from core.config import PluginChoice, load_config, resolve
from core.registry import default_registry
from core.runtime.run import run_episodes

ROOT = Path(__file__).resolve().parents[1]

#: task -> (default run config, paper's real-world success with mocap, facts §6)
TASKS = {
    "cup_rearrangement": ("configs/cup_umi_gripper.toml", 0.85),
    "kettlebell_push": ("configs/push_umi_gripper.toml", 0.95),
    "ball_toss": ("configs/toss_umi_gripper.toml", 0.75),
}


def measure(task: str, config: Path, episodes: int, seed: int) -> dict[str, float]:
    cfg = load_config(config)
    task_choice = cfg.task if cfg.task.name == task else PluginChoice(name=task)
    cfg = cfg.with_run(log_mcap=False, seed=seed, episodes=episodes)
    cfg = cfg.model_copy(update={"task": task_choice, "policy": PluginChoice(name="scripted")})
    resolved = resolve(cfg, default_registry(), str(config))
    failures: list[str] = []

    def on_episode(k, result):
        if not result.success:
            failures.append(f"seed {result.seed}: {result.termination}")

    wall0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        summary = run_episodes(resolved, episodes, on_episode, Path(out))
    wall = time.perf_counter() - wall0
    sim = sum(r.duration_s for r in summary.results)
    return {
        "success": summary.success_rate,
        "survival": summary.survival_rate,
        "position_error_m": summary.position_error,
        "orientation_error_rad": summary.orientation_error,
        "realtime_factor": sim / wall,
        "wall_s": wall,
        "failures": failures,
        "embodiment": cfg.embodiment.name,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", choices=[*TASKS, "all"], default="all", help="task to measure (default: all three)")
    parser.add_argument(
        "--config", type=Path, default=None, help="run config naming the embodiment (default: the task's umi_gripper config)"
    )
    parser.add_argument("--episodes", "-n", type=int, default=10, help="episodes per task (seeded)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    args = parser.parse_args()
    tasks = list(TASKS) if args.task == "all" else [args.task]
    if args.config is not None and len(tasks) > 1:
        parser.error("--config needs a single --task")
    print(f"{'task':18s} {'embodiment':12s} {'N':>4s} {'success':>8s} {'vs paper':>9s} {'survival':>9s} "
          f"{'pos err':>8s} {'orn err':>8s} {'x realtime':>10s}")
    for task in tasks:
        default_config, paper = TASKS[task]
        config = args.config or ROOT / default_config
        m = measure(task, config, args.episodes, args.seed)
        print(f"{task:18s} {m['embodiment']:12s} {args.episodes:4d} {100 * m['success']:7.1f}% "
              f"{m['success'] / paper:8.2f}x "
              f"{100 * m['survival']:8.1f}% {100 * m['position_error_m']:6.2f}cm "
              f"{np.degrees(m['orientation_error_rad']):6.2f}deg "
              f"{m['realtime_factor']:9.1f}x")
        for failure in m["failures"]:
            print(f"    failed: {failure}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
