"""Where cup episodes go wrong: the grasp, the lift and the carry of each episode, per body.

Runs ``--episodes`` episodes of a cup-rearrangement config (default: the shipped diffusion
policy's) on ``--embodiment`` and prints one line per episode:

* when the fingers first close (1 cm below their starting width) and the TCP's offset from
  the cup then, across [cm] and in height [cm], and where the cup's axis then is in the TCP
  frame [cm]: along x the fingers close on it, along y (the pads' width, ±1.2 cm) it is
  squeezed out sideways when it lies beyond a pad's edge; and how far the TCP then is from
  the planned trajectory's point for that instant [cm] (the controller's lag);
* when the cup first rises 2 cm, and its highest rise;
* the cup's largest tilt from upright while lifted [deg] (a cup turning in the fingers);
* the TCP's speed and acceleration, 95th percentiles over the episode [m/s, m/s²];
* the handle's direction at the start and its final error from the task's +y [deg] (the
  success tolerance is 15 deg), the final cup-saucer centre distance and the first unmet
  success condition;

then the counts: grasps within 3 cm (across and in height), how many of those close with the
cup's axis beyond a pad's edge (and how many of those tip it) and their largest lag, lifts,
tipped cups (more than 45 deg while lifted), and the median acceleration percentile.
``--smoothing-window-s`` overrides ``[run] smoothing_window_s`` (the cross-fade between
chunks); ``--hide GEOM`` makes geoms transparent for the whole episode (a diagnosis: what the
policy does without them; see ``benchmarks/umi_first_view.py``).

    python benchmarks/cup_episode_probe.py --embodiment ur5e [--episodes 10] [--seed 1000]
        [--smoothing-window-s 0.3] [--hide cup_rearrangement_pedestal] [CONFIG]
"""

from __future__ import annotations

import argparse

import numpy as np

from core import geometry as geo
from core.config import load_config, resolve
from core.registry import default_registry
from core.runtime.run import outcome, run_episodes
from core.runtime.zero_shot import on_embodiment
from embodiments.umi_gripper.geometry import PAD_HALF_WIDTH
from tasks.cup_rearrangement.scene import HANDLE_TARGET_YAW, handle_yaw

CONFIG = "configs/cup_umi_diffusion.toml"
#: physics steps between two samples of an episode's state
SAMPLE_EVERY = 10
#: the fingers count as closing this far below their starting width [m]
CLOSING_M = 0.01
#: the cup counts as lifted this far above where it stood [m]
LIFTED_M = 0.02
#: a grasp within this of the cup, across and in height, counts as on the cup [m]
ON_CUP_M = 0.03
#: a lifted cup tilted more than this has turned in the fingers [deg]
TIPPED_DEG = 45.0


def probe(episode, record: dict[str, list]) -> None:
    """Append the state of ``episode`` to ``record`` (every :data:`SAMPLE_EVERY` physics steps)."""
    if int(round(episode.clock.now / episode.clock.dt)) % SAMPLE_EVERY:
        return
    truth = episode.parts.task.privileged_state(episode.model, episode.data)
    T_cup, T_saucer = truth["cup_pose"], truth["saucer_pose"]
    T_task_tcp = episode.true_T_task_tcp()
    axis = T_cup[:3, 3] + T_cup[:3, 2] * truth["cup_height"] / 2  # the middle of the cup's axis
    record["t"].append(episode.clock.now)
    record["width"].append(episode.actuator.read_state(episode.clock.now).gripper_width)
    record["tcp"].append(T_task_tcp[:3, 3].copy())
    record["cup"].append(T_cup[:3, 3].copy())
    record["cup_in_tcp"].append(geo.transform_points(geo.invert_transform(T_task_tcp), axis))
    planned = episode.buffer.current
    target = planned.sample_transforms(episode.clock.now)[0][:3, 3] if planned is not None else np.full(3, np.nan)
    record["target"].append(target)
    record["tilt"].append(np.degrees(geo.tilt_angle(T_cup[:3, :3])))
    record["saucer"].append(T_saucer[:3, 3].copy())
    record["handle"].append(handle_yaw(T_cup[:3, :3]))


