"""Load a UMI policy network from a ``.ckpt`` file or a converted directory, strictly.

``load_model(path)`` accepts either

* a UMI ``.ckpt`` (read by :mod:`.checkpoint`: restricted unpickler, memory-mapped tensors), or
* a directory written by :func:`.convert.convert` (``spec.json`` + ``weights.safetensors``,
  memory-mapped by safetensors; no pickle at all).

The weights go into :class:`~.model.UmiDiffusionModel` with ``strict=True`` after a check
that reports every missing, unexpected or misshapen parameter by name. The model is built on
the ``meta`` device and the memory-mapped tensors become its parameters (no copy, no random
initialisation; only a tensor off a 64-byte boundary is copied), so opening a multi-GB file
costs little more than reading its pickle.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch

from core.errors import CheckpointError
from policies.umi_diffusion.augment import ImageTransform
from policies.umi_diffusion.checkpoint import read_checkpoint
from policies.umi_diffusion.model import UmiDiffusionModel
from policies.umi_diffusion.spec import PolicySpec

SPEC_FILE = "spec.json"
WEIGHTS_FILE = "weights.safetensors"
CONVERTED_FORMAT = "mobilize-umi-diffusion"
#: how many offending names an error message lists
_LIST_AT_MOST = 8
#: byte alignment of every parameter's memory [B] (torch's CPU allocator gives 64): a tensor
#: memory-mapped at an unaligned file offset (safetensors aligns to 8) sends the vectorised
#: kernels down another path, and the same weights then predict values a few 1e-7 apart
TENSOR_ALIGNMENT = 64


def _names(keys: list[str]) -> str:
    more = f" ... ({len(keys) - _LIST_AT_MOST} more)" if len(keys) > _LIST_AT_MOST else ""
    return ", ".join(keys[:_LIST_AT_MOST]) + more


def _aligned(tensor: torch.Tensor) -> torch.Tensor:
    """``tensor``, or a copy of it when its memory is off a :data:`TENSOR_ALIGNMENT` boundary."""
    return tensor if tensor.data_ptr() % TENSOR_ALIGNMENT == 0 else tensor.clone()


def load_weights(model: torch.nn.Module, state_dict: dict[str, torch.Tensor], source: str, assign: bool = False) -> None:
    """``model.load_state_dict(state_dict, strict=True)`` with errors that name the parameters.

    ``assign=True`` makes the (memory-mapped) tensors the parameters instead of copying them,
    for a model built on the ``meta`` device; tensors of another dtype are cast first, and a
    tensor not at a :data:`TENSOR_ALIGNMENT` boundary is copied to one, so the model computes
    the same, bit for bit, whichever file its weights came from.
    """
    own = model.state_dict()
    missing = sorted(set(own) - set(state_dict))
    unexpected = sorted(set(state_dict) - set(own))
    wrong = sorted(k for k in set(own) & set(state_dict) if tuple(own[k].shape) != tuple(state_dict[k].shape))
    problems = []
    if missing:
        problems.append(f"missing {len(missing)} parameter(s): {_names(missing)}")
    if unexpected:
        problems.append(f"unexpected {len(unexpected)} parameter(s): {_names(unexpected)}")
    if wrong:
        problems.append(
            "wrong shapes: "
            + _names([f"{k} {tuple(state_dict[k].shape)} (expected {tuple(own[k].shape)})" for k in wrong])
        )
    if problems:
        raise CheckpointError(
            f"{source}: the weights do not match the architecture its config describes: " + "; ".join(problems)
        )
    if assign:
        state_dict = {k: _aligned(v if v.dtype == own[k].dtype else v.to(own[k].dtype)) for k, v in state_dict.items()}
    model.load_state_dict(state_dict, strict=True, assign=assign)


def read_spec_and_weights(path: str | os.PathLike, weights: str = "auto") -> tuple[PolicySpec, dict[str, torch.Tensor]]:
    """``(spec, state dict)`` of a ``.ckpt`` file or a converted directory (tensors memory-mapped)."""
    path = Path(path)
    if path.is_dir():
        spec_path, weights_path = path / SPEC_FILE, path / WEIGHTS_FILE
        if not spec_path.is_file() or not weights_path.is_file():
            raise CheckpointError(f"{path} is a directory but not a converted policy: expected {SPEC_FILE} and {WEIGHTS_FILE}")
        try:
            doc = json.loads(spec_path.read_text())
        except json.JSONDecodeError as exc:
            raise CheckpointError(f"{spec_path}: not valid JSON: {exc}") from None
        if doc.get("format") != CONVERTED_FORMAT:
            raise CheckpointError(f"{spec_path}: format is {doc.get('format')!r}, expected {CONVERTED_FORMAT!r}")
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        try:
            sd = load_file(weights_path, device="cpu")
        except (SafetensorError, OSError) as exc:
            raise CheckpointError(f"{weights_path}: cannot read the weights: {exc}") from None
        return PolicySpec.from_dict(doc["spec"]), sd
    ckpt = read_checkpoint(path)
    spec = PolicySpec.from_checkpoint(ckpt, weights)
    return spec, ckpt.state_dicts[spec.weights]


def load_model(
    path: str | os.PathLike,
    device: str | torch.device = "cpu",
    weights: str = "auto",
    transform: ImageTransform | None = None,
) -> tuple[UmiDiffusionModel, PolicySpec]:
    """The network of a UMI policy, in eval mode on ``device``, and its spec."""
    spec, sd = read_spec_and_weights(path, weights)
    with torch.device("meta"):  # no random initialisation: the weights replace every tensor
        model = UmiDiffusionModel(spec, transform)
    load_weights(model, sd, str(path), assign=True)
    return model.to(device).eval(), spec
