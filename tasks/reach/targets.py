"""Target trajectories for the ``reach`` task, and the command that writes the shipped file.

``python -m tasks.reach.targets tasks/reach/assets/reach_square.npz`` regenerates it.
"""

from __future__ import annotations

import sys

import numpy as np

from core import geometry as geo
from core.trajectory import Trajectory
from core.trajectory_io import save_trajectory
from core.umi import R_TCP_DOWN


def square_trajectory(
    centre=(0.45, 0.0, 0.35), side_m: float = 0.16, period_s: float = 8.0, dt: float = 0.1
) -> Trajectory:
    """The TCP (pointing down) holds 1 s, then traces a horizontal square and tilts 0.3 rad."""
    c = np.asarray(centre, float)
    h = side_m / 2.0
    corners = c + np.array([[0, 0, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0], [-h, h, 0], [h, h, 0], [0, 0, 0]])
    times = np.arange(0.0, period_s + 1e-9, dt)
    s = np.clip((times - 1.0) / (period_s - 1.0), 0.0, 1.0) * (len(corners) - 1)
    i = np.minimum(s.astype(int), len(corners) - 2)
    a = (s - i)[:, None]
    positions = corners[i] * (1 - a) + corners[i + 1] * a
    tilt = 0.3 * np.sin(np.pi * np.clip((times - 1.0) / (period_s - 1.0), 0, 1))
    R = geo.rotvec_to_matrix(np.stack([tilt, np.zeros_like(tilt), np.zeros_like(tilt)], -1)) @ R_TCP_DOWN
    T = geo.make_transform(R, positions)
    gripper = np.where(times < period_s / 2, 0.08, 0.03)
    return Trajectory.from_transforms(times, T, gripper)


if __name__ == "__main__":
    save_trajectory(sys.argv[1], square_trajectory())
