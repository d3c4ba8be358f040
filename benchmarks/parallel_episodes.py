"""Benchmark: episodes side by side in worker processes (``--jobs``) against one by one.

Runs ``--episodes`` episodes of a config (default: the shipped diffusion policy's cup run on
``--embodiment``, MCAP logging off) first in this process, then with ``--jobs`` worker processes,
and prints both wall times, the speed-up (one by one / side by side) and whether every episode
came out the same (seed, success, tracking errors, termination). The ideal speed-up is
``min(jobs, episodes, free cores)``; starting the workers (imports, one per worker) and the last
episodes running alone take from it.

    python benchmarks/parallel_episodes.py [--config CONFIG] [--embodiment ur5e] [--episodes 6] [--jobs 2]
"""

from __future__ import annotations

import argparse
import time

from core.config import load_config, resolve
from core.registry import default_registry
from core.runtime.run import run_episodes
from core.runtime.zero_shot import on_embodiment


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--config", default="configs/cup_umi_diffusion.toml")
    parser.add_argument("--embodiment", default="ur5e")
    parser.add_argument("--episodes", type=int, default=6)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--seed", type=int, default=1000)
    args = parser.parse_args(argv)
    config = on_embodiment(load_config(args.config), args.embodiment).with_run(seed=args.seed, log_mcap=False)
    resolved = resolve(config, default_registry(), source=args.config)
    timings, summaries = {}, {}
    for jobs in (1, args.jobs):
        start = time.perf_counter()
        summaries[jobs] = run_episodes(resolved, args.episodes, jobs=jobs)
        timings[jobs] = time.perf_counter() - start
        print(f"jobs {jobs}: {args.episodes} episodes in {timings[jobs]:.1f} s "
              f"({timings[jobs] / args.episodes:.1f} s each)", flush=True)  # fmt: skip

    pairs = zip(summaries[1].results, summaries[args.jobs].results, strict=True)
    equal = sum(a.outcome_fields() == b.outcome_fields() for a, b in pairs)
    print(f"{args.embodiment}, {args.config}: speed-up with {args.jobs} jobs {timings[1] / timings[args.jobs]:.2f}x "
          f"(baseline: the same episodes one by one in this run); {equal} of {args.episodes} episodes identical; "
          f"successes {sum(r.success for r in summaries[1].results)} and "
          f"{sum(r.success for r in summaries[args.jobs].results)}")  # fmt: skip
    return 0 if equal == args.episodes else 1


if __name__ == "__main__":
    raise SystemExit(main())
