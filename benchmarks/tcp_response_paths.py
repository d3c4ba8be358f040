"""How closely a robot follows the hand-held gripper's path, with and without its TCP response.

Runs the reach square (``configs/reach_ur5e.toml``'s replayed targets) once on the hand-held
gripper and on each robot, each robot plain and with ``[run] tcp_response_of = "umi_gripper"``,
and prints per run, after the approach (``--after-s``, default 2 s):

* the TCP's mean and largest distance [cm] from the gripper's TCP at the same instant;
* its lag behind the plan along the motion [cm] (median, where the plan moves faster than
  5 cm/s);
* its acceleration at the 95th percentile [m/s²], from positions sampled at the control rate;

and, for each robot, the ratio of the distance with the response to the distance without
(the baseline, measured in the same run).

    python benchmarks/tcp_response_paths.py [--embodiments ur5e go2_arx5] [--after-s 2]
"""

from __future__ import annotations

import argparse

import numpy as np

from core.config import load_config, resolve
from core.registry import default_registry
from core.runtime.run import run_episodes
from core.runtime.zero_shot import on_embodiment

CONFIG = "configs/reach_ur5e.toml"
#: the plan counts as moving above this speed [m/s]
MOVING_M_S = 0.05


def run_path(name: str, response: str | None) -> np.ndarray:
    """``(n, 7)`` per physics step: time [s], the TCP's position and the plan's [m] (task frame)."""
    config = on_embodiment(load_config(CONFIG), name).with_run(log_mcap=False, tcp_response_of=response)
    samples: list[list[float]] = []

    def probe(k, episode):
        def sample(e):
            current = e.buffer.current
            plan = current.sample_transforms(e.clock.now)[0][:3, 3] if current is not None else np.full(3, np.nan)
            samples.append([e.clock.now, *e.true_T_task_tcp()[:3, 3], *plan])

        episode.step_hooks.append(sample)

    run_episodes(resolve(config, default_registry()), episodes=1, on_start=probe)
    return np.array(samples)


def figures(path: np.ndarray, gripper: np.ndarray, after_s: float, control_dt: float) -> dict[str, float]:
    after = path[:, 0] > after_s
    gap = np.linalg.norm(path[after, 1:4] - gripper[after, 1:4], axis=1)
    every = max(1, int(round(control_dt / (path[1, 0] - path[0, 0]))))
    sampled = path[after][::every]
    dt = sampled[1, 0] - sampled[0, 0]
    plan_velocity = np.diff(sampled[:, 4:7], axis=0) / dt
    speed = np.linalg.norm(plan_velocity, axis=1)
    moving = speed > MOVING_M_S
    error = sampled[1:, 4:7] - sampled[1:, 1:4]
    lag = np.sum(error[moving] * plan_velocity[moving], axis=1) / speed[moving]
    tcp_velocity = np.diff(sampled[:, 1:4], axis=0) / dt
    acceleration = np.linalg.norm(np.diff(tcp_velocity, axis=0), axis=1) / dt
    return {"mean": 100 * gap.mean(), "max": 100 * gap.max(), "lag": 100 * float(np.median(lag)),
            "acc": float(np.percentile(acceleration, 95))}  # fmt: skip


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--embodiments", nargs="+", default=["ur5e", "go2_arx5"])
    parser.add_argument("--after-s", type=float, default=2.0, help="compare from this time on [s] (after the approach)")
    args = parser.parse_args()
    control_dt = 0.02  # the controllers' 50 Hz
    gripper = run_path("umi_gripper", None)
    g = figures(gripper, gripper, args.after_s, control_dt)
    print(f"umi_gripper: lag {g['lag']:.2f} cm, acceleration p95 {g['acc']:.2f} m/s²")
    for name in args.embodiments:
        rows = {}
        for response in (None, "umi_gripper"):
            f = figures(run_path(name, response), gripper, args.after_s, control_dt)
            rows[response] = f
            label = f"{name} + {response} response" if response else f"{name} (baseline)"
            print(f"{label}: from the gripper's path {f['mean']:.3f} cm mean, {f['max']:.3f} cm at most; "
                  f"lag {f['lag']:.2f} cm, acceleration p95 {f['acc']:.2f} m/s²")  # fmt: skip
        print(f"{name}: distance to the gripper's path with the response / without: "
              f"{rows['umi_gripper']['mean'] / rows[None]['mean']:.2f}x")  # fmt: skip


if __name__ == "__main__":
    main()
