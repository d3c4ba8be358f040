"""A bank of TCP target trajectories at 200 Hz, looked up for many robots at once.

Each trajectory is ``positions (T, 3)`` [m] and ``quats (T, 4)`` (wxyz) in the world (task)
frame of the training scene, for a robot that starts at the origin facing +x; trajectories of
different lengths are padded with their last pose, so a time past the end holds it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from core import geometry as geo
from core.errors import TrajectoryError

TRAJECTORY_RATE_HZ = 200.0
TRAJECTORY_DT = 1.0 / TRAJECTORY_RATE_HZ


@dataclass
class TrajectoryBank:
    """``positions (M, T, 3)``, ``quats (M, T, 4)`` float32; ``lengths (M,)`` before padding;
    ``sources (M,)``: the recipe each came from (``"random"``, ``"pushing"``, ``"umi"``)."""

    positions: np.ndarray
    quats: np.ndarray
    lengths: np.ndarray
    sources: np.ndarray

    @classmethod
    def from_list(cls, items: list[tuple[np.ndarray, np.ndarray]], sources: list[str]) -> TrajectoryBank:
        """Pad and stack ``(positions (T, 3), quats (T, 4))`` pairs."""
        if not items:
            raise TrajectoryError(
                "the trajectory bank is empty: enable at least one source (trajectories.random.count > 0, "
                "trajectories.pushing.count > 0 or trajectories.umi.path)"
            )
        t_max = max(p.shape[0] for p, _ in items)
        m = len(items)
        pos = np.empty((m, t_max, 3), np.float32)
        quat = np.empty((m, t_max, 4), np.float32)
        for i, (p, q) in enumerate(items):
            t = p.shape[0]
            pos[i, :t], pos[i, t:] = p, p[-1]
            quat[i, :t], quat[i, t:] = q, q[-1]
        return cls(pos, quat, np.array([p.shape[0] for p, _ in items]), np.array(sources))

    @property
    def count(self) -> int:
        return self.positions.shape[0]

    @property
    def duration_s(self) -> float:
        return (self.positions.shape[1] - 1) * TRAJECTORY_DT

    def sample(self, ids: np.ndarray, times: np.ndarray) -> np.ndarray:
        """Targets ``T_world_target (N, K, 4, 4)`` of trajectories ``ids (N,)`` at ``times (N, K)`` [s].

        Times are rounded to the nearest 5 ms sample (exact for the 20 ms preview grid) and
        clamped to the trajectory.
        """
        k = np.clip(np.rint(np.asarray(times) / TRAJECTORY_DT).astype(np.int64), 0, self.positions.shape[1] - 1)
        rows = np.asarray(ids)[:, None]
        R = geo.quat_to_matrix(self.quats[rows, k].astype(np.float64))
        return geo.make_transform(R, self.positions[rows, k].astype(np.float64))
