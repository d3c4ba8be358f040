"""Exported whole-body-controller policies: a small ``.npz`` read with numpy alone.

File format (``np.savez``, loaded with ``allow_pickle=False``, so a file can never run code):

* ``spec_json``: 0-d string, the JSON of :class:`PolicySpec` (observation layout with term
  names, sizes, preview times and scales; action scale; joint names and default pose; rate;
  network shape; provenance);
* ``obs_mean``, ``obs_std`` ``(D,)`` float32 and ``obs_eps`` 0-d: the observation normaliser,
  ``x_n = (x - mean) / (std + eps)`` (rsl-rl's ``EmpiricalNormalization``);
* ``layer{i}_weight`` ``(out, in)`` and ``layer{i}_bias`` ``(out,)`` float32, ``i = 0 .. L-1``:
  the actor MLP, ELU between layers, linear output (the Gaussian's mean; no sampling).

:class:`NumpyPolicy` evaluates it in float32 numpy (about 10-20 us for 128-64-32 on one core).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from core.errors import CheckpointError
from core.npz import read_npz
from embodiments.go2_arx5.rl_wbc.observation import ObservationLayout

FORMAT = "mobilize.rl_wbc.policy"
VERSION = 1


class PolicySpec(BaseModel):
    """Everything needed to run an exported policy and to check it fits its controller."""

    model_config = ConfigDict(extra="forbid")

    format: Literal["mobilize.rl_wbc.policy"] = FORMAT
    version: int = VERSION
    observation: ObservationLayout
    #: (name, size) of each observation term, as :meth:`ObservationLayout.terms` (redundant, for readers)
    terms: tuple[tuple[str, int], ...] = ()
    action_scale: float = Field(gt=0.0, description="rad per unit of action")
    action_clip: float = Field(gt=0.0, description="bound on the raw action")
    joint_names: tuple[str, ...]
    default_joint_positions: tuple[float, ...]
    control_rate_hz: float = Field(gt=0.0)
    hidden_dims: tuple[int, ...]
    activation: Literal["elu"] = "elu"
    target_frame: Literal["task", "body"] = "task"
    #: provenance: config name, iterations, environment steps, evaluation metrics
    trained: dict[str, Any] = Field(default_factory=dict)


class NumpyPolicy:
    """The deterministic actor: normaliser then MLP, float32 numpy."""

    def __init__(self, spec: PolicySpec, obs_mean: np.ndarray, obs_std: np.ndarray, obs_eps: float,
                 weights: list[np.ndarray], biases: list[np.ndarray]) -> None:  # fmt: skip
        self.spec = spec
        self.obs_mean = np.asarray(obs_mean, np.float32)
        self.obs_std = np.asarray(obs_std, np.float32)
        self.obs_eps = float(obs_eps)
        self._scale = (1.0 / (self.obs_std + np.float32(obs_eps))).astype(np.float32)
        self.weights = [np.asarray(w, np.float32) for w in weights]
        self.biases = [np.asarray(b, np.float32) for b in biases]
        self._wt = [np.ascontiguousarray(w.T) for w in self.weights]  # (in, out) for x @ W^T

    @property
    def obs_dim(self) -> int:
        return self.weights[0].shape[1]

    @property
    def action_dim(self) -> int:
        return self.weights[-1].shape[0]

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``(N, A)`` float32 for observations ``(N, D)``."""
        h = (np.asarray(obs, np.float32) - self.obs_mean) * self._scale
        last = len(self._wt) - 1
        for i, (wt, b) in enumerate(zip(self._wt, self.biases)):
            h = h @ wt
            h += b
            if i < last:  # ELU (alpha 1)
                h = np.maximum(h, 0.0) + np.expm1(np.minimum(h, 0.0))
        return h


def save_policy(path: str | Path, policy: NumpyPolicy) -> Path:
    """Write ``policy`` to ``path`` (``.npz``); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    spec = policy.spec.model_copy(update={"terms": policy.spec.observation.terms()})
    arrays: dict[str, np.ndarray] = {
        "spec_json": np.array(spec.model_dump_json()),
        "obs_mean": policy.obs_mean,
        "obs_std": policy.obs_std,
        "obs_eps": np.array(policy.obs_eps),
    }
    for i, (w, b) in enumerate(zip(policy.weights, policy.biases)):
        arrays[f"layer{i}_weight"] = w
        arrays[f"layer{i}_bias"] = b
    with path.open("wb") as f:  # a file object: np.savez would append ".npz" to other suffixes
        np.savez(f, **arrays)
    return path


def load_policy(path: str | Path) -> NumpyPolicy:
    """Read and validate an exported policy; every defect raises :class:`CheckpointError`."""
    path = Path(path)
    arrays = read_npz(path, CheckpointError, "policy file", "; train one with `train-wbc` or use the shipped asset")
    for key in ("spec_json", "obs_mean", "obs_std", "obs_eps", "layer0_weight", "layer0_bias"):
        if key not in arrays:
            raise CheckpointError(f"{path}: missing array {key!r}; not an rl_wbc policy export")
    try:
        spec = PolicySpec.model_validate(json.loads(str(arrays["spec_json"])))
    except (ValidationError, json.JSONDecodeError) as exc:
        raise CheckpointError(f"{path}: invalid policy spec: {exc}") from None
    if spec.terms and tuple(tuple(t) for t in spec.terms) != spec.observation.terms():
        raise CheckpointError(f"{path}: stored observation terms {spec.terms} disagree with its layout")
    weights, biases = [], []
    i = 0
    while f"layer{i}_weight" in arrays:
        weights.append(arrays[f"layer{i}_weight"])
        biases.append(arrays.get(f"layer{i}_bias"))
        i += 1
    _check_shapes(path, spec, arrays, weights, biases)
    return NumpyPolicy(spec, arrays["obs_mean"], arrays["obs_std"], float(arrays["obs_eps"]), weights, biases)


def _check_shapes(path: Path, spec: PolicySpec, arrays: dict, weights: list, biases: list) -> None:
    d = spec.observation.size
    dims = [d, *spec.hidden_dims, len(spec.joint_names)]
    if len(weights) != len(dims) - 1:
        raise CheckpointError(f"{path}: {len(weights)} layers, the spec's network {dims} needs {len(dims) - 1}")
    for i, (w, b) in enumerate(zip(weights, biases)):
        if b is None or w.shape != (dims[i + 1], dims[i]) or b.shape != (dims[i + 1],):
            raise CheckpointError(
                f"{path}: layer {i} has weight {w.shape} / bias {None if b is None else b.shape}, "
                f"expected ({dims[i + 1]}, {dims[i]}) / ({dims[i + 1]},) for network {dims}"
            )
    for key in ("obs_mean", "obs_std"):
        if arrays[key].shape != (d,):
            raise CheckpointError(f"{path}: {key} has shape {arrays[key].shape}, the layout has {d} observations")
    if len(spec.default_joint_positions) != len(spec.joint_names) or spec.observation.num_joints != len(spec.joint_names):
        raise CheckpointError(f"{path}: joint names, default pose and observation disagree on the joint count")
    for name, arr in [("obs_mean", arrays["obs_mean"]), ("obs_std", arrays["obs_std"]), *[
            (f"layer{i}", w) for i, w in enumerate(weights)]]:  # fmt: skip
        if not np.all(np.isfinite(arr)):
            raise CheckpointError(f"{path}: {name} contains NaN or Inf")
