"""``mobilize train-policy DATASET [DATASET ...] OUT.ckpt``: train a diffusion policy, save it in the UMI format."""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from policies.umi_diffusion.fixtures import SIZES
from policies.umi_diffusion.train import LR, PREDICTION_TYPES, ROTATION_NORMALIZERS, train_policy


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dataset", type=Path, nargs="+",
                        help="UMI-layout zarr dataset(s) from `mobilize collect` (several: their episodes are pooled)")
    parser.add_argument("out", type=Path, help="output checkpoint (.ckpt, UMI format)")
    parser.add_argument("--steps", type=int, default=1000,
                        help="optimiser steps of the U-Net; 0 with --encoder-pretrain-steps: only pre-train the encoder "
                             "(the checkpoint then seeds --encoder-from)")
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--save-every", type=int, help="also write the checkpoint every N steps")
    parser.add_argument("--slim", action="store_true",
                        help="write only the EMA weights the policy runs, parameters as float16 (a quarter of the "
                             "size; for shipping: it cannot be trained further, only run or given to --encoder-from)")
    parser.add_argument("--lr", type=float, default=LR, help=f"peak learning rate (UMI: {LR:g})")
    parser.add_argument("--size", choices=tuple(SIZES), default="small",
                        help="tiny: test-sized; small: a spatial-softmax CNN + a 16/32/64 U-Net that trains on a CPU; "
                             "medium: the same CNN + a 64/128/256 U-Net; umi: ViT-B/16 and UMI's U-Net")
    parser.add_argument("--encoder-pretrain-steps", type=int, default=0,
                        help="first pre-train the image encoder this many steps on the demonstrations' key poses, then "
                             "freeze it and train the U-Net on its cached features (0: UMI's end-to-end training)")
    parser.add_argument("--encoder-pretrain-batch-size", type=int, default=32,
                        help="batch size of the pre-training stage (images are encoded at every step)")
    parser.add_argument("--encoder-pretrain-rotations", action="store_true",
                        help="pre-train the encoder on the key poses' and action steps' rotations too (the handle's direction)")
    parser.add_argument("--encoder-pretrain-objects",
                        help="also pre-train on the simulator's object poses a `mobilize collect` dataset records, in "
                             "the TCP frame: comma-separated names, NAME:position for the position only "
                             "(e.g. cup_pose,saucer_pose:position)")
    parser.add_argument("--encoder-pretrain-views", type=Path, nargs="+", default=(),
                        help="pre-train the image encoder on these views' object poses (`mobilize collect-views`) "
                             "instead of the demonstrations; needs --encoder-pretrain-steps and --encoder-pretrain-objects")
    parser.add_argument("--encoder-pretrain-augmentation", choices=("umi", "deterministic"), default="umi",
                        help="images of the pre-training stage: UMI's training transform (random crop, colour jitter) "
                             "or the inference one (centre crop: what the camera sees stays where it is)")
    parser.add_argument("--image-obs-horizon", type=int, default=2, help="camera frames per observation (UMI: 2)")
    parser.add_argument("--low-dim-obs-horizon", type=int, default=2,
                        help="poses and widths per observation (UMI: 2; 1 leaves out the motion history, so the "
                             "policy cannot just continue the motion it sees)")
    parser.add_argument("--low-dim-noise", type=float, default=0.0,
                        help="std of Gaussian noise added to the normalised low-dim observations in training (0: none, "
                             "as UMI)")
    parser.add_argument("--condition-mlp-dim", type=int, default=0,
                        help="width of a two-layer MLP on the global condition before the U-Net's FiLM layers, so the "
                             "actions can depend on products of observations (0: none, as UMI)")
    parser.add_argument("--encoder-from", type=Path,
                        help="copy the pre-trained image encoder of this checkpoint (same --size), freeze it and train "
                             "only the U-Net on its cached features (e.g. a DAgger round)")
    parser.add_argument("--init-from", type=Path,
                        help="fine-tune this checkpoint's policy (same --size, horizons and prediction type; a --slim one "
                             "will do): its normaliser and frozen encoder are kept, its U-Net trains on (e.g. a DAgger "
                             "round's data with fresh demonstrations); a lower --lr suits it")
    parser.add_argument("--feature-cache", type=Path,
                        help="keep the frozen encoder's features of every episode in this directory and reuse them in "
                             "later trainings with the same encoder (with --encoder-from, --init-from or "
                             "--encoder-pretrain-steps; about 0.5 KB per frame)")
    parser.add_argument("--no-commands", dest="use_commands", action="store_false",
                        help="build the actions from the measured poses (UMI) even where the datasets have the expert's "
                             "commanded poses")
    parser.add_argument("--device", default="cpu", help="cpu or cuda")
    parser.add_argument("--num-threads", type=int,
                        help="CPU threads for torch (default: torch's; use 1 beside other busy processes, where "
                             "more threads wait on each other)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--prediction-type", choices=PREDICTION_TYPES, default="sample",
                        help="denoiser target: sample (the clean action chunk; learns at CPU budgets) or "
                             "epsilon (the noise, UMI's setting)")
    parser.add_argument("--rotation-normalizer", choices=ROTATION_NORMALIZERS, default="range",
                        help="rot6d dimensions range-normalised like positions, or left as they are (identity, UMI's "
                             "setting)")


def run(args: argparse.Namespace) -> int:
    if args.num_threads is not None:
        if args.num_threads < 1:
            raise SystemExit(f"--num-threads must be >= 1, got {args.num_threads}")
        torch.set_num_threads(args.num_threads)
    result = train_policy(args.dataset, args.out, steps=args.steps, batch_size=args.batch_size, size=args.size,
                          device=args.device, seed=args.seed, prediction_type=args.prediction_type,
                          rotation_normalizer=args.rotation_normalizer, lr=args.lr,
                          save_every=args.save_every, slim=args.slim, encoder_pretrain_steps=args.encoder_pretrain_steps,
                          encoder_pretrain_batch_size=args.encoder_pretrain_batch_size,
                          encoder_pretrain_augmentation=args.encoder_pretrain_augmentation,
                          encoder_pretrain_rotations=args.encoder_pretrain_rotations,
                          encoder_pretrain_objects=args.encoder_pretrain_objects,
                          encoder_pretrain_views=args.encoder_pretrain_views,
                          image_obs_horizon=args.image_obs_horizon, low_dim_obs_horizon=args.low_dim_obs_horizon,
                          low_dim_noise=args.low_dim_noise, condition_mlp_dim=args.condition_mlp_dim,
                          use_commands=args.use_commands,
                          encoder_from=args.encoder_from, init_from=args.init_from,
                          feature_cache=args.feature_cache)  # fmt: skip
    loss = f"final loss {result.losses[-1]:.4f}" if result.losses else "the encoder only (--steps 0)"
    print(f"wrote {result.checkpoint} after {result.steps} steps in {result.seconds:.1f} s; {loss}")
    return 0
