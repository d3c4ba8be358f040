"""Reading untrusted ``.npz`` files: arrays only, never pickles; every defect is one error.

``read_npz(path, error, what)`` returns ``{name: array}`` of a ``np.savez`` archive, loaded with
``allow_pickle=False`` (an object array in the file is refused, so reading can never run code)
and fully read before the file is closed. A missing file, a truncated or non-zip file, a single
``.npy`` array or a pickled entry raises ``error`` (the caller's error type) naming the path and
``what`` the file should have been.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path

import numpy as np

#: what numpy raises for a file that is not a clean, pickle-free archive
_UNREADABLE = (ValueError, OSError, EOFError, zipfile.BadZipFile, AttributeError)


def read_npz(path: str | os.PathLike, error: type[Exception], what: str, hint: str = "") -> dict[str, np.ndarray]:
    """The arrays of the ``.npz`` archive at ``path``; see the module docstring. ``hint`` is
    appended to the message for a missing file."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{what} {path} does not exist{hint}")
    try:
        loaded = np.load(path, allow_pickle=False)
    except _UNREADABLE as exc:
        raise error(f"{path}: not a readable .npz {what} (pickles are refused): {exc}") from None
    if not isinstance(loaded, np.lib.npyio.NpzFile):
        raise error(f"{path}: is a single .npy array, not a .npz {what}")
    try:
        with loaded as data:
            return {k: data[k] for k in data.files}
    except _UNREADABLE as exc:
        raise error(f"{path}: not a readable .npz {what} (pickles are refused): {exc}") from None
