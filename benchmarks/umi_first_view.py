"""What each body shows the policy when it hands over, and what the policy makes of it.

A zero-shot run starts the policy at the task's ready pose on every body (``[run]
start_at_ready_pose``). This script runs each body of ``--embodiments`` until then and captures
the first observation the policy gets (the floating gripper: at t = 0; a robot: after its move
to the ready pose). For each body it prints

* the TCP's distance [cm] and angle [deg] from the gripper's at hand-over;
* the wrist view's mean and largest per-pixel difference from the gripper's (0-255, summed over
  colour channels), and the image rows where they differ by more than 60;
* every geom in that view that the gripper's view does not show, and its pixel count
  (segmentation rendering): what only this body puts in front of the camera;
* the policy's first chunk for ``--noise-seeds`` diffusion seeds: where it puts the TCP after
  ``--horizon-s`` (displacement [cm] and turn about the vertical [deg]), and the mean distance
  of that point from the gripper's prediction with the same seed. A body whose view the
  network treats like the gripper's gets the gripper's first move. With ``--hide``, the same
  again with the geoms only that body shows made transparent.

    python benchmarks/umi_first_view.py [CONFIG] [--embodiments umi_gripper,ur5e,go2_arx5]
        [--seed 1001] [--noise-seeds 4] [--horizon-s 0.4] [--hide]

About 1 min on one core (the robots' move to the ready pose is simulated).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass

import mujoco
import numpy as np

from core import geometry as geo
from core.config import load_config, resolve
from core.interfaces.policy import innermost
from core.registry import default_registry
from core.runtime.run import run_episodes
from core.runtime.zero_shot import on_embodiment
from core.values import Observation

#: the config the README's zero-shot table runs
CONFIG = "configs/cup_umi_diffusion.toml"
#: simulated time allowed for a robot to reach the ready pose [s]
HANDOVER_TIMEOUT_S = 6.0
#: a per-pixel difference (sum over RGB, 0-765) above this marks a row as differing
ROW_DIFFERENCE = 60


@dataclass
class Handover:
    """The first observation the inner policy got, and the segmentation of that view."""

    obs: Observation
    geoms: dict[str, int]  # geom name -> pixels in the wrist view


def capture(config_path: str, embodiment: str, seed: int, hidden: tuple[str, ...] = ()):
    """``(Handover, the inner policy)`` of ``embodiment``'s episode ``seed``; the geoms named in
    ``hidden`` are made transparent first (a diagnosis: what the policy does without them)."""
    base = load_config(config_path)
    config = on_embodiment(base, embodiment)
    # the time limit counts from the hand-over, and an episode whose policy never starts ends at
    # twice its length: HANDOVER_TIMEOUT_S for the move, at most half of it after the hand-over
    config = config.with_run(seed=seed, episode_length_s=HANDOVER_TIMEOUT_S / 2)
    resolved = resolve(config, default_registry())
    captured: list[Handover] = []
    inner_of: list = []

    def on_start(k, episode):
        for geom in hidden:
            episode.model.geom(geom).rgba[3] = 0.0
        inner = innermost(episode.parts.policy)
        inner_of.append(inner)
        predict = inner.predict

        def first_predict(obs):
            if not captured:
                captured.append(Handover(obs, _view_geoms(episode, inner.options.camera)))
            return predict(obs)

        inner.predict = first_predict

    run_episodes(resolved, 1, on_start=on_start)
    if not captured:
        raise SystemExit(f"{embodiment} did not reach the ready pose within {HANDOVER_TIMEOUT_S} s")
    return captured[0], inner_of[0]


def _view_geoms(episode, camera: str) -> dict[str, int]:
    cam = episode.model.camera(camera)
    height, width = episode.parts.policy.observation_spec.cameras.get(camera, (96, 96))
    renderer = mujoco.Renderer(episode.model, height, width)
    try:
        renderer.enable_segmentation_rendering()
        renderer.update_scene(episode.data, camera=cam.id)
        seg = renderer.render()
    finally:
        renderer.close()
    ids = seg[..., 0][seg[..., 1] == mujoco.mjtObj.mjOBJ_GEOM]
    names, counts = np.unique(ids, return_counts=True)
    return {mujoco.mj_id2name(episode.model, mujoco.mjtObj.mjOBJ_GEOM, int(g)) or f"geom {g}": int(c)
            for g, c in zip(names, counts)}  # fmt: skip


def first_moves(policy, obs: Observation, noise_seeds: range, horizon_s: float) -> np.ndarray:
    """``(S, 4, 4)``: the TCP pose the first chunk commands ``horizon_s`` after ``obs``, per seed."""
    out = []
    for s in noise_seeds:
        policy.reset(s)
        out.append(policy.predict(obs).sample_transforms(obs.t + horizon_s)[0])
    return np.array(out)


def move_offset_cm(moves: np.ndarray, obs: Observation, ref_moves: np.ndarray, ref_obs: Observation) -> float:
    """Mean distance [cm] between the displacements ``moves`` command from ``obs`` and those
    ``ref_moves`` command from ``ref_obs`` (seed by seed)."""
    ours = moves[:, :3, 3] - obs.T_task_tcp[:3, 3]
    theirs = ref_moves[:, :3, 3] - ref_obs.T_task_tcp[:3, 3]
    return float(100 * np.linalg.norm(ours - theirs, axis=1).mean())


def yaw_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arctan2(R[1, 0], R[0, 0])))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("config", nargs="?", default=CONFIG)
    parser.add_argument("--embodiments", default="umi_gripper,ur5e,go2_arx5")
    parser.add_argument("--seed", type=int, default=1001, help="episode seed (the scene)")
    parser.add_argument("--noise-seeds", type=int, default=4, help="diffusion seeds of the first chunk")
    parser.add_argument("--horizon-s", type=float, default=0.4, help="where the first chunk is read [s after the observation]")
    parser.add_argument("--hide", action="store_true",
                        help="also predict with the geoms only this body shows made transparent (a diagnosis)")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.embodiments.split(",") if n.strip()]
    if names[0] != "umi_gripper":
        names.insert(0, "umi_gripper")  # the reference every body is compared with
    seeds = range(args.seed, args.seed + args.noise_seeds)
    reference = None
    for name in names:
        handover, policy = capture(args.config, name, args.seed)
        obs = handover.obs
        image = next(iter(obs.images.values())).rgb.astype(int)
        moves = first_moves(policy, obs, seeds, args.horizon_s)
        if reference is None:
            reference = (obs, image, set(handover.geoms), moves)
        ref_obs, ref_image, ref_geoms, ref_moves = reference
        dp = 100 * np.linalg.norm(obs.T_task_tcp[:3, 3] - ref_obs.T_task_tcp[:3, 3])
        dr = np.degrees(geo.geodesic_angle(obs.T_task_tcp[:3, :3], ref_obs.T_task_tcp[:3, :3]))
        diff = np.abs(image - ref_image).sum(-1) if image.shape == ref_image.shape else None
        print(f"{name}: hands over at t = {obs.t:.2f} s, TCP {dp:.2f} cm / {dr:.2f} deg from the gripper's")
        if diff is not None:
            rows = np.nonzero(diff.max(1) > ROW_DIFFERENCE)[0]
            print(f"  view vs the gripper's: mean {diff.mean():.1f}, max {diff.max()}, rows differing: {rows.tolist()}")
        extra = {g: n for g, n in handover.geoms.items() if g not in ref_geoms}
        print("  in view, not in the gripper's: " + (", ".join(f"{g} ({n} px)" for g, n in extra.items()) or "nothing"))
        start = obs.T_task_tcp
        for s, T in zip(seeds, moves):
            move = 100 * np.linalg.norm(T[:3, 3] - start[:3, 3])
            turn = yaw_deg(T[:3, :3]) - yaw_deg(start[:3, :3])
            print(f"  first chunk, noise seed {s}: after {args.horizon_s:.1f} s moved {move:.1f} cm, turned "
                  f"{(turn + 180) % 360 - 180:+.0f} deg")  # fmt: skip
        offset = move_offset_cm(moves, obs, ref_moves, ref_obs)
        print(f"  its first move vs the gripper's (same seeds): {offset:.1f} cm apart on average")
        if args.hide and extra:
            hidden, _ = capture(args.config, name, args.seed, tuple(extra))
            offset = move_offset_cm(first_moves(policy, hidden.obs, seeds, args.horizon_s), hidden.obs, ref_moves, ref_obs)
            print(f"  with those geoms made transparent: {offset:.1f} cm apart on average")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
