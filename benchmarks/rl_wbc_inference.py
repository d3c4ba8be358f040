"""Time the inference of the learned whole-body controller (``rl_wbc``) per 50 Hz step, one thread.

Three figures, each median and p99 over ``--steps`` calls on a ``(1, 96)`` observation:

* ``mlp``: :class:`~embodiments.go2_arx5.rl_wbc.policy_file.NumpyPolicy` alone (normaliser + MLP
  128-64-32 ELU in float32 numpy) -- the "inference" the target (<= 50 us) is about;
* ``controller.step``: the whole deployed step (observation from the robot state, odometry and
  4 preview targets, MLP, action to PD targets), states from a robot standing on the floor;
* baseline, in the same run: the same actor in torch (rsl-rl ``MLPModel``), batch 1, one thread.

Run: ``python benchmarks/rl_wbc_inference.py [--steps N] [--policy PATH]`` (default: the shipped
policy). Prints the figures and the ratio of the numpy MLP's median to torch's.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):  # one thread, before numpy loads
    os.environ[_var] = "1"

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from tensordict import TensorDict  # noqa: E402

from core.values import OdometryReading, PreviewTargets  # noqa: E402
from embodiments.go2_arx5.floor import floor_scene  # noqa: E402
from embodiments.go2_arx5.rl_wbc.config import SHIPPED_POLICY, RlWbcOptions  # noqa: E402
from embodiments.go2_arx5.rl_wbc.controller import RlWbc  # noqa: E402
from embodiments.go2_arx5.rl_wbc.training.config import TrainingConfig  # noqa: E402
from embodiments.go2_arx5.rl_wbc.training.export import actor_model  # noqa: E402

TARGET_US = 50.0


def _timed(fn, n: int) -> np.ndarray:
    for _ in range(200):  # warm-up
        fn()
    out = np.empty(n)
    for i in range(n):
        t0 = time.perf_counter()
        fn()
        out[i] = time.perf_counter() - t0
    return out * 1e6


def _row(name: str, us: np.ndarray) -> str:
    return f"{name:<22} median {np.median(us):7.1f} us   p99 {np.percentile(us, 99):7.1f} us"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--policy", type=Path, default=SHIPPED_POLICY)
    args = parser.parse_args()
    torch.set_num_threads(1)

    scene = floor_scene()
    controller = RlWbc(RlWbcOptions(policy=args.policy), embodiment=scene.embodiment)
    policy = controller.policy
    state = scene.actuator.read_state(0.0)
    odometry = OdometryReading(0.0, scene.actuator.T_world_base(), True)
    T_tcp = odometry.T_task_base @ state.T_base_tcp
    k = controller.layout.num_previews
    preview = PreviewTargets(0.0, controller.preview_offsets, np.repeat(T_tcp[None], k, 0), np.full(k, 0.05))
    controller.reset(state)
    obs = np.random.default_rng(0).normal(size=(1, policy.obs_dim)).astype(np.float32)

    # the torch baseline with the same weights
    actor = actor_model(TrainingConfig(), policy.obs_dim, policy.obs_dim, policy.action_dim)
    linears = [m for m in actor.mlp if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        for m, w, b in zip(linears, policy.weights, policy.biases):
            m.weight.copy_(torch.from_numpy(w))
            m.bias.copy_(torch.from_numpy(b))
    actor.obs_normalizer._mean.copy_(torch.from_numpy(policy.obs_mean)[None])
    actor.obs_normalizer._std.copy_(torch.from_numpy(policy.obs_std)[None])
    actor.eval()
    td = TensorDict({"actor": torch.from_numpy(obs)}, batch_size=[1])
    with torch.no_grad():
        np.testing.assert_allclose(policy(obs), actor(td).numpy(), atol=1e-5)

        mlp = _timed(lambda: policy(obs), args.steps)
        step = _timed(lambda: controller.step(state, odometry, preview), args.steps)
        base = _timed(lambda: actor(td), args.steps)
    print(f"policy {args.policy.name}: {policy.obs_dim} observations -> {policy.spec.hidden_dims} -> {policy.action_dim}")
    print(_row("mlp (numpy)", mlp))
    print(_row("controller.step", step))
    print(_row("baseline: torch actor", base))
    print(f"numpy mlp / torch median: {np.median(mlp) / np.median(base):.2f}; "
          f"target <= {TARGET_US:.0f} us: {'met' if np.median(mlp) <= TARGET_US else 'MISSED'} (mlp), "
          f"{'met' if np.median(step) <= TARGET_US else 'missed'} (whole step)")  # fmt: skip


if __name__ == "__main__":
    main()
