"""``make demo``: the main job on the built-in simulation, ending with a summary table.

It runs each config of :data:`DEMO_CONFIGS` for a few seeded episodes, writes MCAP logs
under ``runs/demo/<config>/`` and prints one row per config.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from rich.console import Console
from rich.table import Table

from core.config import load_config, resolve
from core.errors import MobilizeError
from core.registry import default_registry
from core.runtime.run import run_episodes

ROOT = Path(__file__).resolve().parent.parent
DEMO_CONFIGS = ("configs/reach_umi_gripper.toml", "configs/reach_ur5e.toml", "configs/reach_go2_arx5.toml")
EPISODES = 3


def main() -> int:
    console = Console()
    registry = default_registry()
    table = Table(title="mobilize demo")
    for col in ("config", "task", "embodiment", "episodes", "success %", "pos err cm", "wall s"):
        table.add_column(col, justify="right")
    for rel in DEMO_CONFIGS:
        path = ROOT / rel
        try:
            resolved = resolve(load_config(path), registry, source=rel)
        except MobilizeError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        out = ROOT / "runs" / "demo" / path.stem
        console.print(f"running {rel}: {EPISODES} episodes -> {out.relative_to(ROOT)}")
        start = time.perf_counter()

        def report(k, result):
            status = "success" if result.success else f"failure ({result.termination})"
            console.print(f"  episode {k} seed {result.seed}: {status}, "
                          f"pos err {100 * result.position_error:.2f} cm, {result.wall_time_s:.1f} s")

        summary = run_episodes(resolved, EPISODES, report, out)
        table.add_row(
            path.stem, resolved.task.entry.name, resolved.embodiment.entry.name, str(EPISODES),
            f"{100 * summary.success_rate:.0f}", f"{100 * summary.position_error:.2f}",
            f"{time.perf_counter() - start:.1f}",
        )
    console.print(table)
    console.print(f"episode logs (MCAP, open in Foxglove): {Path('runs/demo')}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
