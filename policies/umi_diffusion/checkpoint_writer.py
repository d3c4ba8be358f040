"""Writing checkpoints in the UMI layout, byte-compatible with what ``dill`` produces.

UMI saves with ``torch.save(payload, f, pickle_module=dill)``. The pickle differs from the
standard library's in one place that matters to a loader: dill pickles builtin *types*
(``dict`` in OmegaConf's ``ContainerMetadata.object_type``) as a call
``dill._dill._load_type("dict")`` instead of the global ``builtins.dict``.
:class:`DillCompatiblePickler` emits exactly that, without dill being installed, so the files
written here (test fixtures, :mod:`.train` outputs) exercise the same loader path as the
published checkpoints.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import torch

from policies.umi_diffusion.safe_pickle import SAFE_BUILTIN_TYPES

#: builtin type -> the name dill's ``_load_type`` knows it by
_DILL_TYPE_NAMES = {t: name for name, t in SAFE_BUILTIN_TYPES.items() if name[0].islower() or name == "NoneType"}


class DillCompatiblePickler(pickle._Pickler):
    """Standard pickling, except builtin types go through ``dill._dill._load_type``."""

    def save_global(self, obj: Any, name: str | None = None) -> None:
        type_name = _DILL_TYPE_NAMES.get(obj) if isinstance(obj, type) else None
        if type_name is None:
            super().save_global(obj, name)
            return
        self.write(pickle.GLOBAL + b"dill._dill\n_load_type\n")
        self.save(type_name)
        self.write(pickle.TUPLE1 + pickle.REDUCE)
        self.memoize(obj)


#: what ``torch.save(pickle_module=...)`` needs: a ``Pickler`` attribute
DILL_COMPATIBLE = SimpleNamespace(Pickler=DillCompatiblePickler, __name__="dill_compatible")


def write_umi_checkpoint(
    path: str | os.PathLike,
    cfg: Any,
    state_dicts: dict[str, dict[str, torch.Tensor]],
    pickles: dict[str, bytes] | None = None,
    extra: dict[str, Any] | None = None,
) -> Path:
    """Save ``{"cfg", "state_dicts", "pickles"}`` (plus ``extra`` top-level entries) like UMI does.

    ``cfg`` is an OmegaConf ``DictConfig`` (saved unresolved); state dict tensors are moved to
    the CPU and made contiguous; ``pickles`` values must already be bytes (UMI's are dill
    dumps of the workspace's scalar attributes). The file is written beside ``path`` and then
    renamed onto it, so an interrupted save never leaves a truncated checkpoint.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload: dict[str, Any] = {
        "cfg": cfg,
        "state_dicts": {
            name: {k: v.detach().to("cpu").contiguous() for k, v in sd.items()} for name, sd in state_dicts.items()
        },
        "pickles": dict(pickles or {}),
    }
    payload.update(extra or {})
    partial = path.with_name(path.name + ".partial")
    with open(partial, "wb") as fh:
        torch.save(payload, fh, pickle_module=DILL_COMPATIBLE, pickle_protocol=2)
    os.replace(partial, path)
    return path
