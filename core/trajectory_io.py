"""Trajectory files: ``.npz`` with arrays ``times`` (N,) [s], ``positions`` (N, 3) [m],
``quats`` (N, 4) wxyz, ``gripper`` (N,) [m] and a 0-d string ``frame``.

Loaded with ``allow_pickle=False``: a file can never execute code.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from core.errors import TrajectoryError
from core.trajectory import Trajectory

FIELDS = ("times", "positions", "quats", "gripper")


def save_trajectory(path: str | Path, trajectory: Trajectory) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, **{k: getattr(trajectory, k) for k in FIELDS}, frame=np.array(trajectory.frame))


def load_trajectory(path: str | Path) -> Trajectory:
    path = Path(path)
    if not path.is_file():
        raise TrajectoryError(f"trajectory file {path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in FIELDS if k not in data]
            if missing:
                raise TrajectoryError(
                    f"{path}: missing arrays {missing}; a trajectory file has {', '.join(FIELDS)} (+ frame)"
                )
            frame = str(data["frame"]) if "frame" in data else "task"
            arrays = {k: data[k] for k in FIELDS}
    except (ValueError, OSError) as exc:
        raise TrajectoryError(f"{path}: not a readable .npz trajectory file ({exc})") from None
    try:
        return Trajectory(**arrays, frame=frame)
    except TrajectoryError as exc:
        raise TrajectoryError(f"{path}: {exc}") from None
