"""Walking with the hand on a moving target: ``placo_wbc``'s trot against its crawl (Go2 + ARX5).

On the floor scene the hand first reaches down to the kettlebell push's pose (finger tips 2.5 cm
above the floor, 0.45 m ahead of the base, pointing straight down), then the target moves
``--distance`` metres straight ahead at each ``--speeds`` value and stops. Both gaits run the
same targets; the crawl (``gait = "crawl"``, the baseline) is measured in the same run.

Per gait and speed it prints the mean and 95th-percentile TCP position error [cm] while the
target moves, how far the base got [m] against how far the target went, the steps taken, and
whether the robot fell; then the ratio of the crawl's mean error to the trot's.

``--hand-force-n F`` loads the hand the way the kettlebell does: a constant force ``F`` [N]
pushing the gripper back (-x, at its centre of mass) from the moment the target starts moving
(the 10 lb bell needs 22 N to slide). With ``--gaits trot`` only the trot runs.

Run: ``python benchmarks/walk_tracking.py [--speeds 0.05,0.1,0.2] [--distance 0.8]
[--options JSON] [--hand-force-n 25] [--gaits crawl,trot]`` (``--options``: extra controller
options for both gaits).
"""

from __future__ import annotations

import argparse
import json

import numpy as np
from pydantic import ValidationError

from embodiments.go2_arx5.placo_wbc.config import PlacoWbcOptions
from embodiments.go2_arx5.placo_wbc.floor_run import push_walk


def walk(options: PlacoWbcOptions, speed: float, distance: float, hand_force_n: float = 0.0) -> dict:
    """One walk (module docstring, :func:`~embodiments.go2_arx5.placo_wbc.floor_run.push_walk`);
    returns its figures."""
    w = push_walk(options, speed, distance, hand_force_n)
    t = np.array(w.log.t)
    errors = w.log.position_errors()[(t > w.t_move) & (t < w.t_move + w.moving_s)]
    return {
        "mean_cm": 100.0 * float(errors.mean()),
        "p95_cm": 100.0 * float(np.percentile(errors, 95)),
        "base_m": float(w.scene.actuator.T_world_base()[0, 3] - w.base_x0),
        "steps": w.controller.gait.steps_taken,
        "fell": w.controller.last_hold_reason.startswith("fallen"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--speeds", default="0.05,0.1,0.2", help="target speeds [m/s], comma-separated")
    parser.add_argument("--distance", type=float, default=0.8, help="how far the target moves [m]")
    parser.add_argument("--options", default="{}", help="extra placo_wbc options as a JSON object")
    parser.add_argument("--hand-force-n", type=float, default=0.0, help="constant force pushing the hand back while walking [N]")
    parser.add_argument("--gaits", default="crawl,trot", help="gaits to run, comma-separated (crawl is the baseline)")
    args = parser.parse_args()
    names = args.gaits.split(",")
    if not set(names) <= {"crawl", "trot"}:
        raise SystemExit(f"--gaits: expected crawl and/or trot, got {args.gaits!r}")
    try:
        extra = json.loads(args.options)
        gaits = {g: PlacoWbcOptions.model_validate({**extra, "stepping": True, "gait": g}) for g in names}
    except (ValueError, ValidationError) as exc:
        raise SystemExit(f"--options: {exc}") from None
    speeds = [float(v) for v in args.speeds.split(",")]
    load = f"; the hand pushed back with {args.hand_force_n:g} N" if args.hand_force_n else ""
    print(f"target: {args.distance} m ahead; errors while it moves; crawl = baseline{load}")
    print(f"{'gait':6s} {'m/s':>5s} {'mean cm':>8s} {'p95 cm':>7s} {'base m':>7s} {'steps':>6s}  fell")
    results = {}
    for speed in speeds:
        for name, options in gaits.items():
            r = results[name, speed] = walk(options, speed, args.distance, args.hand_force_n)
            print(f"{name:6s} {speed:5.2f} {r['mean_cm']:8.2f} {r['p95_cm']:7.2f} {r['base_m']:7.2f} {r['steps']:6d}  "
                  f"{'yes' if r['fell'] else 'no'}", flush=True)  # fmt: skip
    for speed in speeds if len(gaits) == 2 else ():
        crawl, trot = results["crawl", speed], results["trot", speed]
        print(f"{speed:.2f} m/s: crawl / trot mean error = {crawl['mean_cm'] / trot['mean_cm']:.1f}x")


if __name__ == "__main__":
    main()
