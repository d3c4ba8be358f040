"""Can a policy's conditioning tell how far the cup in its hand still has to turn? Linearly?

A diffusion U-Net sees its observations only through FiLM layers whose scale and bias are an
affine function of the global condition (the image features, then the normalised low-dim
observations, facts §8). So what the policy has to do should be an affine function of that
condition, or close to one. This probe takes the frames of cup demonstrations where the cup is
in the hand, lifted (``mobilize collect`` datasets, with the task's object poses), computes each
frame's global condition with a checkpoint's frozen encoder, and fits the turn still to do (the
handle's direction to the task's +y, as a unit vector) from it, **by least squares** (affine)
and with a small MLP, from the whole condition, the image features alone and the low-dim
observations alone; then again within each side of the hand the handle is on (the two grasps
across the cup, ``policies/scripted/cup.py``). Fitted on three quarters of the episodes,
evaluated on the other quarter.

Prints the median and 90th percentile of the turn error [deg] per fit, and the affine fit's
held-out median relative to the MLP's on the whole condition, measured in the same run. With
the expert's default grasp (either side of the hand) the turn left flips with the side, which
only a nonlinear read-out of image and wrist yaw together gives; with ``cup_grasp =
"fixed_side"`` demonstrations every frame is on one side. A checkpoint trained with
``--condition-mlp-dim`` gets one more row: the MLP's output, which is what its FiLM projections
read, so the affine fit on it is the one that tells whether the U-Net can read the turn off.

    python benchmarks/umi_turn_probe.py CKPT DATASET [DATASET ...] [--episodes-per-dataset 110]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from umi_encoder_probe import probe  # the same MLP probe (run from the repository root)

from core import geometry as geo
from core.umi import tcp_heading
from policies.umi_diffusion.dataset import UmiDataset, make_sample, open_dataset
from policies.umi_diffusion.loader import load_model
from policies.umi_diffusion.spec import PolicySpec
from tasks.cup_rearrangement.scene import HANDLE_TARGET_YAW, handle_yaw

#: the cup counts as carried this far above where it stood [m]
LIFTED_M = 0.03
#: frames drawn per carried episode
FRAMES_PER_EPISODE = 25
#: ridge of the affine fit, in standardised units
RIDGE = 1e-2


def carried_frames(ds: UmiDataset, episodes: int, rng: np.random.Generator) -> list[tuple[int, int]]:
    """``[(episode, frame)]``: up to :data:`FRAMES_PER_EPISODE` random frames per episode with the cup lifted."""
    if not ds.object_poses or "cup_pose" not in ds.object_poses:
        raise SystemExit("the dataset has no cup poses: record it with `mobilize collect` on the cup task")
    cup = ds.object_poses["cup_pose"]
    out = []
    for e, (s, end) in enumerate(zip(ds.episode_starts()[:episodes], ds.episode_ends[:episodes])):
        idx = np.arange(s, end)
        lifted = idx[cup[idx, 2, 3] - cup[s, 2, 3] > LIFTED_M]
        out += [(e, int(i)) for i in rng.choice(lifted, min(FRAMES_PER_EPISODE, len(lifted)), replace=False)]
    return out


@torch.no_grad()
def conditions(model, spec: PolicySpec, ds: UmiDataset, frames: list[int]) -> np.ndarray:
    """``(B, D)`` global conditions of ``frames`` (deployed image transform)."""
    bounds = ds.episode_bounds()
    out = []
    for start in range(0, len(frames), 128):
        samples = [make_sample(ds, spec, i, bounds)[0] for i in frames[start : start + 128]]
        batch = {k: torch.from_numpy(np.stack([s[k] for s in samples])) for k in samples[0]}
        out.append(model.encode(batch).numpy())
    return np.concatenate(out)


def turn_targets(ds: UmiDataset, frames: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """``(B, 2)`` the turn left as (cos, sin), and ``(B,)`` the side of the hand the handle is on (+-1)."""
    turn, side = [], []
    for i in frames:
        handle = handle_yaw(ds.object_poses["cup_pose"][i][:3, :3])
        turn.append(HANDLE_TARGET_YAW - handle)
        # the handle where the gripper faces (+1) or behind it (-1); the fingers close across it
        side.append(np.sign(np.cos(handle - tcp_heading(ds.T_task_tcp[i][:3, :3]))))
    turn = np.array(turn)
    return np.stack([np.cos(turn), np.sin(turn)], axis=1), np.array(side)


def angle_errors(pred: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``(B,)`` [deg] between the directions of ``(B, 2)`` vectors."""
    d = np.arctan2(pred[:, 1], pred[:, 0]) - np.arctan2(target[:, 1], target[:, 0])
    return np.degrees(np.abs(np.array([geo.wrap_angle(a) for a in d])))


