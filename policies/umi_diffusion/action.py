"""UMI actions <-> task-frame TCP trajectories (facts §8).

An action step is 10 numbers: the TCP position ``(3,)`` [m] and rot6d ``(6,)`` **relative to
the TCP pose at the last observation** (``T_rel = inv(T_ref) @ T``), then the absolute gripper
width [m]. Step ``k`` (0-based) is timed at ``t_ref + k * dt``.

Decoding drops steps timed before the observation time ``t_ref`` (after shifting them earlier
by the policy-to-robot ``latency``: a command must be sent that much before it should be
executed, like UMI's ``robot_action_latency``). The network's widths are unconstrained; values
below 0 m are clipped to 0 (the upper limit is the embodiment's, enforced by its safety layer).
"""

from __future__ import annotations

import logging

import numpy as np

from core import geometry as geo
from core.errors import GeometryError
from core.trajectory import Trajectory

logger = logging.getLogger(__name__)

ACTION_DIM = 10
#: tolerance when comparing a step time with the observation time [s]
TIME_EPS = 1e-9


def encode_actions(T_task_tcp: np.ndarray, widths: np.ndarray, T_task_ref: np.ndarray) -> np.ndarray:
    """``(N, 10)`` UMI actions of poses ``(N, 4, 4)`` and widths ``(N,)`` [m], relative to ``T_task_ref``."""
    T_rel = geo.relative_transform(np.asarray(T_task_ref), np.asarray(T_task_tcp))
    widths = np.asarray(widths, dtype=np.float64).reshape(-1, 1)
    return np.concatenate([T_rel[..., :3, 3], geo.matrix_to_rot6d(T_rel[..., :3, :3]), widths], axis=-1)


def decode_poses(actions: np.ndarray, T_task_ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(T_task_tcp (N, 4, 4), widths (N,))`` of ``(N, 10)`` actions (rot6d by Gram-Schmidt)."""
    a = np.asarray(actions, dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != ACTION_DIM:
        raise GeometryError(f"UMI actions must have shape (N, {ACTION_DIM}), got {a.shape}")
    T_rel = geo.make_transform(geo.rot6d_to_matrix(a[:, 3:9]), a[:, :3])
    return np.asarray(T_task_ref) @ T_rel, a[:, 9].copy()


def squeezed_widths(widths: np.ndarray, offset: float, open_width: float) -> np.ndarray:
    """Commanded gripper widths [m] for predicted ``widths``: ``offset`` narrower once a width is
    ``offset`` or more below ``open_width`` (the demonstrations' widest), ramping in linearly
    above that, so the fully open gripper stays fully open; never below 0.

    The actions are demonstrated *measured* widths: on an object they equal its width, and a
    position-controlled gripper commanded exactly that holds it without squeezing.
    """
    widths = np.asarray(widths, dtype=np.float64)
    return np.maximum(widths - np.clip(open_width - widths, 0.0, offset), 0.0)


def decode_actions(
    actions: np.ndarray,
    T_task_ref: np.ndarray,
    t_ref: float,
    dt: float,
    latency: float = 0.0,
    width_offset: float = 0.0,
    open_width: float = np.inf,
) -> Trajectory:
    """A task-frame :class:`Trajectory` of ``(N, 10)`` actions predicted at observation time ``t_ref``.

    Step ``k`` is at ``t_ref + k * dt - latency``; steps before ``t_ref`` are dropped. If every
    step is (the latency exceeds the horizon), the last pose is held from ``t_ref`` on and a
    warning is logged. Widths [m] go through :func:`squeezed_widths`.
    """
    T, widths = decode_poses(actions, T_task_ref)
    widths = squeezed_widths(widths, width_offset, open_width)
    times = t_ref + dt * np.arange(len(T)) - latency
    keep = times >= t_ref - TIME_EPS
    if not np.any(keep):
        logger.warning(
            "all %d action steps lie before the observation time (latency %.3f s > horizon %.3f s): "
            "holding the last predicted pose", len(T), latency, dt * (len(T) - 1)
        )
        return Trajectory.hold(t_ref, T[-1], float(widths[-1]))
    return Trajectory.from_transforms(times[keep], T[keep], widths[keep], frame="task")
