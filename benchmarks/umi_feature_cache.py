"""How much ``train-policy --feature-cache`` saves: the frozen encoder's features computed, then read back.

Runs the caching stage of a frozen-encoder training (:func:`policies.umi_diffusion.pretrain.cached_features`)
on the whole episodes of DATASET that fit in ``--frames``, three times, with one checkpoint's
encoder:

1. without a cache (what every training did before: the baseline);
2. with an empty cache (computes and writes every episode);
3. with that cache (reads every episode back).

Prints the frames per second of each, the ratio of each to the baseline, the cache's size per
frame, and checks that the features read back are bit for bit the computed ones.

    python benchmarks/umi_feature_cache.py DATASET.zarr [--checkpoint CKPT] [--frames 20000]

DATASET: any UMI-layout dataset at the checkpoint's image size, e.g. ``mobilize collect
configs/cup_umi_gripper.toml runs/data/bench.zarr --episodes 10 --image-size 96``.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch

from policies.umi_diffusion.dataset import UmiDataset, open_dataset
from policies.umi_diffusion.feature_cache import FeatureCache
from policies.umi_diffusion.loader import load_model
from policies.umi_diffusion.pretrain import cached_features

SHIPPED = Path("policies/umi_diffusion/assets/cup_compact.ckpt")


def first_episodes(ds: UmiDataset, frames: int) -> UmiDataset:
    """The whole episodes of ``ds`` that end within its first ``frames`` frames (at least one)."""
    n_episodes = max(1, int(np.searchsorted(ds.episode_ends, frames, side="right")))
    n = int(ds.episode_ends[n_episodes - 1])
    cut = {name: getattr(ds, name)[:n] for name in ("images", "T_task_tcp", "gripper_width", "T_task_start")}
    commands = {name: (None if getattr(ds, name) is None else getattr(ds, name)[:n])
                for name in ("commanded_T_task_tcp", "commanded_gripper_width")}  # fmt: skip
    objects = None if ds.object_poses is None else {k: v[:n] for k, v in ds.object_poses.items()}
    return replace(ds, episode_ends=ds.episode_ends[:n_episodes], **cut, **commands, object_poses=objects)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--checkpoint", type=Path, default=SHIPPED, help="whose image encoder (default: the shipped one)")
    parser.add_argument("--frames", type=int, default=20_000, help="at most this many frames, whole episodes")
    parser.add_argument("--num-threads", type=int, default=2)
    args = parser.parse_args(argv)
    torch.set_num_threads(args.num_threads)
    model, _ = load_model(args.checkpoint, torch.device("cpu"), "auto")
    model.eval()
    ds = first_episodes(open_dataset(args.dataset), args.frames)
    print(f"{len(ds)} frames in {len(ds.episode_ends)} episodes of {args.dataset}; encoder of {args.checkpoint}, "
          f"{torch.get_num_threads()} threads")  # fmt: skip
    cached_features(model, first_episodes(ds, 1), torch.device("cpu"), log=None)  # warm-up, untimed
    runs = {}
    with tempfile.TemporaryDirectory() as root:
        cache = FeatureCache(root)
        for name, use in (("no cache (baseline)", None), ("empty cache (compute + write)", cache),
                          ("filled cache (read)", cache)):  # fmt: skip
            t0 = time.perf_counter()
            features = cached_features(model, ds, torch.device("cpu"), log=None, cache=use)["camera0_rgb"]
            runs[name] = (time.perf_counter() - t0, features)
        size = sum(p.stat().st_size for p in Path(root).rglob("*.npy"))
        hits = cache.hits
    base = runs["no cache (baseline)"][0]
    for name, (seconds, _) in runs.items():
        print(f"{name:32s} {seconds:7.2f} s  {len(ds) / seconds:9.0f} frames/s  {base / seconds:7.1f}x the baseline")
    same = all(torch.equal(f, runs["no cache (baseline)"][1]) for _, f in runs.values())
    print(f"cache: {size / len(ds):.0f} bytes per frame; {hits} episodes read back; "
          f"features identical to the baseline's: {same}")  # fmt: skip
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
