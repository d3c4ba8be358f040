"""Several diffusion samples per prediction, and which of them runs.

A diffusion policy's chunk is one draw from a distribution that, in a scene the demonstrations
cover sparsely, can have several modes (go down to grasp, go up to retry; turn the wrist one
way or the other). ``consensus_samples = K`` draws K chunks for the same observation in one
batch (the observation is encoded once, each chunk starts from its own Gaussian noise), and
``sample_selection`` picks the one that runs:

* ``"medoid"``: the chunk whose summed distance to the other K - 1 is smallest
  (:func:`medoid_index`). It is one of the policy's own samples, so it is always a motion the
  network produced, and it lies in the most populated mode; the mean of the samples, by
  contrast, can fall between two modes. Distances are Euclidean over the whole chunk
  ``(horizon, action_dim)`` in the normaliser's units, the space the network was trained in, so
  positions, rot6d and the gripper width weigh as the loss weighed them.
* ``"coherent"``: the chunk that best continues the plan the policy made before
  (:func:`coherent_index`), over the time the two overlap: the mean squared distance of the TCP
  positions [m^2] plus that of the rotation angles scaled by :data:`ROTATION_SCALE_M`. A policy
  re-planning every 0.4 s from fresh noise may switch modes from one chunk to the next (heading
  one way, then the other); this keeps to the motion under way, as the coherence term of
  bidirectional decoding does (Liu et al., 2024). The gripper width takes no part in the choice:
  whether to open or close stays the sampled chunk's own. The first prediction of an episode,
  with no plan before it, and a chunk that does not overlap the previous plan fall back to the
  medoid.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

from core import geometry as geo
from core.trajectory import Trajectory

#: a radian of TCP rotation counts as this many metres in :func:`coherent_index` [m/rad]
#: (0.1 rad, 5.7 deg, weighs like 1 cm)
ROTATION_SCALE_M = 0.1


def medoid_index(chunks: torch.Tensor) -> int:
    """Index of the medoid of ``chunks`` ``(K, horizon, action_dim)``: the chunk with the
    smallest summed Euclidean distance to the others (the first such on a tie)."""
    if chunks.dim() != 3 or chunks.shape[0] < 1:
        raise ValueError(f"chunks must be (K >= 1, horizon, action_dim), got {tuple(chunks.shape)}")
    flat = chunks.reshape(chunks.shape[0], -1).double()
    return int(torch.cdist(flat, flat).sum(dim=1).argmin())


def coherent_index(candidates: Sequence[Trajectory], previous: Trajectory, t: float) -> int | None:
    """Index of the candidate that best continues ``previous`` (see the module docstring): the
    smallest mean squared position distance [m^2] plus ``(ROTATION_SCALE_M * angle)^2`` to it at
    the candidates' waypoint times in ``[t, previous.end]``, ``t`` [s] the observation time (the
    first such on a tie); ``None`` when no waypoint lies in that window. The candidates are
    task-frame trajectories with the same waypoint times (the chunks of one prediction)."""
    if not candidates:
        raise ValueError("coherent_index needs at least one candidate")
    times = candidates[0].times
    times = times[(times >= t) & (times <= previous.end)]
    if times.size == 0:
        return None
    p_prev, q_prev, _ = previous.sample(times)
    R_prev = geo.quat_to_matrix(q_prev)
    costs = []
    for candidate in candidates:
        p, q, _ = candidate.sample(times)
        angle = geo.geodesic_angle(geo.quat_to_matrix(q), R_prev)
        costs.append(float(np.mean(np.sum((p - p_prev) ** 2, axis=-1) + (ROTATION_SCALE_M * angle) ** 2)))
    return int(np.argmin(costs))
