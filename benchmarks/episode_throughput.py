"""Benchmark: episode throughput (simulated seconds per wall second) against bare ``mj_step``.

For each run config given (default: the reach configs), one full episode runs through the real
runtime (policy, buffer, safety layer, controller, actuator, MCAP logging off), then the same
compiled scene is stepped bare with ``mj_step`` for the same number of physics steps. Prints
both rates and the ratio (runtime / bare): the overhead of everything that is not physics.
Run: ``python benchmarks/episode_throughput.py [CONFIG ...]``.
"""

from __future__ import annotations

import argparse
import time

import mujoco

from core.config import load_config, resolve
from core.registry import default_registry
from core.runtime.episode import Episode, EpisodeSettings
from core.runtime.run import build_parts

DEFAULT_CONFIGS = ["configs/reach_umi_gripper.toml", "configs/reach_ur5e.toml"]


def measure(path: str, registry) -> tuple[float, float, int]:
    resolved = resolve(load_config(path), registry, source=path)
    episode = Episode(build_parts(resolved, 0), EpisodeSettings(seed=0))
    start = time.perf_counter()
    result = episode.run()
    wall = time.perf_counter() - start
    steps = episode.clock.ticks
    model, data = episode.model, mujoco.MjData(episode.model)
    start = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_step(model, data)
    bare = time.perf_counter() - start
    return result.duration_s / wall, result.duration_s / bare, steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("configs", nargs="*", default=DEFAULT_CONFIGS)
    args = parser.parse_args()
    registry = default_registry()
    print(f"{'config':<40} {'runtime sim s/wall s':>22} {'bare mj_step':>14} {'ratio':>7}")
    for path in args.configs:
        runtime, bare, steps = measure(path, registry)
        print(f"{path:<40} {runtime:>22.1f} {bare:>14.1f} {runtime / bare:>7.3f}   ({steps} physics steps)")


if __name__ == "__main__":
    main()
