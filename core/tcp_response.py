"""Making a stiff robot's TCP respond to its targets like another body's (a reference model).

A policy trained on one body learns that body's response to its own commands. The hand-held
UMI gripper is a Cartesian impedance on a free body: a mass-spring-damper that trails its
target by a few millimetres and rounds off every step. A position-controlled arm follows the
same target almost exactly, so where a new chunk starts off the old one's course it jumps
where the gripper would have eased over.

:class:`TcpResponse` is such a response, per axis a linear second-order system

    x'' = w^2 (u - x) - 2 z w x'       (position, per axis of the task frame)
    e'' = -w_r^2 e - 2 z_r w_r e'      (rotation: e = rotvec(R R_u^T), the error to the target u)

(``w = 2 pi frequency_hz``, ``z`` the damping ratio). :class:`TcpResponseFilter` runs it on
the tracked target at the controller rate, the target held over each period as a servo holds
it (exact zero-order-hold discretisation), and gives the controller the filtered pose instead;
every sample of a preview gets the same correction, so the preview's own course (its
velocity feed-forward) is kept. The rotation uses one error vector for all three axes, exact
for turns about a fixed axis and close for the small per-period errors it sees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import expm

from core import geometry as geo
from core.values import PreviewTargets


@dataclass(frozen=True)
class TcpResponse:
    """A TCP's response to its target: natural frequencies [Hz] and damping ratios [-]."""

    frequency_hz: float
    damping_ratio: float
    rotation_frequency_hz: float
    rotation_damping_ratio: float

    def __post_init__(self) -> None:
        for name in ("frequency_hz", "rotation_frequency_hz"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TcpResponse.{name} must be > 0 Hz, got {getattr(self, name)}")
        for name in ("damping_ratio", "rotation_damping_ratio"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"TcpResponse.{name} must be >= 0, got {getattr(self, name)}")

    @classmethod
    def of_impedance(
        cls, mass_kg: float, stiffness_n_m: float, damping_n_s_m: float,
        inertia_kg_m2: float, rotation_stiffness_nm_rad: float, rotation_damping_nm_s_rad: float,
    ) -> TcpResponse:  # fmt: skip
        """The response of a free body of that mass and inertia on that Cartesian impedance."""
        w = np.sqrt(stiffness_n_m / mass_kg)
        w_r = np.sqrt(rotation_stiffness_nm_rad / inertia_kg_m2)
        return cls(
            frequency_hz=float(w / (2 * np.pi)),
            damping_ratio=float(damping_n_s_m / (2 * np.sqrt(stiffness_n_m * mass_kg))),
            rotation_frequency_hz=float(w_r / (2 * np.pi)),
            rotation_damping_ratio=float(rotation_damping_nm_s_rad / (2 * np.sqrt(rotation_stiffness_nm_rad * inertia_kg_m2))),
        )


def _transition(frequency_hz: float, damping_ratio: float, dt: float) -> np.ndarray:
    """``(2, 2)``: (error, rate) after ``dt`` [s] of ``e'' = -w^2 e - 2 z w e'``."""
    w = 2 * np.pi * frequency_hz
    return expm(np.array([[0.0, 1.0], [-w * w, -2.0 * damping_ratio * w]]) * dt)


class TcpResponseFilter:
    """:class:`TcpResponse` run on a preview's targets, one step per control period ``dt`` [s].

    The state is the filtered pose ``T_task_tcp`` (4, 4) with its linear and angular velocity
    (task frame). It starts at the measured TCP at rest (:meth:`start`), on the first preview
    after a reset or a hold.
    """

    def __init__(self, response: TcpResponse, dt: float) -> None:
        if not dt > 0:
            raise ValueError(f"the control period must be > 0 s, got {dt}")
        self.response = response
        self._phi = _transition(response.frequency_hz, response.damping_ratio, dt)
        self._phi_r = _transition(response.rotation_frequency_hz, response.rotation_damping_ratio, dt)
        self.T: np.ndarray | None = None
        self.v = np.zeros(3)
        self.w = np.zeros(3)

    def reset(self) -> None:
        """Forget the state: the next :meth:`step` needs :meth:`start` first (after a hold)."""
        self.T = None

    def start(self, T_task_tcp: np.ndarray) -> None:
        """Start at rest at the measured TCP ``T_task_tcp`` (4, 4)."""
        self.T = np.array(T_task_tcp, dtype=np.float64)
        self.v = np.zeros(3)
        self.w = np.zeros(3)

    def step(self, preview: PreviewTargets) -> PreviewTargets:
        """Advance one period towards ``preview``'s first target; the preview moved by the same
        correction (``T_filtered @ inv(T_target)``, in the task frame) for every sample."""
        if self.T is None:
            raise RuntimeError("TcpResponseFilter.step before start(): give it the measured TCP first")
        U = preview.T_task_tcp[0]
        e = self.T[:3, 3] - U[:3, 3]
        p = U[:3, 3] + self._phi[0, 0] * e + self._phi[0, 1] * self.v
        self.v = self._phi[1, 0] * e + self._phi[1, 1] * self.v
        e_r = geo.matrix_to_rotvec(self.T[:3, :3] @ U[:3, :3].T)
        r = self._phi_r[0, 0] * e_r + self._phi_r[0, 1] * self.w
        self.w = self._phi_r[1, 0] * e_r + self._phi_r[1, 1] * self.w
        self.T = geo.make_transform(geo.rotvec_to_matrix(r) @ U[:3, :3], p)
        correction = self.T @ geo.invert_transform(U)
        return PreviewTargets(
            now=preview.now, times=preview.times, T_task_tcp=correction @ preview.T_task_tcp,
            gripper_width=preview.gripper_width,
        )
