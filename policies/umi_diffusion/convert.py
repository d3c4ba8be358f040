"""Converting a UMI ``.ckpt`` into a pickle-free directory, and describing either form.

``convert(ckpt, out_dir)`` writes

* ``weights.safetensors``: the state dict the policy runs (``ema_model`` when
  ``cfg.training.use_ema``), tensors only -- no code can hide in it, and it is memory-mapped
  on load;
* ``spec.json``: format name, the :class:`~.spec.PolicySpec` (observation keys, shapes,
  horizons, down-sampling, ``dt``, encoder and U-Net architecture, scheduler, augmentation,
  normaliser fields), a tensor index and where it came from.

``info(path)`` returns that description for a ``.ckpt`` file or a converted directory.

``slim(ckpt, out_ckpt)`` writes the UMI checkpoint a ``train-policy --slim`` run would have
written: only the state dict the policy runs, its parameters as float16 (a quarter of the
size), the config and the ``pickles`` entries as they were.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import torch

from core.errors import CheckpointError
from policies.umi_diffusion.checkpoint import read_checkpoint
from policies.umi_diffusion.checkpoint_writer import write_umi_checkpoint
from policies.umi_diffusion.loader import CONVERTED_FORMAT, SPEC_FILE, WEIGHTS_FILE, load_weights
from policies.umi_diffusion.model import UmiDiffusionModel
from policies.umi_diffusion.spec import PolicySpec


def _summary(spec: PolicySpec, state_dict: dict[str, torch.Tensor]) -> dict:
    n_params = sum(v.numel() for k, v in state_dict.items() if not k.startswith("normalizer."))
    return {
        "observations": {
            k.name: {"type": k.kind, "shape": list(k.shape), "horizon": k.horizon, "dt_s": k.dt(spec.frame_rate_hz),
                     "used": not k.ignore_by_policy}
            for k in spec.obs
        },  # fmt: skip
        "action": {"dim": spec.action_dim, "horizon": spec.action_horizon, "dt_s": spec.action_dt},
        "encoder": {"type": spec.model_name, **spec.encoder.to_dict()},
        "parameters": n_params,
        "normalizer": sorted(spec.normalizer_dims),
    }


def convert(in_ckpt: str | os.PathLike, out_dir: str | os.PathLike, weights: str = "auto") -> Path:
    """Write ``out_dir/{weights.safetensors, spec.json}`` from a UMI checkpoint; returns ``out_dir``.

    The weights are loaded into the model first (``strict=True``), so a converted directory is
    known to be complete.
    """
    from safetensors.torch import save_file

    in_ckpt, out_dir = Path(in_ckpt), Path(out_dir)
    ckpt = read_checkpoint(in_ckpt)
    spec = PolicySpec.from_checkpoint(ckpt, weights)
    sd = ckpt.state_dicts[spec.weights]
    with torch.device("meta"):
        check = UmiDiffusionModel(spec)
    load_weights(check, sd, str(in_ckpt), assign=True)
    out_dir.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.contiguous().clone() for k, v in sd.items()}
    save_file(tensors, out_dir / WEIGHTS_FILE, metadata={"format": CONVERTED_FORMAT})
    doc = {
        "format": CONVERTED_FORMAT,
        "spec": spec.to_dict(),
        "summary": _summary(spec, sd),
        "source": {"file": in_ckpt.name, "bytes": in_ckpt.stat().st_size, "state_dict": spec.weights,
                   "pickles_ignored": ckpt.pickle_keys},  # fmt: skip
        "tensors": {k: {"shape": list(v.shape), "dtype": str(v.dtype).removeprefix("torch.")} for k, v in sd.items()},
    }
    (out_dir / SPEC_FILE).write_text(json.dumps(doc, indent=1) + "\n")
    return out_dir


def slim_weights(module: torch.nn.Module) -> dict[str, torch.Tensor]:
    """``module``'s state dict with its parameters as float16 and its buffers (normaliser
    statistics, the encoder's feature statistics) kept as they are."""
    params = {name for name, _ in module.named_parameters()}
    return {k: (v.half() if k in params and v.is_floating_point() else v) for k, v in module.state_dict().items()}


def slim(in_ckpt: str | os.PathLike, out_ckpt: str | os.PathLike) -> Path:
    """Write ``out_ckpt``: ``in_ckpt`` with only the weights its policy runs (``ema_model`` when
    ``cfg.training.use_ema``), parameters as float16; returns ``out_ckpt``.

    The weights are loaded into the model first (``strict=True``), so a broken file is refused
    before anything is written. ``pickles`` are copied as bytes, never unpickled. Slimming a
    slim checkpoint gives the same weights again.
    """
    from omegaconf import OmegaConf

    in_ckpt, out_ckpt = Path(in_ckpt), Path(out_ckpt)
    if out_ckpt.resolve() == in_ckpt.resolve():
        raise CheckpointError(f"{out_ckpt} is the input checkpoint; give another output path")
    ckpt = read_checkpoint(in_ckpt)
    spec = PolicySpec.from_checkpoint(ckpt)
    with torch.device("meta"):
        model = UmiDiffusionModel(spec)
    load_weights(model, ckpt.state_dicts[spec.weights], str(in_ckpt), assign=True)
    if ckpt.pickles is None:
        raise CheckpointError(f"{in_ckpt}: 'pickles' must map names to bytes, as UMI writes them")
    return write_umi_checkpoint(
        out_ckpt, OmegaConf.create(ckpt.cfg_raw), {spec.weights: slim_weights(model)}, ckpt.pickles
    )


def info(path: str | os.PathLike) -> dict:
    """The spec and a summary of a ``.ckpt`` file or a converted directory."""
    path = Path(path)
    if path.is_dir():
        spec_path = path / SPEC_FILE
        if not spec_path.is_file():
            raise CheckpointError(f"{path} is a directory without {SPEC_FILE}; not a converted policy")
        doc = json.loads(spec_path.read_text())
        doc.pop("tensors", None)
        return doc | {"path": str(path), "kind": "converted"}
    ckpt = read_checkpoint(path)
    spec = PolicySpec.from_checkpoint(ckpt)
    return {
        "path": str(path),
        "kind": "umi_ckpt",
        "format": CONVERTED_FORMAT,
        "spec": spec.to_dict(),
        "summary": _summary(spec, ckpt.state_dicts[spec.weights]),
        "source": {"file": path.name, "bytes": path.stat().st_size, "state_dicts": sorted(ckpt.state_dicts),
                   "state_dict": spec.weights, "pickles_ignored": ckpt.pickle_keys},  # fmt: skip
    }
