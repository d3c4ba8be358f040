"""A restricted unpickler for UMI checkpoints: an allow-list of globals, nothing else.

A pickle is a program: every ``GLOBAL``/``STACK_GLOBAL`` opcode imports an object that later
opcodes may call. :class:`RestrictedUnpickler` resolves globals only from :data:`ALLOWED`
(listed below, checked by exact ``module.name``); anything else raises
:class:`~core.errors.CheckpointError` naming the forbidden global *before* anything is called.

What a UMI ``.ckpt`` (``torch.save`` with ``pickle_module=dill``) needs, and what each entry
becomes here:

* OmegaConf containers and nodes (``DictConfig``, ``ListConfig``, ``ContainerMetadata``,
  ``Metadata``, ``AnyNode`` ... ): the real classes; their ``__setstate__`` only stores data;
* ``dill._dill._load_type(name)``: dill's way of pickling builtin *types* (``dict`` for
  ``ContainerMetadata.object_type``); replaced by a lookup in :data:`SAFE_BUILTIN_TYPES`
  (dill itself is never imported);
* ``typing.Any``, ``collections.OrderedDict`` / ``defaultdict``: the real objects;
* ``_codecs.encode``: how protocol 2 pickles ``bytes``; only ``encode(str, "latin1")``;
* ``torch._utils._rebuild_tensor_v2`` / ``_rebuild_parameter`` and the ``torch.*Storage``
  types: replaced by functions that build CPU tensors over the storages the caller supplies
  through ``persistent_load`` (memory-mapped records of the zip, see :mod:`.checkpoint`).
"""

from __future__ import annotations

import collections
import io
import pickle
import typing
from collections.abc import Callable
from dataclasses import dataclass
from functools import cache
from typing import Any

import torch

from core.errors import CheckpointError

#: Builtin types ``dill._dill._load_type`` may return (by dill's names and the builtin names).
SAFE_BUILTIN_TYPES: dict[str, type] = {
    "dict": dict, "DictType": dict,
    "list": list, "ListType": list,
    "tuple": tuple, "TupleType": tuple,
    "set": set, "SetType": set,
    "frozenset": frozenset, "FrozenSetType": frozenset,
    "str": str, "StringType": str,
    "int": int, "IntType": int,
    "float": float, "FloatType": float,
    "bool": bool, "BooleanType": bool,
    "NoneType": type(None),
}  # fmt: skip

_STORAGE_DTYPES: dict[str, torch.dtype] = {
    "FloatStorage": torch.float32,
    "DoubleStorage": torch.float64,
    "HalfStorage": torch.float16,
    "BFloat16Storage": torch.bfloat16,
    "LongStorage": torch.int64,
    "IntStorage": torch.int32,
    "ShortStorage": torch.int16,
    "CharStorage": torch.int8,
    "ByteStorage": torch.uint8,
    "BoolStorage": torch.bool,
    "UntypedStorage": torch.uint8,
}
_DTYPES = {
    str(d).removeprefix("torch."): d
    for d in (torch.float32, torch.float64, torch.float16, torch.bfloat16, torch.int64, torch.int32,
              torch.int16, torch.int8, torch.uint8, torch.bool)
}  # fmt: skip


@dataclass(frozen=True)
class StorageType:
    """What ``torch.FloatStorage`` & co. unpickle to: only the element type."""

    dtype: torch.dtype


@dataclass(frozen=True)
class LoadedStorage:
    """A storage record: untyped bytes (usually a view into a memory-mapped file) and its dtype."""

    key: str
    untyped: torch.UntypedStorage
    dtype: torch.dtype

    @property
    def numel(self) -> int:
        return self.untyped.nbytes() // self.dtype.itemsize


def _load_type(name: str) -> type:
    """Stand-in for ``dill._dill._load_type``: a lookup in :data:`SAFE_BUILTIN_TYPES`."""
    if not isinstance(name, str) or name not in SAFE_BUILTIN_TYPES:
        raise CheckpointError(
            f"the checkpoint asks dill for builtin type {name!r}, which is not allowed; "
            f"allowed: {sorted(SAFE_BUILTIN_TYPES)}"
        )
    return SAFE_BUILTIN_TYPES[name]