def affine_fit(x_fit: np.ndarray, y_fit: np.ndarray):
    """Ridge least squares on standardised inputs; returns ``predict(x) -> y``."""
    mean, std = x_fit.mean(0), x_fit.std(0) + 1e-6
    A = np.c_[(x_fit - mean) / std, np.ones(len(x_fit))]
    W = np.linalg.solve(A.T @ A + RIDGE * np.eye(A.shape[1]), A.T @ y_fit)
    return lambda x: np.c_[(x - mean) / std, np.ones(len(x))] @ W


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoint")
    parser.add_argument("datasets", nargs="+")
    parser.add_argument("--episodes-per-dataset", type=int, default=110)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    model, spec = load_model(args.checkpoint)
    rng = np.random.default_rng(0)
    xs, ys, sides, groups = [], [], [], []
    for d, path in enumerate(args.datasets):
        ds = open_dataset(path)
        picked = carried_frames(ds, args.episodes_per_dataset, rng)
        frames = [i for _, i in picked]
        xs.append(conditions(model, spec, ds, frames))
        y, side = turn_targets(ds, frames)
        ys.append(y)
        sides.append(side)
        groups += [(d, e) for e, _ in picked]
        print(f"{path}: {len(frames)} carried frames", flush=True)
    x, y, side = np.concatenate(xs), np.concatenate(ys), np.concatenate(sides)
    episodes = sorted(set(groups))
    held_episodes = {episodes[k] for k in rng.permutation(len(episodes))[: len(episodes) // 4]}
    held = np.array([g in held_episodes for g in groups])
    n_low = sum(int(np.prod(k.shape)) * k.horizon for k in spec.low_dim_keys)
    parts = {"whole condition": x, "image features": x[:, : x.shape[1] - n_low],
             "low-dim observations": x[:, x.shape[1] - n_low :]}  # fmt: skip
    if model.model.global_cond_encoder is not None:  # what the FiLM projections read
        with torch.no_grad():
            parts["condition MLP output"] = model.model.global_cond_encoder(torch.from_numpy(x)).numpy()
    print(f"{len(x)} frames, {held.sum()} held out; condition {x.shape[1]} wide ({n_low} low-dim); the handle "
          f"on one side of the hand in {np.mean(side > 0):.0%} of them")  # fmt: skip
    reference = None
    for rows, label in ((np.ones(len(x), bool), "all frames"), (side > 0, "handle on one side"),
                        (side < 0, "handle on the other side")):  # fmt: skip
        fit, test = rows & ~held, rows & held
        if test.sum() < 10 or fit.sum() < 50:
            print(f"{label}: too few frames ({fit.sum()} to fit, {test.sum()} held out)")
            continue
        for name, features in parts.items():
            affine = angle_errors(affine_fit(features[fit], y[fit])(features[test]), y[test])
            mlp = angle_errors(probe(features[fit], y[fit])(features[test]), y[test])
            if reference is None:
                reference = np.median(mlp)
            print(f"{label:24s} | {name:20s} | affine {np.median(affine):5.1f} deg median, {np.percentile(affine, 90):5.1f} "
                  f"p90 ({np.median(affine) / max(reference, 1e-6):4.1f}x the MLP on all) | MLP {np.median(mlp):5.1f} "
                  f"median, {np.percentile(mlp, 90):5.1f} p90 | {test.sum()} held out", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
