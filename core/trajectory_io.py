"""Trajectory files: ``.npz`` with arrays ``times`` (N,) [s], ``positions`` (N, 3) [m],
``quats`` (N, 4) wxyz, ``gripper`` (N,) [m] and a 0-d string ``frame``.

Loaded with ``allow_pickle=False``: a file can never execute code. The file is written to
exactly the path given (whatever its suffix); every way a file can be unreadable (missing,
empty, not a zip, a bare ``.npy``, pickled object arrays, missing arrays) raises
:class:`~core.errors.TrajectoryError` naming the file and the problem.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.errors import TrajectoryError
from core.npz import read_npz
from core.trajectory import Trajectory

FIELDS = ("times", "positions", "quats", "gripper")


def save_trajectory(path: str | Path, trajectory: Trajectory) -> None:
    """Write ``trajectory`` to ``path`` (an uncompressed ``.npz`` archive, no pickled data)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    # through a file object: np.savez would append ".npz" to any other suffix
    with path.open("wb") as f:
        np.savez(f, **{k: getattr(trajectory, k) for k in FIELDS}, frame=np.array(trajectory.frame))


def load_trajectory(path: str | Path) -> Trajectory:
    """Read a trajectory written by :func:`save_trajectory` (never unpickles anything)."""
    path = Path(path)
    data = read_npz(path, TrajectoryError, "trajectory file")
    missing = [k for k in FIELDS if k not in data]
    if missing:
        raise TrajectoryError(f"{path}: missing arrays {missing}; a trajectory file has {', '.join(FIELDS)} (+ frame)")
    frame = "task"
    if "frame" in data:
        frame_arr = data["frame"]
        if frame_arr.ndim != 0 or frame_arr.dtype.kind != "U":
            raise TrajectoryError(
                f"{path}: 'frame' must be a 0-d string array, got dtype {frame_arr.dtype} shape {frame_arr.shape}"
            )
        frame = str(frame_arr)
    arrays = {k: data[k] for k in FIELDS}
    try:
        return Trajectory(**arrays, frame=frame)
    except TrajectoryError as exc:
        raise TrajectoryError(f"{path}: {exc}") from None
