"""Several diffusion samples per prediction, and the one the others agree with: their medoid.

A diffusion policy's chunk is one draw from a distribution that, in a scene the demonstrations
cover sparsely, can have several modes (go down to grasp, go up to retry; turn the wrist one
way or the other). ``consensus_samples = K`` draws K chunks for the same observation in one
batch (the observation is encoded once, each chunk starts from its own Gaussian noise) and runs
the **medoid**: the chunk whose summed distance to the other K - 1 is smallest. It is one of the
policy's own samples, so it is always a motion the network produced, and it lies in the most
populated mode; the mean of the samples, by contrast, can fall between two modes.

Distances are Euclidean over the whole chunk ``(horizon, action_dim)`` in the normaliser's
units, the space the network was trained in, so positions, rot6d and the gripper width weigh
as the loss weighed them.
"""

from __future__ import annotations

import torch


def medoid_index(chunks: torch.Tensor) -> int:
    """Index of the medoid of ``chunks`` ``(K, horizon, action_dim)``: the chunk with the
    smallest summed Euclidean distance to the others (the first such on a tie)."""
    if chunks.dim() != 3 or chunks.shape[0] < 1:
        raise ValueError(f"chunks must be (K >= 1, horizon, action_dim), got {tuple(chunks.shape)}")
    flat = chunks.reshape(chunks.shape[0], -1).double()
    return int(torch.cdist(flat, flat).sum(dim=1).argmin())
