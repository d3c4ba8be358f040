"""How much a trained policy's image encoder knows about the cup: a probe of its frozen features.

For each checkpoint, a small MLP is fitted on the encoder's features of frames of ``--fit``
(a UMI-layout dataset recorded by ``mobilize collect``, with the task's object poses) to the cup's
position and its handle's direction in the frame's TCP frame, and evaluated on frames of
``--held-out`` (scenes the probe never saw; a DAgger round's data also has the learner's own,
off-path viewpoints). Only frames with the cup resting on the table are used: where the policy
has to find it and see which way its handle points.

Prints, per checkpoint and set, the median and 90th percentile of the position error [cm] and of
the handle's direction error [deg], and the ratio of each checkpoint's held-out medians to the
first checkpoint's, measured in the same run.

    python benchmarks/umi_encoder_probe.py --fit A.zarr --held-out B.zarr CKPT [CKPT ...]
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from torch import nn

from core import geometry as geo
from policies.umi_diffusion.augment import ImageTransform
from policies.umi_diffusion.dataset import UmiDataset, open_dataset
from policies.umi_diffusion.loader import load_model
from policies.umi_diffusion.model import UmiDiffusionModel
from policies.umi_diffusion.observation import prepare_image

#: a cup whose bottom is this close to the table top is resting on it [m]
ON_TABLE_M = 0.005
PROBE_WIDTH, PROBE_STEPS, PROBE_BATCH, PROBE_LR = 256, 3000, 256, 1.0e-3


def cup_targets(ds: UmiDataset, idx: np.ndarray) -> np.ndarray:
    """``(B, 5)``: the cup's position in the TCP frame [m], then (cos, sin) of its handle's
    direction (the cup's +y) in the TCP's xy plane."""
    T = geo.invert_transform(ds.T_task_tcp[idx]) @ ds.object_poses["cup_pose"][idx]
    handle = np.arctan2(T[:, 1, 1], T[:, 0, 1])
    return np.concatenate([T[:, :3, 3], np.cos(handle)[:, None], np.sin(handle)[:, None]], axis=1)


def resting_frames(ds: UmiDataset, n: int, seed: int) -> np.ndarray:
    if not ds.object_poses or "cup_pose" not in ds.object_poses:
        raise SystemExit("the dataset has no cup poses: record it with `mobilize collect` on the cup task")
    on_table = np.flatnonzero(ds.object_poses["cup_pose"][:, 2, 3] < ON_TABLE_M)
    return np.sort(np.random.default_rng(seed).choice(on_table, size=min(n, len(on_table)), replace=False))


@torch.no_grad()
def features(model: UmiDiffusionModel, ds: UmiDataset, idx: np.ndarray) -> np.ndarray:
    """``(B, D)``: ``model``'s image features of frames ``idx``, deployed (centre-crop) transform."""
    spec = model.spec
    key = spec.rgb_keys[0]
    transform = ImageTransform(spec.augment, "deterministic")
    out = []
    for start in range(0, len(idx), 256):
        images = np.stack([prepare_image(ds.images[j], key.shape[1:]) for j in idx[start : start + 256]])
        out.append(model.obs_encoder.image_features(key.name, torch.from_numpy(images), transform))
    return torch.cat(out).numpy()


def errors(pred: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position errors [cm] and handle direction errors [deg], ``(B,)`` each."""
    position = np.linalg.norm(pred[:, :3] - target[:, :3], axis=1) * 100.0
    turn = np.arctan2(pred[:, 4], pred[:, 3]) - np.arctan2(target[:, 4], target[:, 3])
    return position, np.degrees(np.abs((turn + np.pi) % (2.0 * np.pi) - np.pi))


def probe(x_fit: np.ndarray, y_fit: np.ndarray, seed: int = 0):
    """An MLP fitted to standardised features and targets; returns ``predict(x) -> y``."""
    torch.manual_seed(seed)
    mean, std = x_fit.mean(0), x_fit.std(0) + 1e-6
    x = torch.tensor((x_fit - mean) / std, dtype=torch.float32)
    y = torch.tensor(y_fit, dtype=torch.float32)
    scale = y.std(0)
    net = nn.Sequential(nn.Linear(x.shape[1], PROBE_WIDTH), nn.Mish(), nn.Linear(PROBE_WIDTH, PROBE_WIDTH), nn.Mish(),
                        nn.Linear(PROBE_WIDTH, y.shape[1]))  # fmt: skip
    opt = torch.optim.Adam(net.parameters(), PROBE_LR)
    gen = torch.Generator().manual_seed(seed)
    for _ in range(PROBE_STEPS):
        i = torch.randint(0, len(x), (PROBE_BATCH,), generator=gen)
        loss = (((net(x[i]) - y[i]) / scale) ** 2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    def predict(x_new: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return net(torch.tensor((x_new - mean) / std, dtype=torch.float32)).numpy()

    return predict


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", help="UMI checkpoints; the first is the baseline of the ratios")
    parser.add_argument("--fit", required=True, help="dataset the probe is fitted on")
    parser.add_argument("--held-out", required=True, help="dataset of other scenes the probe is evaluated on")
    parser.add_argument("--frames", type=int, default=12000, help="fitting frames (half as many held out)")
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    fit, held = open_dataset(args.fit), open_dataset(args.held_out)
    i_fit, i_held = resting_frames(fit, args.frames, 0), resting_frames(held, args.frames // 2, 1)
    y_fit, y_held = cup_targets(fit, i_fit), cup_targets(held, i_held)
    baseline = None
    for checkpoint in args.checkpoints:
        model, _ = load_model(checkpoint)
        x_fit = features(model, fit, i_fit)
        predict = probe(x_fit, y_fit)
        rows = {}
        for name, x, y in (("fit scenes", x_fit, y_fit), ("held out", features(model, held, i_held), y_held)):
            position, handle = errors(predict(x), y)
            rows[name] = (np.median(position), np.median(handle))
            print(f"{checkpoint} | {name:10s} | cup position {np.median(position):5.2f} cm median, "
                  f"{np.percentile(position, 90):5.2f} p90 | handle {np.median(handle):5.1f} deg median, "
                  f"{np.percentile(handle, 90):5.1f} p90 | {len(x)} frames", flush=True)  # fmt: skip
        baseline = baseline or rows["held out"]
        print(f"{checkpoint} | held-out medians / first checkpoint's: position "
              f"{rows['held out'][0] / baseline[0]:.2f}x, handle {rows['held out'][1] / baseline[1]:.2f}x")  # fmt: skip


if __name__ == "__main__":
    main()
