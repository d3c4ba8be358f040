"""``make demo``: the main job on the built-in simulation — zero-shot cross-embodiment runs.

The cup-rearrangement config (``configs/cup_umi_gripper.toml``: the scripted expert on the
hand-held UMI gripper) runs unchanged except for its embodiment line on the UMI gripper, the
UR5e and the Go2 + ARX5; then, when the shipped diffusion-policy checkpoint is present, the
same with that checkpoint (``configs/cup_umi_diffusion.toml``). Each prints a table; MCAP logs
go to ``runs/demo/``. The episodes run side by side, one worker process per available CPU core
(the same results as one by one, :func:`core.runtime.run.run_episodes`).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from core.console import make_console
from core.errors import MobilizeError
from core.runtime.jobs import available_cores
from core.runtime.zero_shot import DEFAULT_EMBODIMENTS, failure_lines, table, zero_shot

ROOT = Path(__file__).resolve().parent.parent
DEMO_RUNS = (
    ("configs/cup_umi_gripper.toml", 3),
    ("configs/cup_umi_diffusion.toml", 5),
)


def main() -> int:
    console = make_console()
    start = time.perf_counter()
    jobs = available_cores()
    for rel, episodes in DEMO_RUNS:
        path = ROOT / rel
        if not path.is_file():
            console.print(f"[yellow]skipping {rel}: not present[/yellow]")
            continue
        console.rule(f"{rel}: {episodes} episodes on each of {', '.join(DEFAULT_EMBODIMENTS)} ({jobs} side by side)")
        try:
            rows = zero_shot(path, DEFAULT_EMBODIMENTS, episodes, ROOT / "runs" / "demo" / path.stem, console, jobs=jobs)
        except MobilizeError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        console.print(table(rows, f"zero-shot: {rel}"))
        for line in failure_lines(rows):
            console.print(line)
    console.print(f"done in {time.perf_counter() - start:.0f} s; episode logs (MCAP, open in Foxglove): runs/demo/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
