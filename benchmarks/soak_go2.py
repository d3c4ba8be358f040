"""Soak: the legged embodiment for 30 simulated minutes with the policy replanning.

The Go2 + ARX5 runs the ``placo_wbc`` controller through the real runtime (safety layer, MCAP
log to a temporary file, ground-truth odometry) while a policy replans a slow figure-eight for
the TCP at 10 Hz (1 s horizons). Every simulated minute the resident memory (RSS) and the
Python heap (tracemalloc) are sampled; every control period's wall time is measured.
Prints memory growth (MB per simulated minute after the first minute, by least squares), the
number of control periods whose wall time exceeded the 20 ms real-time budget (overruns), and
the real-time factor. Run: ``python benchmarks/soak_go2.py [--minutes 30]``.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

from core.config import parse_config, resolve
from core.interfaces.policy import TrajectoryPolicy
from core.registry import default_registry
from core.runtime.episode import Episode, EpisodeSettings
from core.runtime.run import build_parts
from core.trajectory import Trajectory

CONTROL_BUDGET_S = 0.02


class FigureEight(TrajectoryPolicy):
    """Replans a 0.08 m figure-eight around the TCP's start pose, 1 s ahead, at 10 Hz."""

    rate_hz = 10.0

    def reset(self, seed: int) -> None:
        self.T0 = None

    def predict(self, obs) -> Trajectory:
        if self.T0 is None:
            self.T0 = obs.T_task_tcp.copy()
        times = obs.t + np.linspace(0.0, 1.0, 11)
        w = 2 * np.pi / 8.0  # one loop per 8 s
        s = np.clip(times / 2.0, 0.0, 1.0)[:, None]  # ramp in over 2 s (start gate)
        offset = s * np.stack([0.08 * np.sin(w * times), 0.08 * np.sin(2 * w * times), 0.03 * np.sin(w * times)], -1)
        T = np.repeat(self.T0[None], len(times), 0)
        T[:, :3, 3] += offset
        return Trajectory.from_transforms(times, T, np.full(len(times), 0.05))


def rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * resource.getpagesize() / 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--minutes", type=float, default=30.0, help="simulated minutes")
    args = parser.parse_args()
    cfg = parse_config({
        "embodiment": {"name": "go2_arx5"},
        "policy": {"name": "replay", "options": {"path": "tasks/reach/assets/reach_square.npz"}},
        "task": {"name": "reach", "options": {"targets": "tasks/reach/assets/reach_square.npz",
                                              "episode_length_s": args.minutes * 60.0}},
    })
    resolved = resolve(cfg, default_registry())
    parts = build_parts(resolved, 0)
    parts = type(parts)(parts.embodiment, parts.controller, parts.odometry, FigureEight(), parts.task)
    with tempfile.TemporaryDirectory() as tmp:
        episode = Episode(parts, EpisodeSettings(seed=0, log_path=Path(tmp) / "soak.mcap", log_images=False))
        samples: list[tuple[float, float, float]] = []
        # preallocated, so the probe itself does not grow the heap it measures
        period_walls = np.zeros(int(args.minutes * 60.0 / CONTROL_BUDGET_S) + 10)
        state = {"last_wall": None, "next_control": 0.0, "next_sample": 0.0, "n": 0}
        tracemalloc.start()

        def probe(ep: Episode) -> None:
            t = ep.data.time
            if t + 1e-9 >= state["next_control"]:
                now = time.perf_counter()
                if state["last_wall"] is not None and state["n"] < len(period_walls):
                    period_walls[state["n"]] = now - state["last_wall"]
                    state["n"] += 1
                state["last_wall"] = now
                state["next_control"] += CONTROL_BUDGET_S
            if t + 1e-9 >= state["next_sample"]:
                samples.append((t / 60.0, rss_mb(), tracemalloc.get_traced_memory()[0] / 1e6))
                state["next_sample"] += 60.0
                if len(samples) > 1:
                    print(f"  t = {t / 60:5.1f} min  RSS {samples[-1][1]:7.1f} MB  heap {samples[-1][2]:6.1f} MB", flush=True)

        episode.step_hooks.append(probe)
        start = time.perf_counter()
        result = episode.run()
        wall = time.perf_counter() - start
        log_mb = (Path(tmp) / "soak.mcap").stat().st_size / 1e6
    tracemalloc.stop()
    minutes, rss, heap = (np.array(c) for c in zip(*samples))
    keep = minutes >= 1.0
    rss_slope = np.polyfit(minutes[keep], rss[keep], 1)[0] if keep.sum() > 1 else float("nan")
    heap_slope = np.polyfit(minutes[keep], heap[keep], 1)[0] if keep.sum() > 1 else float("nan")
    walls = period_walls[: state["n"]]
    overruns = int(np.sum(walls > CONTROL_BUDGET_S))
    print(f"simulated {result.duration_s / 60:.1f} min in {wall:.0f} s wall: real-time factor {result.duration_s / wall:.1f}x")
    print(f"survived: {result.survived}, termination: {result.termination}, "
          f"tracking error {100 * result.position_error:.2f} cm, safety events {len(result.events)}")
    print(f"memory growth: RSS {rss_slope:+.3f} MB/min, Python heap {heap_slope:+.4f} MB/min "
          f"(RSS {rss[keep][0]:.0f} -> {rss[-1]:.0f} MB); MCAP log {log_mb:.0f} MB")
    print(f"control periods: {len(walls)}, wall time per period median {1e3 * np.median(walls):.2f} ms, "
          f"p99 {1e3 * np.percentile(walls, 99):.2f} ms; overruns of the {1e3 * CONTROL_BUDGET_S:.0f} ms budget: "
          f"{overruns} ({100 * overruns / max(1, len(walls)):.3f} %)")


if __name__ == "__main__":
    main()
