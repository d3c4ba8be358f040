"""Reading UMI diffusion-policy ``.ckpt`` files safely (facts §8).

A UMI checkpoint is ``torch.save(payload, pickle_module=dill)`` in torch's zip format::

    payload = {"cfg": DictConfig (unresolved ${...}),
               "state_dicts": {"model": {...}, "ema_model": {...}, "optimizer": {...}?},
               "pickles": {"global_step": <dill bytes>, ...}}

:func:`read_checkpoint` never runs code from the file:

* the zip is checked first (a clear error for a non-zip, a truncated or a compressed file);
* ``data.pkl`` is unpickled by :class:`~.safe_pickle.RestrictedUnpickler` (an allow-list of
  globals; ``dill`` is not needed and never imported);
* tensor records are **memory-mapped** (one ``UntypedStorage.from_file`` of the whole file,
  sliced per record), so a multi-GB file is neither read nor copied until the weights are
  copied into the model;
* ``pickles`` stays raw bytes and is never unpickled;
* the config becomes a plain tree; its interpolations are resolved by
  :mod:`.interpolation` (no Python ``eval``).
"""

from __future__ import annotations

import os
import struct
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from core.errors import CheckpointError
from policies.umi_diffusion.interpolation import cfg_get, resolve_config
from policies.umi_diffusion.safe_pickle import LoadedStorage, restricted_loads

_ZIP_LOCAL_MAGIC = b"PK\x03\x04"
_LOCAL_HEADER = struct.Struct("<4s5H3I2H")  # 30 bytes; the last two fields: name and extra lengths


@dataclass
class RawCheckpoint:
    """What a UMI checkpoint holds, loaded safely.

    ``cfg_raw``: the config as saved (plain dicts/lists, interpolations unresolved);
    ``cfg``: resolved (unresolvable values are markers that raise on use, see
    :func:`~.interpolation.cfg_get`); ``state_dicts``: name -> parameter name -> CPU tensor
    (memory-mapped); ``pickle_keys``: the names under ``pickles``; ``pickles``: their raw bytes,
    never unpickled (``None`` when the file's ``pickles`` is not a map of names to bytes).
    """

    path: Path
    cfg_raw: dict
    cfg: dict
    state_dicts: dict[str, dict[str, torch.Tensor]]
    pickle_keys: list[str] = field(default_factory=list)
    pickles: dict[str, bytes] | None = None

    def get(self, dotted: str, default: Any = ...) -> Any:
        """A resolved config value, ``"task.obs_down_sample_steps"``; errors name the key."""
        return cfg_get(self.cfg, dotted) if default is ... else cfg_get(self.cfg, dotted, default)

    def weights_name(self, override: str = "auto") -> str:
        """``"ema_model"`` when ``cfg.training.use_ema`` (or asked for), else ``"model"``."""
        if override == "auto":
            name = "ema_model" if bool(self.get("training.use_ema", False)) else "model"
        else:
            name = override
        if name not in self.state_dicts:
            raise CheckpointError(
                f"{self.path}: the checkpoint has no state dict {name!r} "
                f"(cfg.training.use_ema={self.get('training.use_ema', None)!r}); it has {sorted(self.state_dicts)}"
            )
        return name


def _record_offsets(path: Path, zf: zipfile.ZipFile, size: int) -> dict[str, tuple[int, int]]:
    """``name -> (data offset, length)`` of every stored record, checked against the file size."""
    out: dict[str, tuple[int, int]] = {}
    with open(path, "rb") as fh:
        for info in zf.infolist():
            if info.compress_type != zipfile.ZIP_STORED:
                raise CheckpointError(
                    f"{path}: record {info.filename!r} is compressed; torch checkpoints store records "
                    "uncompressed (was the file re-zipped?)"
                )
            fh.seek(info.header_offset)
            header = fh.read(_LOCAL_HEADER.size)
            if len(header) < _LOCAL_HEADER.size or header[:4] != _ZIP_LOCAL_MAGIC:
                raise CheckpointError(f"{path}: record {info.filename!r} has a corrupt local header")
            name_len, extra_len = _LOCAL_HEADER.unpack(header)[-2:]
            start = info.header_offset + _LOCAL_HEADER.size + name_len + extra_len
            if start + info.file_size > size:
                raise CheckpointError(
                    f"{path}: record {info.filename!r} ends at byte {start + info.file_size}, beyond the "
                    f"file's {size} bytes: the file is truncated"
                )
            out[info.filename] = (start, info.file_size)
    return out


