"""The camera frames of several UMI-layout datasets, read from disk when indexed.

A training on a frozen encoder whose features are cached (``train-policy --feature-cache``)
reads each episode's frames once, to hash and maybe encode them, and never again: holding all
of them in memory (27.6 KB a frame at 96 px, 22 GB for 800,000 frames) is then what limits the
data a machine can train on. :class:`DiskFrames` stands in for the ``(N, H, W, 3)`` uint8 image
array of :class:`~policies.umi_diffusion.dataset.UmiDataset`: ``frames[i]``, ``frames[a:b]``
and ``frames[index_array]`` read those frames (``data/camera0_rgb``, one chunk per frame as
``mobilize collect`` writes it) and return arrays; frame numbers run over the datasets in order.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import zarr

from core.errors import CheckpointError


class DiskFrames:
    """``(N, H, W, 3)`` uint8 frames of the zarr datasets at ``paths``, in order, read on demand."""

    def __init__(self, stores: list[zarr.storage.BaseStore], paths: list[Path]) -> None:
        self._stores = stores
        self._arrays = [zarr.open_group(store=s, mode="r")["data/camera0_rgb"] for s in stores]
        shapes = {tuple(a.shape[1:]) for a in self._arrays}
        if len(shapes) != 1:
            raise CheckpointError(f"datasets {[str(p) for p in paths]} have different image shapes {sorted(shapes)}; "
                             "collect them with one --image-size")  # fmt: skip
        self._starts = np.cumsum([0] + [len(a) for a in self._arrays])
        self.shape = (int(self._starts[-1]), *shapes.pop())
        self.dtype = np.dtype(self._arrays[0].dtype)
        self.ndim = len(self.shape)

    def __len__(self) -> int:
        return self.shape[0]

    def _locate(self, i: int) -> tuple[int, int]:
        if not -len(self) <= i < len(self):
            raise IndexError(f"frame {i} out of range for {len(self)} frames")
        i %= len(self)
        part = int(np.searchsorted(self._starts, i, side="right") - 1)
        return part, i - int(self._starts[part])

    def __getitem__(self, index) -> np.ndarray:
        if isinstance(index, (int, np.integer)):
            part, j = self._locate(int(index))
            return self._arrays[part][j]
        if isinstance(index, slice):
            start, stop, step = index.indices(len(self))
            if step != 1:
                return self[np.arange(start, stop, step)]
            out = np.empty((max(0, stop - start), *self.shape[1:]), self.dtype)
            at = start
            while at < stop:
                part, j = self._locate(at)
                n = min(stop - at, len(self._arrays[part]) - j)
                out[at - start : at - start + n] = self._arrays[part][j : j + n]
                at += n
            return out
        idx = np.asarray(index)
        if idx.dtype.kind not in "iu" or idx.ndim != 1:
            raise TypeError(f"frames are indexed by an int, a slice or a 1-D integer array, not {type(index).__name__}")
        return np.stack([self[int(i)] for i in idx]) if len(idx) else np.empty((0, *self.shape[1:]), self.dtype)

    def __array__(self, dtype=None, copy=None) -> np.ndarray:
        out = self[:]
        return out.astype(dtype) if dtype is not None else out

    def close(self) -> None:
        for store in self._stores:
            if hasattr(store, "close"):
                store.close()
