"""Benchmark: how fast each body releases the ball in the scripted toss.

The scripted toss plans a swing that lets go of the ball at the speed that carries it into the
bin (``policies.scripted.toss.release_speed``, about 1.9 m/s at 45 deg). Whether a body can
throw is whether it reaches that speed. For each run config (default: the toss on
``umi_gripper``, ``ur5e`` and ``go2_arx5``), ``N`` seeded episodes run through
:func:`core.runtime.run.run_episodes` with the ``scripted`` policy; a probe takes the ball's
velocity (task frame) at the first moment after the grasp that the measured finger opening
exceeds the ball's diameter (the release: on the hand-held gripper this gives the planned speed
to 1 %). Prints, per body, the planned release speed,
the measured one (mean over episodes; forward and up components), their ratio, the ratio to the
hand-held gripper's measured speed in the same run (the baseline, the first config), and the
task's success rate. A success without a release near the planned speed is a ball that dropped
and rolled to within the task's radius of the bin.

Run::

    python benchmarks/toss_release.py                       # 3 episodes per body
    python benchmarks/toss_release.py --episodes 10 --configs configs/toss_go2_arx5.toml
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from core.config import PluginChoice, load_config, resolve
from core.registry import default_registry
from core.runtime.episode import Episode
from core.runtime.run import run_episodes
from tasks.ball_toss.release import ReleaseProbe

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = ("configs/toss_umi_gripper.toml", "configs/toss_ur5e.toml", "configs/toss_go2_arx5.toml")


def measure(config: Path, episodes: int, seed: int) -> dict:
    cfg = load_config(config)
    cfg = cfg.with_run(log_mcap=False, seed=seed, episodes=episodes)
    cfg = cfg.model_copy(update={"policy": PluginChoice(name="scripted")})
    resolved = resolve(cfg, default_registry(), str(config))
    probes: list[ReleaseProbe] = []
    planned: list[float] = []
    episodes_run: list[Episode] = []

    def on_start(k: int, episode: Episode) -> None:
        probes.append(ReleaseProbe())
        episode.step_hooks.append(probes[-1])
        episodes_run.append(episode)

    def on_episode(k: int, result) -> None:
        speed = getattr(episodes_run[k].parts.policy.behaviour, "release_speed", None)
        if speed is not None:
            planned.append(float(speed))

    with tempfile.TemporaryDirectory() as out:
        summary = run_episodes(resolved, episodes, on_episode, Path(out), on_start=on_start)
    released = [p.velocity for p in probes if p.velocity is not None]
    v = np.mean(released, axis=0) if released else np.full(3, np.nan)
    return {
        "embodiment": cfg.embodiment.name,
        "planned_m_s": float(np.mean(planned)) if planned else float("nan"),
        "speed_m_s": float(np.linalg.norm(v)),
        "forward_m_s": float(np.hypot(v[0], v[1])),
        "up_m_s": float(v[2]),
        "released": len(released),
        "success": summary.success_rate,
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", nargs="+", default=list(CONFIGS), help="toss run configs; the first is the baseline")
    parser.add_argument("--episodes", "-n", type=int, default=3, help="episodes per body (seeded)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the first episode")
    args = parser.parse_args()
    rows = []
    for c in args.configs:
        path = Path(c) if Path(c).is_absolute() else ROOT / c
        print(f"{path.name}: {args.episodes} episodes ...", flush=True)
        rows.append(measure(path, args.episodes, args.seed))
    base = rows[0]["speed_m_s"]
    print("embodiment      planned  released  forward     up  x plan  x base   n  success")
    for r in rows:
        ratios = f"{r['speed_m_s'] / r['planned_m_s']:6.2f}x {r['speed_m_s'] / base:6.2f}x"
        speeds = f"{r['planned_m_s']:7.2f}  {r['speed_m_s']:8.2f}  {r['forward_m_s']:7.2f} {r['up_m_s']:6.2f}"
        print(f"{r['embodiment']:<14} {speeds} {ratios} {r['released']:3d} {100 * r['success']:7.1f}%")
    print("(speeds in m/s, task frame; 'x base': against the first config's measured release)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