def summarise(record: dict[str, list]) -> dict[str, float]:
    t, width = np.array(record["t"]), np.array(record["width"])
    tcp, cup, tilt = np.array(record["tcp"]), np.array(record["cup"]), np.array(record["tilt"])
    closing = np.nonzero(width < width[0] - CLOSING_M)[0]
    k = closing[0] if len(closing) else None
    rise = cup[:, 2] - cup[0, 2]
    lifted = rise > LIFTED_M
    dt = t[1] - t[0]
    velocity = np.gradient(tcp, dt, axis=0)
    acceleration = np.gradient(velocity, dt, axis=0)
    return {
        "close_s": t[k] if k is not None else np.nan,
        "across_cm": 100 * np.linalg.norm(tcp[k, :2] - cup[k, :2]) if k is not None else np.nan,
        "height_cm": 100 * (tcp[k, 2] - cup[k, 2]) if k is not None else np.nan,
        "cup_in_tcp_cm": 100 * np.array(record["cup_in_tcp"])[k] if k is not None else np.full(3, np.nan),
        "lag_cm": 100 * np.linalg.norm(np.array(record["target"])[k] - tcp[k]) if k is not None else np.nan,
        "lift_s": t[np.argmax(lifted)] if lifted.any() else np.nan,
        "rise_cm": 100 * rise.max(),
        "tilt_deg": tilt[lifted].max() if lifted.any() else 0.0,
        "speed_p95": float(np.percentile(np.linalg.norm(velocity, axis=1), 95)),
        "accel_p95": float(np.percentile(np.linalg.norm(acceleration, axis=1), 95)),
        "saucer_cm": 100 * np.linalg.norm(cup[-1, :2] - np.array(record["saucer"])[-1, :2]),
        "handle_start_deg": np.degrees(geo.wrap_angle(record["handle"][0] - HANDLE_TARGET_YAW)),
        "handle_deg": np.degrees(geo.wrap_angle(record["handle"][-1] - HANDLE_TARGET_YAW)),
    }


def grasped_on_cup(row: dict[str, float]) -> bool:
    """Whether the fingers of a :func:`summarise` row first closed within :data:`ON_CUP_M` of the cup."""
    return row["across_cm"] <= 100 * ON_CUP_M and abs(row["height_cm"]) <= 100 * ON_CUP_M


def fmt_cm(v: np.ndarray) -> str:
    return "(" + ", ".join(f"{x:+.1f}" for x in v) + ")"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", default=CONFIG)
    parser.add_argument("--embodiment", default="umi_gripper")
    parser.add_argument("--episodes", type=int, default=10)
    parser.add_argument("--seed", type=int, default=1000, help="seed of the first episode")
    parser.add_argument("--smoothing-window-s", type=float, help="override [run] smoothing_window_s")
    parser.add_argument("--hide", nargs="*", default=(), metavar="GEOM", help="geoms made transparent (a diagnosis)")
    args = parser.parse_args(argv)
    base = load_config(args.config)
    run = {"seed": args.seed} | ({"smoothing_window_s": args.smoothing_window_s} if args.smoothing_window_s else {})
    config = on_embodiment(base, args.embodiment)
    config = config.with_run(**run)
    records: list[dict[str, list]] = []

    def on_start(k, episode):
        for geom in args.hide:
            episode.model.geom(geom).rgba[3] = 0.0
        keys = ("t", "width", "tcp", "target", "cup", "cup_in_tcp", "tilt", "saucer", "handle")
        record: dict[str, list] = {key: [] for key in keys}
        records.append(record)
        episode.step_hooks.append(lambda e: probe(e, record))

    def on_episode(k, result):
        s = summarise(records[k])
        print(f"{args.embodiment} seed {result.seed}: closes at {s['close_s']:.1f} s, {s['across_cm']:.1f} cm across / "
              f"{s['height_cm']:+.1f} cm high of the cup, its axis at {fmt_cm(s['cup_in_tcp_cm'])} cm in the TCP frame, the TCP "
              f"{s['lag_cm']:.1f} cm from its target; "
              f"lifts at {s['lift_s']:.1f} s, up to {s['rise_cm']:.1f} cm; "
              f"tilt while lifted {s['tilt_deg']:.0f} deg; TCP p95 {s['speed_p95']:.2f} m/s, {s['accel_p95']:.1f} m/s²; "
              f"handle {s['handle_start_deg']:+.0f} deg from the left at the start, {s['handle_deg']:+.0f} at the end; "
              f"cup {s['saucer_cm']:.1f} cm from the saucer; {outcome(result)}", flush=True)  # fmt: skip

    summary = run_episodes(resolve(config, default_registry()), args.episodes, on_episode, on_start=on_start)
    rows = [summarise(r) for r in records]
    grasps = [r for r in rows if grasped_on_cup(r)]
    lag = [r["lag_cm"] for r in grasps]
    off_pads = [r for r in grasps if abs(r["cup_in_tcp_cm"][1]) > 100 * PAD_HALF_WIDTH]
    lifts = sum(np.isfinite(r["lift_s"]) for r in rows)
    tipped = sum(r["tilt_deg"] > TIPPED_DEG for r in rows)
    print(f"{args.embodiment}: {len(rows)} episodes; grasps on the cup {len(grasps)} ({len(off_pads)} beyond a pad's edge, "
          f"{sum(r['tilt_deg'] > TIPPED_DEG for r in off_pads)} of them tipping it; the TCP "
          f"{np.nanmax(lag) if lag else np.nan:.1f} cm from its target at most), lifts {lifts}, tipped cups {tipped}, "
          f"successes {sum(r.success for r in summary.results)}; TCP acceleration p95, median over episodes "
          f"{np.median([r['accel_p95'] for r in rows]):.1f} m/s²")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
