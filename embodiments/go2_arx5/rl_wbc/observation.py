"""The actor observation of the learned whole-body controller: ONE implementation, batched.

Both the training environment (``N`` robots at once) and the deployed controller (``N = 1``)
call :func:`actor_observation`; nothing else builds the observation.

Layout (facts section 5), concatenated in this order, ``(N, layout.size)``:

==================  ==========  ===============================================================
term                size        value
==================  ==========  ===============================================================
``joint_pos``       18          ``q - q_default`` [rad], controller joint order
``joint_vel``       18          ``qd * 0.05`` [rad/s scaled]
``gravity``         3           unit gravity vector in the base frame (``(0, 0, -1)`` level)
``ang_vel``         3           base angular velocity in the base frame ``* 0.25`` [rad/s scaled]
``targets``         9 * K       per preview time ``k`` (in order): ``T_rel = inv(T_task_tcp) @
                                T_task_target_k``; position ``T_rel[:3, 3] * 10`` [m scaled],
                                then ``rot6d(T_rel[:3, :3]) * 1.5`` (first two ROWS,
                                :func:`core.geometry.matrix_to_rot6d`)
``last_action``     18          the policy's previous output (unscaled)
==================  ==========  ===============================================================

``T_task_tcp`` is the robot's own estimate of its TCP in the task frame, odometry times
kinematics (``T_task_base @ T_base_tcp``). Until the first odometry pose has arrived
(``targets_valid`` False) every entry of the ``targets`` block is ``-1``.

Because targets are expressed relative to the current TCP, the observation does not depend on
which fixed frame the targets and the TCP are given in (task or body frame), only on their
relative pose; the frame a target *lives* in is a property of the environment that moves it.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from core import geometry as geo
from core.errors import CheckpointError, GeometryError

#: values per preview time: position (3) + rot6d (6)
TARGET_SIZE = 9


class ObservationLayout(BaseModel):
    """Names, sizes and scales of the actor observation; stored in every exported policy."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    preview_times: tuple[float, ...] = Field(
        (0.02, 0.04, 0.06, 1.0),
        description="target sample times relative to now [s], non-decreasing (released runs: -0.06 ... 0.06, 1.0)",
    )
    num_joints: int = Field(18, gt=0, description="joint vector length (legs FL, FR, RL, RR then arm joint1..6)")
    joint_vel_scale: float = Field(0.05, gt=0.0, description="factor on joint velocities [rad/s]")
    ang_vel_scale: float = Field(0.25, gt=0.0, description="factor on the base angular velocity [rad/s]")
    target_pos_scale: float = Field(10.0, gt=0.0, description="factor on target positions relative to the TCP [m]")
    target_rot_scale: float = Field(1.5, gt=0.0, description="factor on the rot6d of target rotations relative to the TCP")
    missing_target_value: float = Field(-1.0, description="fill value of the targets block before the first odometry pose")

    @field_validator("preview_times")
    @classmethod
    def _non_decreasing(cls, v: tuple[float, ...]) -> tuple[float, ...]:
        if len(v) == 0:
            raise ValueError("preview_times needs at least one time")
        if any(b < a for a, b in zip(v[:-1], v[1:])):
            raise ValueError(f"preview_times must be non-decreasing, got {v}")
        return v

    @property
    def num_previews(self) -> int:
        return len(self.preview_times)

    def terms(self) -> tuple[tuple[str, int], ...]:
        """``(name, size)`` of each term, in order."""
        n = self.num_joints
        return (
            ("joint_pos", n),
            ("joint_vel", n),
            ("gravity", 3),
            ("ang_vel", 3),
            ("targets", TARGET_SIZE * self.num_previews),
            ("last_action", n),
        )

    @property
    def size(self) -> int:
        return sum(s for _, s in self.terms())

    def slices(self) -> dict[str, slice]:
        """Term name -> its slice of the observation vector."""
        out, start = {}, 0
        for name, size in self.terms():
            out[name] = slice(start, start + size)
            start += size
        return out

    def check_matches(self, other: ObservationLayout, where: str) -> None:
        """Raise :class:`CheckpointError` naming every field in which ``other`` differs."""
        diffs = [
            f"{k}: checkpoint {getattr(other, k)!r}, expected {getattr(self, k)!r}"
            for k in type(self).model_fields
            if getattr(self, k) != getattr(other, k)
        ]
        if diffs:
            raise CheckpointError(
                f"{where}: observation layout does not match the configured one ({'; '.join(diffs)}). "
                "Use a checkpoint trained with this layout, or set the controller's `observation` options "
                "to the checkpoint's layout."
            )