def _codecs_encode(obj: Any, encoding: str = "utf-8", errors: str = "strict") -> bytes:
    """Stand-in for ``_codecs.encode``: protocol-2 ``bytes`` are ``encode(text, "latin1")``."""
    if not isinstance(obj, str) or encoding not in ("latin1", "latin-1") or errors != "strict":
        raise CheckpointError(
            f"the checkpoint calls _codecs.encode with ({type(obj).__name__}, {encoding!r}); only "
            "encode(str, 'latin1') (how pickle stores bytes) is allowed"
        )
    return obj.encode("latin1")


def _rebuild_tensor(
    storage: Any,
    storage_offset: int,
    size: tuple,
    stride: tuple,
    requires_grad: bool = False,
    backward_hooks: Any = None,
    metadata: Any = None,
) -> torch.Tensor:
    """Stand-in for ``torch._utils._rebuild_tensor_v2``: a tensor view over a loaded storage."""
    if not isinstance(storage, LoadedStorage):
        raise CheckpointError(f"a tensor in the checkpoint is built on {type(storage).__name__}, not a storage record")
    if backward_hooks:
        raise CheckpointError("a tensor in the checkpoint carries backward hooks; refusing it")
    size, stride = tuple(int(s) for s in size), tuple(int(s) for s in stride)
    if len(size) != len(stride) or any(s < 0 for s in size) or any(s < 0 for s in stride) or storage_offset < 0:
        raise CheckpointError(f"tensor record {storage.key}: malformed size {size} / stride {stride}")
    if all(s > 0 for s in size):
        last = int(storage_offset) + sum((n - 1) * st for n, st in zip(size, stride))
        if last >= storage.numel:
            raise CheckpointError(
                f"tensor over storage record {storage.key} reaches element {last}, but the record holds "
                f"{storage.numel} elements: the file is corrupt or truncated"
            )
    t = torch.empty((0,), dtype=storage.dtype)
    return t.set_(storage.untyped, int(storage_offset), size, stride)


def _rebuild_parameter(data: Any, requires_grad: bool = False, backward_hooks: Any = None) -> torch.Tensor:
    """Stand-in for ``torch._utils._rebuild_parameter``: the plain tensor (weights are data)."""
    if not isinstance(data, torch.Tensor):
        raise CheckpointError(f"a parameter in the checkpoint wraps {type(data).__name__}, not a tensor")
    return data


@cache
def allowed_globals() -> dict[tuple[str, str], Any]:
    """``(module, name) -> object`` for every global a checkpoint may reference."""
    from omegaconf import base, dictconfig, listconfig, nodes

    table: dict[tuple[str, str], Any] = {
        ("omegaconf.dictconfig", "DictConfig"): dictconfig.DictConfig,
        ("omegaconf.listconfig", "ListConfig"): listconfig.ListConfig,
        ("omegaconf.base", "ContainerMetadata"): base.ContainerMetadata,
        ("omegaconf.base", "Metadata"): base.Metadata,
        ("omegaconf.base", "UnionNode"): base.UnionNode,
        ("dill._dill", "_load_type"): _load_type,
        ("typing", "Any"): typing.Any,
        ("collections", "OrderedDict"): collections.OrderedDict,
        ("collections", "defaultdict"): collections.defaultdict,
        ("_codecs", "encode"): _codecs_encode,
        ("torch._utils", "_rebuild_tensor_v2"): _rebuild_tensor,
        ("torch._utils", "_rebuild_parameter"): _rebuild_parameter,
        ("torch", "Size"): torch.Size,
    }
    for name in ("AnyNode", "StringNode", "IntegerNode", "FloatNode", "BooleanNode", "BytesNode", "NoneNode"):
        table[("omegaconf.nodes", name)] = getattr(nodes, name)
    for name, dtype in _STORAGE_DTYPES.items():
        table[("torch", name)] = StorageType(dtype)
    table[("torch.storage", "UntypedStorage")] = StorageType(torch.uint8)
    for name, dtype in _DTYPES.items():
        table[("torch", name)] = dtype
    # a checkpoint re-saved with the standard pickler names the builtin types directly
    for name in ("dict", "list", "tuple", "set", "frozenset", "str", "int", "float", "bool"):
        table[("builtins", name)] = SAFE_BUILTIN_TYPES[name]
    return table


