"""``mobilize record-trajectories CONFIG OUT.npz``: TCP target trajectories of real episodes.

Runs the episodes of a config (normally a scripted expert on the hand-held ``umi_gripper``, the
"UMI-like" trajectories of the paper) and samples the tracked target (the trajectory buffer at
the current time) at 200 Hz in the task frame. Writes the recorded-trajectory format that
training and ``eval-controller`` read (:func:`embodiments.go2_arx5.rl_wbc.training.samplers.load_recorded`):
``ee_pos`` (T, 3) [m], ``ee_axis_angle`` (T, 3) [rad], ``episode_ends`` (M,), ``frequency_hz``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from core import geometry as geo
from core.config import load_config, resolve
from core.registry import default_registry
from core.runtime.episode import Episode, EpisodeSettings
from core.runtime.run import build_parts
from core.runtime.safety import SafetyConfig

RATE_HZ = 200.0


def record(config: Path, out: Path, episodes: int, log=print) -> int:
    resolved = resolve(load_config(config), default_registry(), source=str(config))
    cfg = resolved.config.run
    positions, rotvecs, ends = [], [], []
    for k in range(episodes):
        parts = build_parts(resolved, cfg.seed + k)
        safety = SafetyConfig.model_validate({**parts.embodiment.safety_overrides(), **resolved.config.safety})
        episode = Episode(parts, EpisodeSettings(seed=cfg.seed + k, episode_length_s=cfg.episode_length_s,
                                                 smoothing_window_s=cfg.smoothing_window_s, safety=safety))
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
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "wb") as f:
        np.savez(f, ee_pos=np.concatenate(positions), ee_axis_angle=np.concatenate(rotvecs),
                 episode_ends=np.array(ends), frequency_hz=np.array(RATE_HZ))
    log(f"wrote {out}: {len(ends)} trajectories, {ends[-1]} samples at {RATE_HZ:g} Hz")
    return len(ends)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", type=Path, help="run config (e.g. configs/toss_umi_gripper.toml)")
    parser.add_argument("out", type=Path, help="output .npz")
    parser.add_argument("--episodes", type=int, default=10)


def run(args: argparse.Namespace) -> int:
    record(args.config, args.out, args.episodes)
    return 0