def carried_with_base(T_base_now: np.ndarray, T_base_start: np.ndarray, T_targets: np.ndarray) -> np.ndarray:
    """The body-frame ablation's targets: task-frame targets ``(N, K, 4, 4)`` carried along
    with the base, ``T_base_now @ inv(T_base_start) @ T_target``, for base poses ``(N, 4, 4)``
    now and at the start (the same frame as the targets). The base's motion since the start then
    moves the targets with it, so the controller cannot correct it (paper, Table 1 ablation)."""
    carry = np.asarray(T_base_now) @ geo.invert_transform(np.asarray(T_base_start))
    return carry[:, None] @ np.asarray(T_targets)


def target_block(
    layout: ObservationLayout, T_task_tcp: np.ndarray, T_task_targets: np.ndarray, targets_valid: np.ndarray
) -> np.ndarray:
    """The ``targets`` term ``(N, 9 K)``.

    ``T_task_tcp`` ``(N, 4, 4)``; ``T_task_targets`` ``(N, K, 4, 4)`` at ``layout.preview_times``;
    ``targets_valid`` ``(N,)`` bool (False: no odometry yet, the row is ``missing_target_value``).
    """
    n, k = T_task_targets.shape[0], T_task_targets.shape[1]
    if k != layout.num_previews:
        raise GeometryError(f"got {k} targets per robot, the layout has {layout.num_previews} preview times")
    rel = geo.relative_transform(T_task_tcp[:, None], T_task_targets)  # (N, K, 4, 4)
    block = np.empty((n, k, TARGET_SIZE))
    block[..., :3] = rel[..., :3, 3] * layout.target_pos_scale
    block[..., 3:] = geo.matrix_to_rot6d(rel[..., :3, :3]) * layout.target_rot_scale
    block = block.reshape(n, k * TARGET_SIZE)
    block[~np.asarray(targets_valid, bool)] = layout.missing_target_value
    return block


def actor_observation(
    layout: ObservationLayout,
    *,
    q: np.ndarray,
    qd: np.ndarray,
    q_default: np.ndarray,
    gravity_base: np.ndarray,
    angvel_base: np.ndarray,
    T_task_tcp: np.ndarray,
    T_task_targets: np.ndarray,
    targets_valid: np.ndarray,
    last_action: np.ndarray,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """The actor observation ``(N, layout.size)`` (float64, or written into ``out``).

    Shapes: ``q``, ``qd``, ``last_action`` ``(N, n)``; ``q_default`` ``(n,)`` or ``(N, n)``;
    ``gravity_base``, ``angvel_base`` ``(N, 3)``; poses as in :func:`target_block`.
    """
    q = np.asarray(q, float)
    n = q.shape[0]
    obs = np.empty((n, layout.size)) if out is None else out
    s = layout.slices()
    obs[:, s["joint_pos"]] = q - q_default
    obs[:, s["joint_vel"]] = np.asarray(qd, float) * layout.joint_vel_scale
    obs[:, s["gravity"]] = gravity_base
    obs[:, s["ang_vel"]] = np.asarray(angvel_base, float) * layout.ang_vel_scale
    obs[:, s["targets"]] = target_block(layout, T_task_tcp, T_task_targets, targets_valid)
    obs[:, s["last_action"]] = last_action
    return obs
