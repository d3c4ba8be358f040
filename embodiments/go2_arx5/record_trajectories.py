"""``mobilize record-trajectories CONFIG OUT.npz``: TCP target trajectories of real episodes.

Runs the episodes of a config (normally a scripted expert on the hand-held ``umi_gripper``, the
"UMI-like" trajectories of the paper) and samples the tracked target (the trajectory buffer at
the current time) at 200 Hz in the task frame. Writes the recorded-trajectory format that
training and ``eval-controller`` read (:func:`embodiments.go2_arx5.rl_wbc.training.samplers.load_recorded`):
``ee_pos`` (T, 3) [m], ``ee_axis_angle`` (T, 3) [rad], ``episode_ends`` (M,), ``frequency_hz``,
and ``T_task_stance`` (4, 4): the floor frame under the ``--stance-for`` embodiment (default
``go2_arx5``) where the config's task stands it, so that training and evaluation put the trajectories where the task has
them relative to that robot (heights above the floor kept) instead of translating them onto its
start TCP. A hand-held gripper's recording, translated, would otherwise start at the legged
robot's TCP height: the scripted toss, which starts low to pick the ball, then rises 1.26 m
above the floor, out of the Go2 + ARX5's reach. ``--stance-for none`` leaves it out.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from core import geometry as geo
from core.capabilities import Capability
from core.config import load_config, resolve
from core.errors import ConfigError
from core.registry import BuildContext, default_registry
from core.runtime.episode import Episode
from core.runtime.run import build_parts, episode_settings
from embodiments.go2_arx5.rl_wbc.training.samplers import save_recorded
from embodiments.go2_arx5.stance import floor_frame

RATE_HZ = 200.0


def task_stance(resolved, embodiment_name: str, seed: int) -> np.ndarray:
    """``T_task_stance`` ``(4, 4)``: the floor frame under ``embodiment_name`` where the config's
    task stands it (:func:`embodiments.go2_arx5.stance.floor_frame`)."""
    registry = default_registry()
    task_name = resolved.task.entry.name
    embodiment = registry.get("embodiments", embodiment_name).build({}, BuildContext(task_name=task_name, seed=seed))
    if not embodiment.has(Capability.MOBILE_BASE):
        raise ConfigError(f"--stance-for {embodiment_name!r} is not a mobile-base embodiment; a stance is where a "
                          "task stands a legged (or wheeled) robot. Use go2_arx5, or 'none'")  # fmt: skip
    task = resolved.task.build(BuildContext(embodiment=embodiment, task_name=task_name, seed=seed))
    return floor_frame(task.robot_placement(embodiment), embodiment.nominal_base_height())


def record(config: Path, out: Path, episodes: int, log=print, stance_for: str | None = "go2_arx5") -> int:
    resolved = resolve(load_config(config), default_registry(), source=str(config))
    cfg = resolved.config.run
    T_task_stance = None if stance_for is None else task_stance(resolved, stance_for, cfg.seed)
    positions, rotvecs, ends = [], [], []
    for k in range(episodes):
        parts = build_parts(resolved, cfg.seed + k)
        episode = Episode(parts, episode_settings(resolved, parts, cfg.seed + k))
        samples: list[np.ndarray] = []

        def probe(ep: Episode, samples=samples) -> None:
            if ep.buffer.current is not None:
                samples.append(ep.buffer.current.sample_transforms(ep.data.time)[0])

        episode.step_hooks.append(probe)
        result = episode.run()
        parts.odometry.close()
        if len(samples) < 2:
            continue
        T = np.stack(samples)
        positions.append(T[:, :3, 3])
        rotvecs.append(geo.matrix_to_rotvec(T[:, :3, :3]))
        ends.append(sum(len(p) for p in positions))
        log(f"episode {k + 1}/{episodes}: {'success' if result.success else 'failure'}, {len(T)} samples")
    save_recorded(out, list(zip(positions, rotvecs)), T_task_stance)
    stance = ""
    if T_task_stance is not None:
        stance = f", stance of {stance_for}: floor at {np.round(T_task_stance[:3, 3], 3).tolist()} in the task frame"
    log(f"wrote {out}: {len(ends)} trajectories, {ends[-1]} samples at {RATE_HZ:g} Hz{stance}")
    return len(ends)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", type=Path, help="run config (e.g. configs/toss_umi_gripper.toml)")
    parser.add_argument("out", type=Path, help="output .npz")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--stance-for", default="go2_arx5", metavar="EMBODIMENT",
                        help="store where the task stands this legged embodiment (default go2_arx5; 'none': translate "
                             "the trajectories onto the robot's start TCP instead)")


def run(args: argparse.Namespace) -> int:
    record(args.config, args.out, args.episodes, stance_for=None if args.stance_for == "none" else args.stance_for)
    return 0