@cache
def buildable_types() -> frozenset[type]:
    """Types whose instances the ``BUILD`` opcode may give state to (``__setstate__``)."""
    from omegaconf import base, dictconfig, listconfig, nodes

    return frozenset(
        {dictconfig.DictConfig, listconfig.ListConfig, base.ContainerMetadata, base.Metadata, base.UnionNode,
         nodes.AnyNode, nodes.StringNode, nodes.IntegerNode, nodes.FloatNode, nodes.BooleanNode, nodes.BytesNode,
         nodes.NoneNode, collections.OrderedDict, collections.defaultdict}
    )  # fmt: skip


class RestrictedUnpickler(pickle._Unpickler):
    """Unpickles with :func:`allowed_globals` only; storages come from ``load_storage``.

    ``load_storage(key, dtype, numel) -> LoadedStorage`` serves the torch zip format's
    persistent ids ``("storage", StorageType, key, location, numel)``; ``location`` is
    ignored (everything is loaded on the CPU).

    It is the pure-Python unpickler so that ``BUILD`` can be restricted as well: state may
    only be given to instances of :func:`buildable_types` (never to a tensor, whose
    ``__setstate__`` would re-point it at other memory or attach hooks).
    """

    dispatch = dict(pickle._Unpickler.dispatch)

    def _load_build(self) -> None:
        inst = self.stack[-2] if len(self.stack) >= 2 else None
        if type(inst) not in buildable_types():
            raise CheckpointError(
                f"{self._source}: refusing to load: the pickle sets the state of a {type(inst).__name__} "
                "object, which only OmegaConf containers and ordered dicts may receive"
            )
        pickle._Unpickler.load_build(self)

    dispatch[pickle.BUILD[0]] = _load_build

    def __init__(self, data: bytes, load_storage: Callable[[str, torch.dtype, int], LoadedStorage], source: str):
        super().__init__(io.BytesIO(data))
        self._load_storage = load_storage
        self._source = source

    def find_class(self, module: str, name: str) -> Any:
        obj = allowed_globals().get((module, name))
        if obj is None:
            raise CheckpointError(
                f"{self._source}: refusing to load: the pickle references the forbidden global "
                f"'{module}.{name}' (only OmegaConf containers, torch tensors and a few builtins are "
                "allowed; a checkpoint that needs more may run code on load)"
            )
        return obj

    def persistent_load(self, pid: Any) -> Any:
        if not (isinstance(pid, tuple) and len(pid) == 5 and pid[0] == "storage"):
            raise CheckpointError(f"{self._source}: unknown persistent id {pid!r:.80} (expected a torch storage record)")
        _, storage_type, key, _location, numel = pid
        if not isinstance(storage_type, StorageType):
            raise CheckpointError(f"{self._source}: storage record {key!r} has no storage type")
        return self._load_storage(str(key), storage_type.dtype, int(numel))


def restricted_loads(data: bytes, load_storage: Callable[[str, torch.dtype, int], LoadedStorage], source: str) -> Any:
    """Unpickle ``data`` with :class:`RestrictedUnpickler`; pickle errors become CheckpointErrors."""
    try:
        return RestrictedUnpickler(data, load_storage, source).load()
    except CheckpointError:
        raise
    except (pickle.UnpicklingError, EOFError, ValueError, TypeError, AttributeError, IndexError, KeyError) as exc:
        raise CheckpointError(f"{source}: the checkpoint's pickle is malformed: {type(exc).__name__}: {exc}") from None