def open_torch_zip(path: str | os.PathLike) -> tuple[zipfile.ZipFile, str, dict[str, tuple[int, int]], int]:
    """Open and check a torch zip file: ``(zip, archive prefix, record offsets, file size)``."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {path} does not exist (or is not a file)")
    size = path.stat().st_size
    with open(path, "rb") as fh:
        head = fh.read(4)
    if head != _ZIP_LOCAL_MAGIC:
        raise CheckpointError(
            f"{path} is not a torch zip checkpoint: it starts with {head!r}, expected {_ZIP_LOCAL_MAGIC!r} "
            "(legacy non-zip torch files and raw pickles are refused: they cannot be read without running code)"
        )
    try:
        zf = zipfile.ZipFile(path)
    except zipfile.BadZipFile as exc:
        raise CheckpointError(
            f"{path} ({size} bytes) starts like a zip but the end-of-archive directory expected at its end is "
            f"missing or corrupt ({exc}): the file is truncated or damaged; download or copy it again"
        ) from None
    pkl = [n for n in zf.namelist() if n.endswith("/data.pkl") and n.count("/") == 1]
    if len(pkl) != 1:
        zf.close()
        raise CheckpointError(f"{path} is a zip but not a torch checkpoint: expected one '<name>/data.pkl', found {pkl}")
    prefix = pkl[0][: -len("data.pkl")]
    offsets = _record_offsets(path, zf, size)
    byteorder = prefix + "byteorder"
    if byteorder in offsets and zf.read(byteorder).strip() not in (b"little", b""):
        zf.close()
        raise CheckpointError(f"{path}: big-endian checkpoints are not supported")
    return zf, prefix, offsets, size


def load_torch_zip(path: str | os.PathLike) -> Any:
    """Unpickle a torch zip file with the restricted unpickler; tensors are memory-mapped CPU views."""
    path = Path(path)
    zf, prefix, offsets, size = open_torch_zip(path)
    try:
        try:
            data = zf.read(prefix + "data.pkl")
        except (zipfile.BadZipFile, OSError) as exc:
            raise CheckpointError(f"{path}: cannot read data.pkl: {exc}") from None
    finally:
        zf.close()
    mapped: list[torch.UntypedStorage] = []
    cache: dict[str, LoadedStorage] = {}

    def load_storage(key: str, dtype: torch.dtype, numel: int) -> LoadedStorage:
        if key in cache:
            return cache[key]
        record = f"{prefix}data/{key}"
        if record not in offsets:
            raise CheckpointError(f"{path}: tensor record {record!r} is missing from the archive")
        start, length = offsets[record]
        nbytes = numel * dtype.itemsize
        if nbytes > length:
            raise CheckpointError(
                f"{path}: tensor record {record!r} should hold {numel} x {dtype} = {nbytes} bytes but has {length}"
            )
        if not mapped:
            mapped.append(torch.UntypedStorage.from_file(os.fspath(path), shared=False, nbytes=size))
        cache[key] = LoadedStorage(key, mapped[0][start : start + nbytes], dtype)
        return cache[key]

    return restricted_loads(data, load_storage, str(path))


def _plain_config(cfg: Any, path: Path) -> dict:
    from omegaconf import DictConfig, OmegaConf

    if isinstance(cfg, DictConfig):
        cfg = OmegaConf.to_container(cfg, resolve=False, throw_on_missing=False)
    if not isinstance(cfg, dict):
        raise CheckpointError(f"{path}: 'cfg' is a {type(cfg).__name__}, expected an OmegaConf DictConfig")
    return cfg


def read_checkpoint(path: str | os.PathLike) -> RawCheckpoint:
    """Load a UMI ``.ckpt`` safely (see the module docstring)."""
    path = Path(path)
    payload = load_torch_zip(path)
    if not isinstance(payload, dict) or "cfg" not in payload or "state_dicts" not in payload:
        have = sorted(payload) if isinstance(payload, dict) else type(payload).__name__
        raise CheckpointError(
            f"{path} is a torch file but not a UMI workspace checkpoint: expected a dict with 'cfg', "
            f"'state_dicts' and 'pickles', found {have}"
        )
    state_dicts = payload["state_dicts"]
    if not isinstance(state_dicts, dict) or not state_dicts:
        raise CheckpointError(f"{path}: 'state_dicts' must be a non-empty dict, found {type(state_dicts).__name__}")
    models: dict[str, dict[str, torch.Tensor]] = {}
    for name, sd in state_dicts.items():
        if name not in ("model", "ema_model"):
            continue  # optimizer state and the like: not needed for inference
        if not isinstance(sd, dict) or not all(isinstance(v, torch.Tensor) for v in sd.values()):
            raise CheckpointError(f"{path}: state dict {name!r} must map parameter names to tensors")
        models[str(name)] = dict(sd)
    if not models:
        raise CheckpointError(f"{path}: 'state_dicts' has neither 'model' nor 'ema_model' (it has {sorted(state_dicts)})")
    cfg_raw = _plain_config(payload["cfg"], path)
    pickles = payload.get("pickles", {})
    return RawCheckpoint(
        path=path,
        cfg_raw=cfg_raw,
        cfg=resolve_config(cfg_raw),
        state_dicts=models,
        pickle_keys=sorted(str(k) for k in pickles) if isinstance(pickles, dict) else [],
        pickles=dict(pickles) if isinstance(pickles, dict) and all(isinstance(v, bytes) for v in pickles.values()) else None,
    )
